"""Exchange search (Fedorov-style swaps).

From a start subset, swap a member for a non-member while that improves the criterion; stop
when no single swap improves it.

Members are visited in ascending order; for each, the best replacement among all non-members
is found exactly (Rayleigh bounds skip most candidates) and taken if it improves the value by
more than ``IMPROVE_RTOL`` (so rounding cannot make it cycle). The result is never worse than
the start.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from study.selection.core import Problem, SelectionResult

IMPROVE_RTOL = 1e-10


def exchange(problem: Problem, k: int, rng: np.random.Generator | None = None,
             start: Any = "greedy", max_swaps: int = 100_000) -> SelectionResult:
    """Swap search from ``start``.

    Parameters
    ----------
    problem : Problem
        Blocks and criterion.
    k : int
        Subset size.
    rng : numpy.random.Generator, optional
        Draws the start subset when ``start="random"``.
    start : {"greedy", "random", "relaxation"} or array_like of int
        Start subset: the greedy solution, a random k-subset, the k largest weights of the
        convex relaxation (O1, O3, O5), or given positions.
    max_swaps : int
        Safety cap on the number of swaps.

    Returns
    -------
    SelectionResult
        ``trace`` holds the start value and the value after each swap; ``info`` has
        ``start`` (positions), ``start_value`` and ``swaps`` (pairs ``(out, in)``).
    """
    from study.selection.greedy import greedy

    start_time = time.perf_counter()
    k = problem.check_k(k)
    evaluations0 = problem.evaluations
    if isinstance(start, str) and start == "greedy":
        members = greedy(problem, k).selected.copy()
    elif isinstance(start, str) and start == "relaxation":
        from study.selection.relaxation import relaxation_bound

        _, weights, _ = relaxation_bound(problem, k)
        members = np.sort(np.argsort(-weights, kind="stable")[:k])
    elif isinstance(start, str) and start == "random":
        if rng is None:
            raise ValueError("exchange with start='random' needs a numpy Generator (rng)")
        members = np.sort(rng.choice(problem.n_poses, size=k, replace=False))
    elif isinstance(start, str):
        raise ValueError(f"unknown exchange start {start!r}; use 'greedy', 'random', "
                         "'relaxation' or ids")
    else:
        members = np.unique(np.asarray(start, dtype=np.intp))
        if members.size != k or members.min() < 0 or members.max() >= problem.n_poses:
            raise ValueError(f"exchange start must be {k} distinct positions in "
                             f"[0, {problem.n_poses}), got {np.asarray(start).tolist()}")
    start_members = members.copy()
    value, rank = problem.value_of(members)
    key = value if np.isfinite(value) else -np.inf
    trace = [value]
    swaps: list[tuple[int, int]] = []
    improved = True
    current = False                  # the spectrum and projections below are of `members`
    inside = np.zeros(problem.n_poses, dtype=bool)
    while improved and len(swaps) < max_swaps:
        improved = False
        for position in range(k):
            if not current:          # only a swap changes them: not recomputed per position
                info = problem.subset_info(members)
                inside[:] = False
                inside[members] = True
                outside_all = np.flatnonzero(~inside)
                lam, vec = problem.eig(info)
                projected = problem.projections(vec)           # every pose, (n, p)
                current = True
            if outside_all.size == 0:
                break
            leaving = members[position]
            base = info - problem.info[leaving]
            threshold = key + IMPROVE_RTOL * abs(key) if np.isfinite(key) else -np.inf
            rest = lam - projected[leaving]
            # only a candidate that can beat the threshold matters (the best is among them)
            screen = problem.could_beat(rest, projected[outside_all], threshold)
            outside = outside_all if screen is None else outside_all[screen]
            if outside.size == 0:
                continue
            d = rest[None, :] + projected[outside]

            def build(idx: np.ndarray, base: np.ndarray = base,
                      outside: np.ndarray = outside) -> np.ndarray:
                return base[None] + problem.info[outside[idx]]

            j, cand_key, cand_rank, _ = problem.best_candidate(d, build)
            if cand_key > threshold:
                entering = int(outside[j])
                swaps.append((int(leaving), entering))
                members[position] = entering
                key, rank = cand_key, cand_rank
                trace.append(float(key))
                improved = True
                current = False
        members = np.sort(members)
    members = np.sort(members)
    value, rank = problem.value_of(members)
    info_out = {"start": start_members.tolist(), "start_value": trace[0], "swaps": swaps}
    return SelectionResult("exchange", problem.criterion, problem.spectrum, problem.n_poses, k,
                           members, sorted(set(range(problem.n_poses)) - set(members.tolist())),
                           trace, value, rank, time.perf_counter() - start_time,
                           problem.evaluations - evaluations0, info=info_out)
