"""Import real measurements: an NDI Track CSV export plus an encoder log -> a data set.

Tracker file: NDI Track's CSV export. One header row, then one row per frame. It has a frame
number column (``Frame``, ``Frame#`` or ``Frame Number``) and, for every tool, a block of
eight consecutive columns ``Q0, Qx, Qy, Qz, Tx, Ty, Tz, Error`` (other columns such as
``Port`` or ``State`` may stand between blocks and are ignored). A transform the camera
could not compute is written as a huge negative number (about -3.7e28) or as text such as
``MISSING``; such frames are skipped and counted.

Encoder log: a CSV with columns ``frame, j1_deg, j2_deg, j4_deg, j5_deg``; rows are joined
to the tracker's frames by frame number.

Every row is checked: a wrong column count, a non-number or a frame without encoder
readings gives an error (or a counted skip) that names the file and the row.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sim.dataset import ENCODER_COLUMNS, DataSet
from sim.errors import DataSetError
from sim.inputs import MAX_TABLE_BYTES, input_file
from sim.pose_table import (
    MAX_ID,
    MAX_READING_DEG,
    numeric_column,
    read_csv_checked,
    validate_poses,
)

BLOCK = ("Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error")
FRAME_NAMES = ("frame", "frame#", "frame number", "frame no")
#: NDI writes missing transforms as about -3.7e28; anything below this is "missing".
MISSING_BELOW = -1e27


@dataclass
class ImportReport:
    """What the import kept and skipped."""

    kept: int = 0
    skipped: dict[str, int] = field(default_factory=dict)

    def skip(self, reason: str) -> None:
        """Count one skipped frame."""
        self.skipped[reason] = self.skipped.get(reason, 0) + 1


def tool_blocks(header: list[str]) -> list[int]:
    """Column indices where a tool block ``Q0 .. Error`` starts in an NDI header row."""
    names = [h.strip().lower() for h in header]
    block = [b.lower() for b in BLOCK]
    return [i for i in range(len(names) - 7) if names[i:i + 8] == block]


def _frame_number(text: str, where: str) -> int:
    """A frame number: an integer from 0 to 2^53 written as text (``"12"`` or ``"12.0"``)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value == round(value) and 0 <= value < MAX_ID):
        raise DataSetError(f"{where}: {text!r} is not a frame number (an integer from 0 to "
                           f"{MAX_ID:,})")
    return int(value)


def read_ndi(path: Path | str, tool: int = 1) -> tuple[pd.DataFrame, ImportReport]:
    """Read one tool's transforms from an NDI Track CSV export.

    Parameters
    ----------
    path : path
        The export.
    tool : int
        Which tool block (1-based, in column order).

    Returns
    -------
    table : pandas.DataFrame
        Columns ``frame, q0, qx, qy, qz, tx_mm, ty_mm, tz_mm, error_mm`` of the frames with a
        valid transform.
    report : ImportReport
    """
    path = input_file(path, "tracker export", MAX_TABLE_BYTES)
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DataSetError(f"{path}: not a text CSV export ({exc}); export it from NDI Track "
                           "as CSV") from None
    if not rows:
        raise DataSetError(f"{path}: empty file")
    header = rows[0]
    starts = tool_blocks(header)
    if not starts:
        raise DataSetError(f"{path}, row 1: no tool block {','.join(BLOCK)} in the header")
    if not 1 <= tool <= len(starts):
        raise DataSetError(f"{path}: tool {tool} requested, the file has {len(starts)} tool "
                           "block(s)")
    lowered = [h.strip().lower() for h in header]
    frame_col = next((lowered.index(n) for n in FRAME_NAMES if n in lowered), None)
    if frame_col is None:
        raise DataSetError(f"{path}, row 1: no frame number column ({'/'.join(FRAME_NAMES)})")
    start = starts[tool - 1]
    report = ImportReport()
    records = []
    for number, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise DataSetError(f"{path}, row {number}: {len(row)} columns, the header has "
                               f"{len(header)}")
        frame = _frame_number(row[frame_col], f"{path}, row {number}, column "
                                              f"{header[frame_col]}")
        values = []
        missing = False
        for offset in range(len(BLOCK)):
            text = row[start + offset].strip()
            try:
                value = float(text)
            except ValueError:
                if text.lower() in ("missing", "", "nan", "disabled"):
                    missing = True
                    break
                raise DataSetError(f"{path}, row {number}, column {header[start + offset]}: "
                                   f"{text!r} is not a number") from None
            if value < MISSING_BELOW or not np.isfinite(value):
                missing = True
                break
            values.append(value)
        if missing:
            report.skip("transform missing")
            continue
        records.append([frame, *values])
    table = pd.DataFrame(records, columns=["frame", "q0", "qx", "qy", "qz", "tx_mm", "ty_mm",
                                           "tz_mm", "error_mm"])
    if table["frame"].duplicated().any():
        dup = int(table.loc[table["frame"].duplicated(), "frame"].iloc[0])
        raise DataSetError(f"{path}: frame {dup} appears twice")
    return table, report


