"""``python -m study plan``: the poses to measure on a serial robot, in the order to visit."""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from study.cli.common import Subparsers, UsageError, add_force
from study.cli.robot_args import add_robot_arguments, robot_from_args


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import ACCURACY_CRITERIA, CRITERIA, SEARCHES, WORST_CASE_CRITERIA

    p = sub.add_parser("plan", help="which poses to measure on a serial robot, and in which "
                                    "order",
                       description="Draw candidates the tracker sees and that do not "
                                   "self-collide, choose K by a criterion, order them to keep "
                                   "joint travel short (nearest neighbour + 2-opt) and write "
                                   "PLAN/plan.csv (joint targets, expected tracker reading) and "
                                   "PLAN/plan.json (robot file and hash, frames, criterion, "
                                   "predicted accuracy, the command).")
    add_robot_arguments(p, required=True)
    p.add_argument("--poses", type=int, required=True, metavar="K", help="poses to measure")
    p.add_argument("--pool", type=int, default=200, help="candidates (default: %(default)s)")
    p.add_argument("--criterion", default="O1", type=str.upper,
                   choices=[*CRITERIA, *ACCURACY_CRITERIA, *WORST_CASE_CRITERIA],
                   help="index to maximise, or IA / GA: the predicted mean / worst pose error "
                        "over random poses of the workspace to minimise (default: "
                        "%(default)s)")
    p.add_argument("--search", default="exchange", choices=SEARCHES)
    p.add_argument("--seed", type=int, default=0, help="seed of the candidates")
    p.add_argument("--scenario", default="clean", help="the tracker's model (clean|paper)")
    p.add_argument("--scene", metavar="FILE.xml",
                   help="an MJCF of the cell (table, fixtures, walls; in the robot file's root "
                        "frame, m): no planned pose touches it")
    p.add_argument("--candidates", metavar="FILE.csv",
                   help="your own candidate poses instead of --pool random ones: one row per "
                        "pose, a column per joint (<joint>_deg|_rad, _mm|_m; a plan.csv "
                        "qualifies); those out of the tracker's view or colliding are counted "
                        "and left out")
    p.add_argument("--compliance", action="store_true",
                   help="plan for calibrate --compliance: the criterion sees the joint "
                        "compliances the robot's gravity torques make identifiable")
    p.add_argument("--out", required=True, help="output plan folder")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan the measurements and write the folder."""
    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from sim.serial.dataset import reading_columns
    from sim.serial.spec import REVOLUTE
    from sim.transforms import matrix_to_quaternion
    from study.identification.serial_model import measured_setup
    from study.selection.plan import PREDICTION_POSES, PREDICTION_SIGMA, plan_measurements

    if args.poses < 1 or (args.candidates is None and args.pool < args.poses):
        raise UsageError(f"--poses must be between 1 and --pool ({args.pool}), got "
                         f"{args.poses}")
    robot = robot_from_args(args)
    source = Path(robot.chain.source).resolve()
    offset = tuple(args.tool_offset) if args.tool_offset else None
    arm, model = measured_setup(str(source), args.base, args.tool, offset, args.measure)
    candidates = None
    if args.candidates is not None:
        from sim.pose_table import read_candidates

        candidates = read_candidates(args.candidates, arm.seen.joints, arm.seen.chain.limits)
        args.pool = candidates.shape[0]
    if args.criterion == "GA" and args.search in ("greedy", "exact"):
        raise UsageError(f"--criterion GA (the predicted worst error, not a spectral index) "
                         f"is searched by exchange, elimination, random or exhaustive, not "
                         f"{args.search}")
    if args.search == "exhaustive" and args.pool > 30:
        raise UsageError("--search exhaustive is not feasible beyond a pool of 30; use "
                         "exchange or exact")
    if args.compliance:
        from study.identification.serial_model import with_compliance

        model = with_compliance(model)
    scenario = get_scenario(args.scenario)
    scene = None
    if args.scene is not None:
        from sim.serial.collision import scene_collision

        scene = scene_collision(source, robot.chain, args.scene)
    plan = plan_measurements(arm, model, args.poses, args.pool, args.criterion, args.search,
                             np.random.default_rng(args.seed), scenario, scene, candidates)
    import pandas as pd

    revolute = np.array([j.kind == REVOLUTE for j in arm.seen.chain.actuated])
    shown = np.where(revolute, np.degrees(plan.joints), plan.joints * 1000.0)
    table = pd.DataFrame(shown, columns=reading_columns(arm.seen))
    table.insert(0, "pool_id", plan.pool_ids)
    table.insert(0, "order", np.arange(1, len(plan.pool_ids) + 1))
    for i, axis in enumerate("xyz"):
        table[f"expected_t{axis}_mm"] = plan.expected[:, i, 3] * 1000.0
    if args.measure == "pose":
        quat = matrix_to_quaternion(plan.expected[:, :3, :3])
        for i, name in enumerate(("q0", "qx", "qy", "qz")):
            table[f"expected_{name}"] = quat[:, i]
    camera = arm.seen.chain.joints[0].origin @ np.linalg.inv(robot.chain.joints[0].origin)
    command = "python -m study " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["plan"] else \
        f"python -m study plan --robot {args.robot} --poses {args.poses} --pool {args.pool}"
    meta = {"robot": str(source), "sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
            "base": args.base, "tool": args.tool, "tool_offset_m": list(offset) if offset
            else None, "measure": args.measure,
            "base_in_tracker": camera.tolist(), "units": "joints deg (revolute) or mm; "
            "expected tracker readings mm, tracker frame",
            "criterion": args.criterion, "search": args.search, "value": plan.value,
            "parameters": model.names, "compliance": args.compliance,
            "candidates": None if args.candidates is None else {
                "file": str(Path(args.candidates).resolve()), "rows": args.pool,
                **plan.candidates_left_out},
            "poses": args.poses, "pool": args.pool, "seed": args.seed,
            "scenario": scenario.name, "scene": None if args.scene is None else
            str(Path(args.scene).resolve()), "joint_travel": plan.travel,
            "joint_travel_pool_order": plan.travel_unordered,
            "predicted_rms": {"translation_mm": plan.predicted_mm,
                              "rotation_deg": None if np.isnan(plan.predicted_deg)
                              else plan.predicted_deg,
                              "over_poses": PREDICTION_POSES,
                              "noise_m_rad": list(PREDICTION_SIGMA)},
            "command": command}
    inputs = {k: v for k, v in meta.items() if k in ("robot", "sha256", "base", "tool",
                                                     "measure", "criterion", "search", "poses",
                                                     "pool", "seed", "scenario", "scene",
                                                     "compliance", "candidates")}
    from study.reporting.plan_figure import plan_picture

    with output_folder(args.out, "plan", inputs, args.force) as staging:
        table.to_csv(Path(staging) / "plan.csv", index=False, float_format="%.10g")
        (Path(staging) / "plan.json").write_text(json.dumps(meta, indent=2) + "\n")
        plan_picture(plan, scenario.tracker, Path(staging) / "plan.png")
    saving = 1.0 - plan.travel / plan.travel_unordered if plan.travel_unordered else 0.0
    print(f"{arm.seen.chain.name}: {args.poses} of {args.pool} poses by {args.criterion} "
          f"({args.search}), value {plan.value:.6g}; joint travel {plan.travel:.3g} (pool "
          f"order {plan.travel_unordered:.3g}, {100 * saving:.0f} % shorter); predicted RMS "
          f"error {plan.predicted_mm:.3g} mm" + ("" if np.isnan(plan.predicted_deg) else
                                              f", {plan.predicted_deg:.3g} deg"))
    if plan.candidates_left_out:
        print(f"  of the {args.pool} candidates in {args.candidates}: "
              f"{plan.candidates_left_out['not_seen']} out of the tracker's view, "
              f"{plan.candidates_left_out['colliding']} colliding, left out")
    print(f"  wrote {args.out}/plan.csv, {args.out}/plan.json and {args.out}/plan.png")
    return 0
