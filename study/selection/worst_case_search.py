"""GA's searches: exchange, elimination, random, exhaustive (the problem: :mod:`.worst_case`)."""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import numpy as np

from study.selection.accuracy import AccuracyDesign
from study.selection.core import Problem, SelectionResult
from study.selection.worst_case import (
    IMPROVE_RTOL,
    MAX_SUBSETS,
    WORST_CASE_SEARCHES,
    WorstCase,
    worst_value,
)


def worst_case_exchange(problem: WorstCase, k: int, start: Any = "ia",
                        rng: np.random.Generator | None = None,
                        max_swaps: int = 100_000) -> SelectionResult:
    """GA's exchange search from ``start``.

    Parameters
    ----------
    problem : WorstCase
        The pool and region.
    k : int
        Subset size.
    start : {"ia", "relaxation", "elimination", "random"} or array_like of int
        IA's exchange answer (from IA's greedy subset, or from its relaxation's k largest
        weights: GA then never ends worse than IA's choice), GA's elimination answer, a
        random k-subset (needs ``rng``) or given positions.
    rng : numpy.random.Generator, optional
        Draws the random start.
    max_swaps : int
        Safety cap on the number of swaps.

    Returns
    -------
    SelectionResult
        ``trace``: GA's value after the start and each swap (never falling); ``info``:
        ``start``, ``start_value``, ``swaps`` (pairs ``(out, in)``).
    """
    start_time, evaluations0 = time.perf_counter(), problem.evaluations
    k = problem.check_k(k)
    members = _start_subset(problem, k, start, rng)
    start_members = members.tolist()
    current = float(np.max(problem.errors(members)))
    trace: list[float] = [worst_value(current)]
    swaps: list[tuple[int, int]] = []
    members = _exchange_pass(problem, members, current, max_swaps, swaps, trace)
    info = {"start": start_members, "start_value": trace[0], "swaps": swaps}
    return problem.result("exchange", k, members,
                          sorted(set(range(problem.n_poses)) - set(members.tolist())),
                          trace, start_time, evaluations0, info)


def _exchange_pass(problem: WorstCase, members: np.ndarray, current: float, max_swaps: int,
                   swaps: list[tuple[int, int]], trace: list[float]) -> np.ndarray:
    """Swaps that lower the worst error ``current`` of ``members``, until none does.

    Each swap is appended to ``swaps`` and GA's value after it to ``trace``.
    """
    outside = np.setdiff1d(np.arange(problem.n_poses), members)
    improved = True
    while improved and len(swaps) < max_swaps and outside.size:
        improved = False
        for position in range(members.size):
            rest = np.delete(members, position)
            candidates = _swap_candidates(problem, rest, outside)
            j = int(np.argmin(candidates))
            threshold = current * (1.0 - IMPROVE_RTOL) if np.isfinite(current) else np.inf
            if not candidates[j] < threshold:
                continue
            trial = np.sort(np.append(rest, outside[j]))
            trial_errors = problem.errors(trial)
            trial_value = float(np.max(trial_errors))
            if not trial_value < threshold:          # the update's rounding: not taken
                continue
            swaps.append((int(members[position]), int(outside[j])))
            outside = np.sort(np.append(np.delete(outside, j), members[position]))
            members, current = trial, trial_value
            trace.append(worst_value(trial_value))
            improved = True
    return members


def _swap_candidates(problem: WorstCase, rest: np.ndarray, outside: np.ndarray) -> np.ndarray:
    """Worst ``e`` ``(c,)`` of ``rest`` plus each of ``outside``."""
    info_rest = problem.info[rest].sum(axis=0)
    lam = np.linalg.eigvalsh(info_rest)
    if lam[0] > 1e3 * problem.rtol**2 * max(lam[-1], 0.0):   # comfortably full rank
        inverse = np.linalg.inv(info_rest)
        rest_errors = problem.errors_of(info_rest[None])[0]
        return problem.updated_worst(inverse, rest_errors, outside, +1.0)
    # ``rest`` alone is (nearly) singular: every candidate's M directly
    return np.max(problem.errors_of(info_rest[None] + problem.info[outside]), axis=1)


