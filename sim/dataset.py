"""Data sets on disk: ``poses.csv``, ``verification.csv`` and (simulated only) ``truth.json``.

``poses.csv`` / ``verification.csv`` have one row per pose:

| column | unit | meaning |
|---|---|---|
| ``id`` | - | pose id (unique integer within the file) |
| ``j1_deg``, ``j2_deg``, ``j4_deg``, ``j5_deg`` | deg | encoder readings |
| ``tx_mm``, ``ty_mm``, ``tz_mm`` | mm | tracker translation of the marker body |
| ``q0``, ``qx``, ``qy``, ``qz`` | - | tracker rotation, unit quaternion, scalar first (NDI) |
| ``error_mm`` | mm | tracker fit error (RMS marker residual) |
| ``m1x_mm`` ... ``m3z_mm`` | mm | optional raw marker positions |

The loader validates every file and rejects a bad one with a message naming the file, the
row (1-based, as a spreadsheet shows it after the header) and the column. Nothing is
altered silently; quaternions are renormalised only when their norm is within 1e-6 of 1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.errors import DataSetError
from sim.inputs import MAX_JSON_BYTES, MAX_TABLE_BYTES, input_file
from sim.transforms import homogeneous, quaternion_to_matrix
from sim.truth_check import check_truth
from sim.truth_record import TruthRecord

ENCODER_COLUMNS = ("j1_deg", "j2_deg", "j4_deg", "j5_deg")
POSE_COLUMNS = ("tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz")
REQUIRED_COLUMNS = ("id", *ENCODER_COLUMNS, *POSE_COLUMNS, "error_mm")
MARKER_COLUMNS = tuple(f"m{i}{a}_mm" for i in (1, 2, 3) for a in "xyz")
FLOAT_FORMAT = "%.10g"


@dataclass
class DataSet:
    """A calibration pool, an optional verification set and optional ground truth.

    Attributes
    ----------
    poses : pandas.DataFrame
        The calibration pool (columns as in the module docstring).
    verification : pandas.DataFrame or None
        Independent poses of the same robot.
    truth : TruthRecord or None
        Contents of ``truth.json`` (simulated data only).
    """

    poses: pd.DataFrame
    verification: pd.DataFrame | None = None
    truth: TruthRecord | None = None

    def require_verification(self) -> pd.DataFrame:
        """:attr:`verification`, or a one-line error if the data set has none."""
        if self.verification is None:
            raise DataSetError("this data set has no verification poses "
                               "(verification.csv); simulate or import some")
        return self.verification

    def require_truth(self) -> TruthRecord:
        """:attr:`truth`, or a one-line error if the data set is not simulated."""
        if self.truth is None:
            raise DataSetError("this data set has no ground truth (truth.json): only "
                               "simulated data sets have one")
        return self.truth


def encoder_angles(frame: pd.DataFrame) -> np.ndarray:
    """Encoder readings ``(n, 4)`` in rad from a poses table."""
    return np.radians(frame[list(ENCODER_COLUMNS)].to_numpy(dtype=float))


def measured_poses(frame: pd.DataFrame) -> np.ndarray:
    """Tracker poses ``(n, 4, 4)`` (mm) from a poses table."""
    quat = frame[["q0", "qx", "qy", "qz"]].to_numpy(dtype=float)
    t = frame[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(dtype=float)
    return homogeneous(quaternion_to_matrix(quat), t)


#: Ids run from 0 to below this (2^53: every id is exact as a float, as CSV readers hold them).
MAX_ID = 2**53
#: Largest joint reading in degrees: one turn either way.
MAX_READING_DEG = 360.0
#: Largest coordinate (mm) a tracker measurement can have: 10 m, beyond any optical volume.
MAX_COORDINATE_MM = 10_000.0


def validate_poses(frame: pd.DataFrame, source: str,
                   reading_columns: tuple[str, ...] = ENCODER_COLUMNS,
                   require_fit_error: bool = True, allow_empty: bool = False) -> pd.DataFrame:
    """Check a poses table; return it with typed columns or raise :class:`DataSetError`.

    One validation for every robot: ``reading_columns`` are the robot's joint readings
    (the platform's encoders by default; ``<joint>_deg`` or ``<joint>_mm`` for a serial
    robot), angles (``_deg``) within [-360, 360]. ``error_mm`` (the tracker's fit error) is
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
    if markers:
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


def read_poses(path: Path | str) -> pd.DataFrame:
    """Read and validate a poses CSV."""
    return validate_poses(read_csv_checked(path), str(path))


def load_dataset(directory: Path | str, require_verification: bool = False) -> DataSet:
    """Load a data set folder.

    Parameters
    ----------
    directory : path
        Folder with ``poses.csv`` and optionally ``verification.csv`` and ``truth.json``.
    require_verification : bool
        Raise if ``verification.csv`` is missing.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"data set folder {directory} not found")
    poses = read_poses(directory / "poses.csv")
    ver_path = directory / "verification.csv"
    if ver_path.exists():
        verification = read_poses(ver_path)
    elif require_verification:
        raise FileNotFoundError(f"{ver_path} not found; this command needs verification poses")
    else:
        verification = None
    truth_path = directory / "truth.json"
    truth = None
    if truth_path.exists():
        try:
            truth = json.loads(input_file(truth_path, "truth file", MAX_JSON_BYTES).read_text())
        except json.JSONDecodeError as exc:
            raise DataSetError(f"{truth_path}: not valid JSON ({exc})") from None
        check_truth(truth, truth_path)
        truth = TruthRecord.from_dict(truth)
    return DataSet(poses, verification, truth)


def write_dataset(dataset: DataSet, directory: Path | str) -> list[Path]:
    """Write ``poses.csv``, ``verification.csv`` and ``truth.json`` (those present)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, frame in (("poses.csv", dataset.poses), ("verification.csv",
                                                        dataset.verification)):
        if frame is None:
            continue
        path = directory / name
        frame.to_csv(path, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
        written.append(path)
    if dataset.truth is not None:
        path = directory / "truth.json"
        path.write_text(json.dumps(dataset.truth.to_dict(), indent=2, sort_keys=True) + "\n")
        written.append(path)
    return written


def poses_table(ids: np.ndarray, readings: np.ndarray, poses: np.ndarray,
                fit_error: np.ndarray, markers: np.ndarray | None = None) -> pd.DataFrame:
    """Build a poses table from arrays (readings rad, poses (n, 4, 4) mm, markers mm)."""
    from sim.transforms import matrix_to_quaternion

    quat = matrix_to_quaternion(poses[:, :3, :3])
    data: dict[str, Any] = {"id": np.asarray(ids, dtype=np.int64)}
    for k, column in enumerate(ENCODER_COLUMNS):
        data[column] = np.degrees(readings[:, k])
    for k, column in enumerate(("tx_mm", "ty_mm", "tz_mm")):
        data[column] = poses[:, k, 3]
    for k, column in enumerate(("q0", "qx", "qy", "qz")):
        data[column] = quat[:, k]
    data["error_mm"] = fit_error
    if markers is not None:
        flat = markers.reshape(markers.shape[0], 9)
        for k, column in enumerate(MARKER_COLUMNS):
            data[column] = flat[:, k]
    return pd.DataFrame(data)
