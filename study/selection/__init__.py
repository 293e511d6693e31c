"""Pose selection on per-pose Jacobian blocks of any robot.

The paper's searches (elimination, random, exhaustive), stronger ones (greedy, exchange) and
a certified bound.

Use :func:`select` for one search, or the search functions directly with a :class:`Problem`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from study.selection.core import Problem, SelectionResult, check_blocks
from study.selection.elimination import elimination
from study.selection.exchange import exchange
from study.selection.exhaustive import exhaustive, exhaustive_all
from study.selection.greedy import greedy
from study.selection.random_search import random_search, random_subsets
from study.selection.relaxation import BOUNDED_CRITERIA, relaxation_bound

SEARCHES: tuple[str, ...] = ("elimination", "random", "exhaustive", "greedy", "exchange")

__all__ = [
    "BOUNDED_CRITERIA", "SEARCHES", "Problem", "SelectionResult", "check_blocks", "elimination",
    "exchange", "exhaustive", "exhaustive_all", "greedy", "random_search", "random_subsets",
    "relaxation_bound", "select",
]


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
    if search not in SEARCHES:
        raise ValueError(f"unknown search {search!r}; choose one of {list(SEARCHES)}")
    for name, flag in (("with_bound", with_bound), ("progress", progress)):
        if not isinstance(flag, bool | np.bool_):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    problem = Problem(blocks, criterion, spectrum)
    if search == "elimination":
        result = elimination(problem, k)
    elif search == "random":
        if rng is None:
            raise ValueError("random search needs a seeded numpy Generator (rng)")
        result = random_search(problem, k, rng, iterations)
    elif search == "exhaustive":
        result = exhaustive(problem, k, progress=progress, **options)
    elif search == "greedy":
        result = greedy(problem, k)
    else:
        result = exchange(problem, k, rng, **options)
    if with_bound and problem.criterion in BOUNDED_CRITERIA:
        result.bound, _, details = relaxation_bound(problem, k)
        result.info["bound_seconds"] = details["seconds"]
    return result
