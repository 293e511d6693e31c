"""Multi-start greedy and exchange: independent seeded starts, the best result kept."""

from __future__ import annotations

import time

import numpy as np

from study.selection.core import Problem, SelectionResult
from study.selection.exchange import exchange
from study.selection.greedy import greedy


def multi_start(problem: Problem, k: int, search: str, starts: int,
                rng: np.random.Generator | None, first_start: object = "greedy",
                ) -> SelectionResult:
    """The best of ``starts`` runs of greedy or exchange.

    Run 0 is the plain search (greedy from nothing; exchange from ``first_start``, by default
    the greedy subset). Runs 1.. use independent Generators spawned from ``rng``: greedy seeded
    with one random pose, exchange from a random k-subset. Ties keep the earliest run.

    Parameters
    ----------
    problem : Problem
        Blocks and criterion.
    k : int
        Subset size.
    search : {"greedy", "exchange"}
        Which search.
    starts : int
        Number of runs (>= 1).
    rng : numpy.random.Generator, optional
        Needed when ``starts > 1``.
    first_start : object
        Exchange's start for run 0 (``"greedy"``, ``"relaxation"`` or positions).

    Returns
    -------
    SelectionResult
        The best run's, with ``info["starts"]`` (runs) and ``info["start_values"]`` (each
        run's final value) and ``info["best_start"]``.
    """
    if search not in ("greedy", "exchange"):
        raise ValueError(f"multi-start applies to greedy and exchange, not {search!r}")
    if isinstance(starts, bool) or not isinstance(starts, int | np.integer) or starts < 1:
        raise ValueError(f"starts must be a positive integer, got {starts!r}")
    if starts > 1 and rng is None:
        raise ValueError("multi-start needs a seeded numpy Generator (rng) for its starts")
    t0 = time.perf_counter()
    evaluations0 = problem.evaluations
    streams = rng.spawn(starts - 1) if starts > 1 and rng is not None else []
    runs = [greedy(problem, k) if search == "greedy" else
            exchange(problem, k, start=first_start)]
    for stream in streams:
        if search == "greedy":
            runs.append(greedy(problem, k, first=[int(stream.integers(problem.n_poses))]))
        else:
            runs.append(exchange(problem, k, stream, start="random"))
    values = [r.value if np.isfinite(r.value) else -np.inf for r in runs]
    best = int(np.argmax(values))
    result = runs[best]
    result.info.update({"starts": int(starts), "start_values": [float(v) for v in values],
                        "best_start": best})
    result.seconds = time.perf_counter() - t0
    result.evaluations = problem.evaluations - evaluations0
    return result
