"""Benchmarks: medians over repeats, with a plain reference measured in the same run.

Each benchmark returns a :class:`~study.bench.timing.BenchResult`; the CLI prints it.
Machines here are shared and noisy, so the numbers that matter are medians and the ratio
against the reference.
"""

from __future__ import annotations

from collections.abc import Callable

from study.bench.kernels import bench_kinematics, bench_select
from study.bench.pipeline import (
    bench_adequacy,
    bench_calibrate,
    bench_env,
    bench_montecarlo,
    bench_sim,
    bench_zscores,
)
from study.bench.render import bench_render
from study.bench.search import bench_exact, bench_multistart, bench_threads
from study.bench.timing import BenchResult, median_time
from study.bench.worst_case import bench_worst_case

#: Every benchmark by the name ``python -m study bench NAME`` takes.
BENCHMARKS: dict[str, Callable[..., BenchResult]] = {
    "kinematics": bench_kinematics, "select": bench_select, "calibrate": bench_calibrate,
    "sim": bench_sim, "montecarlo": bench_montecarlo, "env": bench_env, "zscores": bench_zscores,
    "exact": bench_exact, "multistart": bench_multistart, "threads": bench_threads,
    "adequacy": bench_adequacy, "render": bench_render, "ga": bench_worst_case,
}

__all__ = ["BENCHMARKS", "BenchResult", "median_time"]
