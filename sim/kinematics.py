"""Analytic forward kinematics of the calibration chain and its parameter Jacobian.

Everything is vectorised over poses. Conventions, stated once:

- joint angles ``q`` have shape ``(n, 4)``: encoder readings of J1, J2, J4, J5 in **rad**;
- poses are homogeneous transforms ``(n, 4, 4)`` of the marker body in the **tracker frame**,
  translations in **mm**;
- a Jacobian has shape ``(n, 6, 27)`` over the chain parameters (mm, rad); its rows are
  ``[dx, dy, dz]`` (mm, tracker frame) then ``[wx, wy, wz]`` (rad, the small rotation vector
  ``w`` with ``dR = [w]x R``, tracker frame).

The chain is a list of elementary transforms (rotations and translations about the axes of
the current frame, plus fixed constants). Each one's value is a constant plus a linear
combination of parameters and joint angles; the passive J3 of the ideal parallelogram is
``-(q2 + offset2) + theta3``. A derivative with respect to a parameter is then the sum of
the screw motions of the elementary transforms it enters.
"""

from __future__ import annotations

import functools

import numpy as np

from sim.chain import FIXED, ROT, TRANS, CompiledChain, Op, compiled, cross_rows
from sim.parameters import CHAIN_INDEX, DEG, N_CHAIN, Parameters
from sim.transforms import axis_rotation

#: Joint order of the encoder vector.
ENCODER_JOINTS: tuple[str, ...] = ("J1", "J2", "J4", "J5")

#: Joint ranges (rad), shape (4, 2), rows in ``ENCODER_JOINTS`` order.
JOINT_RANGES = np.array([[-45.0, 45.0], [-45.0, 45.0], [-60.0, 60.0], [-30.0, 30.0]]) * DEG


#: Orientation of the robot base frame W (z up, y = pitch axis) in the tracker frame at
#: nominal: the camera looks along +y_W from 1.5 m, its z axis points back at the camera.
R_TRACKER_BASE = axis_rotation(0, -90.0 * DEG)
#: Frame 0 of the DH chain (z0 = J1 axis = y_W) relative to W.
R_BASE_FRAME0 = axis_rotation(0, -90.0 * DEG)
#: Marker-body frame relative to the J5 frame at nominal, so that the platform
#: orientation in W is a pure pitch (rotation about y_W).
R_FRAME5_TOOL = axis_rotation(0, 90.0 * DEG)
#: Constant DH/Hayati joint angles added to the encoder joints (rad).
THETA_CONST = {"J1": -90.0 * DEG, "J2": 0.0, "J4": 90.0 * DEG, "J5": 0.0}

#: The fixed op between the base translation and the base rotations.
_BASE_FIXED = R_TRACKER_BASE @ R_BASE_FRAME0
_EYE4 = np.eye(4)

_ROT, _TRANS, _FIXED = ROT, TRANS, FIXED
_Op = Op


def _p(name: str, coef: float = 1.0) -> tuple[int, float]:
    return (CHAIN_INDEX[name], coef)


def tilt_matrix(axis_tilt: tuple[float, float]) -> np.ndarray:
    """``Rx(tx) Ry(ty)`` (4 x 4): the frame a tilted joint axis turns in (rad)."""
    return axis_rotation(0, axis_tilt[0]) @ axis_rotation(1, axis_tilt[1])


def tilted_fixed_matrices(j1_tilts: np.ndarray, j4_tilts: np.ndarray) -> np.ndarray:
    """The fixed ops' matrices of ``build_chain(j1_tilt, j4_tilt)``, for many tilt pairs.

    The tilted chains share one structure and differ only in these, so many true robots
    can be evaluated as one batch (:meth:`sim.chain.CompiledChain.end_frames_many`).

    Parameters
    ----------
    j1_tilts, j4_tilts : ndarray, shape (B, 2)
        Tilts about local x and y (rad).

    Returns
    -------
    ndarray, shape (B, 6, 4, 4)
        In op order: base, J1 tilt and its transpose, J4 tilt and its transpose, tool.
    """
    out = np.tile(np.stack([_BASE_FIXED, _EYE4, _EYE4, _EYE4, _EYE4, R_FRAME5_TOOL]),
                  (len(j1_tilts), 1, 1, 1))
    for slot, tilts in ((1, np.asarray(j1_tilts, float)), (3, np.asarray(j4_tilts, float))):
        c, s = np.cos(tilts[:, 0]), np.sin(tilts[:, 0])
        cy, sy = np.cos(tilts[:, 1]), np.sin(tilts[:, 1])
        # Rx(tx) Ry(ty), entry by entry
        tilt = np.stack([np.stack([cy, 0 * c, sy], -1), np.stack([s * sy, c, -s * cy], -1),
                         np.stack([-c * sy, s, c * cy], -1)], 1)
        out[:, slot, :3, :3] = tilt
        out[:, slot + 1, :3, :3] = tilt.transpose(0, 2, 1)
    return out


