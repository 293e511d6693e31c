"""Data sets on disk, one format and one loader for every robot.

A data set folder holds ``poses.csv`` (the calibration pool), optionally
``verification.csv`` (independent poses of the same robot) and, when simulated,
``truth.json``; a serial robot's folder also holds ``robot.json`` (its robot file, frames,
tool offset and measurement kind; :mod:`sim.serial.dataset`). Both tables have one row per
pose (validated by :func:`sim.pose_table.validate_poses`):

| column | unit | meaning |
|---|---|---|
| ``id`` | - | pose id (unique integer within the file) |
| readings | deg, mm | the platform's ``j1_deg j2_deg j4_deg j5_deg``; a serial robot's |
| | | ``<joint>_deg`` (revolute) or ``<joint>_mm`` (prismatic) per actuated joint |
| ``tx_mm``, ``ty_mm``, ``tz_mm`` | mm | tracker translation of the marker body |
| ``q0``, ``qx``, ``qy``, ``qz`` | - | tracker rotation, unit quaternion, scalar first (NDI; |
| | | the identity for position measurements) |
| ``error_mm`` | mm | tracker fit error (RMS marker residual); the platform's tables need it |
| ``m1x_mm`` ... ``m3z_mm`` | mm | optional raw marker positions |

:func:`load_dataset` reads any robot's folder: the folder's :class:`DataSetRobot` (the
platform, or the serial robot ``robot.json`` names) turns the tables into readings and
measured poses in the robot's own units and types ``truth.json``. Every file is validated
whole; a bad one is refused with a one-line :class:`~sim.errors.DataSetError` naming the
file, row and column. Nothing is altered silently. A ``verification.csv`` with a header
only means no verification poses (:meth:`DataSet.verification_arrays` is None).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from sim.errors import DataSetError
from sim.inputs import read_json
from sim.pose_table import MARKER_COLUMNS, POSE_COLUMNS, read_csv_checked, validate_poses
from sim.transforms import homogeneous, quaternion_to_matrix
from sim.truth_check import check_truth
from sim.truth_record import TruthRecord

ENCODER_COLUMNS = ("j1_deg", "j2_deg", "j4_deg", "j5_deg")
REQUIRED_COLUMNS = ("id", *ENCODER_COLUMNS, *POSE_COLUMNS, "error_mm")
FLOAT_FORMAT = "%.10g"


class DataSetRobot(Protocol):
    """The robot of a data set as its files describe it: columns, units, truth.

    The platform (:data:`PLATFORM`) and every serial robot
    (:class:`sim.serial.dataset.SerialDataRobot`) are the two adapters.
    """

    @property
    def name(self) -> str:
        """``"platform"`` or the serial robot's name."""
        ...

    @property
    def reading_columns(self) -> tuple[str, ...]:
        """Its joint-reading columns, in reading order."""
        ...

    @property
    def mm_per_length(self) -> float:
        """Millimetres per unit of its measured poses (platform 1: mm; serial 1000: m)."""
        ...

    @property
    def requires_fit_error(self) -> bool:
        """Whether its tables must have ``error_mm``."""
        ...

    @property
    def joints(self) -> tuple[tuple[str, str], ...]:
        """``(name, kind)`` of each joint with a reading, in reading order."""
        ...

    @property
    def limits(self) -> np.ndarray:
        """Joint limits ``(J, 2)`` (rad; m for prismatic joints), reading order."""
        ...

    @property
    def seen(self) -> Any:
        """A serial robot's measured chain; None for the platform (:mod:`sim.kinematics`)."""
        ...

    @property
    def settings(self) -> Any:
        """What ``robot.json`` says (a serial robot's RobotSettings); None for the platform."""
        ...

    @property
    def measure(self) -> str:
        """What the tracker measured of the tool: ``"pose"`` or ``"position"``."""
        ...

    def readings(self, frame: pd.DataFrame) -> np.ndarray:
        """Joint readings ``(n, J)`` (rad; m for prismatic joints) of a validated table."""
        ...

    def measured(self, frame: pd.DataFrame) -> np.ndarray:
        """Tracker poses ``(n, 4, 4)`` (the robot's length unit) of a validated table."""
        ...

    def truth_from(self, doc: Any, source: str) -> Any:
        """A ``truth.json`` object validated whole and typed (one-line DataSetError)."""
        ...


@dataclass(frozen=True)
class PlatformDataRobot:
    """The platform's data sets: four encoder columns, tracker poses in mm."""

    name: str = "platform"
    reading_columns: tuple[str, ...] = ENCODER_COLUMNS
    mm_per_length: float = 1.0
    requires_fit_error: bool = True
    settings: Any = None
    measure: str = "pose"
    joints: tuple[tuple[str, str], ...] = tuple((c.split("_")[0], "revolute")
                                                for c in ENCODER_COLUMNS)
    seen: Any = None

    @property
    def limits(self) -> np.ndarray:
        """The joint ranges ``(4, 2)`` of J1, J2, J4, J5 (rad)."""
        from sim.kinematics import JOINT_RANGES

        return JOINT_RANGES.copy()

    def readings(self, frame: pd.DataFrame) -> np.ndarray:
        """Encoder readings ``(n, 4)`` in rad."""
        return encoder_angles(frame)

    def measured(self, frame: pd.DataFrame) -> np.ndarray:
        """Tracker poses ``(n, 4, 4)`` (mm)."""
        return measured_poses(frame)

    def truth_from(self, doc: Any, source: str) -> TruthRecord:
        """The platform's :class:`~sim.truth_record.TruthRecord`."""
        check_truth(doc, source)
        return TruthRecord.from_dict(doc)


