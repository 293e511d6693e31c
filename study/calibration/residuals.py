"""Pose residuals of the chain: ``model - measured`` and their RMS.

Also the weighted residual function with its analytic Jacobian (what
:func:`study.calibration.calibrate` minimises).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.kinematics import chain_inputs, forward_kinematics
from sim.parameters import DEG, CalibrationModel, Parameters
from sim.transforms import pose_error, rotation_log

#: mm of translation error that weigh as 1 deg of rotation in :attr:`Rms.worst_mm` (the
#: default weighting of IA and GA, :data:`study.selection.accuracy.ROTATION_WEIGHT`).
WORST_MM_PER_DEG = 1.0


@dataclass
class Rms:
    """RMS pose error: translation (mm) and rotation (deg) over poses.

    ``worst_mm`` is the largest pose error over the poses, ``sqrt(t^2 + (c r)^2)`` with
    ``t`` in mm, ``r`` in deg and ``c`` = :data:`WORST_MM_PER_DEG` mm per deg (translation
    only for position errors): the true counterpart of GA's predicted worst error. It is not
    part of :meth:`to_dict`.
    """

    translation_mm: float
    rotation_deg: float
    worst_mm: float = float("nan")

    def to_dict(self) -> dict[str, float]:
        """``{"translation_mm": ..., "rotation_deg": ...}``."""
        return {"translation_mm": float(self.translation_mm),
                "rotation_deg": float(self.rotation_deg)}


def rms_of(errors: np.ndarray, mm_per_length: float = 1.0) -> Rms:
    """RMS of pose errors ``(n, 6)`` or position errors ``(n, 3)``, each part's squared norm.

    Parameters
    ----------
    errors : ndarray, shape (n, 6) or (n, 3)
        Translation (the robot's length unit) and rotation vector (rad) per pose.
    mm_per_length : float
        Millimetres per length unit: 1 for the platform (mm), ``MM_PER_M`` for a serial
        robot (m).

    Returns
    -------
    Rms
        Translation in mm, rotation in deg (NaN for position errors or no poses).
    """
    if errors.shape[0] == 0:
        return Rms(float("nan"), float("nan"))
    t = float(np.sqrt(np.mean(np.sum(errors[:, :3] ** 2, axis=1)))) * mm_per_length
    r = (float(np.sqrt(np.mean(np.sum(errors[:, 3:] ** 2, axis=1))) / DEG)
         if errors.shape[1] == 6 else float("nan"))
    combined = (np.sum(errors[:, :3] ** 2, axis=1) * mm_per_length ** 2
                + np.sum(errors[:, 3:] ** 2, axis=1) * (WORST_MM_PER_DEG / DEG) ** 2)
    return Rms(t, r, float(np.sqrt(np.max(combined))))


def model_errors(q: np.ndarray, measured: np.ndarray, params: Parameters) -> np.ndarray:
    """``model - measured`` per pose, ``(n, 6)``: translation (mm), rotation vector (rad)."""
    return pose_error(forward_kinematics(q, params), measured)


def inverse_left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3) at rotation vectors ``(n, 3)`` -> ``(n, 3, 3)``."""
    theta = np.sqrt(phi[:, 0] ** 2 + phi[:, 1] ** 2 + phi[:, 2] ** 2)
    K = np.zeros((phi.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = phi[:, 2], -phi[:, 1], phi[:, 0]
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0,
                    1.0 / safe**2 - (1 + np.cos(safe)) / (2 * safe * np.sin(safe)))
    return np.eye(3) - 0.5 * K + coef[:, None, None] * (K @ K)



def residual_functions(q: np.ndarray, measured: np.ndarray, model: CalibrationModel,
                       start: Parameters, sigma: np.ndarray) -> tuple[Any, Any, np.ndarray]:
    """Weighted residual ``fun(x) -> (6n,)`` and its analytic Jacobian ``jac(x) -> (6n, p)``.

    ``x`` holds the model's parameters (mm, rad); the others stay at ``start``. Rows are
    pose-major: pose 0's six components, then pose 1's, ...; each divided by ``sigma``.

    Returns
    -------
    fun, jac : callable
    x0 : ndarray, shape (p,)
        The start in model coordinates.
    """
    idx = model.indices
    weights = 1.0 / sigma
    chain, q_chain = chain_inputs(q)           # checked once, not at every evaluation
    base = start.vector.copy()
    cache: dict[str, Any] = {}

    def evaluate(x: np.ndarray) -> None:
        key = x.tobytes()
        if cache.get("key") == key:
            return
        vec = base.copy()
        vec[idx] = x
        T, jac = chain.evaluate(q_chain, vec, jacobian=True)
        assert jac is not None
        dt = T[:, :3, 3] - measured[:, :3, 3]
        phi = rotation_log(T[:, :3, :3] @ np.swapaxes(measured[:, :3, :3], 1, 2))
        J = jac[:, :, idx]
        J_rot = inverse_left_jacobian(phi) @ J[:, 3:, :]
        cache["key"] = key
        cache["r"] = (np.concatenate([dt, phi], axis=1) * weights).ravel()
        cache["J"] = (np.concatenate([J[:, :3, :], J_rot], axis=1)
                      * weights[None, :, None]).reshape(-1, idx.size)

    def fun(x: np.ndarray) -> np.ndarray:
        evaluate(x)
        return cache["r"]

    def jac(x: np.ndarray) -> np.ndarray:
        evaluate(x)
        return cache["J"]

    return fun, jac, base[idx].copy()
