"""``python -m study import-ndi``.

Turn an NDI Track export and an encoder log into a data set folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from study.cli.common import (
    Subparsers,
    UsageError,
    add_force,
)


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("import-ndi", help="import an NDI Track CSV export + encoder log",
                       description="Join tool transforms (Q0..Error blocks) of an NDI Track "
                                   "CSV export with an encoder log (frame, j1_deg, j2_deg, "
                                   "j4_deg, j5_deg) into DIR/poses.csv.")
    p.add_argument("tracker", help="NDI Track CSV export")
    p.add_argument("encoders", help="encoder log CSV")
    p.add_argument("--out", required=True, help="output data set folder")
    p.add_argument("--tool", type=int, default=1, help="tool block to use (1-based)")
    p.add_argument("--cutoff", type=float, default=None,
                   help="drop frames with fit error above this (mm), e.g. 0.30")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Turn an NDI Track export and an encoder log into a data set folder."""
    from sim.dataset import write_dataset
    from sim.ndi import import_ndi
    from sim.outputs import output_folder

    if args.cutoff is not None and not (np.isfinite(args.cutoff) and args.cutoff > 0):
        raise UsageError(f"--cutoff must be a finite fit error > 0 (mm), got {args.cutoff}")
    inputs = {"tracker": str(Path(args.tracker).absolute()),
              "encoders": str(Path(args.encoders).absolute()), "tool": args.tool,
              "cutoff": args.cutoff}
    with output_folder(args.out, "import-ndi", inputs, args.force) as staging:
        data, report = import_ndi(args.tracker, args.encoders, args.tool, args.cutoff)
        written = [p.name for p in write_dataset(data, staging)]
    print(f"imported {report.kept} poses from {args.tracker} + {args.encoders}; skipped "
          f"{report.skipped or 'none'}")
    for name in written:
        print(f"  wrote {args.out}/{name}")
    return 0
