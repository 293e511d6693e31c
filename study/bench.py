"""Benchmarks: medians over repeats, with a plain reference measured in the same run.

Each benchmark returns a :class:`BenchResult`; the CLI prints it. Machines here are shared
and noisy, so the numbers that matter are medians and the ratio against the reference.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim.kinematics import pose_and_jacobian, sample_joint_angles
from sim.parameters import Parameters, get_model
from sim.reference import jacobian_central_differences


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


def bench_kinematics(repeats: int = 21, n_poses: int = 1000, reference_repeats: int = 3,
                     seed: int = 0) -> BenchResult:
    """FK + analytic identification Jacobian for ``n_poses`` poses vs pose-by-pose differences.

    The reference evaluates the plain per-pose DH implementation (:mod:`sim.reference`)
    twice per parameter per pose (central differences, as the paper did), on the same poses.
    """
    q = sample_joint_angles(n_poses, np.random.default_rng(seed))
    params = Parameters.nominal().perturbed(np.random.default_rng(seed + 1))
    model = get_model("paper18")

    def fast() -> None:
        _, jac = pose_and_jacobian(q, params)
        jac[:, :, model.indices]

    fast_s = median_time(fast, repeats)
    ref_s = median_time(lambda: jacobian_central_differences(q, params), reference_repeats)
    result = BenchResult("kinematics")
    result.rows.append({
        "case": f"FK + analytic Jacobian, {n_poses} poses, 27 chain parameters",
        "median_s": fast_s, "reference_median_s": ref_s, "speedup": ref_s / fast_s,
        "target": "<= 0.020 s and >= 100x", "meets_target": fast_s <= 0.020 and
        ref_s / fast_s >= 100})
    result.notes.append(f"fast: median of {repeats} runs; reference: pose-by-pose central "
                        f"differences with sim.reference (plain DH), median of "
                        f"{reference_repeats} runs, same poses and parameters")
    return result


BENCHMARKS: dict[str, Callable[..., BenchResult]] = {"kinematics": bench_kinematics}
