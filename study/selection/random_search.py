"""Random search (the paper's): the best of ``iterations`` uniformly random k-subsets."""

from __future__ import annotations

import time

import numpy as np

from study.selection.core import Problem, SelectionResult
from study.selection.subsets import evaluate_subsets


def random_subsets(n_poses: int, k: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` uniformly random k-subsets of ``range(n_poses)``, each sorted: ``(count, k)``."""
    return np.sort(np.argsort(rng.random((count, n_poses)), axis=1)[:, :k], axis=1)


def random_search(problem: Problem, k: int, rng: np.random.Generator,
                  iterations: int = 100) -> SelectionResult:
    """Best of ``iterations`` random subsets (ties: the first drawn).

    Parameters
    ----------
    problem : Problem
        Blocks and criterion.
    k : int
        Subset size.
    rng : numpy.random.Generator
        The only source of randomness.
    iterations : int
        Number of random subsets drawn.

    Returns
    -------
    SelectionResult
        ``trace`` is the best value so far after each draw; ``info["values"]`` every draw's.
    """
    start_time = time.perf_counter()
    k = problem.check_k(k)
    if not isinstance(rng, np.random.Generator):
        raise ValueError("random search needs a numpy.random.Generator (rng)")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
        raise TypeError(f"iterations must be an integer, got {iterations!r}")
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    evaluations0 = problem.evaluations
    subsets = random_subsets(problem.n_poses, k, iterations, rng)
    keys = evaluate_subsets(problem, subsets)[:, problem.column]
    keys = np.where(np.isnan(keys), -np.inf, keys)
    best = int(np.argmax(keys))
    selected = subsets[best].copy()
    value, rank = problem.value_of(selected)
    trace = np.maximum.accumulate(keys)
    return SelectionResult("random", problem.criterion, problem.spectrum, problem.n_poses, k,
                           selected,
                           sorted(set(range(problem.n_poses)) - set(selected.tolist())),
                           [float(v) if np.isfinite(v) else float("nan") for v in trace],
                           value, rank, time.perf_counter() - start_time,
                           problem.evaluations - evaluations0,
                           info={"values": [float(v) if np.isfinite(v) else None for v in keys]})
