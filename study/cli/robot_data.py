"""``simulate --robot``: a serial robot's simulated data set (with ``robot.json``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from study.cli.common import UsageError
from study.cli.robot_args import robot_from_args


def simulate_serial(args: argparse.Namespace) -> int:
    """Simulate a true serial robot measured by the tracker; write its data set.

    :func:`sim.serial.simulate.simulate_serial`, plus the truth's base values for the
    robot's base set (a noise-free fit over ``4 rank`` random poses drawn after the
    verification poses) in ``truth.json``.
    """
    import dataclasses

    from sim.dataset import write_dataset
    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from sim.serial.simulate import run_settings
    from sim.serial.simulate import simulate_serial as simulate
    from sim.units import MM_PER_M
    from study.calibration.fit import calibrate
    from study.calibration.residuals import rms_of
    from study.identification.serial_model import measured_setup

    if not np.isfinite(args.noise_scale) or args.noise_scale < 0:
        raise UsageError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    if args.verification < 0:
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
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
    rng = np.random.default_rng(args.seed)
    data = simulate(arm, settings, scenario, args.poses, args.verification, rng,
                    args.noise_scale, compliance)
    grid = seen.sample_joints(4 * model.rank, rng)
    exact_fit = calibrate(grid, seen.forward(grid, data.truth.errors), model)
    left = rms_of(exact_fit.residuals, MM_PER_M)
    data.truth = dataclasses.replace(
        data.truth, base_parameters=model.names, base_values=exact_fit.x,
        base_fit_residual={"translation_mm": left.translation_mm,
                           "rotation_deg": None if args.measure == "position"
                           else left.rotation_deg})
    inputs = {k: v for k, v in settings.to_dict().items() if k != "units"}
    with output_folder(args.out, "simulate", inputs, args.force) as staging:
        written = write_dataset(data, staging)
    print(f"{seen.chain.name} ({args.measure} measurements, {scenario.name} scenario, seed "
          f"{args.seed}): {len(data.poses)} calibration + {args.verification} verification "
          f"poses; {model.rank} base parameters")
    for path in written:
        print(f"  wrote {args.out}/{path.name}")
    return 0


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
