"""Forward greedy addition: from the empty set, add the pose that most improves the criterion.

While no candidate can complete the rank the criterion is undefined: the pose that most
raises the rank is added, ties broken by the largest sum of log non-zero eigenvalues (the
pseudo log-determinant), then by the lowest index. From the first step at which some
candidate gives full rank, the candidate with the best criterion is added.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from study.identification.indices import eigenvalues, ranks, single_criterion_from_sorted
from study.selection.core import Problem, SelectionResult


def _start_rank(problem: Problem, info: np.ndarray, candidates: np.ndarray) -> int:
    lam = eigenvalues(info[None] + problem.info[candidates])
    problem.evaluations += candidates.size
    rank = ranks(lam, problem.rtol)
    if rank.max() == problem.n_params:
        values, _ = single_criterion_from_sorted(lam, problem.column, problem.spectrum,
                                                 problem.rtol)
        return int(np.argmax(np.where(np.isnan(values), -np.inf, values)))
    smax = np.sqrt(lam.max(axis=1, keepdims=True))
    nonzero = np.sqrt(lam) > problem.rtol * smax
    pseudo = np.where(nonzero, np.log(np.where(nonzero, lam, 1.0)), 0.0).sum(axis=1)
    best = np.lexsort((np.arange(candidates.size), -pseudo, -rank))[0]
    return int(best)


def next_pose(problem: Problem, chosen: list[int], info: np.ndarray, rank: int) -> int:
    """The pose forward greedy addition takes next (see the module docstring).

    Parameters
    ----------
    problem : Problem
        Blocks and criterion.
    chosen : list of int
        Poses taken so far.
    info : ndarray, shape (p, p)
        Their information matrix.
    rank : int
        Its rank.

    Returns
    -------
    int
        Pose position to add.
    """
    available = np.ones(problem.n_poses, dtype=bool)
    available[chosen] = False
    candidates = np.flatnonzero(available)
    if rank < problem.n_params:
        return int(candidates[_start_rank(problem, info, candidates)])
    lam, vec = problem.eig(info)
    d = lam[None, :] + problem.projections(vec, candidates)

    def build(idx: np.ndarray) -> np.ndarray:
        return info[None] + problem.info[candidates[idx]]

    j, _, _, _ = problem.best_candidate(d, build)
    return int(candidates[j])


def greedy(problem: Problem, k: int, rng: np.random.Generator | None = None,
           first: Sequence[int] = ()) -> SelectionResult:
    """Forward greedy selection of ``k`` poses.

    Parameters
    ----------
    problem : Problem
        Blocks and criterion.
    k : int
        Poses to select.
    rng : numpy.random.Generator, optional
        Unused (deterministic); accepted for a uniform interface.
    first : sequence of int
        Poses taken before the greedy additions (a multi-start's seed); default none.

    Returns
    -------
    SelectionResult
        ``order`` lists poses in the order added; ``trace`` the value after each addition
        (NaN while rank deficient).
    """
    start_time = time.perf_counter()
    k = problem.check_k(k)
    evaluations0 = problem.evaluations
    p = problem.n_params
    chosen: list[int] = [int(i) for i in first]
    if len(set(chosen)) != len(chosen) or len(chosen) > k or any(
            not 0 <= i < problem.n_poses for i in chosen):
        raise ValueError(f"first poses must be at most k={k} distinct positions in "
                         f"[0, {problem.n_poses}), got {chosen}")
    info = problem.info[chosen].sum(axis=0) if chosen else np.zeros((p, p))
    trace: list[float] = []
    rank = problem.value_of(np.array(chosen))[1] if chosen else 0
    while len(chosen) < k:
        pose = next_pose(problem, chosen, info, rank)
        chosen.append(pose)
        info = info + problem.info[pose]
        value, rank = problem.value_of(np.array(chosen))
        trace.append(value)
    selected = np.sort(np.array(chosen))
    value, rank = problem.value_of(selected)
    return SelectionResult("greedy", problem.criterion, problem.spectrum, problem.n_poses, k,
                           selected, chosen, trace, value, rank,
                           time.perf_counter() - start_time, problem.evaluations - evaluations0)
