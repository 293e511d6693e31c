"""Shared machinery of the searches: input checks, the result object, candidate scoring.

A *problem* is a set of per-pose blocks ``(n_poses, rows_per_pose, n_params)``, a criterion
and a spectrum convention. Searches work on per-pose information matrices ``M_i = J_i^T J_i``;
a subset's information matrix is the sum of its members'.

Candidate moves (remove a pose, add one, swap two) are scored without computing every
candidate's spectrum: with the current ``M = V diag(lambda) V^T``, a candidate ``M'`` has
Rayleigh quotients ``d_k = v_k^T M' v_k = lambda_k -+ ||J_i v_k||^2``, which give a rigorous
upper bound on its index (:func:`study.identification.indices.upper_bounds_from_rayleigh`).
Candidates are then evaluated exactly (``eigvalsh``) in decreasing order of their bound until
no remaining bound can beat the best exact value.
The result is the same as evaluating every candidate;
ties go to the lowest pose index.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.errors import RankDeficientError
from sim.threads import limit_blas_threads
from study.identification.indices import (
    CRITERIA,
    GRAM_RANK_RTOL,
    check_criterion,
    check_spectrum,
    eigenvalues,
    information_matrices,
    ranks,
    single_criterion_from_sorted,
    upper_bounds_from_rayleigh,
)

log = logging.getLogger(__name__)

#: Candidates whose upper bound is within this relative margin of the best exact value are
#: still evaluated, so rounding in a tight bound cannot hide the true best.
BOUND_MARGIN = 1e-8


#: Largest magnitude of a block entry. The criteria take up to the fourth power of the
#: entries (O4 = s_min^2 / s_max on the eigenvalues of JᵀJ), which overflows float64 near
#: 1e77; beyond 1e50 is a unit mix-up, not a design.
MAX_BLOCK_ENTRY = 1e50
#: Smallest largest-magnitude of non-zero blocks: below it the inverse powers O5 and the
#: searches' gradients take of the information matrix (``lam ** -2`` of eigenvalues near
#: ``1e-12`` times the largest, entries to the power -4) overflow float64 near 1e-71.
MIN_BLOCK_SCALE = 1e-50


def check_blocks(blocks: Any) -> np.ndarray:
    """Validate blocks: a finite float array of shape ``(n_poses, rows_per_pose, n_params)``.

    Arrays must hold real numbers of at most 64 bits (long double, complex, boolean, text,
    object or structured arrays are refused rather than rounded or cast) with magnitudes up
    to :data:`MAX_BLOCK_ENTRY` (and, unless all zero, reaching :data:`MIN_BLOCK_SCALE`).
    """
    dtype = getattr(blocks, "dtype", None)
    if isinstance(dtype, np.dtype) and (dtype.kind not in "fiu" or
                                        (dtype.kind == "f" and dtype.itemsize > 8)):
        raise ValueError(f"blocks have dtype {dtype}; give real numbers as float64 "
                         "(array.astype(numpy.float64)): the searches compute in float64")
    try:
        arr = np.asarray(blocks, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("blocks must be a numeric array of shape (n_poses, rows_per_pose, "
                         "n_params)") from None
    if arr.ndim != 3:
        raise ValueError(f"blocks must have 3 dimensions (n_poses, rows_per_pose, n_params), "
                         f"got {arr.ndim} with shape {arr.shape}")
    if 0 in arr.shape:
        raise ValueError(f"blocks must not be empty, got shape {arr.shape}")
    bad = ~np.all(np.isfinite(arr), axis=(1, 2))
    if bad.any():
        raise ValueError(f"blocks contain NaN or inf at pose(s) {np.flatnonzero(bad)[:10].tolist()}"
                         " (0-based); remove or re-measure those poses")
    largest = float(np.max(np.abs(arr)))
    if largest > MAX_BLOCK_ENTRY:
        pose = int(np.argmax(np.max(np.abs(arr), axis=(1, 2))))
        raise ValueError(f"blocks reach {largest:.3g} (pose {pose}, 0-based), beyond "
                         f"{MAX_BLOCK_ENTRY:g}, where their information matrix overflows "
                         "float64; rescale them (lengths in m or mm, angles in rad)")
    if 0 < largest < MIN_BLOCK_SCALE:
        raise ValueError(f"blocks are at most {largest:.3g} in magnitude, below "
                         f"{MIN_BLOCK_SCALE:g}, where the inverse of their information matrix "
                         "overflows float64; rescale them (lengths in m or mm, angles in rad)")
    return arr


@dataclass
class SelectionResult:
    """What a search found.

    Attributes
    ----------
    search : str
        Search name.
    criterion : str
        ``"O1"`` .. ``"O5"``.
    spectrum : str
        ``"singular"`` or ``"gram"``.
    n_poses, k : int
        Pool size and subset size.
    selected : ndarray of int, shape (k,)
        Chosen pose positions (0-based), ascending.
    order : list of int
        Elimination: poses in the order removed. Greedy: poses in the order added. Others:
        the poses not selected, ascending.
    trace : list of float
        Criterion value after each step (elimination: after each removal, starting with the
        full pool; greedy: after each addition; exchange: start, then after each swap;
        random: best so far after each iteration; exhaustive: the optimum).
    value : float
        Criterion of the selected subset.
    rank : int
        Rank of the selected subset's Jacobian.
    seconds : float
        Wall time of the search.
    evaluations : int
        Number of spectra computed exactly.
    bound : float or None
        Certified upper bound on the best achievable value (O1, O3, O5), if computed.
    info : dict
        Search-specific details.
    """

    search: str
    criterion: str
    spectrum: str
    n_poses: int
    k: int
    selected: np.ndarray
    order: list[int]
    trace: list[float]
    value: float
    rank: int
    seconds: float
    evaluations: int = 0
    bound: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def removed(self) -> list[int]:
        """Poses not selected: in removal order for elimination, else ascending."""
        if self.search == "elimination":
            return list(self.order)
        return sorted(set(range(self.n_poses)) - set(self.selected.tolist()))

    @property
    def gap(self) -> float | None:
        """Relative optimality gap ``bound / value - 1``, if a bound is known.

        How much better than the returned subset the best one can be, relative to it: the
        one definition everywhere (``info["gap"]`` of the exact search is the same number).
        """
        if self.bound is None or not np.isfinite(self.bound) or self.value <= 0:
            return None
        return float(max(self.bound / self.value - 1.0, 0.0))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (0-based positions)."""
        return {
            "search": self.search, "criterion": self.criterion, "spectrum": self.spectrum,
            "n_poses": self.n_poses, "k": self.k,
            "selected": [int(i) for i in self.selected],
            "removed": [int(i) for i in self.removed],
            "order": [int(i) for i in self.order],
            "value": float(self.value), "rank": int(self.rank),
            "trace": [float(v) for v in self.trace],
            "seconds": float(self.seconds), "evaluations": int(self.evaluations),
            "bound": None if self.bound is None else float(self.bound),
            "gap": self.gap,
            **{key: self.info[key] for key in ("exact", "nodes") if key in self.info},
            **({"info": self.info} if self.info else {}),
        }


