"""The fitting procedure of every robot's calibration, once: LM, the noise, LM again.

A robot's calibration (:func:`study.calibration.fit.calibrate`, for the platform or a serial
robot) supplies its residuals as a :data:`Problem`: given the row sigmas and a start, the
residuals divided by those sigmas, their Jacobian and the start vector. This module does the
rest, the same for both:

1. a Levenberg-Marquardt solve with the prior sigmas;
2. under the weighted objective with estimated weights, the noise of each group of rows
   (:data:`~study.calibration.uncertainty.NOISE_GROUPS`) estimated at that solution, and a
   second solve with those sigmas, from the first solution; noise-free data (an estimate at
   or below ``floor``) keep the prior;
3. the group-wise sandwich covariance, Satterthwaite degrees of freedom and the noise at the
   solution (:func:`uncertainty_of`), NaN inside
   :func:`~study.calibration.uncertainty.accuracy_only`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import OptimizeResult

from study.calibration.lm import lm_solve
from study.calibration.uncertainty import (
    component_noise,
    parameter_uncertainty,
    uncertainty_wanted,
)

log = logging.getLogger(__name__)

#: ``problem(sigma, x)`` -> ``(fun, jac, x0)``: the residuals divided by the row sigmas
#: ``(rows,)``, their Jacobian, and the start (``x``, or the robot's own start for None).
Problem = Callable[[np.ndarray, np.ndarray | None],
                   tuple[Callable[[np.ndarray], np.ndarray],
                         Callable[[np.ndarray], np.ndarray], np.ndarray]]


@dataclass(frozen=True)
class TwoStageFit:
    """What :func:`fit_two_stage` found.

    Attributes
    ----------
    result : OptimizeResult
        The last solve (:func:`~study.calibration.lm.lm_solve`'s fields).
    sigma : ndarray, shape (rows,)
        Row sigmas of the last solve (the robot's units).
    nfev : int
        Residual evaluations of every solve.
    """

    result: OptimizeResult
    sigma: np.ndarray
    nfev: int


def fit_two_stage(problem: Problem, sigma: np.ndarray, x_scale: np.ndarray | float,
                  groups: tuple[int, ...], reestimate: bool, floor: np.ndarray, tol: float,
                  max_nfev: int) -> TwoStageFit:
    """Solve, and under ``reestimate`` solve again with the noise estimated at the solution.

    Parameters
    ----------
    problem : Problem
        The robot's residuals (see :data:`Problem`).
    sigma : ndarray, shape (rows,)
        Prior row sigmas.
    x_scale : ndarray of shape (n,) or float
        Typical size of each parameter (the solver's scaling).
    groups : tuple of int, length rows
        Noise group of each row.
    reestimate : bool
        Estimate the noise and solve again (the weighted objective with estimated weights).
    floor : ndarray, shape (rows,)
        Estimates at or below this are "noise-free data": the prior sigmas are kept.
    tol, max_nfev
        The solver's tolerance and evaluation cap, per solve.
    """
    fun, jac, x0 = problem(sigma, None)
    result = lm_solve(fun, jac, x0, x_scale, tol, max_nfev)
    nfev = int(result.nfev)
    if reestimate:
        with np.errstate(invalid="ignore", divide="ignore"):
            variance, _ = component_noise(result.jac, result.fun, groups)
            estimated = sigma * np.sqrt(variance[list(groups)])
        if np.all(np.isfinite(estimated)) and np.all(estimated > floor):
            sigma = estimated
            fun, jac, x0 = problem(sigma, result.x)
            result = lm_solve(fun, jac, x0, x_scale, tol, max_nfev)
            nfev += int(result.nfev)
    return TwoStageFit(result, np.asarray(sigma, dtype=float), nfev)


def uncertainty_of(fit: TwoStageFit, groups: tuple[int, ...],
                   names: Sequence[str] | None = None,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Covariance ``(p, p)``, std ``(p,)``, degrees of freedom ``(p,)`` and noise ``(rows,)``.

    The group-wise sandwich at the last solve (the robot's units); every entry NaN inside
    :func:`~study.calibration.uncertainty.accuracy_only`. With ``names``, parameters left
    without a finite std (effective degrees of freedom <= 2) are named in a warning.
    """
    J, fun = fit.result.jac, fit.result.fun
    p, rows = J.shape[1], len(groups)
    if not uncertainty_wanted():
        return (np.full((p, p), np.nan), np.full(p, np.nan), np.full(p, np.nan),
                np.full(rows, np.nan))
    cov, std, dof = parameter_uncertainty(J, fun, groups)
    if names is not None and np.all(np.isfinite(cov)) and not np.all(np.isfinite(std)):
        log.warning("too few poses for a finite standard deviation of %s (effective "
                    "degrees of freedom <= 2); add poses",
                    [names[int(i)] for i in np.flatnonzero(~np.isfinite(std))])
    with np.errstate(invalid="ignore", divide="ignore"):
        noise = fit.sigma * np.sqrt(component_noise(J, fun, groups)[0][list(groups)])
    return cov, std, dof, noise
