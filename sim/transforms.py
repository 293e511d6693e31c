"""Small rigid-body helpers, vectorised over a leading axis.

Rotation vectors are in rad, translations in mm. ``pose_error(pose, reference)`` is the 6-D
difference used throughout: ``[t - t_ref (mm, 3), log(R R_ref^T) (rad, 3)]``, both in the
frame the poses are expressed in (the tracker frame). The calibration's residual is
``pose_error(model, measured)``: model minus measured, the sign of the identification
Jacobian (derivatives of the model pose).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray, shape (..., 3)
        Axis times angle (rad), angle in [0, pi].

    """
    R = np.asarray(R, dtype=float)
    vee = np.empty((*R.shape[:-2], 3))
    vee[..., 0] = R[..., 2, 1] - R[..., 1, 2]
    vee[..., 1] = R[..., 0, 2] - R[..., 2, 0]
    vee[..., 2] = R[..., 1, 0] - R[..., 0, 1]
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = ((trace - 1.0) / 2.0).clip(-1.0, 1.0)
    sin = 0.5 * np.sqrt(vee[..., 0] ** 2 + vee[..., 1] ** 2 + vee[..., 2] ** 2)
    angle = np.arctan2(sin, cos)
    # angle / (2 sin angle), with its series near zero (the inner where keeps it finite)
    away = sin > 1e-8
    factor = np.where(away, angle / (2.0 * np.where(away, sin, 1.0)), 0.5 + angle**2 / 12.0)
    out = factor[..., None] * vee
    near_pi = cos < -0.99
    if np.any(near_pi):
        out[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
    return out


def rotation_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors ``w`` (..., 3) in rad -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    shape = w.shape[:-1]
    return Rotation.from_rotvec(w.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)


def pose_error(pose: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """6-D difference of poses from reference poses: ``pose - reference``.

    Parameters
    ----------
    pose, reference : ndarray, shape (n, 4, 4)
        Homogeneous transforms in the same frame (mm).

    Returns
    -------
    ndarray, shape (n, 6)
        ``[dx, dy, dz]`` (mm) and the rotation vector of ``R R_ref^T`` (rad).

    """
    dt = pose[:, :3, 3] - reference[:, :3, 3]
    dw = rotation_log(pose[:, :3, :3] @ np.swapaxes(reference[:, :3, :3], -1, -2))
    return np.concatenate([dt, dw], axis=1)


def quaternion_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices from unit quaternions, scalar first (NDI order q0, qx, qy, qz).

    Parameters
    ----------
    quat : ndarray, shape (n, 4)
        Unit quaternions ``(q0, qx, qy, qz)``.

    Returns
    -------
    ndarray, shape (n, 3, 3)

    """
    quat = np.asarray(quat, dtype=float)
    return Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_matrix()


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions, scalar first and non-negative, from rotation matrices (n, 3, 3)."""
    q = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()[:, [3, 0, 1, 2]]
    q[q[:, 0] < 0] *= -1.0
    return q


def axis_rotation(axis: int, angle: float) -> np.ndarray:
    """The 4 x 4 rotation by ``angle`` (rad) about the frame's ``axis`` (0 x, 1 y, 2 z)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(4)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation matrix nearest ``m`` (3, 3) in the Frobenius norm (SVD, det +1).

    Also the chordal mean of rotations when ``m`` is their sum.
    """
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Stack rotations (n, 3, 3) and translations (n, 3) into transforms (n, 4, 4)."""
    n = R.shape[0]
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    T[:, 3, 3] = 1.0
    return T
