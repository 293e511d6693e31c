"""Observability indices O1..O5 from one spectrum per subset, batched.

For a stacked identification Jacobian ``J`` with ``p`` columns and singular values
``s_1 >= ... >= s_m > 0`` (``m`` = rank):

- O1 = (s_1 s_2 ... s_m)^(1/m) / sqrt(m)   (Borm & Menq)
- O2 = s_min / s_max                        (inverse condition number, Driels & Pathre)
- O3 = s_min                                (minimum singular value, Nahvi & Hollerbach)
- O4 = s_min^2 / s_max                      (noise amplification index, Nahvi & Hollerbach)
- O5 = 1 / (1/s_1 + ... + 1/s_m)            (Sun & Hollerbach)

All are maximised. Spectra are computed from information matrices ``M = J^T J`` (a subset's is
the sum of its poses'), whose eigenvalues are ``lambda_i = s_i^2``. Two conventions:

- ``spectrum="singular"`` (default): ``s_i = sqrt(lambda_i)``, the definitions as written;
- ``spectrum="gram"``: ``s_i = lambda_i``, the eigenvalues of ``J^T J``; this reproduces the
  paper's tables, whose O1, O3, O5 scale linearly with the number of poses.

Rank: ``m`` counts singular values above ``GRAM_RANK_RTOL * s_max``. Eigenvalues of ``J^T J``
resolve singular values down to about ``sqrt(p * eps) * s_max`` (~1e-7 for p = 18), so the
tolerance is set above that; use column scaling when a design's true ``s_min / s_max`` is
smaller. A subset with ``m < p`` does not identify every parameter: its index values are NaN
and its rank is reported; searches rank it below every full-rank subset.
"""

from __future__ import annotations

import numpy as np

from study.choices import CRITERIA as CRITERIA
from study.choices import SPECTRA as SPECTRA

#: Relative tolerance on singular values for the rank (see the module docstring).
GRAM_RANK_RTOL = 1e-6


def check_criterion(criterion: str) -> str:
    """Return ``criterion`` normalised to upper case, or raise a one-line error."""
    c = str(criterion).upper()
    if c not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; choose one of {list(CRITERIA)}")
    return c


def check_spectrum(spectrum: str) -> str:
    """Return ``spectrum`` if known, or raise a one-line error."""
    if spectrum not in SPECTRA:
        raise ValueError(f"unknown spectrum {spectrum!r}; choose one of {list(SPECTRA)}")
    return spectrum


def information_matrices(blocks: np.ndarray) -> np.ndarray:
    """Per-pose information matrices ``J_i^T J_i``.

    Parameters
    ----------
    blocks : ndarray, shape (n_poses, rows_per_pose, n_params)
        Identification Jacobian blocks.

    Returns
    -------
    ndarray, shape (n_poses, n_params, n_params)
    """
    return np.einsum("nrp,nrq->npq", blocks, blocks, optimize=True)


