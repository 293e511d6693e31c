"""``--robot FILE --base FRAME --tool FRAME``: the options that pick a serial robot."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from study.cli.common import UsageError

if TYPE_CHECKING:
    from sim.serial import SerialRobot


def add_robot_arguments(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """Add the robot options (without ``--robot``: the 4-DOF platform, unless required)."""
    parser.add_argument("--robot", metavar="FILE.urdf|FILE.xml|NAME", required=required,
                        help="a serial robot from URDF or MJCF instead of the platform, or "
                             "an example-robot-data name (ur3, ur5, ur10, panda)")
    parser.add_argument("--base", metavar="FRAME", help="base link (URDF) or body (MJCF)")
    parser.add_argument("--tool", metavar="FRAME",
                        help="tool link (URDF), or body or site (MJCF)")
    parser.add_argument("--tool-offset", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="measured point in the tool frame (m; default: its origin)")
    parser.add_argument("--measure", choices=("pose", "position"), default="pose",
                        help="what the tracker measures of the tool (default: %(default)s)")


def robot_from_args(args: argparse.Namespace) -> SerialRobot:
    """Load ``--robot`` between ``--base`` and ``--tool``; one-line errors."""
    from sim.serial import load_robot
    from sim.serial.examples import EXAMPLES, resolve_robot

    if args.robot not in EXAMPLES and (not args.base or not args.tool):
        raise UsageError("--robot needs --base FRAME and --tool FRAME (link names in URDF, "
                         "body or site names in MJCF)")
    try:
        # an example name wins over a folder of that name (e.g. a Monte-Carlo --out ur10)
        args.robot, args.base, args.tool = resolve_robot(args.robot, args.base, args.tool)
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    try:
        return load_robot(args.robot, args.base, args.tool, args.tool_offset)
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
