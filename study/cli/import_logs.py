"""``python -m study import-logs``: a real serial robot's joint and tracker logs -> a data set.

The data set is the one ``simulate --robot`` writes (``robot.json``, ``poses.csv``, optional
``verification.csv``), without ``truth.json``; ``calibrate``, ``select``, ``export`` and
``verify`` read it. Log formats and matching: :mod:`sim.serial.import_logs`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from study.cli.common import Subparsers, UsageError, add_force
from study.cli.robot_args import add_robot_arguments, robot_from_args


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("import-logs", help="a serial robot's joint + tracker logs -> data set",
                       description="Match a joint log (frame or t, <joint>_deg|_rad|_mm|_m) "
                                   "with a tracker log (NDI Track export, or frame or t, "
                                   "x_mm, y_mm, z_mm, qw, qx, qy, qz) by frame number or by "
                                   "time, and write a data set folder; every sample left out "
                                   "is counted by reason.")
    add_robot_arguments(p, required=True)
    p.add_argument("--joints", required=True, help="joint log CSV")
    p.add_argument("--tracker", required=True, help="tracker log CSV (NDI export or plain)")
    p.add_argument("--match", choices=("frame", "time"), default="frame",
                   help="join by frame number or by timestamp (default: %(default)s)")
    p.add_argument("--tolerance", type=float, default=0.005,
                   help="largest time difference of a match, s (default: %(default)s)")
    p.add_argument("--tool-block", type=int, default=1,
                   help="NDI tool block to use (1-based)")
    p.add_argument("--cutoff", type=float, default=None,
                   help="drop samples whose tracker fit error is above this (mm)")
    p.add_argument("--static-speed", type=float, default=None, metavar="SPEED",
                   help="streams: keep only still poses, every joint slower than this (deg/s "
                        "for revolute, mm/s for prismatic joints); needs --match time")
    p.add_argument("--dwell", type=float, default=0.5,
                   help="with --static-speed: how long a pose must stay still, s "
                        "(default: %(default)s)")
    p.add_argument("--verification", type=int, default=0,
                   help="the last N matched poses go to verification.csv (default: 0)")
    p.add_argument("--plan", metavar="PLAN",
                   help="the plan folder the poses came from: its robot file must be this "
                        "one, unchanged (SHA-256), with the same frames")
    p.add_argument("--out", required=True, help="output data set folder")
    add_force(p)
    p.set_defaults(func=run)


def check_plan(plan: str, robot_file: Path, base: str, tool: str) -> None:
    """One line unless ``plan/plan.json`` was made for this very robot file and frames."""
    import hashlib
    import json

    from sim.inputs import MAX_JSON_BYTES, input_file

    path = Path(plan) / "plan.json"
    try:
        meta = json.loads(input_file(path, "plan file", MAX_JSON_BYTES).read_text())
    except FileNotFoundError:
        raise UsageError(f"--plan {plan}: no plan.json there; give the folder `plan` wrote"
                         ) from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise UsageError(f"{path}: not valid JSON") from None
    digest = hashlib.sha256(robot_file.read_bytes()).hexdigest()
    if not isinstance(meta, dict) or meta.get("sha256") != digest:
        raise UsageError(f"{robot_file} has changed since {path} was planned (SHA-256 "
                         f"{digest[:12]} vs {str(meta.get('sha256'))[:12]}); plan again or "
                         "import with the robot file the plan used")
    if (meta.get("base"), meta.get("tool")) != (base, tool):
        raise UsageError(f"{path} planned between {meta.get('base')!r} and {meta.get('tool')!r}"
                         f", not {base!r} and {tool!r}")


def run(args: argparse.Namespace) -> int:
    """Match the logs and write the data set folder."""
    from sim.dataset import DataSet, write_dataset
    from sim.outputs import output_folder
    from sim.serial.dataset import RobotSettings, SerialDataRobot
    from sim.serial.import_logs import import_logs
    from study.identification.serial_model import measured_setup

    if args.cutoff is not None and not (np.isfinite(args.cutoff) and args.cutoff > 0):
        raise UsageError(f"--cutoff must be a finite fit error > 0 (mm), got {args.cutoff}")
    if not (np.isfinite(args.tolerance) and args.tolerance > 0):
        raise UsageError(f"--tolerance must be a finite time > 0 (s), got {args.tolerance}")
    if args.verification < 0:
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
    static = None
    if args.static_speed is not None:
        if not (np.isfinite(args.static_speed) and args.static_speed > 0):
            raise UsageError(f"--static-speed must be a finite speed > 0, got "
                             f"{args.static_speed}")
        if not (np.isfinite(args.dwell) and args.dwell > 0):
            raise UsageError(f"--dwell must be a finite time > 0 (s), got {args.dwell}")
        if args.match != "time":
            raise UsageError("--static-speed finds still poses in time-stamped streams: add "
                             "--match time")
    robot = robot_from_args(args)
    source = str(Path(robot.chain.source).resolve())
    if args.plan is not None:
        check_plan(args.plan, Path(source), args.base, args.tool)
    offset = tuple(args.tool_offset) if args.tool_offset else None
    arm, _ = measured_setup(source, args.base, args.tool, offset, args.measure)
    if args.static_speed is not None:
        from sim.serial.import_logs import StaticDetection
        from sim.serial.spec import REVOLUTE

        per_joint = np.array([np.radians(args.static_speed) if j.kind == REVOLUTE
                              else args.static_speed / 1000.0 for j in arm.seen.chain.actuated])
        static = StaticDetection(per_joint, float(args.dwell))
    logs = import_logs(arm.seen, args.joints, args.tracker, args.measure, args.match,
                       args.tolerance, args.tool_block, args.cutoff, static)
    n = logs.readings.shape[0]
    if args.verification >= n:
        raise UsageError(f"--verification {args.verification} leaves no calibration pose of "
                         f"the {n} matched")
    cut = n - args.verification
    settings = {"robot": source, "base": args.base, "tool": args.tool,
                "tool_offset_m": list(offset) if offset else None, "measure": args.measure,
                "imported_from": {"joints": str(Path(args.joints).absolute()),
                                  "tracker": str(Path(args.tracker).absolute()),
                                  "match": args.match, "tolerance_s": args.tolerance,
                                  "static_speed": args.static_speed, "dwell_s": args.dwell,
                                  "skipped": logs.skipped},
                "units": "readings in deg (revolute) or mm (prismatic); tracker in mm"}
    inputs = {"joints": settings["imported_from"]["joints"],
              "tracker": settings["imported_from"]["tracker"], "robot": source,
              "base": args.base, "tool": args.tool, "measure": args.measure,
              "match": args.match, "tolerance": args.tolerance, "cutoff": args.cutoff,
              "verification": args.verification, "static_speed": args.static_speed,
              "dwell": args.dwell}
    data_robot = SerialDataRobot(arm.seen, RobotSettings.from_dict(settings, "the settings"))
    error = logs.fit_error_mm if np.all(np.isfinite(logs.fit_error_mm)) else None
    data = DataSet(data_robot.table(logs.readings[:cut], logs.measured[:cut],
                               None if error is None else error[:cut]),
                   data_robot.table(logs.readings[cut:], logs.measured[cut:],
                               None if error is None else error[cut:]), robot=data_robot)
    with output_folder(args.out, "import-logs", inputs, args.force) as staging:
        written = write_dataset(data, staging)
    print(f"imported {n} poses ({cut} calibration, {args.verification} verification) from "
          f"{args.joints} + {args.tracker}; skipped {logs.skipped or 'none'}")
    for path in written:
        print(f"  wrote {args.out}/{path.name}")
    return 0