def eigenvalues(info: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending, clipped at 0) of symmetric PSD matrices ``(..., p, p)``."""
    return np.clip(np.linalg.eigvalsh(info), 0.0, None)


def spectrum_values(lam: np.ndarray, spectrum: str = "singular") -> np.ndarray:
    """Map eigenvalues of ``J^T J`` to the spectrum the indices use (same shape)."""
    check_spectrum(spectrum)
    return np.sqrt(lam) if spectrum == "singular" else lam


def ranks(lam: np.ndarray, rtol: float = GRAM_RANK_RTOL) -> np.ndarray:
    """Rank from eigenvalues ``(..., p)``: singular values above ``rtol * s_max``."""
    s = np.sqrt(np.clip(lam, 0.0, None))
    smax = s.max(axis=-1, keepdims=True)
    return np.sum(s > rtol * smax, axis=-1) * (smax[..., 0] > 0)


def criteria_from_eigenvalues(lam: np.ndarray, spectrum: str = "singular",
                              rtol: float = GRAM_RANK_RTOL) -> tuple[np.ndarray, np.ndarray]:
    """All five indices from eigenvalues of information matrices.

    Parameters
    ----------
    lam : ndarray, shape (..., p)
        Eigenvalues of ``J^T J`` (any order).
    spectrum : {"singular", "gram"}
        See the module docstring.
    rtol : float
        Rank tolerance on singular values.

    Returns
    -------
    values : ndarray, shape (..., 5)
        O1..O5; NaN where the rank is below ``p``.
    rank : ndarray of int, shape (...)
    """
    lam = np.sort(np.clip(lam, 0.0, None), axis=-1)
    p = lam.shape[-1]
    rank = ranks(lam, rtol)
    full = rank == p
    s = spectrum_values(np.where(full[..., None], lam, 1.0), spectrum)
    smin, smax = s[..., 0], s[..., -1]
    values = np.stack([
        np.exp(np.mean(np.log(s), axis=-1)) / np.sqrt(p),
        smin / smax,
        smin,
        smin**2 / smax,
        1.0 / np.sum(1.0 / s, axis=-1),
    ], axis=-1)
    values[~full] = np.nan
    return values, rank


def single_criterion_from_sorted(lam: np.ndarray, column: int, spectrum: str = "singular",
                                 rtol: float = GRAM_RANK_RTOL) -> tuple[np.ndarray, np.ndarray]:
    """One index (``column`` 0..4 for O1..O5) from ascending eigenvalues ``(b, p)``.

    The fast path of the searches: ``lam`` must already be sorted ascending (as ``eigvalsh``
    returns it). Returns ``(values, rank)`` with NaN values where rank deficient.
    """
    lam = np.maximum(lam, 0.0)
    sv = np.sqrt(lam)
    p = lam.shape[1]
    full = sv[:, 0] > rtol * sv[:, -1]         # ascending: full rank iff s_min clears the tol
    if full.all():
        rank = np.full(lam.shape[0], p)
    else:
        rank = np.sum(sv > rtol * sv[:, -1:], axis=1)
        lam = np.where(full[:, None], lam, 1.0)
        sv = np.where(full[:, None], sv, 1.0)
    s = sv if spectrum == "singular" else lam
    smin, smax = s[:, 0], s[:, -1]
    if column == 0:
        v = np.exp(np.log(s).mean(axis=1)) / np.sqrt(p)
    elif column == 1:
        v = smin / smax
    elif column == 2:
        v = smin.copy()
    elif column == 3:
        v = smin * smin / smax
    else:
        v = 1.0 / (1.0 / s).sum(axis=1)
    v[~full] = np.nan
    return v, rank


def criterion_of_spectrum(lam: np.ndarray, column: int, spectrum: str = "singular",
                          rtol: float = GRAM_RANK_RTOL) -> float:
    """One index from the ascending eigenvalues ``(p,)`` of one information matrix.

    The scalar fast path of the gym environment; NaN when rank deficient.
    """
    smallest, largest = max(float(lam[0]), 0.0), max(float(lam[-1]), 0.0)
    if not np.sqrt(smallest) > rtol * np.sqrt(largest):
        return float("nan")
    s = np.sqrt(lam) if spectrum == "singular" else lam
    smin, smax = float(s[0]), float(s[-1])
    if column == 0:
        return float(np.exp(np.log(s).mean()) / np.sqrt(lam.size))
    if column == 1:
        return smin / smax
    if column == 2:
        return smin
    if column == 3:
        return smin * smin / smax
    return float(1.0 / (1.0 / s).sum())


def criterion_value(blocks: np.ndarray, criterion: str, spectrum: str = "singular",
                    rtol: float = GRAM_RANK_RTOL) -> float:
    """One index of the stacked blocks ``(n_poses, rows, p)`` (NaN if rank deficient)."""
    c = CRITERIA.index(check_criterion(criterion))
    lam = eigenvalues(information_matrices(blocks).sum(axis=0))
    values, _ = criteria_from_eigenvalues(lam, spectrum, rtol)
    return float(values[c])


def all_criteria(blocks: np.ndarray, spectrum: str = "singular",
                 rtol: float = GRAM_RANK_RTOL) -> tuple[dict[str, float], int]:
    """``({"O1": ..., ..., "O5": ...}, rank)`` of the stacked blocks ``(n_poses, rows, p)``."""
    lam = eigenvalues(information_matrices(blocks).sum(axis=0))
    values, rank = criteria_from_eigenvalues(lam, spectrum, rtol)
    return dict(zip(CRITERIA, map(float, values), strict=True)), int(rank)


def upper_bounds_from_rayleigh(d: np.ndarray, criterion: str, spectrum: str = "singular",
                               rtol: float = GRAM_RANK_RTOL) -> np.ndarray:
    """Upper bounds on an index from Rayleigh quotients in any orthonormal basis.

    If ``d[..., k] = v_k^T M' v_k`` for an orthonormal basis ``v_k``, then
    ``lambda_min(M') <= min d``, ``lambda_max(M') >= max d`` (Rayleigh), ``log det M' <=
    sum log d`` (Hadamard) and ``tr f(M') >= sum f(d)`` for convex ``f`` (Peierls). Each
    index is monotone in these, which gives a rigorous upper bound; ``-inf`` where ``M'`` is
    certainly rank deficient.

    Parameters
    ----------
    d : ndarray, shape (..., p)
        Rayleigh quotients.
    criterion, spectrum, rtol
        As in :func:`criteria_from_eigenvalues`.

    Returns
    -------
    ndarray, shape (...)
    """
    c = check_criterion(criterion)
    p = d.shape[-1]
    dpos = np.maximum(d, 1e-300)
    a = dpos.min(axis=-1)
    b = dpos.max(axis=-1)
    dead = ~(a > (rtol * rtol) * b)           # s_min <= rtol * s_max for certain
    singular = spectrum == "singular"
    if c == "O1":
        out = np.exp(np.log(dpos).mean(axis=-1) * (0.5 if singular else 1.0)) / np.sqrt(p)
    elif c == "O5":
        out = 1.0 / (1.0 / (np.sqrt(dpos) if singular else dpos)).sum(axis=-1)
    else:
        smin, smax = (np.sqrt(a), np.sqrt(b)) if singular else (a, b)
        out = smin / smax if c == "O2" else smin if c == "O3" else smin * smin / smax
    return np.where(dead, -np.inf, out)
