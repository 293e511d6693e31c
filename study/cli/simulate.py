"""``python -m study simulate``: simulate a data set and write it to a folder."""

from __future__ import annotations

import argparse

import numpy as np

from study.cli.common import (
    Subparsers,
    UsageError,
    add_force,
)
from study.cli.robot_args import add_robot_arguments


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("simulate", help="simulate a data set of the true robot",
                       description="Write poses.csv, verification.csv and truth.json of a "
                                   "simulated robot (see the README for the columns).")
    p.add_argument("--scenario", default=None,
                   help="clean|paper (default: paper; clean with --robot)")
    p.add_argument("--poses", type=int, default=20, help="calibration pool size")
    p.add_argument("--verification", type=int, default=110, help="verification poses")
    p.add_argument("--seed", type=int, default=0, help="root seed")
    p.add_argument("--noise-scale", type=float, default=1.0,
                   help="scales every random measurement error; 0 = noise-free")
    p.add_argument("--compliance", type=float, nargs="+", metavar="URAD_PER_NM",
                   help="serial robots: the true joints' compliance in urad/(N m), one value "
                        "for every revolute joint or one per joint; the link sides deflect "
                        "by each pose's gravity torque (default: rigid)")
    p.add_argument("--out", required=True, help="output folder")
    add_robot_arguments(p)
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Simulate a data set and write it to a folder."""
    from sim.dataset import write_dataset
    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from sim.simulate import simulate

    if args.robot:
        from study.cli.robot_data import simulate_serial

        return simulate_serial(args)
    if args.compliance is not None:
        raise UsageError("--compliance is for serial robots (--robot); the platform's "
                         "encoders sit on the joint side, so a joint's twist is read")
    scenario = get_scenario("paper" if args.scenario is None else args.scenario)
    if args.verification < 0:                    # --poses: checked by _check_common
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
    if not np.isfinite(args.noise_scale) or args.noise_scale < 0:
        raise UsageError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    inputs = {"scenario": scenario.name, "poses": args.poses, "verification": args.verification,
              "seed": args.seed, "noise_scale": args.noise_scale}
    with output_folder(args.out, "simulate", inputs, args.force) as staging:
        data = simulate(scenario, args.poses, args.verification, args.seed, args.noise_scale)
        written = [p.name for p in write_dataset(data, staging)]
    errors = data.poses["error_mm"]
    print(f"scenario {scenario.name} (seed {args.seed}, noise scale {args.noise_scale:g}): "
          f"{len(data.poses)} calibration + {args.verification} verification poses")
    print(f"  tracker fit error of kept poses: mean {errors.mean():.3f} mm, range "
          f"{errors.min():.3f}-{errors.max():.3f} mm")
    print(f"  rejected: {data.require_truth().rejected}")
    for name in written:
        print(f"  wrote {args.out}/{name}")
    return 0
