"""Statics of the wire-held mechanism: wire tensions and the loads the joints carry.

At a static pose the wires (pull only) balance gravity in the motion space of the closed
linkage; the servos correct the rest and the loop closure takes the constraint force. From
that balance, the moment of every load on a joint's distal side about its anchor (used by
:mod:`sim.clearance`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
from scipy.optimize import nnls

from sim.mjcf import ENCODER_JOINT_NAMES

if TYPE_CHECKING:
    from sim.placement import Mechanism

#: Relative singular value below which a loop-closure row is redundant.
LOOP_RANK_RTOL = 1e-6


def static_balance(mech: Mechanism, qpos: np.ndarray, min_tension: float, max_tension: float,
                   loads: bool,
                   ) -> tuple[np.ndarray, np.ndarray,
                              tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
    """Wire tensions, their feasibility and (with ``loads``) the joints' load moments.

    Parameters
    ----------
    mech : Mechanism
        The compiled robot.
    qpos : ndarray, shape (n, 6)
        Joint angles J1, J2, J3, J4, J5, J2b (rad).
    min_tension, max_tension : float
        Tension limits (N).
    loads : bool
        Also compute the load moments (see :func:`joint_loads`).

    Returns
    -------
    tensions : ndarray, shape (n, n_wires)
        Wire tensions (N, positive = pulling): ``min_tension + s``, ``s >= 0`` the least-norm
        balance (non-negative least squares with a vanishing ridge).
    feasible : ndarray of bool, shape (n,)
    loads : tuple of three ndarrays (n, 5, 3), or None
        Anchors (mm), unit axes and moments (N m) of J1-J5, tracker frame.
    """
    m, d = mech.model, mech.data
    n = qpos.shape[0]
    tensions = np.zeros((n, m.ntendon))
    feasible = np.zeros(n, dtype=bool)
    anchors, axes, moments = (np.zeros((n, 5, 3)) for _ in range(3))
    if loads:
        select = np.zeros((m.nv, 4))
        for k, name in enumerate(ENCODER_JOINT_NAMES):
            select[mech.dadr[name], k] = 1.0
        layout = _load_layout(mech)
        serial, subtree, weight, attach, wire_anchors, attach_in, tip_in, j3b_in = layout
    for i in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[mech.qorder] = qpos[i]
        mujoco.mj_forward(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, mech._jac1, None, mech.tip)
        mujoco.mj_jacSite(m, d, mech._jac2, None, mech.j3b)
        loop = mech._jac1 - mech._jac2
        _, sv, vt = np.linalg.svd(loop)
        # The parallelogram's out-of-plane closure row is redundant (singular value ~1e-16
        # at an exact placement, ~1e-8 where the soft loop settled): a relative 1e-6 keeps
        # its rank at 2 in both, so the motion space, and the tensions, do not jump.
        motion = vt[int(np.sum(sv > LOOP_RANK_RTOL * sv[0])):].T     # nv x (nv - rank)
        ten_j = _wire_jacobian(mech)
        # a pulling tension t shortens the wire: generalised force -ten_J^T t
        a = -(motion.T @ ten_j.T)
        b = motion.T @ d.qfrc_bias - a @ np.full(m.ntendon, min_tension)
        # More wires than the motion space has directions: many tensions balance the pose.
        # The least-norm one (of s >= 0) is unique and moves continuously with the pose, as
        # a tension controller's distribution does; a bare NNLS vertex would jump between
        # poses a micro-radian apart, and the clearance's side with it. Tikhonov rows of
        # weight 1e-6 |a| pick it without moving the balance measurably.
        ridge = 1e-6 * float(np.linalg.norm(a, 2))
        s, _ = nnls(np.vstack([a, ridge * np.eye(m.ntendon)]),
                    np.concatenate([b, np.zeros(m.ntendon)]))
        residual = float(np.linalg.norm(a @ s - b))
        t = min_tension + s
        tensions[i] = t
        scale = max(float(np.linalg.norm(motion.T @ d.qfrc_bias)), 1e-9)
        feasible[i] = residual <= 1e-6 * scale and float(t.max()) <= max_tension
        if not loads:
            continue
        system = np.hstack([select, loop.T])
        solution, *_ = np.linalg.lstsq(system, d.qfrc_bias + ten_j.T @ t,
                                       rcond=LOOP_RANK_RTOL)
        lam = solution[4:]                 # on bar2 at its tip; -lam on the coupler
        a_j = d.xanchor[serial]                                  # (5, 3) m
        span = d.site_xpos[wire_anchors] - d.site_xpos[attach]
        pulls = t[:, None] * span / np.linalg.norm(span, axis=1, keepdims=True)
        moment = np.einsum("jb,jbk->jk", subtree,
                           np.cross(d.xipos[None] - a_j[:, None], weight[None]))
        moment += np.einsum("jw,jwk->jk", attach_in,
                            np.cross(d.site_xpos[attach][None] - a_j[:, None],
                                     pulls[None]))
        moment += tip_in[:, None] * np.cross(d.site_xpos[mech.tip] - a_j, lam)
        moment -= j3b_in[:, None] * np.cross(d.site_xpos[mech.j3b] - a_j, lam)
        anchors[i], axes[i], moments[i] = a_j, d.xaxis[serial], moment
    if not loads:
        return tensions, feasible, None
    R = mech.world_in_tracker[:3, :3]
    return tensions, feasible, (mech.to_tracker(anchors), axes @ R.T, moments @ R.T)

def joint_loads(mech: Mechanism, qpos: np.ndarray,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Moments the serial joints J1-J5 carry in a static pose held by the wires.

    The loads on each joint's distal side are gravity of its bodies, the wire tensions of
    :meth:`Mechanism.wire_tensions` (they pull the platform) and, for J2 and J3, the
    loop-closure force the second bar exerts on the coupler (from the static balance
    ``S tau + J_loop^T lambda = gravity + wire forces``, least norm: the share of an
    out-of-plane load between the two bars is statically indeterminate and taken as zero).
    Their moment about the joint's anchor has a component along the axis (the servo's
    torque; zero for the passive J3) and a bending part the bearing carries.

    Parameters
    ----------
    mech : Mechanism
        The compiled robot.
    qpos : ndarray, shape (n, 6)
        Joint angles J1, J2, J3, J4, J5, J2b (rad).

    Returns
    -------
    anchors : ndarray, shape (n, 5, 3)
        Joint anchors, tracker frame (mm).
    axes : ndarray, shape (n, 5, 3)
        Unit joint axes, tracker frame.
    moments : ndarray, shape (n, 5, 3)
        Moment of the distal loads about each anchor (N m), tracker frame.
    """
    _, _, loads = static_balance(mech, qpos, 5.0, 400.0, True)
    assert loads is not None
    return loads


