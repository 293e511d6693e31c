"""Uncertainty of the identified parameters.

The same for both objectives. The residual components fall into four noise
groups (:data:`NOISE_GROUPS`: lateral and depth translation, lateral and depth rotation of
the camera frame); each group's noise level is estimated at the solution as
``s_g^2 = sum r_g^2 / (rows_g - sum h)`` with the leverages ``h`` of the group's rows (so the
degrees of freedom sum to ``6n - p``). The covariance is the group-wise sandwich
``A^-1 (sum_g s_g^2 J_g^T J_g) A^-1`` with ``A = J^T J`` of the weighted Jacobian: ``s^2 A^-1``
when the weights are right, and still right when they are not (the unweighted objective).
The noise levels are estimates, so an estimate divided by its scale is Student-t, not
normal: each parameter's effective degrees of freedom ``nu`` follow from Satterthwaite's
formula over the groups, the reported ``std`` includes the t variance factor
``nu / (nu - 2)`` (so ``E[z^2] = 1``), and :meth:`CalibrationResult.interval` gives t-based
intervals. Before this, six sigmas estimated from 15 poses (about 12 degrees of freedom each)
with ``s^2 (J^T W J)^-1`` made mean z^2 1.27 and 95 % intervals cover 92 %
(``python -m study bench zscores`` measures it).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np

#: Whether calibrations compute standard deviations (see :func:`accuracy_only`).
_UNCERTAINTY: ContextVar[bool] = ContextVar("uncertainty", default=True)


@contextmanager
def accuracy_only() -> Iterator[None]:
    """Calibrations inside score accuracy only: no standard deviations, no warning about them.

    For every robot's calibration (:func:`study.calibration.fit.calibrate`). Callers that
    use only the identified parameters (the k-sweep, the gym environments) need neither the
    covariance (a sixth of a small calibration's time) nor, for small subsets that leave too
    few degrees of freedom, a warning every episode. Inside, ``std``, ``covariance``,
    ``dof`` and ``noise`` of the result are NaN, and so are its residuals and its initial and
    final RMS.
    """
    token = _UNCERTAINTY.set(False)
    try:
        yield
    finally:
        _UNCERTAINTY.reset(token)


def uncertainty_wanted() -> bool:
    """False inside :func:`accuracy_only`."""
    return _UNCERTAINTY.get()

#: Which residual components share a noise level: an optical tracker's noise is the same
#: across its two lateral axes and larger along its depth axis (z of the camera frame), for
#: positions and for rotations alike, so x and y share a group and z is its own.
NOISE_GROUPS: tuple[int, ...] = (0, 0, 1, 2, 2, 3)
#: The same for position-only measurements (three rows per pose).
POSITION_NOISE_GROUPS: tuple[int, ...] = (0, 0, 1)


def component_noise(J: np.ndarray, r: np.ndarray,
                    groups_of_rows: tuple[int, ...] = NOISE_GROUPS,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Noise variance of each group of residual components, with leverage-based dof.

    Parameters
    ----------
    J : ndarray, shape (m n, p)
        Weighted Jacobian, pose-major rows (``m`` rows per pose).
    r : ndarray, shape (m n,)
        Weighted residuals at the solution.
    groups_of_rows : tuple of int, length m
        The noise group of each of a pose's rows (default :data:`NOISE_GROUPS`).

    Returns
    -------
    variance : ndarray, shape (n_groups,)
        ``sum r_g^2 / dof_g`` over the rows of each group of :data:`NOISE_GROUPS`
        (weighted units).
    dof : ndarray, shape (n_groups,)
        Rows of the group minus the sum of their leverages; sums to ``6n - p``.
    """
    m = len(groups_of_rows)
    q, _ = np.linalg.qr(J)
    leverage = np.sum(q**2, axis=1).reshape(-1, m)
    groups = np.asarray(groups_of_rows)
    dof = np.bincount(groups, leverage.shape[0] - leverage.sum(axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        variance = np.bincount(groups, np.sum(r.reshape(-1, m) ** 2, axis=0)) / dof
    return variance, dof


def sandwich_covariance(J: np.ndarray, r: np.ndarray,
                        groups_of_rows: tuple[int, ...] = NOISE_GROUPS,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Group-wise sandwich covariance ``(p, p)`` and Satterthwaite dof ``(p,)``.

    See the module docstring. Units are those of the columns of ``J``; ``groups_of_rows``
    as in :func:`component_noise`.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``J^T J`` is singular.
    """
    variance, dof_g = component_noise(J, r, groups_of_rows)
    groups = np.asarray(groups_of_rows)
    A_inv = np.linalg.inv(J.T @ J)
    rows = J.reshape(-1, len(groups_of_rows), J.shape[1])
    meat = np.zeros_like(A_inv)
    terms = np.zeros((variance.size, J.shape[1]))    # each group's share of each variance
    for g in range(variance.size):
        Jg = rows[:, groups == g, :].reshape(-1, J.shape[1])
        meat += variance[g] * Jg.T @ Jg
        terms[g] = variance[g] * np.sum((Jg @ A_inv) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = terms.sum(axis=0) ** 2 / np.sum(terms**2 / dof_g[:, None], axis=0)
    return A_inv @ meat @ A_inv, dof


def parameter_uncertainty(J: np.ndarray, r: np.ndarray,
                          groups_of_rows: tuple[int, ...] = NOISE_GROUPS,
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Covariance, t-corrected standard deviations and their degrees of freedom.

    The one uncertainty of every robot's calibration: :func:`sandwich_covariance` and each
    parameter's std with the Student-t variance factor ``nu / (nu - 2)`` (NaN where
    ``nu <= 2``).

    Parameters
    ----------
    J : ndarray, shape (m n, p)
        Weighted Jacobian at the solution, pose-major rows.
    r : ndarray, shape (m n,)
        Weighted residuals at the solution.
    groups_of_rows : tuple of int, length m
        The noise group of each of a pose's rows.

    Returns
    -------
    covariance : ndarray, shape (p, p)
        Without the t factor (units of the columns of ``J``); NaN if ``J^T J`` is singular.
    std : ndarray, shape (p,)
    dof : ndarray, shape (p,)
    """
    p = J.shape[1]
    try:
        cov, dof = sandwich_covariance(J, r, groups_of_rows)
    except np.linalg.LinAlgError:
        return np.full((p, p), np.nan), np.full(p, np.nan), np.full(p, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(dof > 2, dof / (dof - 2), np.nan)
    return cov, np.sqrt(np.clip(np.diag(cov), 0.0, None) * factor), dof


def t_intervals(x: np.ndarray, covariance: np.ndarray, dof: np.ndarray, std: np.ndarray,
                level: float = 0.95) -> np.ndarray:
    """Two-sided t-based confidence intervals ``(p, 2)`` of every robot's calibration.

    ``x -+ t_{(1+level)/2, dof} * sqrt(diag(covariance))``; NaN where ``std`` is NaN.
    """
    from scipy import stats

    if not 0 < level < 1:
        raise ValueError(f"confidence level must be in (0, 1), got {level}")
    scale = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid="ignore"):
        half = stats.t.ppf(0.5 + level / 2, dof) * scale
    half = np.where(np.isfinite(std), half, np.nan)
    return np.stack([x - half, x + half], axis=1)
