"""Does the calibration model explain the data? A lack-of-fit test against the tracker's noise.

The tracker reports a fit error per pose: the RMS distance between the measured markers and
the rigidly fitted tool definition. Under the device's noise model (per-axis marker noise,
larger along the camera's depth axis, growing with distance: ``sim.tracker.TrackerModel``
up to one unknown scale ``s^2``) the linearised rigid fit gives, per pose ``i``:

- the expected squared fit residual ``f_i = tr((I - H_i) S_i)`` (``S_i`` the markers' noise
  covariance at unit scale, ``H_i`` the fit's hat matrix), so
  ``s^2 = sum(3 fit_i^2) / sum(f_i)`` estimates the scale with about ``3n`` degrees of
  freedom;
- the pose's noise covariance ``C_i = (A_i^T A_i)^-1 A_i^T S_i A_i (A_i^T A_i)^-1``.

If the model explains the data, the calibration residuals are this noise after the fit:
``T = sum r_i^T C_i^-1 r_i`` has expectation ``s^2 nu`` with
``nu = tr(G^-1 (I - P) G (I - P))`` (``P`` the calibration's weighted hat matrix, ``G``
the pose noise in its weighted units; ``nu = 6n - p`` when the weights are the noise's). The
statistic ``F = T / (nu s^2)`` is then about ``F(nu, 3n)``-distributed; the model is
declared inadequate when its p-value is below :data:`ALPHA` (1 %). Encoder noise, marker
definition errors and every unmodelled geometric error raise ``F``: "inadequate" means the
residuals are larger than the tracker's noise explains, and the reported standard
deviations and intervals, which assume independent errors, then describe the noise part only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats

from sim.tracker import TrackerModel
from sim.truth import TOOL_DEFINITION

if TYPE_CHECKING:
    from study.calibration.result import CalibrationResult

#: Significance level of the test.
ALPHA = 0.01


@dataclass(frozen=True)
class LackOfFit:
    """The test's outcome.

    Attributes
    ----------
    statistic : float
        ``F``: residual variance over the variance the tracker's noise explains (1 when the
        model is adequate, on average).
    p_value : float
        ``P(F(nu, 3n) >= statistic)``.
    adequate : bool
        ``p_value >= ALPHA``.
    dof_residual, dof_noise : float
        ``nu`` and ``3n``.
    noise_scale : float
        ``s``: the tracker's noise relative to its model at the reference distance.
    """

    statistic: float
    p_value: float
    adequate: bool
    dof_residual: float
    dof_noise: float
    noise_scale: float

    def to_dict(self) -> dict[str, float | bool]:
        """JSON-ready."""
        return {"statistic": self.statistic, "p_value": self.p_value,
                "adequate": self.adequate, "dof_residual": self.dof_residual,
                "dof_noise": self.dof_noise, "noise_scale": self.noise_scale,
                "alpha": ALPHA}


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def pose_noise(measured: np.ndarray, tracker: TrackerModel | None = None,
               definition: np.ndarray = TOOL_DEFINITION) -> tuple[np.ndarray, np.ndarray]:
    """Per-pose noise covariance of a tracked pose and expected squared fit residual.

    Parameters
    ----------
    measured : ndarray, shape (n, 4, 4)
        Tracker poses (mm).
    tracker : TrackerModel, optional
        The device's noise model (its shape; the scale is estimated from the data).
    definition : ndarray, shape (m, 3)
        The tool definition (mm, body frame).

    Returns
    -------
    covariance : ndarray, shape (n, 6, 6)
        Of ``[dx dy dz]`` (mm) and the rotation vector (rad), at unit scale.
    fit_square : ndarray, shape (n,)
        Expected sum of squared fit residuals over the markers (mm^2), at unit scale.
    """
    tracker = tracker or TrackerModel()
    R, t = measured[:, :3, :3], measured[:, :3, 3]
    arm = np.einsum("nij,mj->nmi", R, definition)                    # (n, m, 3)
    points = arm + t[:, None]
    m = definition.shape[0]
    A = np.concatenate([np.broadcast_to(np.eye(3), (*arm.shape[:2], 3, 3)), -_skew(arm)],
                       axis=3).reshape(-1, 3 * m, 6)
    scale = np.linalg.norm(points, axis=2) / tracker.reference_mm
    sigma = np.array([tracker.sigma_lateral_mm, tracker.sigma_lateral_mm,
                      tracker.sigma_depth_mm])
    variance = ((sigma[None, None] * scale[..., None]) ** 2).reshape(-1, 3 * m)   # (n, 3m)
    gram_inv = np.linalg.inv(np.einsum("nki,nkj->nij", A, A))
    meat = np.einsum("nki,nk,nkj->nij", A, variance, A)
    covariance = gram_inv @ meat @ gram_inv
    hat_diag = np.einsum("nki,nij,nkj->nk", A, gram_inv, A)
    fit_square = np.sum((1 - hat_diag) * variance, axis=1)
    return covariance, fit_square


def lack_of_fit(residuals: np.ndarray, weighted_jacobian: np.ndarray, row_sigma: np.ndarray,
                measured: np.ndarray, fit_error: np.ndarray,
                tracker: TrackerModel | None = None,
                definition: np.ndarray = TOOL_DEFINITION) -> LackOfFit:
    """Test whether the calibration residuals exceed what the tracker's noise explains.

    Parameters
    ----------
    residuals : ndarray, shape (n, 6)
        ``model - measured`` at the solution (mm, rad).
    weighted_jacobian : ndarray, shape (6 n, p)
        The calibration's Jacobian of the weighted residuals at the solution.
    row_sigma : ndarray, shape (6,)
        The row sigmas that weighted it (mm, rad).
    measured : ndarray, shape (n, 4, 4)
        The tracker poses calibrated on (mm).
    fit_error : ndarray, shape (n,)
        The tracker's fit error of each pose (mm).
    tracker, definition
        As in :func:`pose_noise`.

    Returns
    -------
    LackOfFit

    Raises
    ------
    ValueError
        Fit errors missing, negative or all zero (the test needs the tracker's report).
    """
    fit_error = np.asarray(fit_error, dtype=float)
    n = residuals.shape[0]
    if fit_error.shape != (n,) or not np.all(np.isfinite(fit_error)) or np.any(fit_error < 0):
        raise ValueError(f"lack-of-fit needs one finite fit error >= 0 (mm) per pose, got "
                         f"shape {fit_error.shape}")
    if not np.any(fit_error > 0):
        raise ValueError("every fit error is 0: the tracker's noise is unknown, so lack of "
                         "fit cannot be tested")
    covariance, fit_square = pose_noise(measured, tracker, definition)
    s2 = float(np.sum(3 * fit_error**2) / np.sum(fit_square))
    precision = np.linalg.inv(covariance)
    T = float(np.einsum("ni,nij,nj->", residuals, precision, residuals))
    Jw = np.asarray(weighted_jacobian, dtype=float)
    q, _ = np.linalg.qr(Jw)
    G = np.zeros((6 * n, 6 * n))
    for i in range(n):
        block = slice(6 * i, 6 * i + 6)
        G[block, block] = covariance[i] / np.outer(row_sigma, row_sigma)
    G_inv = np.zeros_like(G)
    for i in range(n):
        block = slice(6 * i, 6 * i + 6)
        G_inv[block, block] = precision[i] * np.outer(row_sigma, row_sigma)
    residual_maker = np.eye(6 * n) - q @ q.T
    nu = float(np.trace(G_inv @ residual_maker @ G @ residual_maker))
    dof_noise = 3.0 * n
    F = T / (nu * s2)
    p = float(stats.f.sf(F, nu, dof_noise))
    return LackOfFit(F, p, p >= ALPHA, nu, dof_noise, float(np.sqrt(s2)))


def calibration_lack_of_fit(result: CalibrationResult[Any], measured: np.ndarray,
                            fit_error: np.ndarray) -> LackOfFit:
    """:func:`lack_of_fit` of any robot's noise-weighted calibration of pose measurements.

    The test works in mm and rad; a serial robot's residuals, row sigmas and poses are in
    m, so their translations are converted (the weighted Jacobian is the same in either
    unit).

    Parameters
    ----------
    result : CalibrationResult
        The calibration (6 rows per pose).
    measured : ndarray, shape (n, 4, 4)
        The tracker poses it was calibrated on (the robot's length unit).
    fit_error : ndarray, shape (n,)
        The tracker's fit error of each pose (mm).
    """
    if result.residuals.shape[1] != 6:
        raise ValueError("lack of fit is tested on pose measurements (6 rows per pose); "
                         "these are positions")
    mm = result.mm_per_length
    to_mm = np.array([mm] * 3 + [1.0] * 3)
    measured_mm = np.array(measured, dtype=float)
    measured_mm[:, :3, 3] *= mm
    return lack_of_fit(result.residuals * to_mm, result.jacobian, result.sigma * to_mm,
                       measured_mm, fit_error)
