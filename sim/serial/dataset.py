"""A serial robot's side of the one data-set format (:mod:`sim.dataset`).

Its tables have one reading column per actuated joint (``<joint>_deg`` for revolute
joints, ``<joint>_mm`` for prismatic ones; mimic joints have none) and no required
``error_mm`` (position measurements have no fit error); its measured poses are in metres.
``robot.json`` names the robot file, frames, tool offset and measurement kind
(:class:`RobotSettings`); ``truth.json`` (simulated only) holds the true frame errors (m,
rad) and the true base parameters (:class:`SerialTruth`). :class:`SerialDataRobot` is the
:class:`~sim.dataset.DataSetRobot` that :func:`sim.dataset.load_dataset` finds for a folder
with ``robot.json``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.errors import DataSetError
from sim.inputs import read_json
from sim.measured import MEASURE_KINDS
from sim.serial.robot import SerialRobot
from sim.serial.spec import REVOLUTE
from sim.transforms import homogeneous, matrix_to_quaternion, quaternion_to_matrix
from sim.truth_check import check_run_fields

#: Largest true frame error or base parameter in ``truth.json`` (m or rad): 10 m is beyond
#: any arm's size, 10 rad beyond any angle's meaning.
MAX_TRUE_ERROR = 10.0
#: A joint softer than this (rad/(N m)) would sag a degree under a 2 N m load: no robot.
MAX_COMPLIANCE = 1e-2


def reading_columns(robot: SerialRobot) -> list[str]:
    """``<joint>_deg`` or ``<joint>_mm`` per actuated joint (mimic joints have no reading)."""
    return [f"{j.name}_{'deg' if j.kind == REVOLUTE else 'mm'}" for j in robot.chain.actuated]


@dataclass(frozen=True)
class SerialTruth:
    """The ground truth of a simulated serial data set (``truth.json``).

    Attributes
    ----------
    error_names : list of str
        The measured chain's frame error parameters, in its order.
    errors : ndarray, shape (6 (J + 1),)
        Their true values (m, rad).
    budget : dict
        The error budget the truth was drawn from (mm, deg).
    compliance : ndarray, shape (J,), optional
        The true joints' compliance (rad/(N m), per actuated joint; :mod:`sim.serial.compliance`);
        None for a rigid robot.
    base_parameters : list of str, optional
        Names of the base parameters the data set was simulated for (``simulate`` writes
        them; the study scores against its own projection of ``errors``).
    base_values : ndarray, shape (rank,), optional
        Their true values (m, rad): the exact fit of the truth on a pose grid.
    base_fit_residual : dict, optional
        What the base set cannot reproduce of the truth: the RMS ``translation_mm`` and
        ``rotation_deg`` (None for position data) of the noise-free fit that gave
        ``base_values``; about 1e-13 when the base set is exact.
    """

    error_names: list[str]
    errors: np.ndarray
    budget: dict[str, float] = field(default_factory=dict)
    compliance: np.ndarray | None = None
    base_parameters: list[str] | None = None
    base_values: np.ndarray | None = None
    base_fit_residual: dict[str, float | None] | None = None

    def joint_compliance(self, robot: SerialRobot) -> np.ndarray:
        """The true compliance of each of ``robot``'s actuated joints ``(J,)`` (0 if rigid)."""
        if self.compliance is None:
            return np.zeros(robot.chain.n_joints)
        return self.compliance

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``truth.json``."""
        out: dict[str, Any] = {"error_names": list(self.error_names),
                               "errors": self.errors.tolist(), "errors_units": "m, rad",
                               "budget": dict(self.budget)}
        if self.base_parameters is not None and self.base_values is not None:
            out["base_parameters"] = list(self.base_parameters)
            out["base_values"] = self.base_values.tolist()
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
        for key in ("error_names", "errors"):
            if key not in doc:
                raise DataSetError(f"{source}: missing key {key!r}")
        if ("base_parameters" in doc) != ("base_values" in doc):
            raise DataSetError(f"{source}: 'base_parameters' and 'base_values' go together; "
                               "give both or neither")
        names, base_names = doc["error_names"], doc.get("base_parameters", [])
        for key, value in (("error_names", names), ("base_parameters", base_names)):
            if not isinstance(value, list) or not all(isinstance(n, str) for n in value):
                raise DataSetError(f"{source}: {key!r} must be a list of names")
        errors = _finite_vector(doc["errors"], len(names), f"{source}: errors",
                                MAX_TRUE_ERROR, "m or rad")
        base = (None if "base_values" not in doc else
                _finite_vector(doc["base_values"], len(base_names), f"{source}: base_values",
                               MAX_TRUE_ERROR, "m or rad"))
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
        return cls(list(names), errors, dict(budget), compliance,
                   None if base is None else list(base_names), base, residual)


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

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``robot.json``."""
        return {"robot": self.robot, "base": self.base, "tool": self.tool,
                "tool_offset_m": None if self.tool_offset_m is None
                else list(self.tool_offset_m), "measure": self.measure, **self.extra}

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


