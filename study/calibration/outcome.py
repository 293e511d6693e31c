"""One calibration outcome: calibrate, verify, recover the truth, score the true accuracy.

Every place that calibrates a selection and reports how good it is (the protocol, the
Monte-Carlo trials and k-sweep of every robot, the gym environments, the ``calibrate``
report, the seed spread) calls :func:`calibration_outcome`, so every number of the harness
comes from the same steps in the same order. The robot's truth is scored by its accuracy
grid: the platform's :class:`~study.calibration.accuracy.AccuracyGrid` or a serial robot's
:class:`~study.calibration.accuracy.SerialAccuracy` (both: ``score``, ``projection``,
``model_error``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from sim.parameters import Parameters
from sim.transforms import pose_error
from sim.truth import TrueRobot
from study.calibration.accuracy import (
    AccuracyGrid,
    SerialAccuracy,
    parameter_recovery,
    recovery_rms,
)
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
        ``{"true", "error", "z"}``, each of shape ``(p,)`` (the model's units), when the truth
        is known:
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

    result: CalibrationResult[Any]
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


def prediction_errors(result: CalibrationResult[Any], q: np.ndarray, measured: np.ndarray,
                      ) -> np.ndarray:
    """``model - measured`` of a calibrated model on other poses, ``(m, rows)``.

    Parameters
    ----------
    result : CalibrationResult
        The calibration (the platform's or a serial robot's).
    q : ndarray, shape (m, J)
        Joint readings.
    measured : ndarray, shape (m, 4, 4)
        Measured tool poses (the robot's length unit).

    Returns
    -------
    ndarray
        Translation (the robot's length unit) and rotation vector (rad) per pose; a serial
        robot's position measurements keep the 3 translation rows.
    """
    if isinstance(result.parameters, Parameters):
        return model_errors(q, measured, result.parameters)
    model = result.model
    link = q
    if np.any(result.compliance):
        from sim.serial.compliance import gravity_torque, link_side

        link = link_side(q, result.compliance, gravity_torque(model.robot.chain).of(q))
    return pose_error(model.robot.forward(link, result.parameters), measured)[:, model.rows]


def calibration_outcome(q: np.ndarray, measured: np.ndarray,
                        model: Any = "paper18",
                        objective: str = DEFAULT_OBJECTIVE,
                        verification: tuple[np.ndarray, np.ndarray] | None = None,
                        truth: TrueRobot | np.ndarray | None = None,
                        grid: AccuracyGrid | SerialAccuracy | None = None,
                        tol: float | None = None) -> CalibrationOutcome:
    """Calibrate on ``(q, measured)`` and score the result.

    Parameters
    ----------
    q : ndarray, shape (n, J)
        Joint readings (the platform's encoder angles in rad).
    measured : ndarray, shape (n, 4, 4)
        Tracker poses (the robot's length unit: platform mm, serial m).
    model, objective
        As in :func:`study.calibration.fit.calibrate` (a serial robot's base set too).
    verification : (ndarray (m, J), ndarray (m, 4, 4)), optional
        Independent poses: readings and tracker poses.
    truth : TrueRobot or ndarray, optional
        The true robot, for parameter recovery against its projection onto the model (from
        ``grid``; the platform's grid is built here when not given). A serial robot's truth
        (its frame errors) needs its ``grid``.
    grid : AccuracyGrid or SerialAccuracy, optional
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
    ValueError
        A serial robot's truth without its grid.
    """
    result = (calibrate(q, measured, model, objective=objective) if tol is None else
              calibrate(q, measured, model, objective=objective, tol=tol))
    return score_calibration(result, verification, truth, grid)


def score_calibration(result: CalibrationResult[Any],
                      verification: tuple[np.ndarray, np.ndarray] | None = None,
                      truth: TrueRobot | np.ndarray | None = None,
                      grid: AccuracyGrid | SerialAccuracy | None = None) -> CalibrationOutcome:
    """Score a calibration already made: :func:`calibration_outcome` after its fit.

    The arguments are :func:`calibration_outcome`'s (``verification`` as readings and
    tracker poses, the truth and its grid); for a fit the caller made itself, e.g. after
    dropping outliers.
    """
    outcome = CalibrationOutcome(result)
    if verification is not None:
        outcome.verification = rms_of(prediction_errors(result, *verification),
                                      result.mm_per_length)
    if truth is not None:
        reference: AccuracyGrid | SerialAccuracy
        if grid is not None:
            reference = grid
        elif isinstance(truth, TrueRobot):
            reference = AccuracyGrid(truth)
        else:
            raise ValueError("a serial robot's truth is scored on its SerialAccuracy; pass "
                             "grid= as well")
        outcome.recovery = parameter_recovery(result.x, result.std,
                                              reference.projection(result.model, result.sigma))
        outcome.recovery_rms = recovery_rms(outcome.recovery["error"], result.model)
        outcome.model_error = reference.model_error(result.model, result.sigma)
    if grid is not None:
        outcome.true_accuracy = grid.score(result)
    return outcome
