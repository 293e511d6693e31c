"""``python -m study verify``: score a robot description on a data set's held-out poses."""

from __future__ import annotations

import argparse

from study.cli.common import Subparsers, print_json


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("verify", help="score a URDF/MJCF on a data set's verification poses",
                       description="RMS and per-pose errors of a robot description (the "
                                   "nominal file, an `export`ed calibration, a colleague's "
                                   "model) on DIR/verification.csv. A file with the export's "
                                   "tracker and measured-point frames is scored as written; "
                                   "any other is first registered (tracker-to-base and tool "
                                   "frames fitted on DIR/poses.csv).")
    p.add_argument("dataset", help="a serial robot's data set folder")
    p.add_argument("--model", required=True, metavar="FILE.urdf|FILE.xml",
                   help="the robot description to score")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Score the description and print the report."""
    from pathlib import Path

    from study.calibration.verification import verify_model
    from study.cli.common import UsageError

    if not Path(args.dataset).is_dir():
        raise UsageError(f"data set folder {args.dataset} not found")
    report = verify_model(args.dataset, args.model)
    if args.json:
        print_json(report)
        return 0
    rms = report["rms"]
    rotation = "" if rms["rotation_deg"] is None else f", {rms['rotation_deg']:.4g} deg"
    print(f"{args.model} on {report['n_poses']} verification poses of {args.dataset}, "
          f"{report['mode']}:")
    print(f"  RMS {rms['translation_mm']:.4g} mm{rotation}")
    print("  worst poses: " + ", ".join(f"id {w['id']} {w['translation_mm']:.3g} mm"
                                        for w in report["worst"]))
    return 0
