"""Compiled kernel of the pose-selection env's step: every candidate's gain in one call.

:meth:`study.env.features.CandidateFeatures.compute` is the reference: two batched
eigendecompositions and a dozen numpy calls a step, most of the step's time for a pool of
20. Here the same quantities come from Cholesky factors in one compiled loop (numba):

- ``A = M + R = L Lᵀ`` gives ``log det A = 2 Σ log L_jj`` and ``A⁻¹``;
- for candidate ``i``, ``G = B_i A⁻¹ B_iᵀ`` has the reference's ``mu`` as eigenvalues;
- ``I + G = K Kᵀ`` gives the log-det gain ``Σ log(1 + mu) = 2 Σ log K_jj`` and the
  leverage ``Σ mu / (1 + mu) / rows = (rows - ‖K⁻¹‖²_F) / rows``.

Equal to the reference to rounding: 1e-11 relative in the paper's conventions, 1e-6 in
mm|rad, where ``M + R`` has a condition number near 1e11 (``tests/test_env_v1.py``
compares them).
"""

from __future__ import annotations

import numba
import numpy as np

from study.env.numba_cache import CACHE


@numba.njit(cache=CACHE)
def _cholesky(a: np.ndarray, out: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """Lower Cholesky factor of the symmetric ``a`` into ``out``; False if not positive."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= out[j, k] * out[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        out[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= out[i, k] * out[j, k]
            out[i, j] = t / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@numba.njit(cache=CACHE)
def _inverse_from_cholesky(chol: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``(L Lᵀ)⁻¹`` into ``out`` from the lower factor ``L`` (lower triangle used)."""
    p = chol.shape[0]
    li = np.zeros((p, p))
    for j in range(p):
        li[j, j] = 1.0 / chol[j, j]
        for i in range(j + 1, p):
            s = 0.0
            for m in range(j, i):
                s -= chol[i, m] * li[m, j]
            li[i, j] = s / chol[i, i]
    out[:, :] = 0.0
    for m in range(p):                      # (L⁻¹)ᵀ L⁻¹, row m of L⁻¹ at a time
        for i in range(m + 1):
            f = li[m, i]
            for j in range(m + 1):
                out[i, j] += f * li[m, j]


@numba.njit(cache=CACHE)
def candidate_gains(matrix: np.ndarray, blocks: np.ndarray, open_: np.ndarray,
                    logdet: np.ndarray, leverage: np.ndarray) -> float:  # pragma: no cover
    """Log-det gains and leverages of the open candidates; ``log det matrix``.

    Parameters
    ----------
    matrix : ndarray, shape (p, p)
        ``M + R``: the measured poses' information plus the prior (symmetric positive
        definite).
    blocks : ndarray, shape (n, rows, p)
        The candidates' blocks (C-contiguous).
    open_ : ndarray of bool, shape (n,)
        Candidates to evaluate; the others get zeros.
    logdet, leverage : ndarray, shape (n,)
        Filled with ``log det(I + G_i)`` and ``tr(G_i (I + G_i)⁻¹) / rows``.

    Returns
    -------
    float
        ``log det matrix``; NaN if it, or some ``I + G_i``, is not positive definite
        (then the outputs are incomplete).
    """
    n, rows, p = blocks.shape
    chol = np.empty((p, p))
    if not _cholesky(matrix, chol):
        return np.nan
    total = 0.0
    for j in range(p):
        total += 2.0 * np.log(chol[j, j])
    inverse = np.empty((p, p))
    _inverse_from_cholesky(chol, inverse)
    t = np.empty((rows, p))             # B_i A⁻¹ (the blocks are 40 % zeros: skipped)
    g = np.empty((rows, rows))
    k = np.empty((rows, rows))
    inv = np.empty(rows)
    for i in range(n):
        if not open_[i]:
            logdet[i] = 0.0
            leverage[i] = 0.0
            continue
        b = blocks[i]
        for r in range(rows):
            for j in range(p):
                t[r, j] = 0.0
            for m in range(p):
                f = b[r, m]
                if f != 0.0:
                    for j in range(p):
                        t[r, j] += f * inverse[m, j]
        for a in range(rows):
            for c in range(a + 1):
                s = 0.0
                for j in range(p):
                    s += t[a, j] * b[c, j]
                g[a, c] = s
                g[c, a] = s
            g[a, a] += 1.0
        if not _cholesky(g, k):
            return np.nan
        gain = 0.0
        for j in range(rows):
            gain += 2.0 * np.log(k[j, j])
        # squared Frobenius norm of K⁻¹, column by column (forward substitution of e_j)
        trace = 0.0
        for j in range(rows):
            for row in range(j, rows):
                s = 1.0 if row == j else 0.0
                for m in range(j, row):
                    s -= k[row, m] * inv[m]
                inv[row] = s / k[row, row]
                trace += inv[row] * inv[row]
        logdet[i] = gain
        leverage[i] = (rows - trace) / rows
    return total


@numba.njit(cache=CACHE)
def squashed_features(logdet: np.ndarray, leverage: np.ndarray, crit: np.ndarray,
                      open_: np.ndarray, p: int, out: np.ndarray) -> None:  # pragma: no cover
    """The observation's four gain rows from the gains, as float32 (one pass each).

    ``out`` ``(4, n)`` gets ``tanh(logdet / p)``, ``clip(leverage, 0, 1)``, ``tanh(crit)``
    and ``clip(crit / best, 0, 1)`` (``best`` the largest open ``crit``; zeros if it is
    not positive), as :meth:`study.env.pose_selection_v1.PoseSelectionV1Env._refresh`
    computes them with numpy.
    """
    n = crit.shape[0]
    best = 0.0
    for i in range(n):
        if open_[i] and crit[i] > best:
            best = crit[i]
    for i in range(n):
        out[0, i] = np.tanh(logdet[i] / p)
        out[1, i] = min(max(leverage[i], 0.0), 1.0)
        out[2, i] = np.tanh(crit[i])
        out[3, i] = min(max(crit[i] / best, 0.0), 1.0) if best > 0 else 0.0


@numba.njit(cache=CACHE)
def spectrum_summary(matrix: np.ndarray, rtol: float, low: float, high: float,
                     log_sv: np.ndarray) -> tuple[np.ndarray, int]:  # pragma: no cover
    """Eigenvalues (ascending), rank and observed log10 singular values of ``matrix``.

    As :meth:`study.env.base.InformationState.add`: singular values ``sqrt(max(lam,
    1e-300))`` above ``rtol`` times the largest count towards the rank and are observed as
    ``clip(log10 s, low, high)``; the others (rounding) read ``low``.
    """
    lam = np.linalg.eigvalsh(matrix)
    p = lam.shape[0]
    top = lam[p - 1]
    s_max = np.sqrt(max(top, 1e-300))
    rank = 0
    for j in range(p):
        s = np.sqrt(max(lam[j], 1e-300))
        if top > 0 and s > rtol * s_max:
            rank += 1
            log_sv[j] = min(max(np.log10(s), low), high)
        else:
            log_sv[j] = low
    return lam, rank


@numba.njit(cache=CACHE)
def o1_observation(measured: np.ndarray, ridge: np.ndarray, blocks: np.ndarray,
                   open_: np.ndarray, scale: float, crit: np.ndarray,
                   rows: np.ndarray) -> float:  # pragma: no cover
    """One step's candidate features under O1, in one call.

    Parameters
    ----------
    measured, ridge : ndarray, shape (p, p)
        ``M`` and the prior ``R``.
    blocks, open_
        As in :func:`candidate_gains`.
    scale : float
        O1's log-criterion per log-det: ``2 p`` (singular values) or ``p`` (eigenvalues).
    crit : ndarray, shape (n,)
        Filled with the criterion gains (the log-det gains over ``scale``).
    rows : ndarray of float32, shape (4, n)
        Filled as :func:`squashed_features` (log-det gains over ``p``).

    Returns
    -------
    float
        ``log det(M + R)``; NaN if not positive definite (outputs incomplete).
    """
    n, _, p = blocks.shape
    matrix = measured + ridge
    logdet = np.empty(n)
    leverage = np.empty(n)
    total = candidate_gains(matrix, blocks, open_, logdet, leverage)
    if total != total:
        return total
    for i in range(n):
        crit[i] = logdet[i] / scale
    squashed_features(logdet, leverage, crit, open_, p, rows)
    return total
