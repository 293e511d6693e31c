"""Exhaustive search (the paper's): every k-subset, streamed in chunks of bounded size.

Subsets are enumerated in lexicographic order (``itertools.combinations``); among exact ties
the first (lexicographically smallest) wins. Memory is bounded by the chunk size, whatever
the number of subsets. One spectrum per subset gives all five indices, so
:func:`exhaustive_all` finds the optimum of every criterion in one pass.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Iterator

import numpy as np
from tqdm.auto import tqdm

from study.identification.indices import CRITERIA
from study.selection.core import Problem, SelectionResult
from study.selection.subsets import evaluate_subsets

log = logging.getLogger(__name__)

#: Subsets per chunk: 16,384 x 18 x 18 doubles = 42 MB of information matrices.
CHUNK = 16_384
#: Largest subset count searched unless ``max_subsets`` says otherwise (about 1.5 h at the
#: measured ~2e5 subsets/s on two cores).
MAX_SUBSETS = 10**9
#: Subsets per second assumed for the time estimate of a refused search (measured, 2 cores).
SUBSETS_PER_SECOND = 2e5


def _chunks(n: int, k: int, chunk: int) -> Iterator[np.ndarray]:
    combos = itertools.combinations(range(n), k)
    while True:
        flat = np.fromiter(itertools.chain.from_iterable(itertools.islice(combos, chunk)),
                           dtype=np.intp)
        if flat.size == 0:
            return
        yield flat.reshape(-1, k)


def exhaustive_all(problem: Problem, k: int, criteria: tuple[str, ...] = CRITERIA,
                   progress: bool = False, chunk: int = CHUNK, limit: int | None = None,
                   max_subsets: float = MAX_SUBSETS) -> dict[str, SelectionResult]:
    """Optimal k-subset for each criterion from one pass over all subsets.

    Parameters
    ----------
    problem : Problem
        Blocks (its own criterion is ignored here).
    k : int
        Subset size.
    criteria : tuple of str
        Which optima to report.
    progress : bool
        Show a tqdm progress bar.
    chunk : int
        Subsets per batch (bounds the memory).
    limit : int, optional
        Examine only the first ``limit`` subsets (for memory benchmarks; the result is then
        not the optimum and ``info["exact"]`` is False).
    max_subsets : float
        Refuse to start when more subsets than this would be examined (``inf`` to allow any).

    Raises
    ------
    ValueError
        More subsets than ``max_subsets``: the message gives the count, the estimated time and
        the searches that scale.

    Returns
    -------
    dict
        ``{criterion: SelectionResult}``; ``info["subsets"]`` is the number examined and
        ``info["initial_value"]`` the value of the first subset (the first k poses).
    """
    start_time = time.perf_counter()
    k = problem.check_k(k)
    total = math.comb(problem.n_poses, k)
    examined = total if limit is None else min(total, limit)
    if examined > max_subsets:
        hours = examined / SUBSETS_PER_SECOND / 3600
        raise ValueError(f"exhaustive search of C({problem.n_poses},{k}) = {examined:.3g} "
                         f"subsets would take about {hours:.3g} h (limit {max_subsets:.3g} "
                         "subsets); use elimination, greedy or exchange, or raise the limit "
                         "(--max-subsets)")
    if examined > 10**8:
        log.warning("exhaustive search over %d subsets; this will take a while", examined)
    columns = [CRITERIA.index(c.upper()) for c in criteria]
    best_key = np.full(len(columns), -np.inf)
    best_subset = [np.arange(k)] * len(columns)
    evaluations0 = problem.evaluations
    first_values = None
    bar = tqdm(total=examined, desc=f"exhaustive C({problem.n_poses},{k})", unit="subset",
               disable=not progress, leave=False)
    seen = 0
    for subsets in _chunks(problem.n_poses, k, chunk):
        if seen >= examined:
            break
        subsets = subsets[:examined - seen]
        seen += subsets.shape[0]
        values = evaluate_subsets(problem, subsets)
        if first_values is None:
            first_values = values[0]
        keys = np.where(np.isnan(values), -np.inf, values)[:, columns]
        arg = np.argmax(keys, axis=0)
        for c, a in enumerate(arg):
            if keys[a, c] > best_key[c]:
                best_key[c] = keys[a, c]
                best_subset[c] = subsets[a].copy()
        bar.update(subsets.shape[0])
    bar.close()
    seconds = time.perf_counter() - start_time
    assert first_values is not None          # at least one chunk was evaluated
    out = {}
    for c, crit in enumerate(criteria):
        value, rank = problem.with_criterion(crit).value_of(best_subset[c])
        out[crit.upper()] = SelectionResult(
            "exhaustive", crit.upper(), problem.spectrum, problem.n_poses, k, best_subset[c],
            sorted(set(range(problem.n_poses)) - set(best_subset[c].tolist())), [value],
            value, rank, seconds, problem.evaluations - evaluations0,
            info={"subsets": seen, "exact": seen == total,
                  "initial_value": float(first_values[columns[c]])})
    return out


def exhaustive(problem: Problem, k: int, rng: np.random.Generator | None = None,
               progress: bool = False, max_subsets: float = MAX_SUBSETS) -> SelectionResult:
    """Optimal k-subset for the problem's criterion (see :func:`exhaustive_all`)."""
    return exhaustive_all(problem, k, (problem.criterion,), progress,
                          max_subsets=max_subsets)[problem.criterion]