def _revolute(axis_tilt: tuple[float, float] | None, const: float,
              params: tuple[tuple[int, float], ...],
              joints: tuple[tuple[int, float], ...]) -> list[_Op]:
    """Ops of a revolute joint about local z, or about a tilted axis.

    A tilted joint rotates about ``a = Rx(tx) Ry(ty) z`` and keeps the link geometry at zero
    joint angle: ``Rot(a, q) Rz(const) = R_t Rz(q) R_t^T Rz(const)``.
    """
    if axis_tilt is None:
        return [_Op(_ROT, 2, const, params, joints)]
    tilt = tilt_matrix(axis_tilt)
    return [_Op(_FIXED, 0, matrix=tilt), _Op(_ROT, 2, 0.0, params, joints),
            _Op(_FIXED, 0, matrix=tilt.T), _Op(_ROT, 2, const)]


@functools.lru_cache(maxsize=1024)
def build_chain(j1_tilt: tuple[float, float] | None = None,
                j4_tilt: tuple[float, float] | None = None) -> tuple[_Op, ...]:
    """Elementary ops of the chain; with axis tilts of J1 and J4 for a true robot (rad).

    Joint index 4 (beyond the four encoders) is an extra angle of the passive J3: zero for
    the ideal parallelogram, the loop-closure correction for a real one.
    """
    x, y, z = 0, 1, 2
    r, t = _ROT, _TRANS
    ops = [
        # tracker -> robot base -> frame 0 (base_r* are small rotations about frame-0 axes)
        _Op(t, x, params=(_p("base_x"),)), _Op(t, y, params=(_p("base_y"),)),
        _Op(t, z, params=(_p("base_z"),)),
        _Op(_FIXED, 0, matrix=_BASE_FIXED),
        _Op(r, x, params=(_p("base_rx"),)), _Op(r, y, params=(_p("base_ry"),)),
        _Op(r, z, params=(_p("base_rz"),)),
        # J1 + DH link 1: Rz(theta1) Tz(d1) Tx(a1) Rx(alpha1)
        *_revolute(j1_tilt, THETA_CONST["J1"], (_p("offset1"),), ((0, 1.0),)),
        _Op(t, z, params=(_p("d1"),)), _Op(t, x, params=(_p("a1"),)),
        _Op(r, x, params=(_p("alpha1"),)),
        # J2 + Hayati bar (ideal planar parallelogram: alpha2 = beta2 = 0): Rz(theta2) Tx(a2)
        _Op(r, z, THETA_CONST["J2"], (_p("offset2"),), ((1, 1.0),)),
        _Op(t, x, params=(_p("a2"),)),
        # passive J3 = -theta2 + theta3 (+ loop correction), then DH coupler
        _Op(r, z, -THETA_CONST["J2"], (_p("offset2", -1.0), _p("theta3")),
            ((1, -1.0), (4, 1.0))),
        _Op(t, z, params=(_p("d3"),)), _Op(t, x, params=(_p("a3"),)),
        _Op(r, x, params=(_p("alpha3"),)),
        # J4 + Hayati link 4: Rz(theta4) Tx(a4) Rx(alpha4) Ry(beta4)
        *_revolute(j4_tilt, THETA_CONST["J4"], (_p("offset4"),), ((2, 1.0),)),
        _Op(t, x, params=(_p("a4"),)), _Op(r, x, params=(_p("alpha4"),)),
        _Op(r, y, params=(_p("beta4"),)),
        # J5
        _Op(r, z, THETA_CONST["J5"], (_p("offset5"),), ((3, 1.0),)),
        # J5 frame -> marker body
        _Op(t, x, params=(_p("tool_x"),)), _Op(t, y, params=(_p("tool_y"),)),
        _Op(t, z, params=(_p("tool_z"),)),
        _Op(r, z, params=(_p("tool_rz"),)), _Op(r, y, params=(_p("tool_ry"),)),
        _Op(r, x, params=(_p("tool_rx"),)),
        _Op(_FIXED, 0, matrix=R_FRAME5_TOOL),
    ]
    return tuple(ops)


