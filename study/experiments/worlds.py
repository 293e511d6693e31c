"""The world of one Monte-Carlo trial: one drawn robot, its pools and the scoring of subsets.

:class:`TrialWorld` is what the trials (:func:`study.experiments.trials.selection_rows`,
:func:`~study.experiments.trials.sweep_rows`) need of a robot; :class:`SimulatedWorld` is
the one world for every robot. It draws the robot and its sets through the simulation's
robot interface (:meth:`sim.robots.SimulatedRobot.draw`) and scores every subset the same
way (:class:`CalibratingWorld`: one :func:`~study.calibration.outcome.calibration_outcome`,
one row of scores). What differs by robot is a :class:`StudyRobot`: the platform's
:class:`PlatformSpec` (its calibration model, accuracy grid) or a serial robot's
:class:`RobotSpec` (file, measurement, error budget, base set, true accuracy over
``accuracy_poses`` random poses, recovery against the base set's projection of the truth).
Lengths in the rows are mm, angles deg.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sim.errors import RankDeficientError
from sim.robots import Drawn, PlatformArm, SimulatedRobot
from sim.serial.measure import ErrorBudget, TrackedArm
from study.calibration.accuracy import SERIAL_ACCURACY_POSES
from study.calibration.outcome import CalibrationOutcome
from study.identification.conventions import Conventions
from study.identification.serial_model import SerialModel, measured_setup


class TrialWorld(Protocol):
    """What a trial needs of one drawn robot (the platform's or a serial robot's world).

    A world holds one true robot, its measured pool and verification poses and its truth
    for scoring; it gives the pool's blocks under index conventions and scores the
    calibration of any subset of pool positions (cached per subset).
    """

    def blocks(self, conventions: Conventions) -> np.ndarray:
        """The pool's identification blocks ``(pool, rows, p)`` under ``conventions``."""

    def evaluate(self, ids: Iterable[int]) -> dict[str, Any]:
        """Calibrate on pool positions ``ids``; every score of a selection trial."""

    def score_sweep(self, ids: Iterable[int]) -> dict[str, Any]:
        """Calibrate on pool positions ``ids``; the scores of a k-sweep row."""

    def accuracy_design(self) -> Any:
        """IA's design (:mod:`study.selection.accuracy`) over the true accuracy's poses."""


#: The scores of one calibrated subset (besides ``identifiable`` and ``converged``).
SCORES: tuple[str, ...] = (
    "final_translation_mm", "final_rotation_deg", "verification_translation_mm",
    "verification_rotation_deg", "true_translation_mm", "true_rotation_deg",
    "recovery_lengths_mm", "recovery_angles_deg", "model_error_translation_mm",
    "true_worst_mm")
#: The scores of a k-sweep row (accuracy only).
SWEEP_SCORES: tuple[str, ...] = (
    "verification_translation_mm", "verification_rotation_deg", "true_translation_mm",
    "true_rotation_deg")


def outcome_scores(out: CalibrationOutcome) -> dict[str, Any]:
    """Every score of a selection trial's row from one calibration outcome (mm, deg)."""
    result, ver, acc, rec = out.result, out.verified(), out.accuracy(), out.recovered()
    return {"identifiable": True, "converged": bool(result.converged),
            "final_translation_mm": result.final.translation_mm,
            "final_rotation_deg": result.final.rotation_deg,
            "verification_translation_mm": ver.translation_mm,
            "verification_rotation_deg": ver.rotation_deg,
            "true_translation_mm": acc.translation_mm,
            "true_rotation_deg": acc.rotation_deg,
            "recovery_lengths_mm": rec["lengths_mm"],
            "recovery_angles_deg": rec["angles_deg"],
            "model_error_translation_mm": out.model_error.translation_mm
            if out.model_error is not None else float("nan"),
            "true_worst_mm": acc.worst_mm}


