"""``python -m study blocks``: identification blocks of a serial robot's base parameters."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from study.cli.common import Subparsers, UsageError, add_force
from study.cli.robot_args import add_robot_arguments, robot_from_args


def add_parser(sub: Subparsers) -> None:
    """Register ``blocks`` on the subparsers ``sub``."""
    p = sub.add_parser("blocks", help="identification blocks of a serial robot (.npy)",
                       description="Per-pose identification Jacobian blocks of a URDF or "
                                   "MJCF serial robot's base parameters at random poses "
                                   "inside the joint limits (m, rad), for `select --blocks`. "
                                   "Writes FILE.npy (n, rows, rank) and FILE.json (column "
                                   "names, joint values, settings).")
    add_robot_arguments(p, required=True)
    p.add_argument("--poses", type=int, default=100, help="candidate poses (default: 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the poses")
    p.add_argument("--out", required=True, metavar="FILE.npy", help="blocks file to write")
    add_force(p)
    p.set_defaults(func=run_blocks)


def run_blocks(args: argparse.Namespace) -> int:
    """Write the blocks and their description."""
    from sim.outputs import check_output_file, output_file
    from study.identification.serial_model import base_parameters

    if not args.out.endswith(".npy"):
        raise UsageError(f"--out {args.out!r} must end in .npy")
    if args.poses < 1:
        raise UsageError(f"--poses must be a positive integer, got {args.poses}")
    from sim.serial.collision import self_collision

    robot = robot_from_args(args)
    side = Path(args.out).with_suffix(".json")
    for path in (args.out, side):             # both refused before any work or writing
        check_output_file(path, args.force)
    if side.exists() and not _is_blocks_description(side):
        raise UsageError(f"{side} exists and is not a blocks description; --out {args.out} "
                         f"writes its description there: move {side.name} or choose another "
                         "--out")
    model = base_parameters(robot, args.measure)
    checker = self_collision(robot.chain.source, robot.chain)
    q = _free_poses(robot, checker, args.poses, np.random.default_rng(args.seed))
    blocks = _in_chunks(model.blocks, q, "blocks")
    with output_file(args.out, args.force) as staging:
        np.save(staging, blocks)
    with output_file(str(side), args.force) as staging:
        Path(staging).write_text(json.dumps({
            "robot": robot.chain.name, "source": robot.chain.source, "base": args.base,
            "tool": args.tool, "tool_offset_m": args.tool_offset, "measure": args.measure,
            "seed": args.seed, "units": "m, rad", "shape": list(blocks.shape),
            "columns": model.names, "joint_names": [j.name for j in robot.chain.actuated],
            "self_collision_checked": checker is not None, "joints": q.tolist()},
            indent=2) + "\n")
    print(f"wrote {args.out} ({blocks.shape[0]} poses x {blocks.shape[1]} rows x "
          f"{blocks.shape[2]} base parameters) and {side}")
    print(f"select from them: python -m study select --blocks {args.out} -k K")
    return 0


def _is_blocks_description(path: Path) -> bool:
    """Whether ``path`` is a description an earlier ``blocks`` run wrote."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(doc, dict) and {"columns", "joints", "shape"} <= set(doc)


#: Rows per call when a bar shows progress; smaller requests run in one call, without a bar.
CHUNK_ROWS = 20_000


def _in_chunks(function: Any, q: np.ndarray, what: str) -> np.ndarray:
    """``function(q)`` row by row in chunks, with a progress bar for large ``q`` (n, dof)."""
    if q.shape[0] <= CHUNK_ROWS:
        return function(q)
    from tqdm import tqdm

    parts = []
    with tqdm(total=q.shape[0], desc=what, unit="pose", leave=False) as bar:
        for start in range(0, q.shape[0], CHUNK_ROWS):
            parts.append(function(q[start:start + CHUNK_ROWS]))
            bar.update(parts[-1].shape[0])
    return np.concatenate(parts)


def _free_poses(robot: Any, checker: Any, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` random joint values inside the limits that do not self-collide."""
    if checker is None:
        return robot.sample_joints(n, rng)
    parts, got = [], 0
    for _ in range(100):
        q = robot.sample_joints(max(2 * (n - got), 16), rng)
        q = q[~_in_chunks(checker.colliding, q, "self-collision check")]
        parts.append(q)
        got += q.shape[0]
        if got >= n:
            return np.concatenate(parts)[:n]
    raise UsageError(f"only {got} self-collision-free poses found for {n} requested; check the "
                     "joint limits and the collision geometry")
