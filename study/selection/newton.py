"""O1's and O5's (gram) convex relaxations solved by a log-barrier Newton method.

Maximise ``phi(B + sum_i w_i M_i)`` over ``0 <= w <= 1``, ``sum w = r`` (``M_i = J_i^T
J_i``, ``B`` the information of poses already fixed in), for ``phi = log det M`` (O1) or
``phi = -tr(M^-1)`` (O5 on the eigenvalues of ``J^T J``, the A-optimal index IA uses). The
barrier ``mu (sum log w_i + log(1 - w_i))`` keeps the iterates inside the box; each Newton
step solves the ``n x n`` system of the barrier problem restricted to ``sum dw = 0``. With
``U_i = J_i L^-T`` (``M = L L^T``) both Hessians are Gram matrices, ``-d^2 phi = Z Z^T``:
``Z_i = vec(U_i^T U_i)`` for log det and ``sqrt(2) vec(X_i^T U_i)``, ``X_i = U_i L^-1``, for
``-tr(M^-1)``. Log det is self-concordant, so its steps are damped by ``1 / (1 + lambda)``;
``-tr(M^-1)``'s steps are backtracked until the barrier objective rises. Every step stays
inside the box; ``mu`` falls by 10 per stage until the duality gap ``2 n mu`` is 1e-11 of
``|phi|`` or the caller's ``closes`` test says the certificate is already good enough.

Only the certificate (:func:`study.selection.concave.certificate`, valid at any weights)
bounds the node, so an inexact solve loosens a bound and never falsifies it. Used by the
branch and bound (:mod:`study.selection.exact`) for every node and by
:func:`study.selection.relaxation.relaxation_bound` for the root.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import solve_triangular

from study.selection.concave import certificate

__all__ = ["barrier_newton", "newton_surrogate"]

#: The surrogates this solver handles: O1's log det and O5's (gram) negative inverse trace.
NEWTON_SURROGATES = ("log_det", "inverse_trace")


def newton_surrogate(criterion: str, spectrum: str) -> str | None:
    """The surrogate :func:`barrier_newton` solves for a criterion, or None (not this solver)."""
    if criterion == "O1":
        return "log_det"
    if criterion == "O5" and spectrum == "gram":
        return "inverse_trace"
    return None


def _surrogate(kind: str, M: np.ndarray, blocks: np.ndarray,
               hessian: bool) -> tuple[float, np.ndarray, np.ndarray | None]:
    """``phi``, its gradient ``(n,)`` and ``Z`` ``(n, p^2)`` (``-Hessian = Z Z^T``) at ``M``.

    Raises ``numpy.linalg.LinAlgError`` where ``M`` is not positive definite.
    """
    n, p = blocks.shape[0], M.shape[0]
    L = np.linalg.cholesky(M)
    U = solve_triangular(L, blocks.reshape(-1, p).T, lower=True).T.reshape(n, -1, p)
    if kind == "log_det":
        phi = 2.0 * float(np.sum(np.log(np.diag(L))))
        g = np.einsum("nrp,nrp->n", U, U)                          # tr(M^-1 M_i)
        Z = np.einsum("nrp,nrq->npq", U, U).reshape(n, -1) if hessian else None
        return phi, g, Z
    L_inv = solve_triangular(L, np.eye(p), lower=True)
    phi = -float(np.sum(L_inv * L_inv))                            # -tr(M^-1)
    X = (U.reshape(-1, p) @ L_inv).reshape(n, -1, p)               # J_i M^-1
    g = np.einsum("nrp,nrp->n", X, X)                              # tr(M^-1 M_i M^-1)
    Z = (np.sqrt(2.0) * np.einsum("nrp,nrq->npq", X, U).reshape(n, -1)) if hessian else None
    return phi, g, Z


def barrier_newton(kind: str, base: np.ndarray, info: np.ndarray, blocks: np.ndarray,
                   w: np.ndarray, r: int, closes: Callable[[float], bool] | None = None,
                   precision: float = 0.0) -> tuple[float, np.ndarray, np.ndarray, int]:
    """Solve O1's (``kind="log_det"``) or O5's gram (``"inverse_trace"``) relaxation from ``w``.

    Parameters
    ----------
    kind : {"log_det", "inverse_trace"}
        The surrogate ``phi``: ``log det M`` or ``-tr(M^-1)``.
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
        ``closes(certificate)`` (in ``phi``) is true when the caller needs no tighter
        bound; checked once per barrier stage.
    precision : float
        Also stop once the certificate is within this share of ``|phi|`` (solved enough to
        branch on; 0: to the barrier's end).

    Returns
    -------
    phi : float
        ``phi`` at the final weights.
    gradient : ndarray, shape (n,)
        Its gradient there.
    weights : ndarray, shape (n,)
        The final weights.
    steps : int
        Newton steps taken.
    """
    if kind not in NEWTON_SURROGATES:
        raise ValueError(f"unknown surrogate {kind!r}; choose one of {NEWTON_SURROGATES}")
    n = w.size
    if r >= n:                        # every pose is chosen: nothing to relax (w = 1)
        w = np.ones(n)
        try:
            phi, g, _ = _surrogate(kind, base + info.sum(axis=0), blocks, hessian=False)
        except np.linalg.LinAlgError:
            return -np.inf, np.zeros(n), w, 0
        return phi, g, w, 0
    try:
        phi, g, Z = _surrogate(kind, base + np.tensordot(w, info, axes=1), blocks, True)
    except np.linalg.LinAlgError:
        return -np.inf, np.zeros(n), w, 0
    # log det's barrier weight starts at 1 (its scale is the dimension's); -tr(M^-1) is
    # in the information's units, so its barrier starts at that scale
    mu = 1.0 if kind == "log_det" else abs(phi) / n
    steps = 0
    for _ in range(60):
        for _ in range(30):
            assert Z is not None
            steps += 1
            grad_f = g + mu * (1.0 / w - 1.0 / (1.0 - w))
            D = Z @ Z.T + mu * np.diag(1.0 / w**2 + 1.0 / (1.0 - w) ** 2)
            try:
                C = np.linalg.cholesky(D)
            except np.linalg.LinAlgError:
                break
            a = np.linalg.solve(C.T, np.linalg.solve(C, grad_f))
            b = np.linalg.solve(C.T, np.linalg.solve(C, np.ones(n)))
            dw = a - (a.sum() / b.sum()) * b
            decrement = float(grad_f @ dw)                # Newton decrement squared
            if decrement < (1e-14 if kind == "log_det" else 1e-14 * abs(phi)):
                break
            step = (1.0 if kind != "log_det" or decrement < 0.25
                    else 1.0 / (1.0 + np.sqrt(decrement)))
            neg, pos = dw < 0, dw > 0
            if neg.any():
                step = min(step, 0.99 * float(np.min(-w[neg] / dw[neg])))
            if pos.any():
                step = min(step, 0.99 * float(np.min((1.0 - w[pos]) / dw[pos])))
            moved = _step(kind, base, info, blocks, w, dw, step, phi, mu, decrement)
            if moved is None:
                break
            w, phi, g, Z = moved
        cert = certificate(phi, g, w, r)
        if (closes is not None and closes(cert)) or cert - phi <= precision * abs(phi):
            break
        if 2 * n * mu < 1e-11 * max(1.0 if kind == "log_det" else 0.0, abs(phi)):
            break
        mu *= 0.1
    return phi, g, w, steps


def _barrier(phi: float, w: np.ndarray, mu: float) -> float:
    return phi + mu * float(np.sum(np.log(w) + np.log(1.0 - w)))


def _step(kind: str, base: np.ndarray, info: np.ndarray, blocks: np.ndarray, w: np.ndarray,
          dw: np.ndarray, step: float, phi: float, mu: float, decrement: float,
          ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray | None] | None:
    """The next iterate along ``dw`` (None: no step).

    Log det's damped step is taken as it is; ``-tr(M^-1)``'s is halved until the barrier
    objective rises by a quarter of the predicted gain.
    """
    before = _barrier(phi, w, mu)
    for _ in range(60):
        trial = w + step * dw
        try:
            phi_t, g_t, Z_t = _surrogate(kind, base + np.tensordot(trial, info, axes=1),
                                         blocks, True)
        except np.linalg.LinAlgError:
            step *= 0.5
            continue
        if kind == "log_det" or _barrier(phi_t, trial, mu) >= before + 0.25 * step * decrement:
            return trial, phi_t, g_t, Z_t
        step *= 0.5
    return None
