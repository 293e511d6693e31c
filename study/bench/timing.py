"""Timing helpers of the benchmarks: the result record and the median of repeats."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class BenchResult:
    """Timings of one benchmark.

    Attributes
    ----------
    name : str
        Benchmark name.
    rows : list of dict
        One row per measured case: ``case``, ``median_s``, ``reference_median_s``,
        ``speedup`` (reference / fast), ``target`` and ``meets_target``.
    notes : list of str
        What was measured and against what.

    """

    name: str
    rows: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn`` after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))
