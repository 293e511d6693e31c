"""One calibration outcome: calibrate, verify, recover the truth, score the true accuracy.

Every place that calibrates a selection and reports how good it is (the protocol, the
Monte-Carlo trials and k-sweep, the gym environments, the ``calibrate`` report, the seed
spread) calls :func:`calibration_outcome`, so every number of the harness comes from the
same steps in the same order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from sim.parameters import CalibrationModel
from sim.truth import TrueRobot
from study.calibration.accuracy import AccuracyGrid, parameter_recovery, recovery_rms
from study.calibration.fit import DEFAULT_OBJECTIVE, CalibrationResult, calibrate
from study.calibration.residuals import Rms, model_errors, rms_of

T = TypeVar("T")


@dataclass
class CalibrationOutcome:
    """What one calibration achieved.

    Attributes
    ----------
    result : CalibrationResult
        The fit (parameters, std, initial and final RMS, convergence).
    verification : Rms or None
        RMS error of the identified model on independent poses (when given).
    recovery : dict or None
        ``{"true", "error", "z"}``, each of shape ``(p,)`` (mm, rad), when the truth is known:
        identified minus the truth projected onto the model (the truth itself when the
        model holds every error of the robot; :meth:`AccuracyGrid.projection`).
    recovery_rms : dict or None
        ``{"lengths_mm", "angles_deg"}``: RMS of identified - projected by kind.
    true_accuracy : Rms or None
        RMS error against the true mechanism over the accuracy grid (when given).
    model_error : Rms or None
        RMS error of the projected model against the truth over the grid: the part of the
        true accuracy no choice of poses removes (when the truth is known).
    """

    result: CalibrationResult
    verification: Rms | None = None
    recovery: dict[str, np.ndarray] | None = None
    recovery_rms: dict[str, float] | None = None
    true_accuracy: Rms | None = None
    model_error: Rms | None = None

    def verified(self) -> Rms:
        """:attr:`verification`, or a one-line error if no verification poses were given."""
        return _given(self.verification, "verification", "verification poses")

    def accuracy(self) -> Rms:
        """:attr:`true_accuracy`, or a one-line error if no accuracy grid was given."""
        return _given(self.true_accuracy, "grid", "the true robot's accuracy grid")

    def recovered(self) -> dict[str, float]:
        """:attr:`recovery_rms`, or a one-line error if the truth was not given."""
        return _given(self.recovery_rms, "truth", "the true robot")


def _given(value: T | None, argument: str, what: str) -> T:
    if value is None:
        raise ValueError(f"this outcome was computed without {what}; pass {argument}= to "
                         "calibration_outcome")
    return value


def calibration_outcome(q: np.ndarray, measured: np.ndarray,
                        model: str | CalibrationModel = "paper18",
                        objective: str = DEFAULT_OBJECTIVE,
                        verification: tuple[np.ndarray, np.ndarray] | None = None,
                        truth: TrueRobot | None = None,
                        grid: AccuracyGrid | None = None,
                        tol: float | None = None) -> CalibrationOutcome:
    """Calibrate on ``(q, measured)`` and score the result.

    Parameters
    ----------
    q : ndarray, shape (n, 4)
        Encoder readings (rad).
    measured : ndarray, shape (n, 4, 4)
        Tracker poses (mm).
    model, objective
        As in :func:`study.calibration.fit.calibrate`.
    verification : (ndarray (m, 4), ndarray (m, 4, 4)), optional
        Independent poses: readings (rad) and tracker poses (mm).
    truth : TrueRobot, optional
        The true robot, for parameter recovery (against its projection onto the model, from
        ``grid`` when given, else from a grid built here).
    grid : AccuracyGrid, optional
        The true robot's accuracy grid, for the true accuracy.
    tol : float, optional
        The solver's tolerance (default that of :func:`calibrate`).

    Returns
    -------
    CalibrationOutcome

    Raises
    ------
    sim.errors.RankDeficientError
        The poses cannot identify every parameter (from :func:`calibrate`).
    """
    result = (calibrate(q, measured, model, objective=objective) if tol is None else
              calibrate(q, measured, model, objective=objective, tol=tol))
    outcome = CalibrationOutcome(result)
    if verification is not None:
        outcome.verification = rms_of(model_errors(*verification, result.parameters))
    if truth is not None:
        reference = grid if grid is not None else AccuracyGrid(truth)
        outcome.recovery = parameter_recovery(result.x, result.std,
                                              reference.projection(result.model, result.sigma))
        outcome.recovery_rms = recovery_rms(outcome.recovery["error"], result.model)
        outcome.model_error = reference.model_error(result.model, result.sigma)
    if grid is not None:
        outcome.true_accuracy = grid.evaluate(result.parameters)
    return outcome
