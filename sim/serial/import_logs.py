"""A serial robot's real measurements in: a joint log and a tracker log -> pose rows.

Joint log (CSV): a key column, ``frame`` (integer) or ``t`` (seconds), and one reading per
joint of the chain named by the joint and its unit: ``<joint>_deg`` or ``<joint>_rad``
(revolute), ``<joint>_mm`` or ``<joint>_m`` (prismatic). Other columns are ignored.

Tracker log: an NDI Track CSV export (tool blocks ``Q0 .. Error``, frames as the key; see
:mod:`sim.ndi`), or a plain CSV with ``frame`` or ``t``, ``x_mm y_mm z_mm`` and, for pose
measurements, ``qw qx qy qz`` (scalar first), and optionally ``error_mm``.

Matching: by frame number (equal keys), or by time (each joint sample takes the nearest
tracker sample within ``tolerance`` seconds, each tracker sample used once). Every sample
left out is counted by its reason; a repeated key is an error naming the file and row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sim.errors import DataSetError
from sim.pose_table import MAX_ID, joint_columns, numeric_column, read_csv_checked
from sim.serial.robot import SerialRobot
from sim.transforms import homogeneous, nearest_rotation, quaternion_to_matrix

MATCHES = ("frame", "time")


@dataclass
class LogImport:
    """Matched samples and the count of every sample left out, by reason."""

    readings: np.ndarray                       # (n, J) rad or m
    measured: np.ndarray                       # (n, 4, 4) m, tracker frame
    fit_error_mm: np.ndarray                   # (n,), NaN where the log has none
    keys: np.ndarray                           # (n,) the joint log's keys
    skipped: dict[str, int] = field(default_factory=dict)

    def skip(self, reason: str, count: int = 1) -> None:
        """Count ``count`` samples left out for ``reason``."""
        if count:
            self.skipped[reason] = self.skipped.get(reason, 0) + int(count)


def _key(frame: pd.DataFrame, path: Path | str) -> tuple[str, np.ndarray]:
    kinds = [k for k in ("frame", "t") if k in frame.columns]
    if len(kinds) != 1:
        raise DataSetError(f"{path}: needs one key column, 'frame' (integer) or 't' "
                           f"(seconds); found {kinds or 'neither'}")
    values = numeric_column(frame, kinds[0], str(path)).to_numpy()
    if kinds[0] == "frame":
        # a float holds every integer exactly only below 2^53 (NDI's frame numbers, too)
        bad = (values != np.round(values)) | (values < 0) | (values >= MAX_ID)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise DataSetError(f"{path}, row {row + 2}, column frame: {values[row]:g} is not "
                               f"a frame number (an integer from 0 to {MAX_ID:,})")
    repeated = pd.Series(values).duplicated().to_numpy()
    if repeated.any():
        row = int(np.flatnonzero(repeated)[0])
        raise DataSetError(f"{path}, row {row + 2}, column {kinds[0]}: {values[row]:g} "
                           "appears twice; one sample per key")
    return kinds[0], values


def read_joint_log(path: Path | str, robot: SerialRobot) -> tuple[str, np.ndarray, np.ndarray]:
    """``(key kind, keys (n,), readings (n, J) in rad or m)`` of a joint log."""
    frame = read_csv_checked(path)
    kind, keys = _key(frame, path)
    return kind, keys, joint_columns(frame, robot.joints, path)


def read_tracker_log(path: Path | str, measure: str, tool: int = 1,
                     ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, int]:
    """``(key kind, keys, poses (n, 4, 4) m, fit errors (n,) mm, transforms missing)``."""
    from sim.inputs import MAX_TABLE_BYTES, input_file
    from sim.ndi import read_ndi, tool_blocks

    try:
        with input_file(path, "tracker log", MAX_TABLE_BYTES).open(newline="") as handle:
            header = handle.readline().split(",")
    except UnicodeDecodeError:
        raise DataSetError(f"{path}: not a text CSV file; export the tracker's log as CSV"
                           ) from None
    if tool_blocks(header):                              # an NDI Track export
        table, report = read_ndi(path, tool)
        quat = table[["q0", "qx", "qy", "qz"]].to_numpy()
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        poses = homogeneous(quaternion_to_matrix(quat),
                            table[["tx_mm", "ty_mm", "tz_mm"]].to_numpy() / 1000.0)
        return ("frame", table["frame"].to_numpy(dtype=float), poses,
                table["error_mm"].to_numpy(dtype=float), sum(report.skipped.values()))
    frame = read_csv_checked(path)
    kind, keys = _key(frame, path)
    needed = ["x_mm", "y_mm", "z_mm", *(["qw", "qx", "qy", "qz"] if measure == "pose" else [])]
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise DataSetError(f"{path}: missing column(s) {missing}; a plain tracker log has "
                           f"{kind}, x_mm, y_mm, z_mm, qw, qx, qy, qz (error_mm optional)")
    values = {c: numeric_column(frame, c, str(path)).to_numpy() for c in needed}
    if measure == "pose":
        quat = np.column_stack([values[c] for c in ("qw", "qx", "qy", "qz")])
        norm = np.linalg.norm(quat, axis=1)
        off = np.abs(norm - 1.0) > 1e-3
        if off.any():
            row = int(np.flatnonzero(off)[0])
            raise DataSetError(f"{path}, row {row + 2}, columns qw..qz: quaternion norm "
                               f"{norm[row]:.4g} is not 1")
        rotation = quaternion_to_matrix(quat / norm[:, None])
    else:
        rotation = np.tile(np.eye(3), (len(keys), 1, 1))
    poses = homogeneous(rotation, np.column_stack([values[c] for c in ("x_mm", "y_mm",
                                                                       "z_mm")]) / 1000.0)
    error = (numeric_column(frame, "error_mm", str(path)).to_numpy() if "error_mm" in
             frame.columns else np.full(len(keys), np.nan))
    return kind, keys, poses, error, 0


@dataclass(frozen=True)
class StaticDetection:
    """Static-pose detection for streams: joints slower than ``speed`` for ``dwell`` s.

    ``speed`` is per joint in the readings' SI units per second (rad/s, m/s).
    """

    speed: np.ndarray
    dwell: float


def _static_segments(t: np.ndarray, readings: np.ndarray, rule: StaticDetection,
                     out: LogImport) -> list[tuple[float, float, np.ndarray]]:
    """``(start, end, mean readings)`` of every run still for at least the dwell time."""
    order = np.argsort(t, kind="stable")
    t, readings = t[order], readings[order]
    step = np.diff(t)
    fast = np.any(np.abs(np.diff(readings, axis=0)) > rule.speed * step[:, None], axis=1)
    still = np.ones(len(t), dtype=bool)        # a sample is still if both its steps are
    still[:-1] &= ~fast
    still[1:] &= ~fast
    segments, start = [], None
    for i in range(len(t) + 1):
        if i < len(t) and still[i]:
            start = i if start is None else start
            continue
        if start is not None:
            if t[i - 1] - t[start] >= rule.dwell:
                segments.append((float(t[start]), float(t[i - 1]),
                                 readings[start:i].mean(axis=0)))
            else:
                out.skip("still for less than the dwell time", i - start)
            start = None
    out.skip("moving (a joint faster than --static-speed)", int((~still).sum()))
    return segments


def _mean_pose(poses: np.ndarray) -> np.ndarray:
    """The mean of rigid poses ``(n, 4, 4)``: mean translation, chordal mean rotation."""
    mean = np.eye(4)
    mean[:3, :3] = nearest_rotation(poses[:, :3, :3].sum(axis=0))
    mean[:3, 3] = poses[:, :3, 3].mean(axis=0)
    return mean


def import_logs(robot: SerialRobot, joints: Path | str, tracker: Path | str, measure: str,
                match: str = "frame", tolerance: float = 0.005, tool: int = 1,
                cutoff_mm: float | None = None, static: StaticDetection | None = None,
                ) -> LogImport:
    """Join a joint log and a tracker log into matched pose rows (see the module docstring).

    With ``static`` (time-keyed streams only) each run of joint samples still for the dwell
    time is one pose: the mean of its readings, and the mean of the tracker samples taken
    during it (``tolerance`` widens the window on both sides).

    Raises
    ------
    DataSetError
        A malformed log, keys of the wrong kind for ``match``, or no matched sample.
    """
    if match not in MATCHES:
        raise DataSetError(f"unknown --match {match!r}; use one of {list(MATCHES)}")
    joint_kind, joint_keys, readings = read_joint_log(joints, robot)
    tracker_kind, tracker_keys, poses, error, missing = read_tracker_log(tracker, measure, tool)
    wanted = "frame" if match == "frame" else "t"
    for path, kind in ((joints, joint_kind), (tracker, tracker_kind)):
        if kind != wanted:
            raise DataSetError(f"{path}: --match {match} needs a {wanted!r} column, the file "
                               f"has {kind!r}")
    out = LogImport(np.zeros((0, readings.shape[1])), np.zeros((0, 4, 4)), np.zeros(0),
                    np.zeros(0))
    out.skip("tracker transform missing", missing)
    if static is not None:
        if match != "time":
            raise DataSetError("static-pose detection needs time stamps: use --match time")
        return _static_import(out, joint_keys, readings, tracker_keys, poses, error, static,
                              tolerance, cutoff_mm, f"{joints} + {tracker}")
    order = np.argsort(tracker_keys, kind="stable")
    sorted_keys = tracker_keys[order]
    slot = np.searchsorted(sorted_keys, joint_keys)
    if match == "frame":
        hit = (slot < len(sorted_keys)) & (sorted_keys[np.minimum(slot, len(sorted_keys) - 1)]
                                           == joint_keys)
        partner = order[np.minimum(slot, len(sorted_keys) - 1)]
        out.skip("no tracker sample for the joint frame", int((~hit).sum()))
    else:
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise DataSetError(f"--tolerance must be a finite time > 0 (s), got {tolerance}")
        before = np.clip(slot - 1, 0, len(sorted_keys) - 1)
        after = np.clip(slot, 0, len(sorted_keys) - 1)
        nearer = np.where(np.abs(sorted_keys[after] - joint_keys) <
                          np.abs(sorted_keys[before] - joint_keys), after, before)
        partner = order[nearer]
        hit = np.abs(tracker_keys[partner] - joint_keys) <= tolerance
        out.skip(f"no tracker sample within {tolerance:g} s", int((~hit).sum()))
        taken = pd.Series(partner[hit]).duplicated().to_numpy()
        duplicate = np.flatnonzero(hit)[taken]
        hit[duplicate] = False
        out.skip("tracker sample nearest to two joint samples", duplicate.size)
    unused = len(tracker_keys) - int(hit.sum())
    out.skip("tracker sample without a joint sample", unused)
    keep = np.flatnonzero(hit)
    if cutoff_mm is not None:
        over = error[partner[keep]] > cutoff_mm
        out.skip("fit error above the cut-off", int(over.sum()))
        keep = keep[~over]
    if keep.size == 0:
        raise DataSetError(f"{joints} + {tracker}: no sample matched (skipped: "
                           f"{out.skipped}); check --match and --tolerance")
    out.readings, out.measured = readings[keep], poses[partner[keep]]
    out.fit_error_mm, out.keys = error[partner[keep]], joint_keys[keep]
    return out


def _static_import(out: LogImport, t: np.ndarray, readings: np.ndarray,
                   tracker_t: np.ndarray, poses: np.ndarray, error: np.ndarray,
                   rule: StaticDetection, tolerance: float, cutoff_mm: float | None,
                   source: str) -> LogImport:
    rows: list[tuple[np.ndarray, np.ndarray, float, float]] = []
    used = np.zeros(len(tracker_t), dtype=bool)
    for start, end, mean_reading in _static_segments(t, readings, rule, out):
        inside = (tracker_t >= start - tolerance) & (tracker_t <= end + tolerance)
        if not inside.any():
            out.skip("no tracker sample during the static pose")
            continue
        used |= inside
        fit = float(np.nanmean(error[inside])) if np.isfinite(error[inside]).any() else np.nan
        if cutoff_mm is not None and fit > cutoff_mm:
            out.skip("fit error above the cut-off")
            continue
        rows.append((mean_reading, _mean_pose(poses[inside]), fit, 0.5 * (start + end)))
    out.skip("tracker sample outside every static pose", int((~used).sum()))
    if not rows:
        raise DataSetError(f"{source}: no static pose found (skipped: {out.skipped}); check "
                           "--static-speed and --dwell")
    out.readings = np.array([r[0] for r in rows])
    out.measured = np.array([r[1] for r in rows])
    out.fit_error_mm = np.array([r[2] for r in rows])
    out.keys = np.array([r[3] for r in rows])
    return out
