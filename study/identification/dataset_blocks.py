"""Data-set helpers for the study side: any robot's data set, blocks at nominal, pose ids."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.dataset import DataSet, load_dataset
from sim.parameters import DEFAULT_MODEL
from study.identification.conventions import Conventions, get_conventions


@dataclass(frozen=True)
class PoolBlocks:
    """Identification blocks of a data set's pool at nominal, for any robot.

    Attributes
    ----------
    blocks : ndarray, shape (n_poses, rows, n_params)
        Under the conventions (rows = ``poses.csv``'s rows, in order): 6 rows per pose, or 3
        for a serial robot measured by position.
    names : list of str
        The parameters of the columns (the platform's model, a serial robot's base set).
    ids : ndarray of int, shape (n_poses,)
        The pose ids of the rows.
    robot : str
        ``"platform"`` or the serial robot's name.
    """

    blocks: np.ndarray
    names: list[str]
    ids: np.ndarray
    robot: str


def calibration_model(data: DataSet, model: str | None = None,
                      compliance: bool = False) -> Any:
    """The model a data set is calibrated on, for any robot.

    The platform's calibration model ``model`` (default ``paper18``), or a serial robot's
    base set (with its identifiable joint compliances when ``compliance``).

    Raises
    ------
    ValueError
        ``model`` named for a serial robot's data set (its columns are its base set), or
        ``compliance`` asked of the platform's.
    """
    settings = data.robot.settings
    if settings is None:
        if compliance:
            raise ValueError("joint compliance is built for serial robots' data sets; the "
                             "platform's joints are read by encoders on the joint side")
        return model or DEFAULT_MODEL
    if model is not None:
        raise ValueError(f"model {model!r} names a model of the platform; this is "
                         f"{data.robot.name}'s data set, calibrated on its base set: drop "
                         "--model (model=)")
    from study.identification.serial_model import measured_setup, with_compliance

    _, base = measured_setup(settings.robot, settings.base, settings.tool,
                             settings.tool_offset_m, settings.measure)
    return with_compliance(base) if compliance else base


@dataclass(frozen=True)
class DataSetPool:
    """A data set's pool as the identification sees it, for any robot.

    Attributes
    ----------
    data : DataSet
        The data set, validated whole.
    model : str or SerialModel
        The platform's calibration model, or a serial robot's base set.
    readings : ndarray, shape (n_poses, J)
        The pool's joint readings (``poses.csv``'s rows, in order).
    ids : ndarray of int, shape (n_poses,)
    expected : ndarray or None
        A serial robot's expected deviations per base parameter (its default error budget).
    """

    data: DataSet
    model: Any
    readings: np.ndarray
    ids: np.ndarray
    expected: np.ndarray | None = None

    @property
    def robot(self) -> str:
        """``"platform"`` or the serial robot's name."""
        return self.data.robot.name

    @property
    def names(self) -> list[str]:
        """The parameters of the columns."""
        if isinstance(self.model, str):
            from sim.parameters import get_model

            return list(get_model(self.model).parameter_names)
        return list(self.model.names)

    def blocks(self, q: np.ndarray, conventions: Conventions) -> np.ndarray:
        """Blocks ``(n, rows, p)`` at readings ``q`` under ``conventions``."""
        return conventions.blocks_of(q, self.model, self.expected)


def open_pool(directory: Path | str, model: str | None = None) -> DataSetPool:
    """The pool of any data set: a platform's, or a serial robot's (``robot.json``).

    Raises
    ------
    ValueError
        ``model`` (a platform model) given for a serial data set.
    DataSetError
        A malformed file.
    """
    data = load_dataset(directory)
    chosen = calibration_model(data, model)
    expected = None
    if not isinstance(chosen, str):
        from sim.serial.measure import ErrorBudget

        expected = ErrorBudget().std_of(chosen.is_length)
    return DataSetPool(data, chosen, data.robot.readings(data.poses),
                       data.poses["id"].to_numpy(), expected)


def dataset_blocks(directory: Path | str, model: str | None = None,
                   conventions: Conventions | None = None) -> PoolBlocks:
    """Identification blocks of any data set's pool at nominal parameters.

    Parameters
    ----------
    directory : path
        A platform data set, or a serial robot's (``robot.json``).
    model : str, optional
        The platform's calibration model (default ``paper18``); a serial robot's columns
        are its base set, and naming a model for it is an error.
    conventions : Conventions, optional
        Default: the ``paper`` preset (see :mod:`study.identification.conventions`). A
        serial robot's ``expected`` column scaling uses its error budget's deviations.

    Raises
    ------
    ValueError
        ``model`` given for a serial data set.
    DataSetError
        A malformed file.
    """
    pool = open_pool(directory, model)
    return PoolBlocks(pool.blocks(pool.readings, conventions or get_conventions()),
                      pool.names, pool.ids, pool.robot)


#: Most pose ids one ``--poses`` list may name.
MAX_IDS = 1_000_000


def parse_ids(text: str) -> list[int]:
    """Pose ids from ``"0,3,5-9"`` (ranges inclusive).

    Raises
    ------
    ValueError
        An empty list, an empty item (``"1,"``, ``"1,,2"``), a non-id, a reversed or huge
        range (one line saying how to write it).
    """
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            break
        try:
            if "-" in part[1:]:
                first, last = part.split("-", 1) if not part.startswith("-") else (part, part)
                lo, hi = int(first), int(last)
            else:
                lo = hi = int(part)
        except ValueError:
            raise ValueError(f"cannot read pose ids {text!r}: {part!r} is not an id or a range "
                             "like 3-7") from None
        if hi < lo:
            raise ValueError(f"pose id range {part!r} is reversed; write it as {hi}-{lo}")
        if hi - lo + len(ids) > MAX_IDS:
            raise ValueError(f"pose ids {text!r} name more than {MAX_IDS:,} poses; a data set "
                             "that large is not a calibration pool")
        ids.extend(range(lo, hi + 1))
    if not ids or any(not part.strip() for part in text.split(",")):
        raise ValueError(f"cannot read pose ids {text!r}: give ids and ranges separated by "
                         "commas, such as 0,3,5-9 (leave out --poses for all poses)")
    return ids


def select_rows(frame: pd.DataFrame, ids: list[int], source: str) -> pd.DataFrame:
    """Rows of ``frame`` with these ids, in the given order; unknown ids are an error."""
    index = {int(v): i for i, v in enumerate(frame["id"].to_numpy())}
    missing = [i for i in ids if i not in index]
    if missing:
        raise ValueError(f"pose id(s) {missing[:10]} not in {source}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"pose ids repeat in the list: {ids}")
    return frame.iloc[np.array([index[i] for i in ids])].reset_index(drop=True)