def worst_case_elimination(problem: WorstCase, k: int) -> SelectionResult:
    """GA's elimination, from the whole pool down to ``k`` poses.

    Each step removes the pose whose removal raises the worst error least (ties: the lowest
    position).

    Returns
    -------
    SelectionResult
        ``order``: the poses in the order removed; ``trace``: the value of the whole pool,
        then after each removal.
    """
    start_time, evaluations0 = time.perf_counter(), problem.evaluations
    k = problem.check_k(k)
    members = np.arange(problem.n_poses)
    errors = problem.errors(members)
    if not np.all(np.isfinite(errors)):
        raise ValueError("the whole pool is rank deficient: no subset identifies every "
                         "parameter (choose a model with fewer parameters)")
    trace, order = [worst_value(float(np.max(errors)))], []
    while members.size > k:
        worst = problem.updated_worst(problem.inverse(members), errors, members, -1.0)
        j = int(np.argmin(worst))
        order.append(int(members[j]))
        members = np.delete(members, j)
        errors = problem.errors(members)
        if not np.all(np.isfinite(errors)):
            raise ValueError(f"every removal from {members.size + 1} poses leaves a rank "
                             f"deficient set: elimination cannot reach k={k} (give a larger k)")
        trace.append(worst_value(float(np.max(errors))))
    return problem.result("elimination", k, members, order, trace, start_time, evaluations0,
                          {})


def worst_case_random(problem: WorstCase, k: int, rng: np.random.Generator,
                      iterations: int = 100) -> SelectionResult:
    """The best of ``iterations`` random k-subsets by GA (ties: the first drawn)."""
    from study.selection.random_search import random_subsets

    start_time, evaluations0 = time.perf_counter(), problem.evaluations
    k = problem.check_k(k)
    if not isinstance(rng, np.random.Generator):
        raise ValueError("random search needs a numpy.random.Generator (rng)")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) \
            or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    subsets = random_subsets(problem.n_poses, k, int(iterations), rng)
    keys = np.array([worst_value(w) for w in _worst_of_subsets(problem, subsets)])
    best = int(np.argmax(keys))
    return problem.result("random", k, subsets[best],
                          sorted(set(range(problem.n_poses)) - set(subsets[best].tolist())),
                          [float(v) for v in np.maximum.accumulate(keys)], start_time,
                          evaluations0, {"values": [float(v) for v in keys]})


def worst_case_exhaustive(problem: WorstCase, k: int,
                          max_subsets: float = MAX_SUBSETS) -> SelectionResult:
    """Every k-subset by GA: the optimum (ties: the first in lexicographic order).

    Raises
    ------
    ValueError
        More subsets than ``max_subsets`` (the message gives the count).
    """
    start_time, evaluations0 = time.perf_counter(), problem.evaluations
    k = problem.check_k(k)
    count = math.comb(problem.n_poses, k)
    if count > max_subsets:
        raise ValueError(f"GA's exhaustive search of {k} of {problem.n_poses} would evaluate "
                         f"{count:.3g} subsets (limit {max_subsets:.3g}); use exchange or "
                         "raise --max-subsets")
    best_key, best = -1.0, None
    combos = itertools.combinations(range(problem.n_poses), k)
    while chunk := list(itertools.islice(combos, 4096)):
        subsets = np.array(chunk, dtype=np.intp)
        keys = np.array([worst_value(w) for w in _worst_of_subsets(problem, subsets)])
        j = int(np.argmax(keys))
        if keys[j] > best_key:
            best_key, best = float(keys[j]), subsets[j]
    assert best is not None
    result = problem.result("exhaustive", k, best,
                            sorted(set(range(problem.n_poses)) - set(best.tolist())),
                            [best_key], start_time, evaluations0, {"subsets": count})
    result.bound = result.value                   # every subset seen: proved optimal
    return result


def _worst_of_subsets(problem: WorstCase, subsets: np.ndarray) -> np.ndarray:
    from study.selection.subsets import stacked_information

    return np.max(problem.errors_of(stacked_information(problem.info, subsets)), axis=1)


