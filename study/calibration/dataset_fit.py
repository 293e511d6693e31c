"""Calibrate a data set folder, any robot's, as ``calibrate`` and ``export`` run it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.dataset import DataSet, load_dataset
from study.calibration.fit import DEFAULT_OBJECTIVE, CalibrationResult, calibrate
from study.identification.dataset_blocks import calibration_model, select_rows


@dataclass(frozen=True)
class DataSetFit:
    """One calibration of a data set's pool.

    Attributes
    ----------
    data : DataSet
        The data set, validated whole.
    model : str or SerialModel
        What was calibrated: the platform's model or a serial robot's base set.
    table : pandas.DataFrame
        The pool's rows calibrated on (chosen ids, outliers dropped).
    q : ndarray, shape (n, J)
        Their readings (rad; m for prismatic joints).
    measured : ndarray, shape (n, 4, 4)
        Their tracker poses (the robot's length unit).
    result : CalibrationResult
    outliers : list of (int, float)
        Dropped poses, as (id, statistic); empty without outlier rejection.
    """

    data: DataSet
    model: Any
    table: pd.DataFrame
    q: np.ndarray
    measured: np.ndarray
    result: CalibrationResult[Any]
    outliers: list[tuple[int, float]] = field(default_factory=list)


def dataset_fit(directory: Path | str, ids: list[int] | None = None,
                model: str | None = None, objective: str = DEFAULT_OBJECTIVE,
                reject_outliers: bool = False, compliance: bool = False) -> DataSetFit:
    """Calibrate any data set folder on its pool (or the poses ``ids``).

    Parameters
    ----------
    directory : path
        A platform data set, or a serial robot's (``robot.json``).
    ids : list of int, optional
        Pose ids of ``poses.csv`` to calibrate on (default: all).
    model : str, optional
        The platform's calibration model (default ``paper18``); a serial robot is
        calibrated on its base set, and naming a model for it is an error.
    objective : {"weighted", "unweighted"}
        The calibration objective.
    reject_outliers : bool
        Drop outlier poses one at a time first (:mod:`study.calibration.outliers`).
    compliance : bool
        Identify a serial robot's joint compliances too
        (:func:`study.identification.serial_model.with_compliance`).

    Raises
    ------
    ValueError
        A platform model for a serial data set, compliance for the platform's, bad ids.
    DataSetError
        A malformed file.
    """
    from study.calibration.outliers import reject_outliers as reject

    data = load_dataset(directory)
    chosen = calibration_model(data, model, compliance)
    table = data.poses if ids is None else select_rows(data.poses, ids,
                                                       f"{directory}/poses.csv")
    q, measured = data.arrays(table)
    if not reject_outliers:
        return DataSetFit(data, chosen, table, q, measured,
                          calibrate(q, measured, chosen, objective=objective))
    outcome = reject(lambda kept: calibrate(q[kept], measured[kept], chosen,
                                            objective=objective),
                     np.linalg.norm(measured[:, :3, 3], axis=1))
    ids_all = table["id"].to_numpy()
    dropped = [(int(ids_all[i]), d) for i, d in outcome.dropped]
    return DataSetFit(data, chosen, table.iloc[outcome.kept].reset_index(drop=True),
                      q[outcome.kept], measured[outcome.kept], outcome.fit, dropped)
