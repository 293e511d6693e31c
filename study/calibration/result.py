"""What every robot's calibration returns: :class:`FitResult`, the fields both share.

The platform's :class:`study.calibration.fit.CalibrationResult` (mm, rad; its calibration
model, the identified chain parameters, RMS before and after) and a serial robot's
:class:`study.calibration.serial_fit.SerialCalibration` (m, rad; its base set, every frame
error) extend it with their own robot's view of the same fit.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from study.calibration.uncertainty import t_intervals


class StopReason(enum.Enum):
    """Why the solver stopped (scipy's ``status``)."""

    IMPROPER_INPUT = -1
    MAX_EVALUATIONS = 0
    GTOL = 1
    FTOL = 2
    XTOL = 3
    FTOL_AND_XTOL = 4

    @property
    def converged(self) -> bool:
        """Whether this reason means convergence."""
        return self.value > 0


@dataclass
class FitResult:
    """The fields of a calibration common to every robot (units: the robot's own).

    Attributes
    ----------
    x : ndarray, shape (p,)
        The identified parameters.
    std : ndarray, shape (p,)
        Their standard deviations, with the Student-t variance factor of the estimated noise
        (NaN if the covariance is singular, ``dof <= 2``, or inside ``accuracy_only()``).
    covariance : ndarray, shape (p, p)
        Group-wise sandwich covariance, without the t factor.
    dof : ndarray, shape (p,)
        Effective (Satterthwaite) degrees of freedom of each parameter's std.
    converged : bool
    reason : StopReason
        Why the solver stopped.
    message : str
        The solver's message.
    iterations : int
        Jacobian evaluations of the final solve.
    function_evaluations : int
        Residual evaluations (of every solve).
    sigma : ndarray, shape (rows,)
        Row sigmas of the final solve.
    noise : ndarray, shape (rows,)
        Noise std of each residual row estimated at the solution.
    objective : {"weighted", "unweighted"}
    condition_number : float
        Of the weighted Jacobian with unit-norm columns, at the start.
    residuals : ndarray, shape (n, rows)
        ``model - measured`` at the solution.
    """

    x: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    dof: np.ndarray
    converged: bool
    reason: StopReason
    message: str
    iterations: int
    function_evaluations: int
    sigma: np.ndarray
    noise: np.ndarray
    objective: str
    condition_number: float
    residuals: np.ndarray

    def interval(self, level: float = 0.95) -> np.ndarray:
        """Two-sided t-based confidence intervals, shape ``(p, 2)`` (the units of ``x``).

        ``x -+ t_{(1+level)/2, dof} * sqrt(diag(covariance))``; NaN where the std is
        (:func:`~study.calibration.uncertainty.t_intervals`).
        """
        return t_intervals(self.x, self.covariance, self.dof, self.std, level)
