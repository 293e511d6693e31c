"""``simulate --robot`` and ``calibrate`` of a serial robot's data set (``robot.json``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from sim.units import MM_PER_M
from study.cli.common import UsageError
from study.cli.robot_args import robot_from_args


def simulate_serial(args: argparse.Namespace) -> int:
    """Simulate a true serial robot measured by the tracker; write its data set."""
    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from sim.serial.dataset import SerialTruth, write_serial_dataset
    from sim.serial.measure import ErrorBudget, collect_serial
    from study.calibration.serial_fit import calibrate_serial
    from study.identification.serial_model import measured_setup

    if not np.isfinite(args.noise_scale) or args.noise_scale < 0:
        raise UsageError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    if args.verification < 0:
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
    robot = robot_from_args(args)
    scenario = get_scenario("clean" if args.scenario is None else args.scenario)
    offset = tuple(args.tool_offset) if args.tool_offset else None
    source = str(Path(robot.chain.source).resolve())
    seen, model, collision = measured_setup(source, args.base, args.tool, offset, args.measure)
    rng = np.random.default_rng(args.seed)
    truth = ErrorBudget().sample(seen, rng)
    pool = collect_serial(seen, truth, args.poses, scenario, args.measure, rng,
                          collision=collision, noise_scale=args.noise_scale)
    ver = (collect_serial(seen, truth, args.verification, scenario, args.measure, rng,
                          collision=collision, noise_scale=args.noise_scale)
           if args.verification else None)
    grid = seen.sample_joints(4 * model.rank, rng)
    true_base = calibrate_serial(model, grid, seen.forward(grid, truth)).x
    settings = {"robot": source, "base": args.base, "tool": args.tool,
                "tool_offset_m": list(offset) if offset else None, "measure": args.measure,
                "scenario": scenario.name, "seed": args.seed, "noise_scale": args.noise_scale,
                "units": "readings in deg (revolute) or mm (prismatic); tracker in mm"}
    truth_doc = SerialTruth(seen.error_names, truth, model.names, true_base,
                            vars(ErrorBudget()))
    inputs = {k: v for k, v in settings.items() if k != "units"}
    empty = (np.zeros((0, seen.chain.n_joints)), np.zeros((0, 4, 4)))
    with output_folder(args.out, "simulate", inputs, args.force) as staging:
        written = write_serial_dataset(staging, seen, settings,
                                       (pool.readings, pool.measured),
                                       (ver.readings, ver.measured) if ver else empty,
                                       truth_doc)
    print(f"{seen.chain.name} ({args.measure} measurements, {scenario.name} scenario, seed "
          f"{args.seed}): {pool.q.shape[0]} calibration + {args.verification} verification "
          f"poses; {model.rank} base parameters")
    for path in written:
        print(f"  wrote {args.out}/{path.name}")
    return 0


def refuse_platform_model(args: argparse.Namespace) -> None:
    """One line if ``--model`` (the platform's models) is given with a serial data set."""
    from sim.serial.dataset import is_serial_dataset

    if getattr(args, "model", None) is not None and is_serial_dataset(args.dataset):
        raise UsageError(f"--model {args.model} names a model of the platform; {args.dataset} "
                         "is a serial robot's data set, calibrated on its base set: drop "
                         "--model")


def calibrate_serial_dataset(args: argparse.Namespace) -> int:
    """Calibrate the base parameters on a serial data set; verify; compare with the truth."""
    from sim.serial.dataset import pose_arrays
    from sim.transforms import pose_error
    from study.calibration.serial_fit import SerialAccuracy, calibrate_serial, pose_rms
    from study.identification.dataset_blocks import (
        open_serial_dataset,
        parse_ids,
        select_rows,
    )

    refuse_platform_model(args)
    data, seen, model = open_serial_dataset(args.dataset)
    table = data.poses
    if args.poses:
        table = select_rows(table, parse_ids(args.poses), str(Path(args.dataset) / "poses.csv"))
    q, measured = pose_arrays(seen, table)
    fit = calibrate_serial(model, q, measured, objective=args.objective)
    rows = 6 if data.settings.measure == "pose" else 3
    report: dict[str, Any] = {
        "robot": seen.chain.name, "measure": data.settings.measure,
        "objective": args.objective, "n_poses": int(q.shape[0]),
        "rank": model.rank, "converged": fit.converged,
        "parameters": [{"name": n, "value": float(v), "std": float(s),
                        "unit": "m" if length else "rad"}
                       for n, v, s, length in zip(model.names, fit.x, fit.std,
                                                  seen.is_length[model.kept], strict=True)],
        "final_translation_mm": pose_rms(pose_error(seen.forward(q, fit.errors),
                                                   measured)[:, :3])[0]}
    if data.verification is not None and len(data.verification):
        q_ver, m_ver = pose_arrays(seen, data.verification)
        report["verification_translation_mm"] = pose_rms(pose_error(
            seen.forward(q_ver, fit.errors), m_ver)[:, :3])[0]
    if data.truth is not None:
        truth = data.truth
        if truth.base_parameters != model.names:
            raise UsageError(f"{Path(args.dataset) / 'truth.json'}: its base parameters are "
                             "not the robot's base set; the truth belongs to another model")
        accuracy = SerialAccuracy(seen, truth.errors, np.random.default_rng(0))
        report["true_translation_mm"], true_deg = accuracy.of(fit.errors)
        if rows == 6:
            report["true_rotation_deg"] = true_deg
        z = (fit.x - truth.base_values) / fit.std
        report["recovery_mean_z2"] = float(np.mean(z**2))
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{report['robot']}: {report['n_poses']} poses, {model.rank} base parameters, "
          f"{'converged' if fit.converged else 'NOT converged'}")
    for p in report["parameters"]:
        scale, unit = (MM_PER_M, "mm") if p["unit"] == "m" else (np.degrees(1.0), "deg")
        print(f"  {p['name']:28s} {p['value'] * scale:+10.4f} +- {p['std'] * scale:.4f} {unit}")
    for key in ("final_translation_mm", "verification_translation_mm", "true_translation_mm",
                "true_rotation_deg", "recovery_mean_z2"):
        if key in report:
            print(f"  {key}: {report[key]:.4g}")
    return 0