#: The platform, as its data sets describe it.
PLATFORM = PlatformDataRobot()


@dataclass
class DataSet:
    """A calibration pool, an optional verification set and optional ground truth.

    Attributes
    ----------
    poses : pandas.DataFrame
        The calibration pool (columns as in the module docstring).
    verification : pandas.DataFrame or None
        Independent poses of the same robot (None without ``verification.csv``; may have
        no rows).
    truth : TruthRecord or SerialTruth or None
        Contents of ``truth.json`` (simulated data only), typed by the robot.
    robot : DataSetRobot
        The robot the tables belong to (default: the platform).
    """

    poses: pd.DataFrame
    verification: pd.DataFrame | None = None
    truth: Any = None
    robot: DataSetRobot = field(default=PLATFORM)

    def arrays(self, frame: pd.DataFrame | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Readings ``(n, J)`` and measured poses ``(n, 4, 4)`` of ``frame`` (default the pool).

        In the robot's units: rad (m for prismatic joints) and its length unit.
        """
        frame = self.poses if frame is None else frame
        return self.robot.readings(frame), self.robot.measured(frame)

    def verification_arrays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`arrays` of the verification poses; None when there are none."""
        if self.verification is None or len(self.verification) == 0:
            return None
        return self.arrays(self.verification)

    def require_verification(self) -> pd.DataFrame:
        """:attr:`verification`, or a one-line error if the data set has none."""
        if self.verification is None or len(self.verification) == 0:
            raise DataSetError("this data set has no verification poses "
                               "(verification.csv); simulate or import some")
        return self.verification

    def require_truth(self) -> Any:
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


def read_poses(path: Path | str, robot: DataSetRobot = PLATFORM,
               allow_empty: bool = False) -> pd.DataFrame:
    """Read and validate one poses CSV of ``robot`` (default the platform)."""
    return validate_poses(read_csv_checked(path), str(path), robot.reading_columns,
                          require_fit_error=robot.requires_fit_error, allow_empty=allow_empty)


def dataset_robot(directory: Path | str) -> DataSetRobot:
    """The robot of a data set folder: the serial robot ``robot.json`` names, or the platform.

    Raises
    ------
    DataSetError
        A malformed ``robot.json``, or a robot file that cannot be loaded.
    """
    if not (Path(directory) / "robot.json").is_file():
        return PLATFORM
    from sim.serial.dataset import serial_data_robot

    return serial_data_robot(directory)


def load_dataset(directory: Path | str, require_verification: bool = False) -> DataSet:
    """Load and validate every file of any robot's data set folder.

    Parameters
    ----------
    directory : path
        Folder with ``poses.csv`` and optionally ``verification.csv``, ``truth.json`` and
        (a serial robot's) ``robot.json``.
    require_verification : bool
        Raise if ``verification.csv`` is missing.

    Raises
    ------
    FileNotFoundError
        No such folder, or no ``verification.csv`` when it is required.
    DataSetError
        A malformed file (the message names file, row and column).
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"data set folder {directory} not found")
    robot = dataset_robot(directory)
    poses = read_poses(directory / "poses.csv", robot)
    ver_path = directory / "verification.csv"
    if ver_path.exists():
        verification = read_poses(ver_path, robot, allow_empty=True)
    elif require_verification:
        raise FileNotFoundError(f"{ver_path} not found; this command needs verification poses")
    else:
        verification = None
    truth_path = directory / "truth.json"
    truth = None
    if truth_path.exists():
        truth = robot.truth_from(read_json(truth_path, "truth file"), str(truth_path))
    return DataSet(poses, verification, truth, robot)


def write_dataset(dataset: DataSet, directory: Path | str) -> list[Path]:
    """Write the data set's files (those present); return their paths.

    ``poses.csv``, ``verification.csv`` (when it has rows), ``truth.json`` and, for a
    serial robot, ``robot.json`` (its settings).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, frame in (("poses.csv", dataset.poses), ("verification.csv",
                                                        dataset.verification)):
        if frame is None or (name == "verification.csv" and len(frame) == 0):
            continue
        path = directory / name
        frame.to_csv(path, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
        written.append(path)
    settings = dataset.robot.settings
    for name, content in (("robot.json", None if settings is None else settings.to_dict()),
                          ("truth.json", None if dataset.truth is None
                           else dataset.truth.to_dict())):
        if content is not None:
            path = directory / name
            path.write_text(json.dumps(content, indent=2, sort_keys=True) + "\n")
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
