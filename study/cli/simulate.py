"""``python -m study simulate``: simulate a data set of any robot and write it to a folder."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from study.cli.common import Subparsers, UsageError, add_force
from study.cli.robot_args import add_robot_arguments, robot_from_args

if TYPE_CHECKING:
    from sim.dataset import DataSet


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
    """Simulate a data set of the platform or a serial robot and write it to a folder."""
    from sim.dataset import write_dataset
    from sim.outputs import output_folder

    if args.verification < 0:                    # --poses: checked by _check_common
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
    if not np.isfinite(args.noise_scale) or args.noise_scale < 0:
        raise UsageError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    make, inputs, summary = _serial(args) if args.robot else _platform(args)
    with output_folder(args.out, "simulate", inputs, args.force) as staging:
        data = make()
        written = write_dataset(data, staging)
    for line in summary(data):
        print(line)
    for path in written:
        print(f"  wrote {args.out}/{path.name}")
    return 0


Plan = tuple[Callable[[], "DataSet"], dict[str, Any], Callable[["DataSet"], list[str]]]


def _platform(args: argparse.Namespace) -> Plan:
    """The platform's simulation (:func:`sim.simulate.simulate`), inputs and summary."""
    from sim.scenarios import get_scenario
    from sim.simulate import simulate

    if args.compliance is not None:
        raise UsageError("--compliance is for serial robots (--robot); the platform's "
                         "encoders sit on the joint side, so a joint's twist is read")
    scenario = get_scenario("paper" if args.scenario is None else args.scenario)
    inputs = {"scenario": scenario.name, "poses": args.poses, "verification": args.verification,
              "seed": args.seed, "noise_scale": args.noise_scale}

    def summary(data: DataSet) -> list[str]:
        errors = data.poses["error_mm"]
        return [f"scenario {scenario.name} (seed {args.seed}, noise scale "
                f"{args.noise_scale:g}): {len(data.poses)} calibration + {args.verification} "
                "verification poses",
                f"  tracker fit error of kept poses: mean {errors.mean():.3f} mm, range "
                f"{errors.min():.3f}-{errors.max():.3f} mm",
                f"  rejected: {data.require_truth().rejected}"]

    return (lambda: simulate(scenario, args.poses, args.verification, args.seed,
                             args.noise_scale)), inputs, summary


def _serial(args: argparse.Namespace) -> Plan:
    """A serial robot's simulation (:func:`sim.serial.simulate.simulate_serial`).

    ``truth.json`` also gets the truth's base values for the robot's base set: a
    noise-free fit over ``4 rank`` random poses drawn after the verification poses.
    """
    import dataclasses
    from pathlib import Path

    from sim.scenarios import get_scenario
    from sim.serial.simulate import run_settings, simulate_serial
    from sim.units import MM_PER_M
    from study.calibration.accuracy import exact_base_fit
    from study.calibration.residuals import rms_of
    from study.identification.serial_model import measured_setup

    robot = robot_from_args(args)
    scenario = get_scenario("clean" if args.scenario is None else args.scenario)
    offset = tuple(args.tool_offset) if args.tool_offset else None
    source = str(Path(robot.chain.source).resolve())
    arm, model = measured_setup(source, args.base, args.tool, offset, args.measure)
    seen = arm.seen
    compliance = true_compliance(args.compliance, seen)
    extra = ({} if compliance is None else
             {"compliance_urad_per_nm": (compliance * 1e6).tolist()})
    settings = run_settings(source, args.base, args.tool, offset, args.measure, scenario.name,
                            args.seed, args.noise_scale, **extra)

    def make() -> DataSet:
        rng = np.random.default_rng(args.seed)
        data = simulate_serial(arm, settings, scenario, args.poses, args.verification, rng,
                               args.noise_scale, compliance)
        exact_fit = exact_base_fit(model, data.truth.errors, rng)
        left = rms_of(exact_fit.residuals, MM_PER_M)
        data.truth = dataclasses.replace(
            data.truth, base_parameters=model.names, base_values=exact_fit.x,
            base_fit_residual={"translation_mm": left.translation_mm,
                               "rotation_deg": None if args.measure == "position"
                               else left.rotation_deg})
        return data

    def summary(data: DataSet) -> list[str]:
        return [f"{seen.chain.name} ({args.measure} measurements, {scenario.name} scenario, "
                f"seed {args.seed}): {len(data.poses)} calibration + {args.verification} "
                f"verification poses; {model.rank} base parameters"]

    inputs = {k: v for k, v in settings.to_dict().items() if k != "units"}
    return make, inputs, summary


def true_compliance(values: list[float] | None, seen: Any) -> np.ndarray | None:
    """``--compliance`` (urad/(N m)) as rad/(N m) per actuated joint; prismatic joints 0.

    Raises
    ------
    UsageError
        Not one value or one per joint, negative or beyond 1e4 urad/(N m), or a robot file
        without masses (the gravity torques need them).
    """
    if values is None:
        return None
    from sim.serial.compliance import gravity_torque, revolute_compliance

    joints = seen.chain.actuated
    given = np.asarray(values, dtype=float)
    if given.size not in (1, len(joints)):
        raise UsageError(f"--compliance takes one value or one per joint ({len(joints)}: "
                         f"{', '.join(j.name for j in joints)}), got {given.size}")
    if not np.all(np.isfinite(given)) or np.any(given < 0) or np.any(given > 1e4):
        raise UsageError(f"--compliance values must be in [0, 1e4] urad/(N m), got "
                         f"{given.tolist()}")
    out = revolute_compliance(seen.chain, given * 1e-6)
    try:
        gravity_torque(seen.chain)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return out
