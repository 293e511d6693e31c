"""``python -m study render``: draw the mechanism into a PNG (headless)."""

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
    p = sub.add_parser("render", help="draw the mechanism into a PNG (headless)",
                       description="Render the nominal mechanism with MuJoCo (MUJOCO_GL=egl).")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--pose", nargs=4, type=float, default=[20.0, 15.0, -25.0, 10.0],
                   metavar=("J1", "J2", "J4", "J5"), help="joint angles in degrees")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=720)
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Draw the mechanism into a PNG (headless)."""
    from sim.kinematics import JOINT_RANGES
    from sim.outputs import output_file
    from sim.render import render_png

    pose = np.radians(np.array(args.pose, dtype=float))
    outside = ~np.isfinite(pose) | (pose < JOINT_RANGES[:, 0]) | (pose > JOINT_RANGES[:, 1])
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise UsageError(f"--pose {('J1', 'J2', 'J4', 'J5')[j]} = {args.pose[j]:g} deg is "
                         f"outside the joint range {np.degrees(JOINT_RANGES[j]).round(1).tolist()}"
                         " deg")
    if Path(args.out).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise UsageError(f"--out {args.out!r} must end in .png or .jpg (the image format)")
    if not (16 <= args.width <= 8192 and 16 <= args.height <= 8192):
        raise UsageError(f"--width and --height must be 16..8192 pixels, got {args.width} x "
                         f"{args.height}")
    with output_file(args.out, args.force) as staging:
        render_png(staging, np.array(args.pose, dtype=float), width=args.width,
                   height=args.height)
    print(f"wrote {args.out}")
    return 0