def read_encoder_log(path: Path | str) -> pd.DataFrame:
    """Read an encoder log (``frame, j1_deg, j2_deg, j4_deg, j5_deg``)."""
    frame = read_csv_checked(path)
    needed = ("frame", *ENCODER_COLUMNS)
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise DataSetError(f"{path}: missing column(s) {missing}; expected {list(needed)}")
    for column in needed:
        frame[column] = numeric_column(frame, column, str(path))
    for row, value in enumerate(frame["frame"]):
        _frame_number(repr(value), f"{path}, row {row + 2}, column frame")
    for column in ENCODER_COLUMNS:
        outside = np.abs(frame[column]) > MAX_READING_DEG
        if outside.any():
            row = int(np.flatnonzero(outside.to_numpy())[0])
            raise DataSetError(f"{path}, row {row + 2}, column {column}: "
                               f"{frame[column].iloc[row]:g} deg is outside [-360, 360]")
    frame["frame"] = frame["frame"].astype(np.int64)
    repeated = frame["frame"].duplicated()
    if repeated.any():
        row = int(np.flatnonzero(repeated.to_numpy())[0])
        raise DataSetError(f"{path}, row {row + 2}, column frame: frame "
                           f"{frame['frame'].iloc[row]} appears twice; one reading per frame")
    return frame[list(needed)]


def import_ndi(tracker_csv: Path | str, encoder_csv: Path | str, tool: int = 1,
               cutoff_mm: float | None = None) -> tuple[DataSet, ImportReport]:
    """Join tracker transforms and encoder readings into a data set (no truth).

    Parameters
    ----------
    tracker_csv, encoder_csv : path
        The two files (see the module docstring).
    tool : int
        Tool block to use (1-based).
    cutoff_mm : float, optional
        Also drop frames whose fit error is above this (the paper used 0.30 mm).

    Returns
    -------
    DataSet
        ``poses`` only; ids are the frame numbers.
    ImportReport
    """
    tracker, report = read_ndi(tracker_csv, tool)
    encoders = read_encoder_log(encoder_csv)
    joined = tracker.merge(encoders, on="frame", how="left", validate="one_to_one")
    no_encoder = joined[list(ENCODER_COLUMNS)].isna().any(axis=1)
    for _ in range(int(no_encoder.sum())):
        report.skip("no encoder reading for the frame")
    joined = joined[~no_encoder]
    if cutoff_mm is not None:
        over = joined["error_mm"] > cutoff_mm
        for _ in range(int(over.sum())):
            report.skip("fit error above the cut-off")
        joined = joined[~over]
    # NDI rounds quaternions to 4 decimals: renormalise (documented, not silent)
    quat = joined[["q0", "qx", "qy", "qz"]].to_numpy()
    norms = np.linalg.norm(quat, axis=1)
    bad = np.abs(norms - 1.0) > 1e-3
    if bad.any():
        frame = int(joined["frame"].iloc[int(np.flatnonzero(bad)[0])])
        raise DataSetError(f"{tracker_csv}, frame {frame}: quaternion norm {norms[bad][0]:.4g} "
                           "is not 1")
    joined = joined.assign(**{c: quat[:, k] / norms for k, c in
                              enumerate(("q0", "qx", "qy", "qz"))})
    table = pd.DataFrame({"id": joined["frame"].to_numpy()})
    for column in ENCODER_COLUMNS:
        table[column] = joined[column].to_numpy()
    for column in ("tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz", "error_mm"):
        table[column] = joined[column].to_numpy()
    if table.empty:
        raise DataSetError(f"{tracker_csv}: no usable frames (skipped: {report.skipped})")
    report.kept = len(table)
    return DataSet(validate_poses(table, str(tracker_csv), ENCODER_COLUMNS)), report