CHAIN_OPS = build_chain()
#: Index of the first op after the base transform (frame 0 starts here).
FIRST_JOINT_OP = 7


def _as_params(params: Parameters | np.ndarray | None) -> np.ndarray:
    if params is None:
        return Parameters.nominal().vector
    if isinstance(params, Parameters):
        return params.vector
    vec = np.asarray(params, dtype=float)
    if vec.shape != (N_CHAIN,):
        raise ValueError(f"parameter vector must have shape ({N_CHAIN},), got {vec.shape}")
    return vec


def check_joint_angles(q: np.ndarray) -> np.ndarray:
    """Return ``q`` as a float array of shape ``(n, 4)``; raise a clear error otherwise."""
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 1 and arr.size == 4:
        arr = arr.reshape(1, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"joint angles must have shape (n, 4) (J1, J2, J4, J5 in rad), "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        rows = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        raise ValueError(f"joint angles contain NaN or inf in row(s) {rows[:10].tolist()}")
    return arr


def _op_values(op: _Op, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    value = np.full(q.shape[0], op.const)
    for i, c in op.params:
        value += c * p[i]
    for j, c in op.joints:
        value += c * q[:, j]
    return value


def _op_matrices(op: _Op, value: np.ndarray) -> np.ndarray:
    n = value.shape[0]
    m = np.zeros((n, 4, 4))
    m[:, 0, 0] = m[:, 1, 1] = m[:, 2, 2] = m[:, 3, 3] = 1.0
    if op.kind == _TRANS:
        m[:, op.axis, 3] = value
    else:
        i, j = [(1, 2), (2, 0), (0, 1)][op.axis]
        c, s = np.cos(value), np.sin(value)
        m[:, i, i] = c
        m[:, i, j] = -s
        m[:, j, i] = s
        m[:, j, j] = c
    return m


def chain_frames(q: np.ndarray, p: np.ndarray, first_op: int = 0,
            ops: tuple[_Op, ...] = CHAIN_OPS) -> list[np.ndarray]:
    """Cumulative frames before each op and after the last, each ``(n, 4, 4)``.

    ``q`` is ``(n, 4)`` (encoders) or ``(n, 5)`` (plus the extra J3 angle).
    """
    n = q.shape[0]
    if q.shape[1] == 4:
        q = np.concatenate([q, np.zeros((n, 1))], axis=1)
    frame = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    frames = []
    for op in ops[first_op:]:
        frames.append(frame)
        if op.kind == _FIXED or not op.joints:
            frame = frame @ _single_matrix(op, p)      # one 4x4, broadcast over poses
        else:
            frame = frame @ _op_matrices(op, _op_values(op, q, p))
    frames.append(frame)
    return frames


def _single_matrix(op: _Op, p: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of an op that does not depend on the joints."""
    if op.kind == _FIXED:
        assert op.matrix is not None
        return op.matrix
    value = op.const + sum(c * p[i] for i, c in op.params)
    return _op_matrices(op, np.array([value]))[0]


def final_frame(q: np.ndarray, p: np.ndarray, ops: tuple[_Op, ...] = CHAIN_OPS,
                first_op: int = 0) -> np.ndarray:
    """The chain's end frame ``(n, 4, 4)``; runs of joint-free ops are multiplied once.

    ``q`` is ``(n, 4)`` or ``(n, 5)`` as in :func:`chain_frames`; the result equals
    ``chain_frames(...)[-1]`` up to rounding (:mod:`sim.chain`: far fewer batched products).
    """
    return compiled(ops, N_CHAIN, first_op).evaluate(_with_j3(q), p)[0]


def _with_j3(q: np.ndarray) -> np.ndarray:
    """Encoder angles ``(n, 4)`` padded with a zero J3 correction; ``(n, 5)`` unchanged."""
    if q.shape[1] == 5:
        return q
    return np.concatenate([q, np.zeros((q.shape[0], 1))], axis=1)


def forward_kinematics(q: np.ndarray, params: Parameters | np.ndarray | None = None,
                       frame: str = "tracker") -> np.ndarray:
    """Marker-body poses for encoder angles.

    Parameters
    ----------
    q : array_like, shape (n, 4)
        Encoder angles of J1, J2, J4, J5 (rad).
    params : Parameters or ndarray of shape (27,), optional
        Chain parameters (mm, rad); nominal when omitted.
    frame : {"tracker", "base"}
        Express the pose in the tracker frame or in the robot base frame W
        (z up, y = pitch axis; W = frame 0 rotated back by the nominal ``R_BASE_FRAME0``).

    Returns
    -------
    ndarray, shape (n, 4, 4)
        Homogeneous transforms, translation in mm.

    """
    q = check_joint_angles(q)
    p = _as_params(params)
    if frame == "tracker":
        return final_frame(q, p)
    if frame == "base":
        return R_BASE_FRAME0 @ final_frame(q, p, first_op=FIRST_JOINT_OP)
    raise ValueError(f"unknown frame {frame!r}; use 'tracker' or 'base'")


def pose_and_jacobian(q: np.ndarray, params: Parameters | np.ndarray | None = None,
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Poses and their analytic Jacobian with respect to all chain parameters.

    Parameters
    ----------
    q : array_like, shape (n, 4)
        Encoder angles (rad).
    params : Parameters or ndarray of shape (27,), optional
        Chain parameters (mm, rad); nominal when omitted.

    Returns
    -------
    poses : ndarray, shape (n, 4, 4)
        Marker-body poses in the tracker frame (mm).
    jacobian : ndarray, shape (n, 6, 27)
        Rows ``[dx, dy, dz]`` (mm per unit) and ``[wx, wy, wz]`` (rad per unit); columns in
        chain order (per mm for lengths, per rad for angles).

    """
    q = check_joint_angles(q)
    p = _as_params(params)
    poses, jac = compiled(CHAIN_OPS, N_CHAIN).evaluate(_with_j3(q), p, jacobian=True)
    assert jac is not None
    return poses, jac


def chain_inputs(q: np.ndarray) -> tuple[CompiledChain, np.ndarray]:
    """The compiled chain and its joint values for encoder angles ``q`` ``(n, 4)`` (rad).

    ``chain.evaluate(values, p, jacobian=True)`` is :func:`pose_and_jacobian` ``(q, p)``
    without its per-call checks: for solvers that evaluate the same poses many times.
    """
    return compiled(CHAIN_OPS, N_CHAIN), _with_j3(check_joint_angles(q))


def joint_jacobian(q: np.ndarray, params: Parameters | np.ndarray | None = None) -> np.ndarray:
    """Jacobian of the marker-body pose with respect to the encoder angles.

    Returns
    -------
    ndarray, shape (n, 6, 4)
        Same row convention as :func:`pose_and_jacobian`; columns J1, J2, J4, J5 (per rad).

    """
    q = check_joint_angles(q)
    p = _as_params(params)
    frames = chain_frames(q, p)
    end = frames[-1][:, :3, 3]
    jac = np.zeros((q.shape[0], 6, 4))
    for op, before in zip(CHAIN_OPS, frames[:-1], strict=False):
        if op.kind != _ROT or not op.joints:
            continue
        axis = before[:, :3, op.axis]
        lin = cross_rows(axis, end - before[:, :3, 3])
        for j, c in op.joints:
            if j >= 4:
                continue
            jac[:, :3, j] += c * lin
            jac[:, 3:, j] += c * axis
    return jac


def sample_joint_angles(n: int, rng: np.random.Generator,
                        ranges: np.ndarray = JOINT_RANGES) -> np.ndarray:
    """Uniform random encoder angles inside the joint ranges.

    Parameters
    ----------
    n : int
        Number of poses.
    rng : numpy.random.Generator
        The only source of randomness.
    ranges : ndarray, shape (4, 2)
        Lower and upper limit of each encoder joint (rad).

    Returns
    -------
    ndarray, shape (n, 4)
        Angles in rad.

    """
    if n < 0:
        raise ValueError(f"number of poses must be >= 0, got {n}")
    return ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * rng.random((n, 4))
