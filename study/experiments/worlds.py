"""The world of one Monte-Carlo trial: one drawn robot, its pools and the scoring of subsets.

:class:`TrialWorld` is what the trials (:func:`study.experiments.trials.selection_rows`,
:func:`~study.experiments.trials.sweep_rows`) need of a robot; :class:`PlatformWorld` is the
platform's (a serial robot's is :class:`study.experiments.serial_trials.SerialWorld`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Protocol

import numpy as np

from sim.errors import RankDeficientError
from study.identification.conventions import Conventions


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


class PlatformWorld:
    """One trial's simulated platform: pools from :func:`sim.simulate.simulate_pools`.

    Parameters
    ----------
    scenario : str
        Error budget, tracker and encoders.
    pool, verification : int
        Pool and verification poses.
    data_seed : int
        Seed of the robot, the poses and the noise.
    model, objective : str
        Calibration model and objective.
    grid_points : int
        Accuracy grid points per joint.
    """

    def __init__(self, scenario: str, pool: int, verification: int, data_seed: int,
                 model: str, objective: str, grid_points: int) -> None:
        from sim.dataset import encoder_angles, measured_poses
        from sim.simulate import simulate_pools
        from study.calibration.accuracy import grid_for_record

        (self.pool, ver), self.record = simulate_pools(scenario, [pool, verification],
                                                       data_seed)
        self.grid = grid_for_record(self.record, grid_points)
        self.verification = (encoder_angles(ver), measured_poses(ver))
        self.q_pool = encoder_angles(self.pool)
        self.model, self.objective = model, objective
        self._truth: Any = None
        self._cache: dict[tuple[int, ...], dict[str, Any]] = {}
        self._sweep_cache: dict[tuple[int, ...], dict[str, Any]] = {}

    def blocks(self, conventions: Conventions) -> np.ndarray:
        """The pool's blocks ``(pool, 6, p)`` of the calibration model."""
        return conventions.blocks(self.q_pool, self.model).blocks

    def accuracy_design(self) -> Any:
        """IA's design: the pool against the accuracy grid's readings (nominal blocks)."""
        from study.selection.accuracy import (
            POOL_CONVENTIONS,
            REGION_CONVENTIONS,
            accuracy_design,
        )

        pool = POOL_CONVENTIONS.blocks(self.q_pool, self.model).blocks
        region = REGION_CONVENTIONS.blocks(self.grid.readings, self.model).blocks
        return accuracy_design(pool, region)

    def _chosen(self, key: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        from sim.dataset import encoder_angles, measured_poses

        chosen = self.pool.iloc[list(key)]
        return encoder_angles(chosen), measured_poses(chosen)

    def evaluate(self, ids: Iterable[int]) -> dict[str, Any]:
        """Fit, verification, true accuracy, recovery and model error of one subset."""
        from study.calibration.accuracy import truth_from_record
        from study.calibration.outcome import calibration_outcome

        key = tuple(sorted(int(i) for i in ids))
        if key not in self._cache:
            if self._truth is None:
                self._truth = truth_from_record(self.record)
            out = calibration_outcome(*self._chosen(key), self.model, self.objective,
                                      self.verification, self._truth, self.grid)
            result, ver, acc, rec = out.result, out.verified(), out.accuracy(), \
                out.recovered()
            self._cache[key] = {
                "converged": bool(result.converged),
                "final_translation_mm": result.final.translation_mm,
                "final_rotation_deg": result.final.rotation_deg,
                "verification_translation_mm": ver.translation_mm,
                "verification_rotation_deg": ver.rotation_deg,
                "true_translation_mm": acc.translation_mm,
                "true_rotation_deg": acc.rotation_deg,
                "recovery_lengths_mm": rec["lengths_mm"],
                "recovery_angles_deg": rec["angles_deg"],
                "model_error_translation_mm": out.model_error.translation_mm
                if out.model_error is not None else float("nan")}
        return self._cache[key]

    def score_sweep(self, ids: Iterable[int]) -> dict[str, Any]:
        """Verification and true accuracy of one subset (accuracy only; rank recorded)."""
        from study.calibration import accuracy_only
        from study.calibration.outcome import calibration_outcome

        key = tuple(sorted(int(i) for i in ids))
        if key in self._sweep_cache:
            return self._sweep_cache[key]
        row = {"identifiable": True, "converged": False,
               "verification_translation_mm": float("nan"),
               "verification_rotation_deg": float("nan"),
               "true_translation_mm": float("nan"), "true_rotation_deg": float("nan")}
        try:
            with accuracy_only():      # the sweep scores accuracy only
                out = calibration_outcome(*self._chosen(key), self.model, self.objective,
                                          self.verification, grid=self.grid)
        except RankDeficientError:     # recorded, not hidden
            row["identifiable"] = False
            self._sweep_cache[key] = row
            return row
        row.update({"converged": bool(out.result.converged),
                    "verification_translation_mm": out.verified().translation_mm,
                    "verification_rotation_deg": out.verified().rotation_deg,
                    "true_translation_mm": out.accuracy().translation_mm,
                    "true_rotation_deg": out.accuracy().rotation_deg})
        self._sweep_cache[key] = row
        return row
