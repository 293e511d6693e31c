"""``python -m study model``.

Print the parameter table and the identifiability result of a calibration model.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from sim.parameters import DEFAULT_MODEL, MODELS, Parameters, get_model
from study.cli.common import Subparsers, UsageError, print_json
from study.cli.robot_args import add_robot_arguments, robot_from_args

if TYPE_CHECKING:
    import pandas as pd


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("model", help="parameter table and identifiability of a model",
                       description="Print the calibration model's parameters (name, unit, "
                                   "nominal) and its identifiability over random poses; "
                                   "with --robot, the identifiable (base) error parameters "
                                   "of a serial robot from URDF or MJCF.")
    p.add_argument("--model", choices=sorted(MODELS),
                   help=f"the platform's calibration model (default: {DEFAULT_MODEL}); a "
                        "serial robot (--robot) has its base set and refuses it")
    p.add_argument("--poses", type=int, default=200,
                   help="random poses stacked for the rank test (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random poses")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_arguments(p)
    p.set_defaults(func=run)


def _model_table(model_name: str) -> pd.DataFrame:
    import pandas as pd

    m = get_model(model_name)
    nominal = Parameters.nominal()
    return pd.DataFrame({
        "name": m.parameter_names,
        "unit": [s.unit for s in m.specs],
        "nominal": [round(nominal[s.name] * s.display_factor, 6) for s in m.specs],
        "group": [s.group for s in m.specs],
        "meaning": [s.description for s in m.specs],
    })


def run(args: argparse.Namespace) -> int:
    """Print the parameter table and the identifiability result of a calibration model."""
    from study.identification.identifiability import analyse

    if args.robot:
        if args.model is not None:
            raise UsageError(f"--model {args.model} names a model of the platform; --robot "
                             f"{args.robot} is described by its base set: drop --model")
        return _serial_model(args)
    args.model = args.model or DEFAULT_MODEL
    report = analyse(args.model, n_poses=args.poses, seed=args.seed)
    table = _model_table(args.model)
    if args.json:
        sv = report.model_singular_values
        out = {
            "robot": "platform", "model": report.model.name,
            "n_parameters": report.model.n_parameters,
            "rank": report.rank,
            "full_column_rank": report.full_column_rank,
            "full_chain_rank": report.full_chain_rank,
            "n_chain_parameters": len(Parameters.nominal().vector),
            "n_poses": report.n_poses,
            "identifiable_set": list(report.identifiable_set),
            "condition_number": float(sv[0] / sv[-1]),
            "dropped": [{"name": d.name, "equivalent_to": d.combination,
                         "residual": d.residual} for d in report.dropped],
            "parameters": table[["name", "unit", "nominal"]].to_dict(orient="records"),
        }
        print_json(out)
        return 0
    m = report.model
    print(f"Calibration model '{m.name}': {m.description}")
    print(f"{m.n_parameters} parameters (lengths in mm, angles in deg; internal units mm, rad)\n")
    print(table.to_markdown(index=False))
    sv = report.model_singular_values
    print(f"\nIdentifiability over {report.n_poses} random poses in the joint ranges "
          "(stacked Jacobian at nominal, unit-norm columns):")
    print(f"  rank of '{m.name}': {report.rank} of {m.n_parameters} "
          f"({'full column rank' if report.full_column_rank else 'RANK DEFICIENT'}); "
          f"condition number {sv[0] / sv[-1]:.3g}")
    print(f"  rank of the over-parameterised chain: {report.full_chain_rank} of "
          f"{len(Parameters.nominal().vector)}")
    print("  dropped by the preference-order QR (and what reproduces their column):")
    for d in report.dropped:
        combo = ", ".join(f"{v:+.3f}*{k}" for k, v in d.combination.items())
        print(f"    {d.name:8s} = {combo}")
    print(f"  residual gap kept/dropped: {report.residual_gap:.1e}")
    return 0


def _serial_model(args: argparse.Namespace) -> int:
    """``model --robot``: the joints, the error parameters and the identifiable base set."""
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
