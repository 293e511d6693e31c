"""What every robot's calibration returns: :class:`CalibrationResult`, one type.

The fields are in the robot's native units: the platform's in mm and rad (its calibration
model, the identified chain :class:`~sim.parameters.Parameters`), a serial robot's in m and
rad (its base set, every frame error as an array). The type parameter ``P`` is what
:attr:`CalibrationResult.parameters` holds.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
from scipy.optimize import OptimizeResult

from study.calibration.residuals import Rms
from study.calibration.uncertainty import t_intervals

#: What a robot's calibration identifies: chain parameters or frame errors.
P = TypeVar("P")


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
class CalibrationResult(Generic[P]):
    """What :func:`study.calibration.fit.calibrate` found, for every robot.

    Units are the robot's own (platform: mm and rad, ``residuals`` ``(n, 6)``; serial robot:
    m and rad, ``residuals`` ``(n, rows)`` with 6 rows for pose measurements, 3 for
    positions). ``std`` is the group-wise sandwich with the Student-t factor
    (``E[z^2] = 1``).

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
        ``model - measured`` at the solution (NaN inside ``accuracy_only()``).
    model : CalibrationModel or SerialModel
        What was identified: the platform's calibration model, or a serial robot's base set
        (with its compliances, if any).
    parameters : P
        The identified model: the platform's chain :class:`~sim.parameters.Parameters`
        (parameters outside the model at their start values), or a serial robot's every
        frame error ``(6 (J + 1),)`` (m, rad; those outside the base set at the start).
    compliance : ndarray, shape (J,)
        A serial robot's joint compliances at the solution (rad/(N m)), zero where its model
        has none; empty for the platform.
    residual_variance : float
        ``s^2`` of the weighted residuals.
    ill_conditioned : bool
        The condition number is above :data:`study.calibration.fit.ILL_CONDITIONED`.
    initial, final : Rms
        The nominal model (or the ``start`` given; a serial robot's registered start is not
        used here) and the identified model on the calibration poses (mm, deg; rotation NaN
        for position measurements; NaN inside ``accuracy_only()``).
    seconds : float
    scipy_result : OptimizeResult
        The last solve.
    mm_per_length : float
        Millimetres per unit of the robot's length: 1 (platform, mm), 1000 (serial, m).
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
    model: Any = field(kw_only=True)
    parameters: P = field(kw_only=True)
    compliance: np.ndarray = field(kw_only=True)
    residual_variance: float = field(kw_only=True)
    ill_conditioned: bool = field(kw_only=True)
    initial: Rms = field(kw_only=True)
    final: Rms = field(kw_only=True)
    seconds: float = field(kw_only=True)
    scipy_result: OptimizeResult = field(kw_only=True, repr=False)
    mm_per_length: float = field(kw_only=True)

    @property
    def jacobian(self) -> np.ndarray:
        """The Jacobian ``(n rows, p)`` of the weighted residuals at the solution."""
        return np.asarray(self.scipy_result.jac)

    def interval(self, level: float = 0.95) -> np.ndarray:
        """Two-sided t-based confidence intervals, shape ``(p, 2)`` (the units of ``x``).

        ``x -+ t_{(1+level)/2, dof} * sqrt(diag(covariance))``; NaN where the std is
        (:func:`~study.calibration.uncertainty.t_intervals`).
        """
        return t_intervals(self.x, self.covariance, self.dof, self.std, level)