class Problem:
    """Blocks, their information matrices and the criterion, with exact and bound scoring.

    Parameters
    ----------
    blocks : array_like, shape (n_poses, rows_per_pose, n_params)
        Identification Jacobian blocks, used as given.
    criterion : str
        ``"O1"`` .. ``"O5"``.
    spectrum : str
        ``"singular"`` (default) or ``"gram"``.
    rtol : float
        Rank tolerance on singular values.
    """

    def __init__(self, blocks: Any, criterion: str = "O1", spectrum: str = "singular",
                 rtol: float = GRAM_RANK_RTOL) -> None:
        limit_blas_threads()
        self.blocks = check_blocks(blocks)
        self.criterion = check_criterion(criterion)
        self.spectrum = check_spectrum(spectrum)
        self.rtol = rtol
        self.column = CRITERIA.index(self.criterion)
        self.info = information_matrices(self.blocks)
        self.n_poses, self.rows, self.n_params = self.blocks.shape
        self.evaluations = 0

    def with_criterion(self, criterion: str) -> Problem:
        """A view of the same blocks and information matrices with another criterion."""
        other = object.__new__(Problem)
        other.__dict__.update(self.__dict__)
        other.criterion = check_criterion(criterion)
        other.column = CRITERIA.index(other.criterion)
        return other

    # --- checks -------------------------------------------------------------------------
    def check_k(self, k: Any) -> int:
        """Validate the subset size against the pool and the parameter count."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise ValueError(f"k must be an integer, got {k!r}")
        k = int(k)
        if k < 1:
            raise ValueError(f"k must be at least 1, got {k}")
        if k > self.n_poses:
            raise ValueError(f"k={k} is larger than the pool of {self.n_poses} poses; "
                             f"choose k <= {self.n_poses}")
        if k * self.rows < self.n_params:
            need = -(-self.n_params // self.rows)
            raise ValueError(f"k={k} is too small for full rank: {k} poses x {self.rows} rows "
                             f"< {self.n_params} parameters; choose k >= {need}")
        pool_rank = int(ranks(eigenvalues(self.info.sum(axis=0)), self.rtol))
        if pool_rank < self.n_params:
            raise RankDeficientError(f"rank-deficient design: the whole pool has rank "
                                     f"{pool_rank} < {self.n_params} parameters; drop "
                                     "unidentifiable parameters or add poses")
        return k

    # --- exact evaluation ---------------------------------------------------------------
    def evaluate(self, info_batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Criterion values and ranks of information matrices ``(b, p, p)``.

        Returns
        -------
        keys : ndarray, shape (b,)
            Criterion value, ``-inf`` where rank deficient (so maximising works).
        rank : ndarray of int, shape (b,)
        """
        lam = np.linalg.eigvalsh(info_batch)
        self.evaluations += lam.shape[0]
        v, rank = single_criterion_from_sorted(lam, self.column, self.spectrum, self.rtol)
        return np.where(np.isnan(v), -np.inf, v), rank

    def subset_info(self, subset: np.ndarray) -> np.ndarray:
        """Information matrix ``(p, p)`` of a subset of pose positions."""
        return self.info[np.asarray(subset, dtype=np.intp)].sum(axis=0)

    def value_of(self, subset: np.ndarray) -> tuple[float, int]:
        """``(value, rank)`` of a subset; the value is NaN when rank deficient."""
        keys, rank = self.evaluate(self.subset_info(subset)[None])
        value = float(keys[0])
        return (value if np.isfinite(value) else float("nan")), int(rank[0])

    def eig(self, info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues (ascending) and eigenvectors of one information matrix."""
        lam, vec = np.linalg.eigh(info)
        return lam, vec

    def projections(self, vectors: np.ndarray, poses: np.ndarray | None = None) -> np.ndarray:
        """``||J_i v_k||^2`` for poses ``i`` and eigenvectors ``v_k``: shape ``(n, p)``."""
        b = self.blocks if poses is None else self.blocks[poses]
        u = (b.reshape(-1, b.shape[2]) @ vectors).reshape(b.shape[0], b.shape[1], -1)
        return np.einsum("nrk,nrk->nk", u, u)    # one pass (a 2-D product, then the sum)

    def could_beat(self, base: np.ndarray, projected: np.ndarray, threshold: float,
                   ) -> np.ndarray | None:
        """Which candidates can exceed ``threshold``, by a bound cheaper than Rayleigh's; or None.

        For O1, each candidate's Rayleigh quotients are ``d_j = base + projected[j]`` and
        its Hadamard bound uses ``sum log d_j``; concavity gives ``log(base + x) <= log base
        + x / base`` for ``base > 0``, so ``sum log d_j <= sum log base + projected[j] @
        (1 / base)``: one matrix-vector product instead of ``p`` logarithms per candidate,
        and never below the Rayleigh bound, so a candidate it rules out cannot beat
        ``threshold``. None (no screening) for other criteria, a non-finite threshold or a
        ``base`` with an entry that is not positive.

        Parameters
        ----------
        base : ndarray, shape (p,)
            The Rayleigh quotients without the candidate.
        projected : ndarray, shape (c, p)
            Each candidate's own quotients.
        threshold : float
            The value a candidate must beat.
        """
        if self.criterion != "O1" or not np.isfinite(threshold) or not np.all(base > 1e-300):
            return None
        power = (0.5 if self.spectrum == "singular" else 1.0) / base.size
        log_bound = power * (np.log(base).sum() + projected @ (1.0 / base))
        limit = np.log(max(threshold, 1e-300) * np.sqrt(base.size))
        return log_bound >= limit - BOUND_MARGIN * max(1.0, abs(limit))

    def best_candidate(self, d: np.ndarray, build: Any) -> tuple[int, float, int, int]:
        """Best of many candidates, exactly, using Rayleigh upper bounds to skip most.

        Parameters
        ----------
        d : ndarray, shape (c, p)
            Rayleigh quotients of each candidate's information matrix.
        build : callable
            ``build(idx) -> (len(idx), p, p)`` information matrices of candidates ``idx``.

        Returns
        -------
        index : int
            Best candidate (lowest index among exact ties).
        key : float
            Its value (``-inf`` if every candidate is rank deficient).
        rank : int
            Its rank.
        n_exact : int
            How many candidates were evaluated exactly.
        """
        ub = upper_bounds_from_rayleigh(d, self.criterion, self.spectrum, self.rtol)
        order = _stable_top(-ub, LEADING)          # usually enough; all of them if not
        best_key, best_idx, best_rank = -np.inf, int(order[0]), 0
        start, chunk = 0, 4
        while start < ub.size:
            if start >= order.size:
                order = np.argsort(-ub, kind="stable")
            # a small relative margin absorbs rounding in bounds that are tight
            if start > 0 and ub[order[start]] < best_key - BOUND_MARGIN * abs(best_key):
                break
            idx = order[start:start + chunk]
            keys, rank = self.evaluate(build(idx))
            for j, key, r in zip(idx, keys, rank, strict=True):
                if key > best_key or (key == best_key and j < best_idx):
                    best_key, best_idx, best_rank = float(key), int(j), int(r)
            start += chunk
            chunk *= 2
        if not np.isfinite(best_key):
            # every bound is -inf or every candidate rank deficient: lowest index wins
            best_idx = int(np.min(order[:start])) if start else int(order[0])
        return best_idx, best_key, best_rank, start


#: Candidates ordered by bound up front (the first five chunks); the rest only if needed.
LEADING = 124


def _stable_top(values: np.ndarray, m: int) -> np.ndarray:
    """``np.argsort(values, kind="stable")[:m]``, without sorting everything."""
    if values.size <= 4 * m:
        return np.argsort(values, kind="stable")
    threshold = np.partition(values, m - 1)[m - 1]
    below = np.flatnonzero(values < threshold)
    ties = np.flatnonzero(values == threshold)[:m - below.size]
    chosen = np.concatenate([below, ties])
    return chosen[np.lexsort((chosen, values[chosen]))]
