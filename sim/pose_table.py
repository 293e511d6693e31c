"""One validated table of poses, for every robot: ``poses.csv`` and ``verification.csv``.

One row per pose: ``id``, the robot's joint readings (its reading columns), the tracker's
``tx_mm ty_mm tz_mm`` and unit quaternion ``q0 qx qy qz`` (scalar first), the tracker's fit
error ``error_mm`` and optional raw marker positions ``m1x_mm`` ... ``m3z_mm``. A bad table
is refused with a one-line :class:`~sim.errors.DataSetError` naming the file, the row
(1-based, as a spreadsheet shows it after the header: the first data line is row 2) and the
column. Nothing is altered silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.errors import DataSetError
from sim.inputs import MAX_TABLE_BYTES, input_file
from sim.serial.spec import REVOLUTE

POSE_COLUMNS = ("tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz")
MARKER_COLUMNS = tuple(f"m{i}{a}_mm" for i in (1, 2, 3) for a in "xyz")


#: Ids run from 0 to below this (2^53: every id is exact as a float, as CSV readers hold them).
MAX_ID = 2**53
#: Largest joint reading in degrees: one turn either way.
MAX_READING_DEG = 360.0
#: Largest coordinate (mm) a tracker measurement can have: 10 m, beyond any optical volume.
MAX_COORDINATE_MM = 10_000.0


def validate_poses(frame: pd.DataFrame, source: str,
                   reading_columns: tuple[str, ...],
                   require_fit_error: bool = True, allow_empty: bool = False) -> pd.DataFrame:
    """Check a poses table; return it with typed columns or raise :class:`DataSetError`.

    One validation for every robot: ``reading_columns`` are the robot's joint readings
    (the platform's encoders; ``<joint>_deg`` or ``<joint>_mm`` for a serial robot),
    angles (``_deg``) within [-360, 360]. ``error_mm`` (the tracker's fit error) is
    required when ``require_fit_error``, checked when present. Rows are numbered as a
    spreadsheet shows them (the header is row 1).
    """
    required = ("id", *reading_columns, *POSE_COLUMNS,
                *(("error_mm",) if require_fit_error else ()))
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise DataSetError(f"{source}: missing column(s) {missing}; expected at least "
                           f"{list(required)}")
    if len(frame) == 0 and not allow_empty:
        raise DataSetError(f"{source}: no poses (the file has a header only)")
    markers = [c for c in MARKER_COLUMNS if c in frame.columns]
    if markers and len(markers) != len(MARKER_COLUMNS):
        absent = [c for c in MARKER_COLUMNS if c not in frame.columns]
        raise DataSetError(f"{source}: marker column(s) {absent} missing beside {markers}; "
                           "give all nine m1x_mm..m3z_mm or none")
    out = frame.copy()
    optional = () if require_fit_error else ("error_mm",)
    numeric = [c for c in frame.columns if c in required or c in optional or c in markers]
    for column in numeric:
        out[column] = numeric_column(frame, column, source,
                                     column in required or column in markers)
    ids = out["id"]
    if not np.all(ids == np.round(ids)):
        row = int(np.flatnonzero(ids != np.round(ids))[0])
        raise DataSetError(f"{source}, row {row + 2}, column id: {cell_text(ids.iloc[row])} "
                           "is not an integer")
    outside = (ids < 0) | (ids >= MAX_ID)
    if outside.any():
        row = int(np.flatnonzero(outside.to_numpy())[0])
        raise DataSetError(f"{source}, row {row + 2}, column id: {ids.iloc[row]:.0f} is not a "
                           f"pose id (ids are integers from 0 to {MAX_ID:,})")
    out["id"] = ids.astype(np.int64)
    duplicated = out["id"].duplicated()
    if duplicated.any():
        row = int(np.flatnonzero(duplicated.to_numpy())[0])
        raise DataSetError(f"{source}, row {row + 2}, column id: id {out['id'].iloc[row]} "
                           "appears twice; ids must be unique")
    norm = np.linalg.norm(out[["q0", "qx", "qy", "qz"]].to_numpy(), axis=1)
    off = np.abs(norm - 1.0) > 1e-6
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise DataSetError(f"{source}, row {row + 2}, columns q0..qz: quaternion norm "
                           f"{norm[row]:.6g} is not 1; the rotation is not valid")
    for column in ("tx_mm", "ty_mm", "tz_mm", "error_mm", *MARKER_COLUMNS):
        if column not in out.columns:
            continue
        big = np.abs(out[column]) > MAX_COORDINATE_MM
        if big.any():
            row = int(np.flatnonzero(big.to_numpy())[0])
            raise DataSetError(f"{source}, row {row + 2}, column {column}: "
                               f"{out[column].iloc[row]:g} mm is not a measurement (more than "
                               f"{MAX_COORDINATE_MM:g} mm, the size of any tracker's volume)")
    if markers and len(out):
        fit_error = float(out["error_mm"].median()) if "error_mm" in out.columns else 0.0
        _check_rigid_markers(out[list(MARKER_COLUMNS)].to_numpy().reshape(-1, 3, 3),
                             fit_error if np.isfinite(fit_error) else 0.0, source)
    if "error_mm" in out.columns and (out["error_mm"] < 0).any():
        row = int(np.flatnonzero((out["error_mm"] < 0).to_numpy())[0])
        raise DataSetError(f"{source}, row {row + 2}, column error_mm: "
                           f"{out['error_mm'].iloc[row]:g} mm; a fit error cannot be negative")
    for column in (c for c in reading_columns if c.endswith("_deg")):
        big = np.abs(out[column]) > MAX_READING_DEG
        if big.any():
            row = int(np.flatnonzero(big.to_numpy())[0])
            raise DataSetError(f"{source}, row {row + 2}, column {column}: "
                               f"{out[column].iloc[row]:g} deg is outside [-360, 360]")
    return out


#: How far (mm) a distance between two markers of one body may stray from its median over
#: the table, on top of six times the median fit error: trackers resolve 0.1-0.3 mm, so more
#: is a marker that moved on the body (or columns mixed up), not noise.
MARKER_RIGIDITY_MM = 1.0


def _check_rigid_markers(markers: np.ndarray, fit_error: float, source: str) -> None:
    """Refuse marker positions ``(n, 3, 3)`` (mm) whose pair distances change over the rows.

    ``fit_error`` is the table's median fit error (mm; 0 without one).
    """
    pairs = ((0, 1), (0, 2), (1, 2))
    distances = np.stack([np.linalg.norm(markers[:, a] - markers[:, b], axis=1)
                          for a, b in pairs], axis=1)
    stray = np.abs(distances - np.median(distances, axis=0))
    tolerance = MARKER_RIGIDITY_MM + 6.0 * fit_error
    if np.any(stray > tolerance):
        row, pair = np.unravel_index(int(np.argmax(stray)), stray.shape)
        a, b = pairs[pair]
        raise DataSetError(f"{source}, row {row + 2}, columns m{a + 1}*_mm/m{b + 1}*_mm: markers "
                           f"{a + 1} and {b + 1} are {distances[row, pair]:.4g} mm apart, "
                           f"{stray[row, pair]:.3g} mm from their usual distance (more than "
                           f"{tolerance:.3g} mm): the marker body is not rigid")


def read_csv_checked(path: Path | str) -> pd.DataFrame:
    """Read a CSV file, or raise a one-line error naming it.

    Refused: a missing, empty or non-CSV file, and a header naming a column twice.
    """
    import csv

    path = input_file(path, "data file", MAX_TABLE_BYTES)
    try:
        with path.open(newline="") as handle:
            header = [name.strip() for name in next(csv.reader(handle), [])]
    except (OSError, UnicodeDecodeError, csv.Error):
        header = []
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise DataSetError(f"{path}: column(s) {repeated} appear twice in the header; each "
                           "column must be named once")
    try:
        frame = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataSetError(f"{path}: not a readable CSV file ({str(exc).strip()})") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    return frame


def numeric_column(frame: pd.DataFrame, column: str, source: str,
                   required: bool = True) -> pd.Series:
    """A column as floats; the first missing, non-numeric or infinite entry is an error."""
    values = pd.to_numeric(frame[column], errors="coerce")
    bad = (values.isna() & frame[column].notna()) | ~np.isfinite(values.fillna(0.0))
    if required:
        bad |= frame[column].isna()
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        cell = frame[column].iloc[row]
        what = ("is empty or NaN; a finite number is needed" if pd.isna(cell) else
                f"{cell_text(cell)} is not a finite number")
        raise DataSetError(f"{source}, row {row + 2}, column {column}: {what}")
    return values.astype(float)


def cell_text(value: Any) -> str:
    """A table cell as an error message shows it: ``'abc'``, ``1.5``, or "empty or NaN"."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float | np.floating) and np.isnan(value):
        return "empty or NaN"
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)


#: Each joint column's unit, to rad or m.
JOINT_UNITS = {"deg": np.pi / 180.0, "rad": 1.0, "mm": 1e-3, "m": 1.0}


def joint_columns(frame: pd.DataFrame, joints: Sequence[tuple[str, str]],
                  path: Path | str) -> np.ndarray:
    """Joint values ``(n, J)`` (rad, m) from one column per joint ``(name, kind)`` of a table.

    Each joint's header says its unit: ``<joint>_deg`` or ``_rad`` (revolute), ``_mm`` or
    ``_m`` (prismatic); a missing, doubled or non-numeric column is one line naming it.
    """
    readings = []
    for name, kind in joints:
        units = ("deg", "rad") if kind == REVOLUTE else ("mm", "m")
        found = [u for u in units if f"{name}_{u}" in frame.columns]
        if len(found) != 1:
            raise DataSetError(f"{path}: joint {name!r} needs one column "
                               f"{' or '.join(f'{name}_{u}' for u in units)}; found "
                               f"{len(found)}")
        column = f"{name}_{found[0]}"
        readings.append(numeric_column(frame, column, str(path)).to_numpy() * JOINT_UNITS[found[0]])
    return np.column_stack(readings)


def read_candidates(path: Path | str, joints: Sequence[tuple[str, str]],
                    limits: np.ndarray) -> np.ndarray:
    """A user's joint values ``(n, J)`` (rad, m) of any robot: one row per pose.

    The columns are :func:`joint_columns`' for the robot's ``joints`` ``(name, kind)`` in
    reading order (a ``plan.csv`` qualifies; other columns are ignored). Every value must
    lie inside its joint's ``limits`` ``(J, 2)``.

    Raises
    ------
    DataSetError
        A missing column, a non-numeric cell, an empty table or a value outside the limits
        (the message names the row and the joint).
    """
    frame = read_csv_checked(path)
    if frame.shape[0] == 0:
        raise DataSetError(f"{path}: no candidate rows")
    q = joint_columns(frame, joints, path)
    outside = (q < limits[:, 0] - 1e-12) | (q > limits[:, 1] + 1e-12)
    if np.any(outside):
        row, joint = (int(v[0]) for v in np.nonzero(outside))
        name = joints[joint][0]
        raise DataSetError(f"{path}, row {row + 2} (the header is row 1): joint {name!r} "
                           f"at {q[row, joint]:g} (rad or m) is outside its limits "
                           f"[{limits[joint, 0]:g}, {limits[joint, 1]:g}]")
    return q
