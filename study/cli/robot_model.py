"""``model --robot``: the identifiable error parameters of a serial robot, printed."""

from __future__ import annotations

import argparse

from study.cli.common import print_json
from study.cli.robot_args import robot_from_args


def run_serial_model(args: argparse.Namespace) -> int:
    """Print the joints, the error parameters and the identifiable base set."""
    from study.identification.serial_model import base_parameters, expected_count

    robot = robot_from_args(args)
    model = base_parameters(robot, args.measure, n_poses=args.poses, seed=args.seed)
    chain = robot.chain
    expected = expected_count(robot, args.measure)
    r, p = chain.counts
    if args.json:
        print_json({
            "robot": chain.name, "source": chain.source, "base": chain.base,
            "tool": chain.tool, "measure": args.measure, "revolute": r, "prismatic": p,
            "n_parameters": robot.n_errors, "rank": model.rank, "expected": expected,
            "n_poses": model.n_poses, "identifiable_set": model.names,
            "condition_number": float(model.singular_values[0] / model.singular_values[-1]),
            "dropped": [{"name": d.name, "equivalent_to": d.combination,
                         "residual": d.residual} for d in model.dependencies],
            "joints": [{"name": j.name, "kind": j.kind, "lower": j.lower, "upper": j.upper,
                        "mimic": (None if j.mimic is None else
                                  {"joint": j.mimic[0], "multiplier": j.mimic[1],
                                   "offset": j.mimic[2]})}
                       for j in chain.joints]})
        return 0
    print(f"Robot {chain.name!r} from {chain.source}: {chain.base} -> {chain.tool}, "
          f"{r} revolute + {p} prismatic joints")
    for j in chain.joints:
        unit = "rad" if j.kind == "revolute" else "m"
        driven = ("" if j.mimic is None else
                  f"  = {j.mimic[1]:g} x {j.mimic[0]} {j.mimic[2]:+g} (mimic: no reading)")
        print(f"  {j.name:24s} {j.kind:9s} [{j.lower:+.4g}, {j.upper:+.4g}] {unit}{driven}")
    print(f"\nError model: 6 frame errors (tx ty tz in m, rx ry rz in rad) per joint and "
          f"the tool = {robot.n_errors} parameters; {args.measure} measurements")
    sv = model.singular_values
    print(f"Identifiable over {model.n_poses} random poses (stacked Jacobian at nominal, "
          f"unit-norm columns): rank {model.rank} (4R + 2P + "
          f"{6 if args.measure == 'pose' else 3} = {expected}); condition number "
          f"{sv[0] / sv[-1]:.3g}")
    if model.rank < expected:
        print(f"  {expected - model.rank} fewer than a generic tool point gives: the measured "
              "point lies on a joint axis (give --tool-offset X Y Z) or axes are special")
    print("  base parameters: " + ", ".join(model.names))
    print("  dropped in preference order (and what reproduces their column):")
    for d in model.dependencies:
        combo = ", ".join(f"{v:+.4g}*{k}" for k, v in list(d.combination.items())[:4])
        print(f"    {d.name:28s} = {combo or '0 (does not move the tool)'}")
    return 0
