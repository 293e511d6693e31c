"""Elimination search (the paper's).

Remove, one at a time, the pose whose removal leaves the highest criterion, until ``k``
remain. Ties go to the lowest pose index.
"""

from __future__ import annotations

import time

import numpy as np

from study.selection.core import Problem, SelectionResult


def elimination(problem: Problem, k: int, rng: np.random.Generator | None = None,
                ) -> SelectionResult:
    """Backward elimination from the whole pool.

    Parameters
    ----------
    problem : Problem
        Blocks ``(n_poses, rows, p)`` and criterion.
    k : int
        Poses to keep.
    rng : numpy.random.Generator, optional
        Unused (the search is deterministic); accepted for a uniform interface.

    Returns
    -------
    SelectionResult
        ``order`` lists the removed poses in removal order; ``trace`` starts with the value
        of the whole pool and has one entry per removal.
    """
    start_time = time.perf_counter()
    k = problem.check_k(k)
    evaluations0 = problem.evaluations
    members = np.arange(problem.n_poses)
    info = problem.info.sum(axis=0)
    value, rank = problem.value_of(members)
    trace, removed = [value], []
    flat = problem.blocks.reshape(-1, problem.n_params)
    while members.size > k:
        lam, vec = problem.eig(info)
        # ||J_i v_k||^2 for every pose at once (one GEMM), then the members' rows
        u = (flat @ vec).reshape(problem.n_poses, problem.rows, -1)
        d = lam[None, :] - np.einsum("nrk,nrk->nk", u, u)[members]

        def build(idx: np.ndarray, info: np.ndarray = info,
                  members: np.ndarray = members) -> np.ndarray:
            return info[None] - problem.info[members[idx]]

        j, key, rank, _ = problem.best_candidate(d, build)
        removed.append(int(members[j]))
        info = info - problem.info[members[j]]
        members = np.delete(members, j)
        trace.append(float(key) if np.isfinite(key) else float("nan"))
    value, rank = problem.value_of(members)
    return SelectionResult("elimination", problem.criterion, problem.spectrum,
                           problem.n_poses, k, members.copy(), removed, trace, value, rank,
                           time.perf_counter() - start_time,
                           problem.evaluations - evaluations0)