def _load_layout(mech: Mechanism) -> tuple[np.ndarray, ...]:
    """Joint ids of J1-J5, which bodies and load points lie distal of each, body weights."""
    m = mech.model
    serial = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
                       for j in ("J1", "J2", "J3", "J4", "J5")])
    def distal(root: int) -> np.ndarray:
        inside = np.zeros(m.nbody)
        for b in range(m.nbody):
            k = b
            while k > 0 and k != root:
                k = m.body_parentid[k]
            inside[b] = float(k == root and b > 0)
        return inside

    subtree = np.stack([distal(int(m.jnt_bodyid[j])) for j in serial])   # (5, nbody)
    weight = m.body_mass[:, None] * m.opt.gravity[None]                  # (nbody, 3) N
    attach = np.array([m.wrap_objid[m.tendon_adr[w] + 1] for w in range(m.ntendon)])
    wire_anchors = np.array([m.wrap_objid[m.tendon_adr[w]]
                                        for w in range(m.ntendon)])
    attach_in = subtree[:, m.site_bodyid[attach]]                        # (5, n_wires)
    tip_in = subtree[:, m.site_bodyid[mech.tip]]
    j3b_in = subtree[:, m.site_bodyid[mech.j3b]]
    return serial, subtree, weight, attach, wire_anchors, attach_in, tip_in, j3b_in


def _wire_jacobian(mech: Mechanism) -> np.ndarray:
    """d(wire length)/dq, shape ``(n_wires, nv)``, at the current ``data`` (positions)."""
    m, d = mech.model, mech.data
    rows = np.zeros((m.ntendon, m.nv))
    for w in range(m.ntendon):
        adr = m.tendon_adr[w]
        anchor, attach = m.wrap_objid[adr], m.wrap_objid[adr + 1]
        span = d.site_xpos[attach] - d.site_xpos[anchor]
        mujoco.mj_jacSite(m, d, mech._jac1, None, attach)
        rows[w] = span / np.linalg.norm(span) @ mech._jac1
    return rows
