"""A serial robot from URDF or MJCF in a Monte-Carlo study: its settings and its world.

:class:`RobotSpec` is what a :class:`study.experiments.trials.TrialSpec` or
:class:`~study.experiments.trials.SweepSpec` holds for a serial robot (``robot=``; None is
the platform); :class:`SerialWorld` is one trial's draw: a fresh true robot
(:class:`sim.serial.measure.ErrorBudget`), a pool of poses the tracker sees, verification
poses, and the scoring of any subset (calibrated by :func:`study.calibration.fit.calibrate`:
fit and verification RMS, true accuracy over ``accuracy_poses`` random poses, and the
recovery of the true base parameters, those of the base set that reproduce the true robot
exactly: :meth:`~study.calibration.accuracy.SerialAccuracy.projection`).
The trial's selections and rows are the platform's (:func:`~study.experiments.trials.
selection_rows`, :func:`~study.experiments.trials.sweep_rows`). Lengths in the rows are mm,
angles deg.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.errors import RankDeficientError
from sim.serial.measure import ErrorBudget, TrackedArm
from sim.units import MM_PER_M
from study.calibration.accuracy import SERIAL_ACCURACY_POSES
from study.identification.conventions import Conventions
from study.identification.serial_model import SerialModel, measured_setup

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

    def arm(self, measure: str | None = None) -> tuple[TrackedArm, SerialModel]:
        """The robot as the tracker measures it, and its base set (loaded once per process).

        The arm has this spec's error budget and self-collision setting.
        """
        arm, model = measured_setup(self.robot, self.base, self.tool, self.tool_offset,
                                    measure or self.measure)
        return dataclasses.replace(arm, collision=arm.collision if self.self_collision
                                   else None, budget=self.budget), model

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


class SerialWorld:
    """One trial's true robot, pool, verification poses and accuracy grid; scores subsets.

    Parameters
    ----------
    spec : RobotSpec
        Robot, measurement, error budget, self-collision, accuracy poses.
    scenario : str
        Tracker and encoder models.
    pool, verification : int
        Pool and verification poses.
    objective : {"weighted", "unweighted"}
        The calibration objective.
    rng : numpy.random.Generator
        Draws the robot, the poses and the noise (in that order).
    """

    def __init__(self, spec: RobotSpec, scenario_name: str, pool: int, verification: int,
                 objective: str, rng: np.random.Generator) -> None:
        from sim.scenarios import get_scenario
        from study.calibration.accuracy import SerialAccuracy

        arm, self.model = spec.arm()
        self.seen = arm.seen
        scenario = get_scenario(scenario_name)
        self.truth = arm.sample_truth(rng)
        self.pool = arm.collect(self.truth, pool, scenario, rng)
        self.verification = arm.collect(self.truth, verification, scenario, rng)
        self.accuracy = SerialAccuracy(self.seen, self.truth, rng, spec.accuracy_poses)
        self.true_base = self.accuracy.projection(self.model)
        self.length = self.seen.is_length[self.model.kept]
        self.rows = 6 if spec.measure == "pose" else 3
        self.expected = spec.budget.std_of(self.length)
        self.objective = objective
        self._cache: dict[tuple[int, ...], dict[str, Any]] = {}

    def blocks(self, conventions: Conventions) -> np.ndarray:
        """The pool's blocks ``(pool, rows, rank)`` under index conventions."""
        return self.model.convention_blocks(self.pool.readings, conventions, self.expected)

    def accuracy_design(self) -> Any:
        """IA's design: the pool against the true-accuracy poses (nominal blocks)."""
        from study.selection.accuracy import (
            POOL_CONVENTIONS,
            REGION_CONVENTIONS,
            accuracy_design,
        )

        pool = self.model.convention_blocks(self.pool.readings, POOL_CONVENTIONS)
        region = self.model.convention_blocks(self.accuracy.joints,
                                              REGION_CONVENTIONS)
        return accuracy_design(pool, region)

    def evaluate(self, ids: Iterable[int]) -> dict[str, Any]:
        """Calibrate on pool positions ``ids`` and score it (cached per subset)."""
        from sim.transforms import pose_error
        from study.calibration.fit import calibrate
        from study.calibration.residuals import rms_of

        key = tuple(sorted(int(i) for i in ids))
        if key in self._cache:
            return self._cache[key]
        idx, seen = list(key), self.seen
        try:
            fit = calibrate(self.pool.readings[idx], self.pool.measured[idx], self.model,
                            objective=self.objective)
        except RankDeficientError:
            self._cache[key] = {"identifiable": False, "converged": False,
                                **dict.fromkeys(SCORES, float("nan"))}
            return self._cache[key]
        ver = pose_error(seen.forward(self.verification.readings, fit.parameters),
                         self.verification.measured)
        recovery = fit.x - self.true_base
        verified = rms_of(ver[:, :self.rows], MM_PER_M)
        true = self.accuracy.of(fit.parameters)
        angles = ~self.length
        self._cache[key] = {
            "identifiable": True, "converged": fit.converged,
            "final_translation_mm": fit.final.translation_mm,
            "final_rotation_deg": fit.final.rotation_deg,
            "verification_translation_mm": verified.translation_mm,
            "verification_rotation_deg": verified.rotation_deg,
            "true_translation_mm": true.translation_mm,
            "true_rotation_deg": true.rotation_deg,
            "recovery_lengths_mm": float(np.sqrt(np.mean(recovery[self.length] ** 2))) * MM_PER_M,
            "recovery_angles_deg": float(np.degrees(np.sqrt(np.mean(recovery[angles] ** 2))))
            if angles.any() else float("nan")}
        return self._cache[key]

    def score_sweep(self, ids: Iterable[int]) -> dict[str, Any]:
        """A k-sweep row's scores: every score of :meth:`evaluate`."""
        return self.evaluate(ids)


#: The scores of one calibrated subset (besides ``identifiable`` and ``converged``).
SCORES: tuple[str, ...] = (
    "final_translation_mm", "final_rotation_deg", "verification_translation_mm",
    "verification_rotation_deg", "true_translation_mm", "true_rotation_deg",
    "recovery_lengths_mm", "recovery_angles_deg")


