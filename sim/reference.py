"""A plain, pose-by-pose implementation of the chain, written from the DH/Hayati formulas.

It shares nothing with :mod:`sim.kinematics` but the parameter object and the documented
constants, so tests can hold the vectorised model against it, and the benchmarks use it
(with central differences) as the reference the fast Jacobian is compared with.
"""

from __future__ import annotations

import math

import numpy as np

from sim.kinematics import R_BASE_FRAME0, R_FRAME5_TOOL, R_TRACKER_BASE, THETA_CONST
from sim.parameters import Parameters
from sim.transforms import rotation_log


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (mm, rad)."""
    return _rz(theta) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rx(alpha)


def hayati(theta: float, a: float, alpha: float, beta: float) -> np.ndarray:
    """Hayati's modified DH transform ``Rz(theta) Tx(a) Rx(alpha) Ry(beta)`` (mm, rad)."""
    return _rz(theta) @ _trans(a, 0, 0) @ _rx(alpha) @ _ry(beta)


def forward_kinematics_one(q: np.ndarray, params: Parameters) -> np.ndarray:
    """Marker-body pose (4, 4) in the tracker frame for one encoder vector ``q`` (4,), rad."""
    p = params
    base = (_trans(p["base_x"], p["base_y"], p["base_z"]) @ R_TRACKER_BASE @ R_BASE_FRAME0
            @ _rx(p["base_rx"]) @ _ry(p["base_ry"]) @ _rz(p["base_rz"]))
    theta2 = q[1] + p["offset2"] + THETA_CONST["J2"]
    chain = (dh(q[0] + p["offset1"] + THETA_CONST["J1"], p["d1"], p["a1"], p["alpha1"])
             @ hayati(theta2, p["a2"], 0.0, 0.0)
             @ dh(-theta2 + p["theta3"], p["d3"], p["a3"], p["alpha3"])
             @ hayati(q[2] + p["offset4"] + THETA_CONST["J4"], p["a4"], p["alpha4"], p["beta4"])
             @ _rz(q[3] + p["offset5"] + THETA_CONST["J5"]))
    tool = (_trans(p["tool_x"], p["tool_y"], p["tool_z"]) @ _rz(p["tool_rz"])
            @ _ry(p["tool_ry"]) @ _rx(p["tool_rx"]) @ R_FRAME5_TOOL)
    return base @ chain @ tool


def jacobian_central_differences(q: np.ndarray, params: Parameters,
                                 step: float = 1e-6) -> np.ndarray:
    """Identification Jacobian of all chain parameters by central differences, pose by pose.

    This is how the paper formed its Jacobian; it is the slow reference.

    Parameters
    ----------
    q : ndarray, shape (n, 4)
        Encoder angles (rad).
    params : Parameters
        Where to differentiate.
    step : float
        Difference step in internal units (mm or rad).

    Returns
    -------
    ndarray, shape (n, 6, 27)
        Same row convention as :func:`sim.kinematics.pose_and_jacobian`.

    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    base = params.vector
    jac = np.zeros((q.shape[0], 6, base.size))
    for k in range(q.shape[0]):
        for i in range(base.size):
            up, down = base.copy(), base.copy()
            up[i] += step
            down[i] -= step
            t_up = forward_kinematics_one(q[k], Parameters(up))
            t_down = forward_kinematics_one(q[k], Parameters(down))
            jac[k, :3, i] = (t_up[:3, 3] - t_down[:3, 3]) / (2 * step)
            jac[k, 3:, i] = rotation_log(t_up[:3, :3] @ t_down[:3, :3].T) / (2 * step)
    return jac
