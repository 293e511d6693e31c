"""Data sets of a serial robot on disk: ``poses.csv``, ``verification.csv``, ``robot.json``.

One row per pose: ``id``, one reading per joint (``<joint>_deg`` for revolute joints,
``<joint>_mm`` for prismatic ones), the tracker's ``tx_mm ty_mm tz_mm`` and unit quaternion
``q0 qx qy qz`` (scalar first; identity for position measurements) in the tracker frame,
and (pose measurements) the tracker's fit error ``error_mm``, which the lack-of-fit test
reads. The tables are validated by the platform's
validator (:func:`sim.dataset.validate_poses`, the same messages and row numbers) with the
robot's reading columns. ``robot.json`` names the robot file, frames, tool offset and
measurement kind; ``truth.json`` (simulated only) holds the true frame errors (m, rad) and
the true base parameters (:class:`SerialTruth`). Every file is validated whole on load.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.dataset import DataSetError, read_csv_checked, validate_poses
from sim.inputs import MAX_JSON_BYTES, input_file
from sim.serial.robot import SerialRobot
from sim.serial.spec import REVOLUTE
from sim.transforms import homogeneous, matrix_to_quaternion, quaternion_to_matrix
from sim.truth_check import check_run_fields

POSE_COLUMNS = ("tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz")
#: What a tracker can measure of the tool: its pose or its position.
MEASURE_KINDS = ("pose", "position")
#: Largest true frame error or base parameter in ``truth.json`` (m or rad): 10 m is beyond
#: any arm's size, 10 rad beyond any angle's meaning.
MAX_TRUE_ERROR = 10.0
#: A joint softer than this (rad/(N m)) would sag a degree under a 2 N m load: no robot.
MAX_COMPLIANCE = 1e-2


def reading_columns(robot: SerialRobot) -> list[str]:
    """``<joint>_deg`` or ``<joint>_mm`` per actuated joint (mimic joints have no reading)."""
    return [f"{j.name}_{'deg' if j.kind == REVOLUTE else 'mm'}" for j in robot.chain.actuated]


def poses_frame(robot: SerialRobot, readings: np.ndarray, measured: np.ndarray,
                fit_error_mm: np.ndarray | None = None) -> pd.DataFrame:
    """The table of readings ``(n, J)`` (rad, m) and tracker poses ``(n, 4, 4)`` (m).

    ``fit_error_mm`` ``(n,)``: the tracker's fit errors, written as ``error_mm`` when they
    are numbers (pose measurements).
    """
    revolute = np.array([j.kind == REVOLUTE for j in robot.chain.actuated])
    shown = np.where(revolute, np.degrees(readings), readings * 1000.0)
    frame = pd.DataFrame(shown, columns=reading_columns(robot))
    frame.insert(0, "id", np.arange(readings.shape[0]))
    for i, axis in enumerate("xyz"):
        frame[f"t{axis}_mm"] = measured[:, i, 3] * 1000.0
    quat = matrix_to_quaternion(measured[:, :3, :3])
    for i, name in enumerate(("q0", "qx", "qy", "qz")):
        frame[name] = quat[:, i]
    if fit_error_mm is not None and np.all(np.isfinite(fit_error_mm)):
        frame["error_mm"] = fit_error_mm
    return frame


def read_pose_table(robot: SerialRobot, path: Path | str,
                    allow_empty: bool = False) -> pd.DataFrame:
    """One validated CSV table of ``robot`` (a one-line :class:`DataSetError` otherwise)."""
    return validate_poses(read_csv_checked(path), str(path), tuple(reading_columns(robot)),
                          require_fit_error=False, allow_empty=allow_empty)


def pose_arrays(robot: SerialRobot, frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Readings ``(n, J)`` (rad, m) and tracker poses ``(n, 4, 4)`` (m) of a validated table."""
    revolute = np.array([j.kind == REVOLUTE for j in robot.chain.actuated])
    shown = frame[reading_columns(robot)].to_numpy(dtype=float)
    readings = np.where(revolute, np.radians(shown), shown / 1000.0)
    quat = frame[["q0", "qx", "qy", "qz"]].to_numpy(dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)   # validated within 1e-6 of 1
    poses = homogeneous(quaternion_to_matrix(quat),
                        frame[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(dtype=float) / 1000.0)
    return readings, poses


def read_poses(robot: SerialRobot, path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """Readings ``(n, J)`` (rad, m) and poses ``(n, 4, 4)`` (m) from one CSV file.

    Raises
    ------
    DataSetError
        A missing column, a non-numeric or non-finite value, a repeated id or a quaternion
        that is not of unit norm (the message names file, row and column).
    """
    return pose_arrays(robot, read_pose_table(robot, path))


@dataclass(frozen=True)
class SerialTruth:
    """The ground truth of a simulated serial data set (``truth.json``).

    Attributes
    ----------
    error_names : list of str
        The measured chain's frame error parameters, in its order.
    errors : ndarray, shape (6 (J + 1),)
        Their true values (m, rad).
    base_parameters : list of str
        Names of the base parameters the data set was simulated for.
    base_values : ndarray, shape (rank,)
        Their true values (m, rad): the exact fit of the truth on a pose grid.
    budget : dict
        The error budget the truth was drawn from (mm, deg).
    compliance : ndarray, shape (J,), optional
        The true joints' compliance (rad/(N m), per actuated joint; :mod:`sim.serial.compliance`);
        None for a rigid robot.
    base_fit_residual : dict, optional
        What the base set cannot reproduce of the truth: the RMS ``translation_mm`` and
        ``rotation_deg`` (None for position data) of the noise-free fit that gave
        ``base_values``; about 1e-13 when the base set is exact.
    """

    error_names: list[str]
    errors: np.ndarray
    base_parameters: list[str]
    base_values: np.ndarray
    budget: dict[str, float] = field(default_factory=dict)
    compliance: np.ndarray | None = None
    base_fit_residual: dict[str, float | None] | None = None

    def joint_compliance(self, robot: SerialRobot) -> np.ndarray:
        """The true compliance of each of ``robot``'s actuated joints ``(J,)`` (0 if rigid)."""
        if self.compliance is None:
            return np.zeros(robot.chain.n_joints)
        return self.compliance

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``truth.json``."""
        out = {"error_names": list(self.error_names), "errors": self.errors.tolist(),
               "errors_units": "m, rad", "base_parameters": list(self.base_parameters),
               "base_values": self.base_values.tolist(), "budget": dict(self.budget)}
        if self.base_fit_residual is not None:
            out["base_fit_residual"] = dict(self.base_fit_residual)
        if self.compliance is not None:
            out["compliance"] = self.compliance.tolist()
            out["compliance_units"] = "rad/(N m) per actuated joint, in reading order"
        return out

    @classmethod
    def from_dict(cls, doc: Any, source: str, robot: SerialRobot | None = None) -> SerialTruth:
        """Validate a ``truth.json`` object whole; ``robot`` checks the error names too."""
        if not isinstance(doc, dict):
            raise DataSetError(f"{source}: must hold a JSON object, got {type(doc).__name__}")
        for key in ("error_names", "errors", "base_parameters", "base_values"):
            if key not in doc:
                raise DataSetError(f"{source}: missing key {key!r}")
        names, base_names = doc["error_names"], doc["base_parameters"]
        for key, value in (("error_names", names), ("base_parameters", base_names)):
            if not isinstance(value, list) or not all(isinstance(n, str) for n in value):
                raise DataSetError(f"{source}: {key!r} must be a list of names")
        errors = _finite_vector(doc["errors"], len(names), f"{source}: errors",
                                MAX_TRUE_ERROR, "m or rad")
        base = _finite_vector(doc["base_values"], len(base_names), f"{source}: base_values",
                              MAX_TRUE_ERROR, "m or rad")
        if robot is not None and names != robot.error_names:
            raise DataSetError(f"{source}: its {len(names)} error parameters are not those of "
                               f"the robot in robot.json ({robot.n_errors}); the truth belongs "
                               "to another robot or measurement kind")
        unknown = sorted(set(base_names) - set(names))
        if unknown:
            raise DataSetError(f"{source}: base parameters {unknown[:5]} are not error "
                               "parameters")
        budget = doc.get("budget", {})
        if not isinstance(budget, dict):
            raise DataSetError(f"{source}: 'budget' must be an object")
        compliance = None
        if doc.get("compliance") is not None:
            value = doc["compliance"]
            if not isinstance(value, list):
                raise DataSetError(f"{source}: compliance must be a list of numbers (rad/(N m) "
                                   "per actuated joint)")
            count = robot.chain.n_joints if robot is not None else len(value)
            compliance = _finite_vector(value, count, f"{source}: compliance", MAX_COMPLIANCE,
                                        "rad/(N m)")
            if np.any(compliance < 0):
                raise DataSetError(f"{source}: compliance holds a negative value; a joint's "
                                   "compliance (rad/(N m)) is at least 0")
        residual = doc.get("base_fit_residual")
        if residual is not None and (
                not isinstance(residual, dict)
                or not isinstance(residual.get("translation_mm"), int | float)
                or not np.isfinite(residual["translation_mm"])
                or residual["translation_mm"] < 0):
            raise DataSetError(f"{source}: 'base_fit_residual' must be an object with a "
                               "translation_mm >= 0")
        return cls(list(names), errors, list(base_names), base, dict(budget), compliance,
                   residual)


def _finite_vector(value: Any, n: int, where: str, limit: float | None = None,
                   units: str = "") -> np.ndarray:
    """``value`` as ``n`` finite floats (each within ``limit``), or a one-line error."""
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise DataSetError(f"{where} must be a list of {n} numbers")
    out = np.array(value, dtype=float)
    if not np.all(np.isfinite(out)):
        raise DataSetError(f"{where} holds NaN or inf")
    if limit is not None and np.any(np.abs(out) > limit):
        k = int(np.argmax(np.abs(out)))
        raise DataSetError(f"{where}[{k}] = {out[k]:g} is beyond {limit:g} {units}; no "
                           "robot's error is that large")
    return out


@dataclass(frozen=True)
class RobotSettings:
    """What ``robot.json`` says: which robot file, frames, marker offset and measurement."""

    robot: str
    base: str
    tool: str
    tool_offset_m: tuple[float, float, float] | None
    measure: str
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, doc: Any, source: str) -> RobotSettings:
        """Validate a ``robot.json`` object whole (one-line :class:`DataSetError`)."""
        if not isinstance(doc, dict):
            raise DataSetError(f"{source}: must hold a JSON object, got {type(doc).__name__}")
        for key in ("robot", "base", "tool", "measure"):
            if not isinstance(doc.get(key), str) or not doc[key]:
                raise DataSetError(f"{source}: {key!r} must be a non-empty string, got "
                                   f"{doc.get(key)!r}")
        if doc["measure"] not in MEASURE_KINDS:
            raise DataSetError(f"{source}: measure {doc['measure']!r} is not one of "
                               f"{list(MEASURE_KINDS)}")
        offset = doc.get("tool_offset_m")
        if offset is not None:
            offset = tuple(_finite_vector(offset, 3, f"{source}: tool_offset_m").tolist())
        check_run_fields(doc, source)
        extra = {k: v for k, v in doc.items()
                 if k not in ("robot", "base", "tool", "measure", "tool_offset_m")}
        return cls(doc["robot"], doc["base"], doc["tool"], offset, doc["measure"], extra)


@dataclass(frozen=True)
class SerialDataSet:
    """A serial robot's data set: its settings, tables and (simulated) truth.

    Attributes
    ----------
    settings : RobotSettings
    poses : pandas.DataFrame
        The calibration pool, validated (columns as in the module docstring).
    verification : pandas.DataFrame or None
        Independent poses (None without ``verification.csv``; may have no rows).
    truth : SerialTruth or None
    """

    settings: RobotSettings
    poses: pd.DataFrame
    verification: pd.DataFrame | None
    truth: SerialTruth | None


def is_serial_dataset(folder: Path | str) -> bool:
    """Whether a data set folder holds a serial robot's data (``robot.json``)."""
    return (Path(folder) / "robot.json").is_file()


def read_settings(folder: Path | str) -> RobotSettings:
    """The validated ``robot.json`` of a serial data set folder."""
    path = Path(folder) / "robot.json"
    try:
        doc = json.loads(input_file(path, "robot settings", MAX_JSON_BYTES).read_text())
    except OSError as exc:
        raise DataSetError(f"{path}: cannot be read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataSetError(f"{path}: not valid JSON ({exc})") from None
    settings = RobotSettings.from_dict(doc, str(path))
    robot = Path(settings.robot)
    if not robot.is_absolute():                 # a moved data set keeps a relative file
        robot = Path(folder) / robot
    if not robot.is_file():
        raise DataSetError(f"{path}: robot file {settings.robot!r} not found; point 'robot' "
                           "at the URDF or MJCF file the data set was measured with")
    return RobotSettings(str(robot.resolve()), settings.base, settings.tool,
                         settings.tool_offset_m, settings.measure, settings.extra)


def load_serial_dataset(folder: Path | str, robot: SerialRobot) -> SerialDataSet:
    """Load and validate every file of a serial data set measured with ``robot``.

    Parameters
    ----------
    folder : path
        The data set folder (``robot.json``, ``poses.csv``, optional ``verification.csv``
        and ``truth.json``).
    robot : SerialRobot
        The measured chain :func:`read_settings` names (from
        :func:`sim.serial.measure.measured_robot`).
    """
    folder = Path(folder)
    settings = read_settings(folder)
    poses = read_pose_table(robot, folder / "poses.csv")
    ver_path = folder / "verification.csv"
    verification = read_pose_table(robot, ver_path, allow_empty=True) if ver_path.exists() \
        else None
    truth_path = folder / "truth.json"
    truth = None
    if truth_path.exists():
        try:
            doc = json.loads(input_file(truth_path, "truth file", MAX_JSON_BYTES).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataSetError(f"{truth_path}: not valid JSON ({exc})") from None
        truth = SerialTruth.from_dict(doc, str(truth_path), robot)
    return SerialDataSet(settings, poses, verification, truth)


def write_serial_dataset(folder: Path, robot: SerialRobot, settings: dict[str, Any],
                         pool: tuple[np.ndarray, ...], verification: tuple[np.ndarray, ...],
                         truth: SerialTruth | None = None) -> list[Path]:
    """Write the tables, ``robot.json`` and (simulated) ``truth.json``; return the paths.

    ``pool`` and ``verification`` are ``(readings, measured)`` or ``(readings, measured,
    fit_error_mm)`` (see :func:`poses_frame`).
    """
    written = []
    for name, table in (("poses.csv", pool), ("verification.csv", verification)):
        path = folder / name
        poses_frame(robot, *table).to_csv(path, index=False, float_format="%.10g")
        written.append(path)
    for name, content in (("robot.json", settings),
                          ("truth.json", truth.to_dict() if truth is not None else None)):
        if content is not None:
            path = folder / name
            path.write_text(json.dumps(content, indent=2) + "\n")
            written.append(path)
    return written
