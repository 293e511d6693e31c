"""Calibration of a serial robot's base error parameters from measured tool poses or points.

Levenberg-Marquardt (scipy) on the base parameters of a
:class:`~study.identification.serial_model.SerialModel` (the dropped error parameters stay
at the start's values, zero by default), with the analytic Jacobian of the compiled chain
and the SO(3) factor of the rotation residual. Residual rows per pose: ``dx, dy, dz`` (m)
and, for pose measurements, the rotation vector of ``R R_measured^T`` (rad), each divided
by its noise ``sigma`` (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from sim.errors import RankDeficientError
from sim.transforms import rotation_log
from study.calibration.residuals import _inverse_left_jacobian
from study.identification.identifiability import SVD_RANK_RTOL
from study.identification.serial_model import SerialModel


@dataclass(frozen=True)
class SerialCalibration:
    """What :func:`calibrate_serial` found.

    Attributes
    ----------
    errors : ndarray, shape (6 (J + 1),)
        Every error parameter (base ones identified, the others as started).
    x : ndarray, shape (rank,)
        The base parameters (m, rad).
    std : ndarray, shape (rank,)
        Their standard deviations from the residual variance (m, rad).
    residual_rms : float
        RMS of the weighted residual (1 when ``sigma`` matches the noise).
    converged : bool
    nfev : int
    """

    errors: np.ndarray
    x: np.ndarray
    std: np.ndarray
    residual_rms: float
    converged: bool
    nfev: int


def _residuals(model: SerialModel, q: np.ndarray, measured: np.ndarray, errors: np.ndarray,
               weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    poses, jac = model.robot.pose_and_jacobian(q, errors)
    J = jac[:, :, model.kept]
    dt = poses[:, :3, 3] - measured[:, :3, 3]
    if model.measure == "position":
        return (dt * weights).ravel(), (J[:, :3] * weights[None, :, None]).reshape(
            -1, model.rank)
    phi = rotation_log(poses[:, :3, :3] @ np.swapaxes(measured[:, :3, :3], 1, 2))
    rows = np.concatenate([J[:, :3], _inverse_left_jacobian(phi) @ J[:, 3:]], axis=1)
    return ((np.concatenate([dt, phi], axis=1) * weights).ravel(),
            (rows * weights[None, :, None]).reshape(-1, model.rank))


def calibrate_serial(model: SerialModel, q: np.ndarray, measured: np.ndarray,
                     sigma: tuple[float, float] = (1e-4, 1e-4),
                     start: np.ndarray | None = None, max_nfev: int = 200,
                     ) -> SerialCalibration:
    """Identify the base parameters from joint readings and measured tool poses.

    Parameters
    ----------
    model : SerialModel
        The robot and its base parameter set (pose or position measurements).
    q : ndarray, shape (n, J)
        Joint readings (rad, m).
    measured : ndarray, shape (n, 4, 4)
        Measured tool poses in the base frame (m); with position measurements only the
        translations are used.
    sigma : (float, float)
        Noise of the translation (m) and rotation (rad) rows.
    start : ndarray, shape (6 (J + 1),), optional
        Start of every error parameter (default zero).
    max_nfev : int
        Function-evaluation cap.

    Raises
    ------
    RankDeficientError
        The poses do not identify every base parameter (the message says how many).
    """
    q = model.robot.check_joints(q)
    measured = np.asarray(measured, dtype=float)
    if measured.shape != (q.shape[0], 4, 4):
        raise ValueError(f"measured poses must have shape ({q.shape[0]}, 4, 4), got "
                         f"{measured.shape}")
    if not np.all(np.isfinite(measured)):
        raise ValueError("measured poses contain NaN or inf")
    rows = 6 if model.measure == "pose" else 3
    weights = 1.0 / np.array([sigma[0]] * 3 + [sigma[1]] * 3)[:rows]
    base = np.zeros(model.robot.n_errors) if start is None else np.array(start, dtype=float)
    _, jac0 = _residuals(model, q, measured, base, weights)
    norms = np.linalg.norm(jac0, axis=0)
    sv = np.linalg.svd(jac0 / np.where(norms > 0, norms, 1.0), compute_uv=False)
    rank = int(np.sum(sv > SVD_RANK_RTOL * sv[0]))
    if rank < model.rank:
        raise RankDeficientError(f"rank-deficient design: these {q.shape[0]} poses identify "
                                 f"only {rank} of the {model.rank} base parameters; add poses "
                                 "that move every joint")
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            errors = base.copy()
            errors[model.kept] = x
            cache[key] = _residuals(model, q, measured, errors, weights)
        return cache[key]

    # typical errors: a millimetre, a milliradian
    result = least_squares(lambda x: evaluate(x)[0], base[model.kept],
                           jac=lambda x: evaluate(x)[1], method="lm", x_scale=1e-3,
                           ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=max_nfev)
    errors = base.copy()
    errors[model.kept] = result.x
    dof = result.fun.size - model.rank
    s2 = float(result.fun @ result.fun / dof) if dof > 0 else float("nan")
    with np.errstate(invalid="ignore"):
        cov = np.linalg.pinv(result.jac.T @ result.jac) * s2
    return SerialCalibration(errors, result.x.copy(), np.sqrt(np.clip(np.diag(cov), 0, None)),
                             float(np.sqrt(np.mean(result.fun**2))), bool(result.status > 0),
                             int(result.nfev))
