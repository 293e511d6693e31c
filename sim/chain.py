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
#: From this many poses the Jacobian's op columns are one matrix product per run (faster
#: than the broadcast product for many poses, slower for few; same values).
_GEMM_POSES = 32
_DIAG = [0, 1, 2, 3]
_EYE = np.eye(4)


def _rotation_entries(slots: list[int], axes: list[int]) -> tuple[np.ndarray, ...]:
    """Flat indices into ``(slots, 4, 4)`` of the rotations about ``axes`` in ``slots``.

    Returns the ``(i, i)`` and ``(j, j)`` entries (cos), ``(j, i)`` (sin) and ``(i, j)``
    (-sin) of each rotation, ``(i, j)`` its plane.
    """
    planes = np.array([_ROT_PLANE[a] for a in axes], dtype=int).reshape(-1, 2)
    base = 16 * np.asarray(slots, dtype=int)
    i, j = planes[:, 0], planes[:, 1]
    return base + 5 * i, base + 5 * j, base + 4 * j + i, base + 4 * i + j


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
        self._rotary_ops = np.flatnonzero(self.rotary)
        self._run_params = [np.flatnonzero(self._param_run == r) for r in range(len(self.runs))]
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
        # constant matrices written by flat index into (n + 1, 4, 4): identity and fixed
        # ops prefilled, the last slot an identity that pads the runs to one length
        self._template = np.tile(_EYE, (n + 1, 1, 1))
        for k, matrix in self._fixed:
            self._template[k] = matrix
        self.fixed_ops = np.array([k for k, _ in self._fixed], dtype=int)
        rot = [k for a in range(3) for k in self._rot_by_axis[a]]
        self._rot_ops = np.array(rot, dtype=int)
        self._rot_entries = _rotation_entries(rot, [ops[k].axis for k in rot])
        trans = [k for a in range(3) for k in self._trans_by_axis[a]]
        self._trans_ops = np.array(trans, dtype=int)
        self._trans_at = np.array([16 * k + 4 * ops[k].axis + 3 for k in trans], dtype=int)
        # runs padded with the identity slot, multiplied in one batched product per position
        self._run_len = max(len(run) for run in self.runs)
        self._pad = np.full((len(self.runs), self._run_len), n, dtype=int)
        position = {}
        for r, run in enumerate(self.runs):
            self._pad[r, :len(run)] = run
            position.update({k: (r, m) for m, k in enumerate(run)})
        position.update({k: (r, self._run_len) for r, k in enumerate(self.joint_ops)})
        self._param_slot = tuple(np.array([position[k][i] for k in self.param_ops], dtype=int)
                                 for i in (0, 1))
        self._joint_template = np.tile(_EYE, (len(joints), 1, 1))
        jrot = [s for a in range(3) for s in self._joint_rot[a]]
        self._joint_rot_slots = np.array(jrot, dtype=int)
        self._joint_rot_entries = _rotation_entries(jrot, [ops[joints[s]].axis for s in jrot])
        jtrans = [s for a in range(3) for s in self._joint_trans[a]]
        self._joint_trans_slots = np.array(jtrans, dtype=int)
        self._joint_trans_at = np.array([16 * s + 4 * ops[joints[s]].axis + 3 for s in jtrans],
                                        dtype=int)
        self._cached: tuple[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def _constant_matrices(self, values: np.ndarray) -> np.ndarray:
        """4x4 matrices ``(..., n_ops + 1, 4, 4)`` of every op from values ``(..., n_ops)``.

        Joint ops' entries are unused (identity); the last slot is an identity.
        """
        lead = values.shape[:-1]
        mats = np.empty((*lead, *self._template.shape))
        mats[...] = self._template
        flat = mats.reshape(*lead, -1)
        if self._rot_ops.size:
            angle = values[..., self._rot_ops]
            c, s = np.cos(angle), np.sin(angle)
            cos_a, cos_b, sin_up, sin_down = self._rot_entries
            flat[..., cos_a] = c
            flat[..., cos_b] = c
            flat[..., sin_up] = s
            flat[..., sin_down] = -s
        if self._trans_ops.size:
            flat[..., self._trans_at] = values[..., self._trans_ops]
        return mats

    def _run_prefixes(self, mats: np.ndarray) -> np.ndarray:
        """Prefix products ``(..., runs, run_len + 1, 4, 4)`` of each run's ops.

        ``[..., r, m]`` is the product of run ``r``'s first ``m`` ops; ``[..., r, -1]`` the
        whole run (the padding is the identity).
        """
        padded = mats[..., self._pad, :, :]                       # (..., R, L, 4, 4)
        prefix = np.empty((*padded.shape[:-3], self._run_len + 1, 4, 4))
        prefix[..., 0, :, :] = _EYE
        for m in range(self._run_len):
            prefix[..., m + 1, :, :] = prefix[..., m, :, :] @ padded[..., m, :, :]
        return prefix

    def _constant_part(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Op values, partial-product columns ``(K, 4, 2)`` and run products ``(R, 4, 4)``.

        Kept for the last ``p`` (the nominal parameters of identification blocks repeat).
        """
        key = p.tobytes()
        if self._cached is not None and self._cached[0] == key:
            return self._cached[1]
        scalar = self.const + self.param_coef @ p
        prefix = self._run_prefixes(self._constant_matrices(scalar))
        # axis and origin columns of every parametered op's partial product (a joint op's
        # partial product is the whole run before it)
        local = prefix[self._param_slot]                           # (K, 4, 4)
        cols = np.stack([local[np.arange(local.shape[0]), :, self._param_axis],
                         local[:, :, 3]], axis=-1)                  # (K, 4, 2)
        part = (scalar, cols, prefix[:, -1])
        self._cached = (key, part)
        return part

    def _joint_matrices(self, values: np.ndarray) -> np.ndarray:
        """Batched matrices ``(n, J, 4, 4)`` of the joint ops from their values ``(n, J)``."""
        n = values.shape[0]
        m = np.empty((n, *self._joint_template.shape))
        m[...] = self._joint_template
        flat = m.reshape(n, -1)
        if self._joint_rot_slots.size:
            angle = values[:, self._joint_rot_slots]
            c, s = np.cos(angle), np.sin(angle)
            cos_a, cos_b, sin_up, sin_down = self._joint_rot_entries
            flat[:, cos_a] = c
            flat[:, cos_b] = c
            flat[:, sin_up] = s
            flat[:, sin_down] = -s
        if self._joint_trans_slots.size:
            flat[:, self._joint_trans_at] = values[:, self._joint_trans_slots]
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
        frame = run_products[0]                          # broadcast by the first product
        for r in range(len(self.joint_ops)):
            frame = frame @ joint_mats[:, r]
            anchors[:, r + 1] = frame
            frame = frame @ run_products[r + 1]
        end = np.ascontiguousarray(frame)
        if not jacobian:
            return end, None
        if n < _GEMM_POSES:
            axes, origins = self._op_columns_batched(anchors, cols)
        else:
            axes, origins = self._op_columns_gemm(anchors, cols)
        # (n, 3, K): axis and origin of every parametered op in the first frame
        rot = self._rotary_ops
        lin = axes.copy()
        a, lever = axes[:, :, rot], end[:, :3, 3, None] - origins[:, :, rot]
        lin[:, 0, rot] = a[:, 1] * lever[:, 2] - a[:, 2] * lever[:, 1]
        lin[:, 1, rot] = a[:, 2] * lever[:, 0] - a[:, 0] * lever[:, 2]
        lin[:, 2, rot] = a[:, 0] * lever[:, 1] - a[:, 1] * lever[:, 0]
        ang = axes * self.rotary
        k = axes.shape[2]
        jac = np.empty((n, 6, self.coef.shape[1]))
        jac[:, :3] = (lin.reshape(n * 3, k) @ self.coef).reshape(n, 3, -1)
        jac[:, 3:] = (ang.reshape(n * 3, k) @ self.coef).reshape(n, 3, -1)
        return end, jac


    def _op_columns_batched(self, anchors: np.ndarray, cols: np.ndarray,
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Axes and origins ``(n, 3, K)``: each op's run anchor @ its partial product."""
        got = anchors[:, self._param_run, :3, :] @ cols             # (n, K, 3, 2)
        return got[..., 0].transpose(0, 2, 1), got[..., 1].transpose(0, 2, 1)

    def _op_columns_gemm(self, anchors: np.ndarray, cols: np.ndarray,
                         ) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`_op_columns_batched`, one matrix product per run (many poses)."""
        n, k = anchors.shape[0], cols.shape[0]
        axes, origins = np.empty((n, 3, k)), np.empty((n, 3, k))
        for r, idx in enumerate(self._run_params):
            if idx.size:
                right = np.concatenate([cols[idx, :, 0].T, cols[idx, :, 1].T], axis=1)
                out = (anchors[:, r, :3, :].reshape(n * 3, 4) @ right).reshape(
                    n, 3, 2, idx.size)
                axes[:, :, idx], origins[:, :, idx] = out[:, :, 0], out[:, :, 1]
        return axes, origins

    def end_frames_many(self, q: np.ndarray, p: np.ndarray,
                        fixed: np.ndarray | None = None) -> np.ndarray:
        """End frames of ``B`` chains of this structure, each with its own values.

        Parameters
        ----------
        q : ndarray, shape (B, n, n_joints)
            Joint values per chain (rad).
        p : ndarray, shape (B, n_params)
            Parameters per chain (mm, rad).
        fixed : ndarray, shape (B, F, 4, 4), optional
            The fixed ops' matrices per chain, in op order (default: this chain's).

        Returns
        -------
        ndarray, shape (B, n, 4, 4)
            Same products as :meth:`evaluate` chain by chain, batched over the chains.
        """
        count, n = q.shape[:2]
        scalar = self.const + p @ self.param_coef.T                 # (B, n_ops)
        mats = self._constant_matrices(scalar)
        if fixed is not None:
            mats[:, self.fixed_ops] = fixed
        runs = self._run_prefixes(mats)[:, :, -1]                    # (B, R, 4, 4)
        values = scalar[:, None, self.joint_ops] + q @ self._joint_coef_t
        joint_mats = self._joint_matrices(values.reshape(count * n, -1)).reshape(
            count, n, len(self.joint_ops), 4, 4)
        frame = np.broadcast_to(runs[:, None, 0], (count, n, 4, 4))
        for r in range(len(self.joint_ops)):
            frame = frame @ joint_mats[:, :, r] @ runs[:, None, r + 1]
        return np.ascontiguousarray(frame)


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
