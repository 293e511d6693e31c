"""``python -m study render``: draw the platform or a serial robot into a PNG (headless)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from study.cli.common import (
    Subparsers,
    UsageError,
    add_force,
)
from study.cli.robot_args import add_robot_arguments


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    p = sub.add_parser("render", help="draw the robot into a PNG (headless)",
                       description="Render the nominal platform, or a URDF/MJCF robot with the "
                                   "tracker where the harness puts it, with MuJoCo "
                                   "(MUJOCO_GL=egl).")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--pose", nargs="+", type=float, metavar="VALUE",
                   help="joint values: J1 J2 J4 J5 in degrees for the platform (default 20 15 "
                        "-25 10); one per actuated joint for --robot (deg, or mm for prismatic "
                        "joints; default: a pose the tracker sees)")
    p.add_argument("--camera", choices=("overview", "framed"), default=None,
                   help="the scene file's camera (whole frame of wires; the platform's "
                        "default: overview) or the camera that frames robot and tracker "
                        "(framed; a --robot has no scene file, so only framed)")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=720)
    add_robot_arguments(p)
    add_force(p)
    p.set_defaults(func=run)


def _platform_pose(values: list[float] | None) -> np.ndarray:
    from sim.kinematics import JOINT_RANGES

    values = [20.0, 15.0, -25.0, 10.0] if values is None else values
    if len(values) != 4:
        raise UsageError(f"--pose needs 4 values for the platform (J1 J2 J4 J5, deg), got "
                         f"{len(values)}")
    pose = np.radians(np.array(values, dtype=float))
    outside = ~np.isfinite(pose) | (pose < JOINT_RANGES[:, 0]) | (pose > JOINT_RANGES[:, 1])
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise UsageError(f"--pose {('J1', 'J2', 'J4', 'J5')[j]} = {values[j]:g} deg is "
                         f"outside the joint range {np.degrees(JOINT_RANGES[j]).round(1).tolist()}"
                         " deg")
    return np.array(values, dtype=float)


def _serial_image(args: argparse.Namespace) -> np.ndarray:
    """The robot at ``--pose`` (or a pose the tracker sees), its tracker and sight line."""
    from sim.render import LATEST_RGBA, Mark
    from sim.scenarios import get_scenario
    from sim.serial.measure import TrackedArm
    from sim.serial.render import serial_view
    from sim.serial.spec import REVOLUTE
    from study.cli.robot_args import robot_from_args

    robot = robot_from_args(args)
    arm = TrackedArm.load(args.robot, args.base, args.tool,
                          None if args.tool_offset is None else tuple(args.tool_offset),
                          args.measure)
    joints = robot.chain.actuated
    if args.pose is None:
        pose = arm.collect(np.zeros(arm.seen.n_errors), 1, get_scenario("clean"),
                           np.random.default_rng(0)).q[0]
    else:
        if len(args.pose) != len(joints):
            raise UsageError(f"--pose needs {len(joints)} values for {robot.chain.name} (one per "
                             f"actuated joint: {', '.join(j.name for j in joints)}), got "
                             f"{len(args.pose)}")
        shown = np.array(args.pose, dtype=float)
        revolute = np.array([j.kind == REVOLUTE for j in joints])
        pose = np.where(revolute, np.radians(shown), shown / 1000.0)
        limits = robot.chain.limits
        outside = ~np.isfinite(pose) | (pose < limits[:, 0]) | (pose > limits[:, 1])
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            unit, scale = ("deg", np.degrees) if revolute[j] else ("mm", lambda v: v * 1000.0)
            raise UsageError(f"--pose {joints[j].name} = {args.pose[j]:g} {unit} is outside "
                             f"its limits {np.round(scale(limits[j]), 1).tolist()} {unit}")
    with serial_view(robot, arm.seen, args.width, args.height, fast=False) as view:
        tip = view.tool_points(pose[None])[0]
        return view.draw(pose, [Mark(tip, 0.006 * view.view_distance, LATEST_RGBA, True)])


def run(args: argparse.Namespace) -> int:
    """Draw the platform or a serial robot into a PNG (headless)."""
    from sim.outputs import output_file
    from sim.render import render_png

    if Path(args.out).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise UsageError(f"--out {args.out!r} must end in .png or .jpg (the image format)")
    if not (16 <= args.width <= 8192 and 16 <= args.height <= 8192):
        raise UsageError(f"--width and --height must be 16..8192 pixels, got {args.width} x "
                         f"{args.height}")
    if args.robot is None:
        pose = _platform_pose(args.pose)
        with output_file(args.out, args.force) as staging:
            render_png(staging, pose, width=args.width, height=args.height,
                       camera=args.camera or "overview")
    else:
        if args.camera == "overview":
            raise UsageError("--camera overview is the platform's scene camera; a --robot is "
                             "drawn from its own file with the framed camera: drop --camera "
                             "or give --camera framed")
        import matplotlib.pyplot as plt

        image = _serial_image(args)
        with output_file(args.out, args.force) as staging:
            plt.imsave(staging, image)
    print(f"wrote {args.out}")
    return 0
