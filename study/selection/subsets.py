"""Evaluate many explicit subsets at once.

An indicator-matrix GEMM gives the information matrices, then batched ``eigvalsh`` is split
over threads (LAPACK releases the GIL, so both cores work).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np

from study.identification.indices import criteria_from_eigenvalues, eigenvalues
from study.selection.core import Problem

#: Threads for batched eigenvalue problems (both cores of the target machine).
N_THREADS = max(1, min(4, os.cpu_count() or 1))
_MIN_PER_THREAD = 2048


@contextmanager
def threads_limited_to(count: int) -> Iterator[None]:
    """Within the block, batched eigenvalue problems use at most ``count`` threads.

    A Monte-Carlo or population worker runs one trial per core, so nested threads only
    compete: it wraps its trial in ``threads_limited_to(1)``. The previous count is restored
    on exit, also after an exception.
    """
    global N_THREADS
    if count < 1:
        raise ValueError(f"thread count must be at least 1, got {count}")
    previous = N_THREADS
    N_THREADS = min(previous, count)
    try:
        yield
    finally:
        N_THREADS = previous


def subset_information(problem: Problem, subsets: np.ndarray) -> np.ndarray:
    """Information matrices ``(c, p, p)`` of subsets given as positions ``(c, k)``."""
    return stacked_information(problem.info, subsets)


def stacked_information(info: np.ndarray, subsets: np.ndarray) -> np.ndarray:
    """Sums ``(c, p, p)`` of per-pose matrices ``info`` ``(n, p, p)`` over ``subsets`` ``(c, k)``.

    One indicator-matrix product (the exhaustive search's and GA's batches).
    """
    n, p, _ = info.shape
    indicator = np.zeros((subsets.shape[0], n))
    np.put_along_axis(indicator, subsets, 1.0, axis=1)
    return (indicator @ info.reshape(n, p * p)).reshape(-1, p, p)


def batched_eigenvalues(info: np.ndarray, threads: int | None = None,
                        min_per_thread: int = _MIN_PER_THREAD) -> np.ndarray:
    """``eigenvalues(info)`` for ``(c, p, p)``, split over threads when it pays.

    ``threads`` defaults to the module's :data:`N_THREADS` at call time (a Monte-Carlo
    worker lowers it to 1 with :func:`threads_limited_to`: one trial per core); a batch is
    split only when every thread gets at least ``min_per_thread`` matrices.
    """
    threads = N_THREADS if threads is None else threads
    c = info.shape[0]
    if threads <= 1 or c < 2 * min_per_thread:
        return eigenvalues(info)
    parts = np.array_split(info, threads)
    with ThreadPoolExecutor(threads) as pool:
        return np.concatenate(list(pool.map(eigenvalues, parts)))


def evaluate_subsets(problem: Problem, subsets: np.ndarray) -> np.ndarray:
    """All five index values ``(c, 5)`` of subsets ``(c, k)``; NaN where rank deficient."""
    lam = batched_eigenvalues(subset_information(problem, np.asarray(subsets, dtype=np.intp)))
    problem.evaluations += lam.shape[0]
    values, _ = criteria_from_eigenvalues(lam, problem.spectrum, problem.rtol)
    return values
