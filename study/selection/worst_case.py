"""Choosing poses for the predicted worst pose error over a region (GA, G-optimal).

IA (:mod:`study.selection.accuracy`) chooses for the predicted *mean* squared pose error over
a region; GA chooses for its *maximum*: with the chosen poses' information ``M`` and the
region's weighted pose-error blocks ``A_w`` (mm, 1 deg = ``R`` mm), the predicted squared
pose error at region pose ``w`` is ``e_w = trace(A_w M^-1 A_w^T)`` (mm^2) and GA's value is
``1 / max_w e_w`` (mm^-2; ``sqrt(1 / value)`` is the predicted worst error in mm). It works
in IA's transformed coordinates (``B_i L^-T`` and ``A_w L^-T``, which give the same
``e_w`` and a better-conditioned ``M``).

A maximum over the region is not a function of ``M``'s spectrum, so the spectral searches'
Rayleigh screens and the branch and bound do not apply. GA has its own searches:

Its searches (:mod:`study.selection.worst_case_search`, :func:`select_worst_case`):

- ``exchange``: from a start, swap a member for the non-member that lowers the worst
  error most, while one lowers it by more than ``IMPROVE_RTOL``. By default it runs from
  two starts, IA's exchange answer (adding poses to a rank-deficient set has no worst case
  to compare; and so GA's answer is never worse by GA than IA's) and GA's elimination
  answer, and keeps the better.
  Each candidate's ``e`` comes from a Woodbury update of ``M^-1`` by its ``rows x rows``
  block; every accepted swap is re-evaluated from scratch, so rounding never accumulates
  and the trace never rises;
- ``elimination``: from the whole pool, remove the pose whose removal raises the worst
  error least (Woodbury downdates), until ``k`` are left;
- ``random``: the best of ``iterations`` random subsets;
- ``exhaustive``: every subset (small pools: it evaluates each ``M^-1`` over the region).

Every answer carries a certified bound (:mod:`study.selection.worst_case_bound`): for any
weighting ``lambda`` of the region's poses, ``max_w e_w >= sum_w lambda_w e_w``, IA's
criterion for the weighted region, so IA's certified relaxation bound for it bounds GA's
value; weightings are moved towards the tightest (the minimax relaxation's). Uniform
weights give IA's own bound, loose by the region's spread of errors (0.33-0.69 of GA's
value on the examples); the weighted one was 0.04-0.30 there. Exhaustive search closes it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from sim.threads import limit_blas_threads
from study.identification.indices import GRAM_RANK_RTOL, ranks
from study.selection.accuracy import AccuracyDesign, transformed_blocks
from study.selection.core import SelectionResult

#: GA's searches; greedy and exact are the spectral searches' only.
WORST_CASE_SEARCHES: tuple[str, ...] = ("exchange", "elimination", "random", "exhaustive")
#: A swap is taken only if it lowers the worst squared error by more than this, relative.
IMPROVE_RTOL = 1e-10
#: Largest subset count of GA's exhaustive search (each subset is one ``M^-1`` over the
#: region: about 1e4-1e5 subsets a second).
MAX_SUBSETS = 10**7
#: Candidates whose updates are computed at once (bounds the ``(c, region rows, rows)``
#: temporaries to a few tens of MB).
_CHUNK_ELEMENTS = 4_000_000


class WorstCase:
    """GA's problem: the pool's and the region's transformed blocks.

    Parameters
    ----------
    design : AccuracyDesign
        IA's design of the pool and region (:func:`study.selection.accuracy.accuracy_design`).
    rtol : float
        A subset whose ``M`` has a singular value (square root of an eigenvalue) below
        ``rtol`` times its largest is rank deficient (value 0), as for the indices
        (:func:`study.identification.indices.ranks`).
    """

    def __init__(self, design: AccuracyDesign, rtol: float = GRAM_RANK_RTOL) -> None:
        limit_blas_threads()
        self.design = design
        self.blocks = np.asarray(design.blocks, dtype=float)            # (n, rows, p)
        self.n_poses, self.rows, self.n_params = self.blocks.shape
        region = transformed_blocks(design.region, design.factor)       # (w, rows, p)
        self.n_region = region.shape[0]
        self.region_rows = region.reshape(-1, self.n_params)           # (w rows, p)
        self.info = np.einsum("nrp,nrq->npq", self.blocks, self.blocks)
        self.rtol = rtol
        self.evaluations = 0

    def check_k(self, k: Any) -> int:
        """``k`` if it is an integer from the parameter count to the pool size."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise ValueError(f"k must be an integer, got {k!r}")
        k = int(k)
        if k > self.n_poses:
            raise ValueError(f"k={k} is larger than the pool ({self.n_poses} poses); "
                             "give k <= the pool size")
        if k * self.rows < self.n_params:
            raise ValueError(f"k={k} poses give {k * self.rows} rows for {self.n_params} "
                             f"parameters: GA needs k >= {math.ceil(self.n_params / self.rows)}")
        return k

    def errors(self, subset: Any) -> np.ndarray:
        """Predicted squared pose error ``(w,)`` (mm^2) at each region pose; inf if singular."""
        return self.errors_of(self.info[np.asarray(subset, dtype=np.intp)].sum(axis=0)[None])[0]

    def errors_of(self, info: np.ndarray) -> np.ndarray:
        """``e`` ``(c, w)`` of information matrices ``(c, p, p)``; inf rows where singular."""
        return self._errors_and_ranks(info)[0]

    def _errors_and_ranks(self, info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`errors_of` and each matrix's rank ``(c,)`` from one eigendecomposition."""
        self.evaluations += info.shape[0]
        per = max(1, _CHUNK_ELEMENTS // (self.region_rows.size))
        out = np.empty((info.shape[0], self.n_region))
        rank = np.empty(info.shape[0], dtype=int)
        for lo in range(0, info.shape[0], per):
            lam, vec = np.linalg.eigh(info[lo:lo + per])
            rank[lo:lo + per] = ranks(lam, self.rtol)
            singular = rank[lo:lo + per] < self.n_params
            lam = np.where(singular[:, None], 1.0, lam)
            projected = (self.region_rows @ vec) ** 2 / lam[:, None, :]
            e = projected.sum(axis=2).reshape(-1, self.n_region, self.rows).sum(axis=2)
            e[singular] = np.inf
            out[lo:lo + per] = e
        return out, rank

    def value_of(self, subset: Any) -> tuple[float, int]:
        """GA's value ``1 / max_w e_w`` (mm^-2; 0 if rank deficient) and the rank of ``M``."""
        info = self.info[np.asarray(subset, dtype=np.intp)].sum(axis=0)
        errors, rank = self._errors_and_ranks(info[None])
        return worst_value(float(np.max(errors[0]))), int(rank[0])

    def updated_worst(self, inverse: np.ndarray, errors: np.ndarray, candidates: np.ndarray,
                      sign: float) -> np.ndarray:
        """Worst ``e`` ``(c,)`` after adding (``sign=+1``) or removing (-1) each candidate.

        ``inverse`` is the current ``M^-1`` ``(p, p)`` and ``errors`` its ``e`` ``(w,)``.
        Woodbury: ``e'_w = e_w - sign * sum_rows diag(G (I + sign T P T^T)^-1 G^T)`` with
        ``G = A P T^T``. A removal that leaves ``M`` singular gives inf.
        """
        out = np.empty(candidates.size)
        q = self.region_rows @ inverse                                   # (w rows, p)
        per = max(1, _CHUNK_ELEMENTS // max(1, q.shape[0] * self.rows))
        eye = np.eye(self.rows)
        for lo in range(0, candidates.size, per):
            t = self.blocks[candidates[lo:lo + per]]                     # (c, rows, p)
            c = t.shape[0]
            g = (t.reshape(c * self.rows, -1) @ q.T).reshape(c, self.rows, -1)  # (c, rows, wr)
            k = eye + sign * (t @ inverse @ t.transpose(0, 2, 1))
            lam_k = np.linalg.eigvalsh(k)
            bad = lam_k[:, 0] <= self.rtol**2 * np.maximum(lam_k[:, -1], 1.0)
            k[bad] = eye
            solved = np.linalg.inv(k) @ g          # rows x rows each: inverted, then one product
            drop = np.sum(g * solved, axis=1).reshape(-1, self.n_region, self.rows).sum(axis=2)
            worst = np.max(errors[None, :] - sign * drop, axis=1)
            worst[bad] = np.inf
            out[lo:lo + per] = worst
        return out

    def inverse(self, subset: np.ndarray) -> np.ndarray:
        """``M^-1`` ``(p, p)`` of a full-rank subset."""
        return np.linalg.inv(self.info[subset].sum(axis=0))

    def result(self, search: str, k: int, selected: np.ndarray, order: list[int],
               trace: list[float], start_time: float, evaluations0: int,
               info: dict[str, Any]) -> SelectionResult:
        """A :class:`SelectionResult` of GA (criterion ``"GA"``, value recomputed)."""
        selected = np.sort(np.asarray(selected, dtype=np.intp))
        value, rank = self.value_of(selected)
        return SelectionResult(search, "GA", "gram", self.n_poses, k, selected, order,
                               trace, value, rank, time.perf_counter() - start_time,
                               self.evaluations - evaluations0, info=info)


def worst_value(worst: float) -> float:
    """GA's value ``1 / worst`` (mm^-2) of a worst squared error (0 if infinite)."""
    return 1.0 / worst if np.isfinite(worst) and worst > 0 else 0.0


def check_trial_searches(searches: tuple[str, ...]) -> None:
    """A one-line ``ValueError`` unless a Monte-Carlo trial can search GA by ``searches``.

    Exhaustive search is refused there too: it evaluates every subset over the region
    (about 20-40 s for the platform's 15 of 20).
    """
    other = [s for s in searches if s not in WORST_CASE_SEARCHES or s == "exhaustive"]
    if other:
        raise ValueError(f"GA is searched by exchange, elimination and random here (not "
                         f"{', '.join(other)}: no spectral search applies, and its exhaustive "
                         "search evaluates every subset over the region); drop them from the "
                         "searches or GA from the criteria")
