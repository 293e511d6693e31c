"""Data sets of a serial robot on disk: ``poses.csv``, ``verification.csv``, ``robot.json``.

One row per pose: ``id``, one reading per joint (``<joint>_deg`` for revolute joints,
``<joint>_mm`` for prismatic ones), the tracker's ``tx_mm ty_mm tz_mm`` and unit quaternion
``q0 qx qy qz`` (scalar first; identity for position measurements) in the tracker frame.
``robot.json`` names the robot file, frames, tool offset and measurement kind;
``truth.json`` (simulated only) holds the true frame errors (m, rad) and the true base
parameters.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.serial.robot import SerialRobot
from sim.serial.spec import REVOLUTE
from sim.transforms import homogeneous, matrix_to_quaternion, quaternion_to_matrix

POSE_COLUMNS = ("tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz")


def reading_columns(robot: SerialRobot) -> list[str]:
    """``<joint>_deg`` or ``<joint>_mm`` per joint."""
    return [f"{j.name}_{'deg' if j.kind == REVOLUTE else 'mm'}" for j in robot.chain.joints]


def poses_frame(robot: SerialRobot, readings: np.ndarray, measured: np.ndarray) -> pd.DataFrame:
    """The table of readings ``(n, J)`` (rad, m) and tracker poses ``(n, 4, 4)`` (m)."""
    revolute = np.array([j.kind == REVOLUTE for j in robot.chain.joints])
    shown = np.where(revolute, np.degrees(readings), readings * 1000.0)
    frame = pd.DataFrame(shown, columns=reading_columns(robot))
    frame.insert(0, "id", np.arange(readings.shape[0]))
    for i, axis in enumerate("xyz"):
        frame[f"t{axis}_mm"] = measured[:, i, 3] * 1000.0
    quat = matrix_to_quaternion(measured[:, :3, :3])
    for i, name in enumerate(("q0", "qx", "qy", "qz")):
        frame[name] = quat[:, i]
    return frame


def read_poses(robot: SerialRobot, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Readings ``(n, J)`` (rad, m) and poses ``(n, 4, 4)`` (m) from one CSV file.

    Raises
    ------
    ValueError
        A missing column, a non-numeric or non-finite value (the message names file, row
        and column) or a quaternion that is not of unit norm.
    """
    try:
        frame = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV file ({exc})") from None
    columns = reading_columns(robot)
    missing = [c for c in (*columns, *POSE_COLUMNS) if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; expected the robot's joints "
                         f"{columns} and {list(POSE_COLUMNS)}")
    values = frame[[*columns, *POSE_COLUMNS]].apply(pd.to_numeric, errors="coerce")
    bad = ~np.isfinite(values.to_numpy(dtype=float))
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{path}: row {row + 1}, column {values.columns[col]!r} is not a "
                         "finite number")
    data = values.to_numpy(dtype=float)
    revolute = np.array([j.kind == REVOLUTE for j in robot.chain.joints])
    readings = np.where(revolute, np.radians(data[:, :len(columns)]),
                        data[:, :len(columns)] / 1000.0)
    quat = data[:, len(columns) + 3:]
    norm = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        row = int(np.flatnonzero(np.abs(norm - 1.0) > 1e-6)[0])
        raise ValueError(f"{path}: row {row + 1}: quaternion norm {norm[row]:.6g} is not 1")
    poses = homogeneous(quaternion_to_matrix(quat / norm[:, None]),
                        data[:, len(columns):len(columns) + 3] / 1000.0)
    return readings, poses


def write_serial_dataset(folder: Path, robot: SerialRobot, settings: dict[str, Any],
                         pool: tuple[np.ndarray, np.ndarray],
                         verification: tuple[np.ndarray, np.ndarray],
                         truth: dict[str, Any] | None = None) -> list[Path]:
    """Write the tables, ``robot.json`` and (simulated) ``truth.json``; return the paths."""
    written = []
    for name, (readings, measured) in (("poses.csv", pool), ("verification.csv",
                                                            verification)):
        path = folder / name
        poses_frame(robot, readings, measured).to_csv(path, index=False, float_format="%.10g")
        written.append(path)
    for name, content in (("robot.json", settings), ("truth.json", truth)):
        if content is not None:
            path = folder / name
            path.write_text(json.dumps(content, indent=2) + "\n")
            written.append(path)
    return written
