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

from sim.chain import cross_rows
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
    n, nv, wires = qpos.shape[0], m.nv, m.ntendon
    serial, subtree, weight, attach, wire_anchors, attach_in, tip_in, j3b_in = \
        _load_layout(mech)
    # MuJoCo state per pose (the only per-pose loop); the algebra below is batched
    loop = np.zeros((n, 3, nv))
    ten_j = np.zeros((n, wires, nv))
    bias = np.zeros((n, nv))
    sites = np.zeros((n, m.nsite, 3))
    xipos = np.zeros((n, m.nbody, 3))
    a_j, axis = np.zeros((n, 5, 3)), np.zeros((n, 5, 3))
    d.qvel[:] = 0.0                  # static: the bias force is gravity alone
    for i in range(n):
        d.qpos[mech.qorder] = qpos[i]
        # only what the statics read: positions, com frames, tendons, gravity (RNE)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        mujoco.mj_rne(m, d, 0, bias[i])
        mujoco.mj_jacSite(m, d, mech._jac1, None, mech.tip)
        mujoco.mj_jacSite(m, d, mech._jac2, None, mech.j3b)
        loop[i] = mech._jac1 - mech._jac2
        # d(wire length)/dq: MuJoCo's tendon Jacobian (equal to the straight-wire
        # geometry's to 1e-16), stored sparse
        mujoco.mju_sparse2dense(ten_j[i], d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr,
                                m.ten_J_colind)
        sites[i] = d.site_xpos
        xipos[i] = d.xipos
        a_j[i], axis[i] = d.xanchor[serial], d.xaxis[serial]
    _, sv, vt = np.linalg.svd(loop)
    # The parallelogram's out-of-plane closure row is redundant (singular value ~1e-16 at
    # an exact placement, ~1e-8 where the soft loop settled): a relative 1e-6 keeps its rank
    # at 2 in both, so the motion space, and the tensions, do not jump.
    rank = np.sum(sv > LOOP_RANK_RTOL * sv[:, :1], axis=1)
    tensions = np.zeros((n, wires))
    feasible = np.zeros(n, dtype=bool)
    for r in np.unique(rank):
        at = np.flatnonzero(rank == r)
        motion = np.swapaxes(vt[at, r:], 1, 2)                       # (k, nv, nv - r)
        # a pulling tension t shortens the wire: generalised force -ten_J^T t
        A = -np.einsum("kvm,kwv->kmw", motion, ten_j[at])
        held = np.einsum("kvm,kv->km", motion, bias[at])
        B = held - A.sum(axis=2) * min_tension
        for k, i in enumerate(at.tolist()):
            # More wires than the motion space has directions: many tensions balance the
            # pose. The least-norm one (of s >= 0) is unique and moves continuously with the
            # pose, as a tension controller's distribution does; a bare NNLS vertex would
            # jump between poses a micro-radian apart, and the clearance's side with it.
            # Tikhonov rows of weight 1e-6 |A|_F pick it without moving the balance.
            ridge = 1e-6 * float(np.sqrt(np.sum(A[k] ** 2)))
            s, _ = nnls(np.vstack([A[k], ridge * np.eye(wires)]),
                        np.concatenate([B[k], np.zeros(wires)]))
            tensions[i] = min_tension + s
            scale = max(float(np.linalg.norm(held[k])), 1e-9)
            feasible[i] = (float(np.linalg.norm(A[k] @ s - B[k])) <= 1e-6 * scale
                           and float(tensions[i].max()) <= max_tension)
    if not loads:
        return tensions, feasible, None
    select = np.zeros((nv, 4))
    for k, name in enumerate(ENCODER_JOINT_NAMES):
        select[mech.dadr[name], k] = 1.0
    system = np.concatenate([np.broadcast_to(select, (n, nv, 4)), np.swapaxes(loop, 1, 2)],
                            axis=2)                                   # (n, nv, 7)
    rhs = bias + np.einsum("nwv,nw->nv", ten_j, tensions)
    solution = np.einsum("nij,nj->ni", np.linalg.pinv(system, rcond=LOOP_RANK_RTOL), rhs)
    lam = solution[:, 4:]                    # on bar2 at its tip; -lam on the coupler
    span = sites[:, wire_anchors] - sites[:, attach]
    pulls = tensions[..., None] * span / np.linalg.norm(span, axis=2, keepdims=True)
    arm = xipos[:, None] - a_j[:, :, None]                            # (n, 5, nbody, 3)
    moment = np.einsum("jb,njbk->njk", subtree, cross_rows(arm, weight[None, None]))
    arm = sites[:, None, attach] - a_j[:, :, None]                    # (n, 5, wires, 3)
    moment += np.einsum("jw,njwk->njk", attach_in, cross_rows(arm, pulls[:, None]))
    moment += tip_in[None, :, None] * cross_rows(sites[:, None, mech.tip] - a_j, lam[:, None])
    moment -= j3b_in[None, :, None] * cross_rows(sites[:, None, mech.j3b] - a_j, lam[:, None])
    R = mech.world_in_tracker[:3, :3]
    return tensions, feasible, (mech.to_tracker(a_j), axis @ R.T, moment @ R.T)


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
    if mech.statics_layout is None:                 # one model per mechanism: fixed
        mech.statics_layout = _new_load_layout(mech)
    return mech.statics_layout


def _new_load_layout(mech: Mechanism) -> tuple[np.ndarray, ...]:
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
