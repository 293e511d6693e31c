"""The chain's elementary ops compiled into a few batched products (the kinematics' hot path).

:mod:`sim.kinematics` describes the chain as a list of elementary transforms. Evaluated op
by op, a pose costs about sixty small batched products, which for the 15-100 poses of a
calibration step is all Python overhead. Between two joints every op is constant over the
poses, so here:

- the ops between joints ("runs") are multiplied once per parameter vector as 4x4 matrices;
- only the five joint transforms are batched over poses;
- the Jacobian columns come from each run's partial products: the axis and origin of every
  parametered op are ``anchor @ partial`` columns, one batched product per run.

Same results as the op-by-op evaluation up to rounding (the products are associated
differently; ``tests/test_kinematics.py`` compares the two).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

#: Op kinds: a rotation or translation along a local axis, or a fixed transform.
ROT, TRANS, FIXED = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Op:
    """One elementary transform of a chain.

    Its value is ``const + sum(c * p[i]) + sum(c * q[j])`` over ``params`` (parameter index,
    coefficient) and ``joints`` (joint index, coefficient): an angle (rad) about local
    ``axis`` (0 x, 1 y, 2 z) for ``ROT``, a length along it for ``TRANS``; ``FIXED`` ops are
    the constant ``matrix`` (4 x 4).
    """

    kind: int
    axis: int
    const: float = 0.0
    params: tuple[tuple[int, float], ...] = ()
    joints: tuple[tuple[int, float], ...] = ()
    matrix: np.ndarray | None = None
_ROT_PLANE = ((1, 2), (2, 0), (0, 1))
_DIAG = [0, 1, 2, 3]
_EYE = np.eye(4)


class CompiledChain:
    """A chain of elementary ops ready for batched evaluation.

    Parameters
    ----------
    ops : tuple of ops
        Elementary transforms with ``kind``, ``axis``, ``const``, ``params`` (chain index,
        coefficient), ``joints`` (joint index, coefficient) and ``matrix`` (fixed ops).
    n_params : int
        Length of the parameter vector.
    n_joints : int
        Columns of the joint vector (encoders plus the passive J3 correction).
    """

    def __init__(self, ops: tuple, n_params: int, n_joints: int = 5) -> None:
        self.ops = ops
        n = len(ops)
        self.const = np.array([op.const for op in ops], dtype=float)
        self.param_coef = np.zeros((n, n_params))
        self.joint_coef = np.zeros((n, n_joints))
        for k, op in enumerate(ops):
            for i, c in op.params:
                self.param_coef[k, i] += c
            for j, c in op.joints:
                self.joint_coef[k, j] += c
        self.joint_ops = [k for k, op in enumerate(ops) if op.kind != FIXED and op.joints]
        self._joint_coef_t = self.joint_coef[self.joint_ops].T.copy()     # (n_joints, J)
        bounds = [-1, *self.joint_ops, n]
        #: runs[r]: the constant ops after joint r - 1 (r = 0: before the first joint)
        self.runs = [list(range(a + 1, b)) for a, b in itertools.pairwise(bounds)]
        run_of = {k: r for r, run in enumerate(self.runs) for k in run}
        run_of.update({k: r for r, k in enumerate(self.joint_ops)})   # a joint ends a run
        self.param_ops = np.array([k for k, op in enumerate(ops) if op.params], dtype=int)
        self._param_run = np.array([run_of[k] for k in self.param_ops], dtype=int)
        self._param_axis = np.array([ops[k].axis for k in self.param_ops], dtype=int)
        self.rotary = np.array([ops[k].kind == ROT for k in self.param_ops])
        self.coef = self.param_coef[self.param_ops]               # (K, n_params)
        self._fixed = [(k, op.matrix) for k, op in enumerate(ops) if op.kind == FIXED]
        self._rot_by_axis = [[k for k in range(n) if ops[k].kind == ROT and ops[k].axis == a
                              and not ops[k].joints] for a in range(3)]
        self._trans_by_axis = [[k for k in range(n) if ops[k].kind == TRANS
                                and ops[k].axis == a and not ops[k].joints] for a in range(3)]
        joints = self.joint_ops
        self._joint_rot = [[s for s, k in enumerate(joints) if ops[k].kind == ROT
                            and ops[k].axis == a] for a in range(3)]
        self._joint_trans = [[s for s, k in enumerate(joints) if ops[k].kind == TRANS
                              and ops[k].axis == a] for a in range(3)]
        self._cached: tuple[bytes, tuple[np.ndarray, np.ndarray, list[np.ndarray]]] | None = None

    def _constant_matrices(self, values: np.ndarray) -> np.ndarray:
        """4x4 matrices of every op from its value; joint ops' entries are unused."""
        mats = np.zeros((len(self.ops), 4, 4))
        mats[:, _DIAG, _DIAG] = 1.0
        for a, (i, j) in enumerate(_ROT_PLANE):
            ks = self._rot_by_axis[a]
            if ks:
                c, s = np.cos(values[ks]), np.sin(values[ks])
                mats[ks, i, i], mats[ks, i, j] = c, -s
                mats[ks, j, i], mats[ks, j, j] = s, c
            if self._trans_by_axis[a]:
                mats[self._trans_by_axis[a], a, 3] = values[self._trans_by_axis[a]]
        for k, matrix in self._fixed:
            mats[k] = matrix
        return mats

    def _constant_part(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """Op values, partial-product columns ``(K, 4, 2)`` and run products, for ``p``.

        Kept for the last ``p`` (the nominal parameters of identification blocks repeat).
        """
        key = p.tobytes()
        if self._cached is not None and self._cached[0] == key:
            return self._cached[1]
        scalar = self.const + self.param_coef @ p
        mats = self._constant_matrices(scalar)
        # before[k]: product of op k's run up to (not including) op k; a joint op's is the
        # whole run before it
        before = np.empty_like(mats)
        run_products = []
        for r, run in enumerate(self.runs):
            acc = _EYE
            for k in run:
                before[k] = acc
                acc = acc @ mats[k]
            if r < len(self.joint_ops):
                before[self.joint_ops[r]] = acc
            run_products.append(acc)
        # axis and origin columns of every parametered op's partial product
        local = before[self.param_ops]                              # (K, 4, 4)
        cols = np.stack([local[np.arange(local.shape[0]), :, self._param_axis],
                         local[:, :, 3]], axis=-1)                  # (K, 4, 2)
        part = (scalar, cols, run_products)
        self._cached = (key, part)
        return part

    def _joint_matrices(self, values: np.ndarray) -> np.ndarray:
        """Batched matrices ``(n, J, 4, 4)`` of the joint ops from their values ``(n, J)``."""
        m = np.zeros((*values.shape, 4, 4))
        m[..., _DIAG, _DIAG] = 1.0
        for a, (i, j) in enumerate(_ROT_PLANE):
            slots = self._joint_rot[a]
            if slots:
                c, s = np.cos(values[:, slots]), np.sin(values[:, slots])
                m[:, slots, i, i], m[:, slots, i, j] = c, -s
                m[:, slots, j, i], m[:, slots, j, j] = s, c
            if self._joint_trans[a]:
                m[:, self._joint_trans[a], a, 3] = values[:, self._joint_trans[a]]
        return m

    def evaluate(self, q: np.ndarray, p: np.ndarray, jacobian: bool = False,
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """End frames and, optionally, the parameter Jacobian.

        Parameters
        ----------
        q : ndarray, shape (n, n_joints)
            Joint values (rad).
        p : ndarray, shape (n_params,)
            Parameters (mm, rad).
        jacobian : bool
            Also return the Jacobian.

        Returns
        -------
        end : ndarray, shape (n, 4, 4)
            End frames (mm).
        jac : ndarray, shape (n, 6, n_params) or None
            Rows ``[dx, dy, dz, wx, wy, wz]`` in the chain's first frame.
        """
        n = q.shape[0]
        scalar, cols, run_products = self._constant_part(p)
        joint_mats = self._joint_matrices(scalar[self.joint_ops] + q @ self._joint_coef_t)
        anchors = np.empty((n, len(self.runs), 4, 4))    # batched frame starting each run
        anchors[:, 0] = _EYE
        frame = np.broadcast_to(run_products[0], (n, 4, 4))
        for r in range(len(self.joint_ops)):
            frame = frame @ joint_mats[:, r]
            anchors[:, r + 1] = frame
            frame = frame @ run_products[r + 1]
        end = np.ascontiguousarray(frame)
        if not jacobian:
            return end, None
        # axis and origin of every parametered op: anchor of its run @ its partial product
        got = anchors[:, self._param_run, :3, :] @ cols             # (n, K, 3, 2)
        axes, origins = got[..., 0], got[..., 1]
        lever = end[:, None, :3, 3] - origins
        lin = np.where(self.rotary[None, :, None], cross_rows(axes, lever), axes)
        ang = axes * self.rotary[None, :, None]
        jac = np.empty((n, 6, self.coef.shape[1]))
        jac[:, :3] = lin.transpose(0, 2, 1) @ self.coef
        jac[:, 3:] = ang.transpose(0, 2, 1) @ self.coef
        return end, jac


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis of ``(..., 3)`` arrays: same operations, less overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


_COMPILED: dict[tuple[int, int], tuple[tuple, CompiledChain]] = {}


def compiled(ops: tuple, n_params: int, first_op: int = 0) -> CompiledChain:
    """The compiled form of ``ops[first_op:]``, cached per ops tuple (kept alive here)."""
    key = (id(ops), first_op)
    hit = _COMPILED.get(key)
    if hit is not None and hit[0] is ops:
        return hit[1]
    if len(_COMPILED) > 1024:
        _COMPILED.clear()
    chain = CompiledChain(tuple(ops[first_op:]), n_params)
    _COMPILED[key] = (ops, chain)
    return chain