def read_settings(folder: Path | str) -> RobotSettings:
    """The validated ``robot.json`` of a serial data set folder (robot file made absolute)."""
    path = Path(folder) / "robot.json"
    settings = RobotSettings.from_dict(read_json(path, "robot settings"), str(path))
    robot = Path(settings.robot)
    if not robot.is_absolute():                 # a moved data set keeps a relative file
        robot = Path(folder) / robot
    if not robot.is_file():
        raise DataSetError(f"{path}: robot file {settings.robot!r} not found; point 'robot' "
                           "at the URDF or MJCF file the data set was measured with")
    return dataclasses.replace(settings, robot=str(robot.resolve()))


@dataclass(frozen=True)
class SerialDataRobot:
    """A serial robot's :class:`~sim.dataset.DataSetRobot`: its measured chain and settings.

    Attributes
    ----------
    seen : SerialRobot
        The chain from the tracker frame to the marker body or point.
    settings : RobotSettings
        Its ``robot.json``.
    """

    seen: SerialRobot
    settings: RobotSettings
    mm_per_length: float = 1000.0
    requires_fit_error: bool = False

    @property
    def name(self) -> str:
        """The robot's name (its chain's)."""
        return self.seen.chain.name

    @property
    def measure(self) -> str:
        """What the tracker measured (``robot.json``'s ``measure``)."""
        return self.settings.measure

    @property
    def reading_columns(self) -> tuple[str, ...]:
        """``<joint>_deg`` or ``<joint>_mm`` per actuated joint."""
        return tuple(reading_columns(self.seen))

    @property
    def joints(self) -> tuple[tuple[str, str], ...]:
        """``(name, kind)`` per actuated joint."""
        return self.seen.joints

    @property
    def limits(self) -> np.ndarray:
        """The actuated joints' limits ``(J, 2)`` (rad, m)."""
        return self.seen.chain.limits.copy()

    def readings(self, frame: pd.DataFrame) -> np.ndarray:
        """Joint readings ``(n, J)`` (rad, m) of a validated table."""
        shown = frame[list(self.reading_columns)].to_numpy(dtype=float)
        return np.where(self._revolute, np.radians(shown), shown / 1000.0)

    def measured(self, frame: pd.DataFrame) -> np.ndarray:
        """Tracker poses ``(n, 4, 4)`` (m) of a validated table."""
        quat = frame[["q0", "qx", "qy", "qz"]].to_numpy(dtype=float)
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)   # validated within 1e-6
        return homogeneous(quaternion_to_matrix(quat),
                           frame[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(dtype=float) / 1000.0)

    def truth_from(self, doc: Any, source: str) -> SerialTruth:
        """The :class:`SerialTruth` of this robot (its error names checked)."""
        return SerialTruth.from_dict(doc, source, self.seen)

    def table(self, readings: np.ndarray, measured: np.ndarray,
              fit_error_mm: np.ndarray | None = None) -> pd.DataFrame:
        """The table of readings ``(n, J)`` (rad, m) and tracker poses ``(n, 4, 4)`` (m).

        Ids 0..n-1. ``fit_error_mm`` ``(n,)``: the tracker's fit errors, written as
        ``error_mm`` when they are numbers (pose measurements).
        """
        shown = np.where(self._revolute, np.degrees(readings), readings * 1000.0)
        frame = pd.DataFrame(shown, columns=list(self.reading_columns))
        frame.insert(0, "id", np.arange(readings.shape[0]))
        for i, axis in enumerate("xyz"):
            frame[f"t{axis}_mm"] = measured[:, i, 3] * 1000.0
        quat = matrix_to_quaternion(measured[:, :3, :3])
        for i, name in enumerate(("q0", "qx", "qy", "qz")):
            frame[name] = quat[:, i]
        if fit_error_mm is not None and np.all(np.isfinite(fit_error_mm)):
            frame["error_mm"] = fit_error_mm
        return frame

    @property
    def _revolute(self) -> np.ndarray:
        return np.array([j.kind == REVOLUTE for j in self.seen.chain.actuated])


def serial_data_robot(folder: Path | str) -> SerialDataRobot:
    """The robot a serial data set folder's ``robot.json`` names, as the tracker sees it.

    Raises
    ------
    DataSetError
        A malformed ``robot.json``, or a robot file that cannot be loaded (the message
        names ``robot.json``).
    """
    from sim.serial.measure import measured_robot

    settings = read_settings(folder)
    try:
        seen, _ = measured_robot(settings.robot, settings.base, settings.tool,
                                 settings.tool_offset_m, settings.measure)
    except (OSError, ValueError, KeyError) as exc:
        raise DataSetError(f"{Path(folder) / 'robot.json'}: cannot load the robot "
                           f"({exc})") from None
    return SerialDataRobot(seen, settings)


def serial_robot_of(data: Any) -> SerialRobot:
    """The measured chain of a serial robot's :class:`~sim.dataset.DataSet`.

    Raises
    ------
    DataSetError
        ``data`` is the platform's data set.
    """
    if not isinstance(data.robot, SerialDataRobot):
        raise DataSetError("this is the platform's data set; a serial robot's (with "
                           "robot.json) is needed here")
    return data.robot.seen
