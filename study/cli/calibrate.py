"""``python -m study calibrate``.

Calibrate on a data set; verify and compare with the truth when available.
"""

from __future__ import annotations

import argparse

from sim.parameters import DEFAULT_MODEL, MODELS
from study.cli.common import (
    Subparsers,
    add_objective_argument,
    print_json,
)


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import DEFAULT_OBJECTIVE

    p = sub.add_parser("calibrate", help="calibrate, verify and (simulated data) compare "
                                         "with the truth",
                       description="Nonlinear least-squares calibration on DIR/poses.csv; "
                                   "verification on DIR/verification.csv if present; "
                                   "recovery and true accuracy if DIR/truth.json exists.")
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--poses", help="pose ids to calibrate on, e.g. 0,2,5-9 (default: all)")
    p.add_argument("--model", choices=sorted(MODELS),
                   help=f"the platform's calibration model (default: {DEFAULT_MODEL}); a "
                        "serial robot is calibrated on its base set and refuses it")
    add_objective_argument(p, DEFAULT_OBJECTIVE)
    from study.choices import OUTLIER_ALPHA

    p.add_argument("--reject-outliers", action="store_true",
                   help="drop and report outlier poses (a robust residual test, "
                        f"Bonferroni at {OUTLIER_ALPHA:g}), refitting after each")
    p.add_argument("--compliance", action="store_true",
                   help="serial robots: identify the joints' compliance too (rad/(N m), the "
                        "link side deflected by each pose's gravity torque from the robot "
                        "file's masses), for the joints whose load varies enough")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate on a data set; verify and compare with the truth when available."""
    from study.identification.dataset_blocks import parse_ids
    from study.reporting.calibration_report import calibration_report, format_report

    ids = parse_ids(args.poses) if args.poses is not None else None
    report = calibration_report(args.dataset, ids, args.model, args.objective,
                                args.reject_outliers, args.compliance)
    if args.json:
        print_json(report)
    else:
        print(format_report(report))
    return 0