class CalibratingWorld:
    """Scoring shared by every robot's world: one calibration outcome per subset, cached.

    An adapter draws the robot and sets the attributes below; :meth:`outcome` calibrates
    any subset of the pool the same way for every robot.
    """

    #: The calibrated model and objective; the pool's readings ``(pool, J)`` and measured
    #: poses ``(pool, 4, 4)`` (the robot's length unit); the verification poses (readings,
    #: measured); the truth and its accuracy grid (``AccuracyGrid`` or ``SerialAccuracy``);
    #: a serial robot's expected deviations.
    model: Any
    objective: str
    pool_readings: np.ndarray
    pool_measured: np.ndarray
    verification: tuple[np.ndarray, np.ndarray]
    truth: Any
    grid: Any
    expected: np.ndarray | None = None

    def __init__(self) -> None:
        self._cache: dict[tuple[int, ...], dict[str, Any]] = {}
        self._sweep_cache: dict[tuple[int, ...], dict[str, Any]] = {}

    @property
    def region_readings(self) -> np.ndarray:
        """The true accuracy's readings ``(m, J)``: the grid's."""
        return np.asarray(self.grid.readings)

    def blocks(self, conventions: Conventions) -> np.ndarray:
        """The pool's blocks ``(pool, rows, p)`` of the calibrated model."""
        return conventions.blocks_of(self.pool_readings, self.model, self.expected)

    def accuracy_design(self) -> Any:
        """IA's design: the pool against the true accuracy's poses (nominal blocks)."""
        from study.selection.accuracy import (
            POOL_CONVENTIONS,
            REGION_CONVENTIONS,
            accuracy_design,
        )

        return accuracy_design(POOL_CONVENTIONS.blocks_of(self.pool_readings, self.model),
                               REGION_CONVENTIONS.blocks_of(self.region_readings, self.model))

    def outcome(self, key: tuple[int, ...], recover: bool) -> CalibrationOutcome:
        """Calibrate on pool positions ``key`` and score it (recovery when ``recover``)."""
        from study.calibration.outcome import calibration_outcome

        idx = list(key)
        return calibration_outcome(self.pool_readings[idx], self.pool_measured[idx],
                                   self.model, self.objective, self.verification,
                                   self.truth if recover else None, self.grid)

    def _scored(self, ids: Iterable[int], cache: dict[tuple[int, ...], dict[str, Any]],
                names: tuple[str, ...], sweep: bool) -> dict[str, Any]:
        from study.calibration import accuracy_only

        key = tuple(sorted(int(i) for i in ids))
        if key in cache:
            return cache[key]
        try:
            if sweep:
                with accuracy_only():      # the sweep scores accuracy only
                    out = self.outcome(key, recover=False)
                row = {"identifiable": True, "converged": bool(out.result.converged),
                       "verification_translation_mm": out.verified().translation_mm,
                       "verification_rotation_deg": out.verified().rotation_deg,
                       "true_translation_mm": out.accuracy().translation_mm,
                       "true_rotation_deg": out.accuracy().rotation_deg}
            else:
                row = outcome_scores(self.outcome(key, recover=True))
        except RankDeficientError:         # recorded, not hidden
            row = {"identifiable": False, "converged": False,
                   **dict.fromkeys(names, float("nan"))}
        cache[key] = row
        return row

    def evaluate(self, ids: Iterable[int]) -> dict[str, Any]:
        """Fit, verification, true accuracy, recovery and model error of one subset."""
        return self._scored(ids, self._cache, SCORES, sweep=False)

    def score_sweep(self, ids: Iterable[int]) -> dict[str, Any]:
        """Verification and true accuracy of one subset (accuracy only; rank recorded)."""
        return self._scored(ids, self._sweep_cache, SWEEP_SCORES, sweep=True)


@dataclass(frozen=True)
class PlatformSpec:
    """The platform in a study: its calibration model and accuracy grid (a :class:`StudyRobot`).

    Attributes
    ----------
    model : str
        Calibration model (``paper18``, ``full``, ...).
    grid_points : int
        Accuracy grid points per joint.
    """

    model: str = "paper18"
    grid_points: int = 4

    def parts(self) -> tuple[SimulatedRobot, Any, np.ndarray | None]:
        """The simulated platform, its calibration model, no expected deviations."""
        return PlatformArm(), self.model, None

    def accuracy(self, drawn: Drawn) -> Any:
        """The true robot's accuracy grid (:class:`~study.calibration.AccuracyGrid`)."""
        from study.calibration.accuracy import AccuracyGrid

        return AccuracyGrid(drawn.truth, self.grid_points)

    def true_values(self, drawn: Drawn, model: str,
                    compliance: np.ndarray | None = None) -> np.ndarray:
        """The drawn robot's true parameters of ``model`` ``(p,)`` (mm, rad)."""
        return np.asarray(drawn.truth.params.to_vector(model))


#: What a study of a serial robot uses where the user does not say (the platform's are
#: :class:`~study.experiments.trials.TrialSpec`'s defaults).
ROBOT_DEFAULTS: dict[str, Any] = {"scenario": "clean", "pool": 100, "k": 20,
                                  "verification": 50, "searches": ("elimination", "random")}


