"""O1's convex relaxation solved by a log-barrier Newton method.

Maximise ``log det(B + sum_i w_i M_i)`` over ``0 <= w <= 1``, ``sum w = r`` (``M_i = J_i^T
J_i``, ``B`` the information of poses already fixed in). The barrier ``mu (sum log w_i +
log(1 - w_i))`` keeps the iterates inside the box; each Newton step solves the ``n x n``
system of the barrier problem restricted to ``sum dw = 0``. Steps are damped by
``1 / (1 + lambda)`` (the barrier problem is self-concordant) and kept inside the box;
``mu`` falls by 10 per stage until the duality gap ``2 n mu`` is 1e-11 of ``|log det|`` or
the caller's ``closes`` test says the certificate is already good enough.

Used by the branch and bound (:mod:`study.selection.exact`) for every node and by
:func:`study.selection.relaxation.relaxation_bound` for the root; the certificate itself is
:func:`study.selection.concave.certificate`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import solve_triangular

from study.selection.concave import certificate

__all__ = ["log_det_newton"]


def log_det_newton(base: np.ndarray, info: np.ndarray, blocks: np.ndarray, w: np.ndarray,
                   r: int, closes: Callable[[float], bool] | None = None,
                   ) -> tuple[float, np.ndarray, np.ndarray, int]:
    """Solve O1's relaxation from ``w``.

    Parameters
    ----------
    base : ndarray, shape (p, p)
        Information of the poses fixed in (zeros at the root).
    info : ndarray, shape (n, p, p)
        Information ``J_i^T J_i`` of the free poses.
    blocks : ndarray, shape (n, rows, p)
        Their Jacobian blocks (``info[i] = blocks[i].T @ blocks[i]``).
    w : ndarray, shape (n,)
        Starting weights, strictly inside the box, summing to ``r``.
    r : int
        Poses still to choose.
    closes : callable, optional
        ``closes(certificate)`` (in log det) is true when the caller needs no tighter bound;
        checked once per barrier stage.

    Returns
    -------
    phi : float
        ``log det`` at the final weights.
    gradient : ndarray, shape (n,)
        ``tr(M^-1 M_i)`` there.
    weights : ndarray, shape (n,)
        The final weights.
    steps : int
        Newton steps taken.
    """
    n, p = w.size, base.shape[0]
    if r >= n:                        # every pose is chosen: nothing to relax (w = 1)
        w = np.ones(n)
        try:
            L = np.linalg.cholesky(base + info.sum(axis=0))
        except np.linalg.LinAlgError:
            return -np.inf, np.zeros(n), w, 0
        U = solve_triangular(L, blocks.reshape(-1, p).T, lower=True).T.reshape(n, -1, p)
        return (2.0 * float(np.sum(np.log(np.diag(L)))), np.einsum("nrp,nrp->n", U, U), w,
                0)
    mu = 1.0
    phi, g = -np.inf, np.zeros(n)
    steps = 0
    for _ in range(60):
        for _ in range(30):
            steps += 1
            M = base + np.tensordot(w, info, axes=1)
            try:
                L = np.linalg.cholesky(M)
            except np.linalg.LinAlgError:
                break
            U = solve_triangular(L, blocks.reshape(-1, p).T, lower=True)
            U = U.T.reshape(n, -1, p)                      # J_i L^-T, (n, rows, p)
            g = np.einsum("nrp,nrp->n", U, U)              # tr(M^-1 M_i)
            B = np.einsum("nrp,nrq->npq", U, U).reshape(n, -1)
            H = B @ B.T                                    # -Hessian of log det
            phi = 2.0 * float(np.sum(np.log(np.diag(L))))
            grad_f = g + mu * (1.0 / w - 1.0 / (1.0 - w))
            D = H + mu * np.diag(1.0 / w**2 + 1.0 / (1.0 - w) ** 2)
            try:
                C = np.linalg.cholesky(D)
            except np.linalg.LinAlgError:
                break
            a = np.linalg.solve(C.T, np.linalg.solve(C, grad_f))
            b = np.linalg.solve(C.T, np.linalg.solve(C, np.ones(n)))
            dw = a - (a.sum() / b.sum()) * b
            decrement = float(grad_f @ dw)                # Newton decrement squared
            if decrement < 1e-14:
                break
            step = 1.0 if decrement < 0.25 else 1.0 / (1.0 + np.sqrt(decrement))
            neg, pos = dw < 0, dw > 0
            if neg.any():
                step = min(step, 0.99 * float(np.min(-w[neg] / dw[neg])))
            if pos.any():
                step = min(step, 0.99 * float(np.min((1.0 - w[pos]) / dw[pos])))
            w = w + step * dw
        if closes is not None and closes(certificate(phi, g, w, r)):
            break
        if 2 * n * mu < 1e-11 * max(1.0, abs(phi)):
            break
        mu *= 0.1
    return phi, g, w, steps