def _start_subset(problem: WorstCase, k: int, start: Any,
                  rng: np.random.Generator | None) -> np.ndarray:
    from study.selection.exchange import exchange

    if isinstance(start, str) and start in ("ia", "relaxation"):
        ia = Problem(problem.blocks, "O5", "gram")
        first = "greedy" if start == "ia" else start
        return np.sort(exchange(ia, k, start=first).selected)
    if isinstance(start, str) and start == "elimination":
        return worst_case_elimination(problem, k).selected
    if isinstance(start, str) and start == "random":
        if rng is None:
            raise ValueError("GA's exchange with start='random' needs a numpy Generator (rng)")
        return np.sort(rng.choice(problem.n_poses, size=k, replace=False))
    if isinstance(start, str):
        raise ValueError(f"unknown exchange start {start!r}; use 'greedy', 'ia', "
                         "'elimination', 'relaxation', 'random' or ids")
    members = np.unique(np.asarray(start, dtype=np.intp))
    if members.size != k or members.min() < 0 or members.max() >= problem.n_poses:
        raise ValueError(f"exchange start must be {k} distinct positions in "
                         f"[0, {problem.n_poses}), got {np.asarray(start).tolist()}")
    return members


def select_worst_case(design: AccuracyDesign, k: int, search: str = "exchange", *,
                      rng: np.random.Generator | None = None, iterations: int = 100,
                      starts: int = 1, start: Any = "greedy", with_bound: bool = True,
                      max_subsets: float = MAX_SUBSETS) -> SelectionResult:
    """Choose ``k`` poses for the smallest predicted worst pose error over the region (GA).

    Parameters
    ----------
    design : AccuracyDesign
        The pool and region (IA's design).
    k : int
        Subset size.
    search : {"exchange", "elimination", "random", "exhaustive"}
        GA's search.
    rng : numpy.random.Generator, optional
        Random search's draws, and exchange's random starts.
    iterations : int
        Random subsets drawn by ``random``.
    starts : int
        Exchange: ``starts - 1`` runs from random subsets (generators spawned from ``rng``)
        besides the run(s) from ``start``; the best kept (ties: the earliest).
    start : str or array_like of int
        Exchange's start (:func:`worst_case_exchange`); ``"greedy"`` (the default) runs
        twice, from IA's exchange answer and from GA's elimination answer (a maximum has
        many local optima: either start alone was up to 9 % worse on a UR10 data set).
    with_bound : bool
        Attach the certified bound (:func:`study.selection.worst_case_bound
        .worst_case_bound`, ``>=`` GA's value of every k-subset).
    max_subsets : float
        Exhaustive search's limit.

    Returns
    -------
    SelectionResult
        ``criterion="GA"``; ``value`` is ``1 / predicted worst squared error`` (mm^-2).

    Raises
    ------
    ValueError
        An unknown or spectral-only search, a bad ``k``, ``starts`` or a missing ``rng``.
    """
    from study.selection.worst_case_bound import worst_case_bound

    if search not in WORST_CASE_SEARCHES:
        raise ValueError(f"GA (the predicted worst error, not a spectral index) is searched "
                         f"by {', '.join(WORST_CASE_SEARCHES)}, not {search!r}")
    if isinstance(starts, bool) or not isinstance(starts, int | np.integer) or starts < 1:
        raise ValueError(f"starts must be a positive integer, got {starts!r}")
    if starts > 1 and (search != "exchange" or rng is None):
        raise ValueError("--starts applies to GA's exchange and needs a seeded Generator")
    problem = WorstCase(design)
    if search == "exchange":
        t0 = time.perf_counter()
        first = ["ia", "elimination"] if isinstance(start, str) and start == "greedy" else [start]
        runs = [worst_case_exchange(problem, k, s, rng) for s in first]
        for stream in (rng.spawn(starts - 1) if starts > 1 and rng is not None else []):
            runs.append(worst_case_exchange(problem, k, "random", stream))
        best = int(np.argmax([r.value for r in runs]))
        result = runs[best]
        result.info.update({"runs": len(runs), "best_run": best,
                            "run_values": [float(r.value) for r in runs]})
        result.seconds = time.perf_counter() - t0
    elif search == "elimination":
        result = worst_case_elimination(problem, k)
    elif search == "random":
        if rng is None:
            raise ValueError("random search needs a seeded numpy Generator (rng)")
        result = worst_case_random(problem, k, rng, iterations)
    else:
        result = worst_case_exhaustive(problem, k, max_subsets)
    if with_bound and result.bound is None:
        result.bound, details = worst_case_bound(problem, k)
        result.info["bound_seconds"] = details["seconds"]
        result.info["bound_certificate"] = details["certificate"]
        result.info["bound_weightings"] = details["weightings"]
    return result