@dataclass(frozen=True)
class RobotSpec:
    """A serial robot of a study: the file, how it is measured, its true robots.

    Attributes
    ----------
    robot, base, tool : str
        The URDF or MJCF file and the frames of the chain.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    measure : {"pose", "position"}
    budget : ErrorBudget
        The true robots' frame errors.
    self_collision : bool
        Leave out poses whose collision geometry touches (MuJoCo contacts; robot files
        without collision geometry are not checked).
    accuracy_poses : int
        Random poses of the true-accuracy score.
    """

    robot: str
    base: str
    tool: str
    tool_offset: tuple[float, float, float] | None = None
    measure: str = "pose"
    budget: ErrorBudget = field(default_factory=ErrorBudget)
    self_collision: bool = True
    accuracy_poses: int = SERIAL_ACCURACY_POSES

    @property
    def rows(self) -> int:
        """Rows per measured pose: 6 (pose) or 3 (position)."""
        return 6 if self.measure == "pose" else 3

    def arm(self) -> tuple[TrackedArm, SerialModel]:
        """The robot as the tracker measures it, and its base set (loaded once per process).

        The arm has this spec's error budget and self-collision setting.
        """
        arm, model = measured_setup(self.robot, self.base, self.tool, self.tool_offset,
                                    self.measure)
        return dataclasses.replace(arm, collision=arm.collision if self.self_collision
                                   else None, budget=self.budget), model

    def parts(self) -> tuple[SimulatedRobot, Any, np.ndarray | None]:
        """The measured arm, its base set and the base set's expected deviations."""
        arm, model = self.arm()
        return arm, model, self.budget.std_of(model.is_length)

    def accuracy(self, drawn: Drawn) -> Any:
        """True accuracy at ``accuracy_poses`` random poses drawn after the sets."""
        from study.calibration.accuracy import SerialAccuracy

        arm, _ = self.arm()
        return SerialAccuracy(arm.seen, drawn.truth, drawn.rng, self.accuracy_poses)

    def true_values(self, drawn: Drawn, model: SerialModel,
                    compliance: np.ndarray | None = None) -> np.ndarray:
        """The drawn robot's true values of ``model`` ``(rank + compliances,)`` (m, rad).

        The frame errors' base values are an exact noise-free fit of the rigid truth
        (:func:`~study.calibration.accuracy.exact_base_fit`, drawing its poses from the
        draw's stream); the identified compliances are those of the true ``compliance``
        ``(J,)`` (rad/(N m)) the robot was drawn with.
        """
        from study.calibration.accuracy import exact_base_fit

        true = exact_base_fit(self.arm()[1], drawn.truth, drawn.rng).x
        if compliance is not None:
            true = np.concatenate([true, compliance[model.compliant]])
        return true

    def rank(self) -> int:
        """The number of base parameters (the robot is loaded once per process)."""
        return int(self.arm()[1].rank)

    def minimum_k(self) -> int:
        """The fewest poses whose rows can identify the base set: ``ceil(rank / rows)``."""
        return -(-self.rank() // self.rows)

    def check_k(self, k: int) -> None:
        """Raise a one-line error if ``k`` poses cannot identify the base set."""
        if k < self.minimum_k():
            raise ValueError(f"k={k} poses x {self.rows} rows cannot identify the "
                             f"{self.rank()} base parameters; use k >= {self.minimum_k()}")


class StudyRobot(Protocol):
    """A robot in a study: the simulated robot, what is calibrated and how accuracy is scored.

    :class:`PlatformSpec` and :class:`RobotSpec` are the two adapters.
    """

    def parts(self) -> tuple[SimulatedRobot, Any, np.ndarray | None]:
        """The simulated robot, its calibration model and expected deviations (or None)."""

    def accuracy(self, drawn: Drawn) -> Any:
        """The true-accuracy score of a drawn robot (``AccuracyGrid`` or ``SerialAccuracy``)."""

    def true_values(self, drawn: Drawn, model: Any,
                    compliance: np.ndarray | None = None) -> np.ndarray:
        """The drawn robot's true values of the calibrated ``model`` ``(p,)``."""


class SimulatedWorld(CalibratingWorld):
    """One trial's robot: a true robot, its pool, verification poses and accuracy.

    Parameters
    ----------
    robot : StudyRobot
        The platform's :class:`PlatformSpec` or a serial robot's :class:`RobotSpec`.
    scenario : str
        Tracker and encoder models (and the platform's error budget).
    pool, verification : int
        Pool and verification poses.
    objective : {"weighted", "unweighted"}
        The calibration objective.
    seed : numpy.random.SeedSequence
        The trial's data stream: the robot, the poses and the noise, each robot in its own
        draw order (:meth:`sim.robots.SimulatedRobot.draw`).
    """

    def __init__(self, robot: StudyRobot, scenario: str, pool: int, verification: int,
                 objective: str, seed: np.random.SeedSequence) -> None:
        super().__init__()
        simulated, self.model, self.expected = robot.parts()
        drawn = simulated.draw(scenario, [pool, verification], seed)
        measured, held = drawn.sets
        self.truth, self.grid = drawn.truth, robot.accuracy(drawn)
        self.pool_readings, self.pool_measured = measured.readings, measured.measured
        self.verification = (held.readings, held.measured)
        self.objective = objective
