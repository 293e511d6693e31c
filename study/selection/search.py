"""The search registry: every search by name, and :func:`select` over raw blocks.

:func:`run_search` is the one dispatch used by :func:`select`, the protocol, Monte-Carlo
trials, the env baselines and the CLI.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from study.choices import SEARCHES as SEARCHES
from study.selection.core import Problem, SelectionResult
from study.selection.elimination import elimination
from study.selection.exact import exact
from study.selection.exchange import exchange
from study.selection.exhaustive import exhaustive
from study.selection.greedy import greedy
from study.selection.multistart import multi_start
from study.selection.random_search import random_search
from study.selection.relaxation import BOUNDED_CRITERIA, relaxation_bound

#: Every search :func:`run_search` knows, in the order reports list them.


def check_search(search: str) -> str:
    """``search`` if it is known, else a one-line ``ValueError`` naming the choices."""
    if search not in SEARCHES:
        raise ValueError(f"unknown search {search!r}; choose one of {list(SEARCHES)}")
    return search


def run_search(problem: Problem, k: int, search: str, *, rng: np.random.Generator | None = None,
               iterations: int = 100, progress: bool = False, **options: Any
               ) -> SelectionResult:
    """Run one search by name on a :class:`Problem`.

    Parameters
    ----------
    problem : Problem
        Blocks, criterion and spectrum.
    k : int
        Subset size.
    search : str
        One of :data:`SEARCHES`.
    rng : numpy.random.Generator, optional
        Needed by ``random`` (and ``exchange`` with ``start="random"``).
    iterations : int
        Random subsets drawn by ``random``.
    progress : bool
        Progress bar (exhaustive and exact search).
    **options
        ``start``, ``max_swaps`` for exchange; ``starts`` for greedy and exchange (multi-start,
        needs ``rng``); ``max_subsets`` for exhaustive; ``time_limit``, ``node_limit`` for
        exact.
    """
    check_search(search)
    starts = options.pop("starts", 1)
    if starts != 1:
        if search not in ("greedy", "exchange"):
            raise ValueError(f"--starts applies to greedy and exchange, not {search}")
        return multi_start(problem, k, search, starts, rng, options.get("start", "greedy"))
    if search == "elimination":
        return elimination(problem, k)
    if search == "random":
        if rng is None:
            raise ValueError("random search needs a seeded numpy Generator (rng)")
        return random_search(problem, k, rng, iterations)
    if search == "exhaustive":
        return exhaustive(problem, k, progress=progress, **options)
    if search == "greedy":
        return greedy(problem, k)
    if search == "exact":
        return exact(problem, k, progress=progress, **options)
    return exchange(problem, k, rng, **options)


def select(blocks: Any, k: int, criterion: str = "O1", search: str = "elimination",
           rng: np.random.Generator | None = None, iterations: int = 100,
           spectrum: str = "singular", with_bound: bool = True, progress: bool = False,
           **options: Any) -> SelectionResult:
    """Choose ``k`` poses from blocks ``(n_poses, rows_per_pose, n_params)``.

    Parameters
    ----------
    blocks : array_like, shape (n_poses, rows_per_pose, n_params)
        Identification Jacobian blocks, used as given (weight and scale them beforehand).
    k : int
        Number of poses to keep.
    criterion : {"O1", "O2", "O3", "O4", "O5"}
        Index to maximise.
    search : {"elimination", "random", "exhaustive", "greedy", "exchange"}
        Search algorithm.
    rng : numpy.random.Generator, optional
        Needed by ``random`` (and ``exchange`` with ``start="random"``).
    iterations : int
        Random subsets drawn by ``random``.
    spectrum : {"singular", "gram"}
        Spectrum convention of the indices.
    with_bound : bool
        Also compute the certified relaxation bound (O1, O3, O5) and the gap.
    progress : bool
        Progress bar for the exhaustive search.
    **options
        Passed to the search (``start``, ``max_swaps`` for exchange; ``max_subsets`` for
        exhaustive).

    Returns
    -------
    SelectionResult
    """
    check_search(search)
    for name, flag in (("with_bound", with_bound), ("progress", progress)):
        if not isinstance(flag, bool | np.bool_):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    problem = Problem(blocks, criterion, spectrum)
    result = run_search(problem, k, search, rng=rng, iterations=iterations, progress=progress,
                        **options)
    if with_bound and problem.criterion in BOUNDED_CRITERIA and search != "exact":
        result.bound, _, details = relaxation_bound(problem, k)
        result.info["bound_seconds"] = details["seconds"]
        result.info["bound_certificate"] = details["certificate"]
    return result
