"""Kernel benchmarks: kinematics with Jacobians, and the selection engine."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sim.kinematics import pose_and_jacobian, sample_joint_angles
from sim.parameters import Parameters, get_model
from sim.reference import jacobian_central_differences
from study.bench.timing import BenchResult, median_time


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


def _plain_criteria(stacked: np.ndarray) -> np.ndarray:
    """All five indices from numpy's SVD of stacked rows (the plain reference)."""
    s = np.linalg.svd(stacked, compute_uv=False)
    p = s.size
    return np.array([np.exp(np.log(s).mean()) / np.sqrt(p), s[-1] / s[0], s[-1],
                     s[-1] ** 2 / s[0], 1.0 / np.sum(1.0 / s)])


def _plain_exhaustive(blocks: np.ndarray, k: int) -> np.ndarray:
    import itertools

    best = np.full(5, -np.inf)
    for subset in itertools.combinations(range(blocks.shape[0]), k):
        best = np.maximum(best, _plain_criteria(blocks[list(subset)].reshape(-1,
                                                                             blocks.shape[2])))
    return best


def _plain_elimination(blocks: np.ndarray, k: int, column: int) -> list[int]:
    members = list(range(blocks.shape[0]))
    removed = []
    while len(members) > k:
        values = [_plain_criteria(blocks[[m for m in members if m != r]].reshape(
            -1, blocks.shape[2]))[column] for r in members]
        removed.append(members.pop(int(np.argmax(values))))
    return removed


def _plain_greedy_steps(blocks: np.ndarray, start: list[int], steps: int,
                        column: int) -> None:
    chosen = list(start)
    for _ in range(steps):
        rest = [i for i in range(blocks.shape[0]) if i not in set(chosen)]
        values = [_plain_criteria(blocks[[*chosen, j]].reshape(-1, blocks.shape[2]))[column]
                  for j in rest]
        chosen.append(rest[int(np.argmax(values))])


def bench_select(repeats: int = 21, seed: int = 0) -> BenchResult:
    """Selection searches vs a plain reference (stacked rows + numpy SVD per subset)."""
    import tracemalloc

    from study.identification.indices import CRITERIA
    from study.identification.jacobian import identification_jacobian
    from study.selection import Problem, elimination, exchange, exhaustive_all, greedy

    rng = np.random.default_rng(seed)
    result = BenchResult("select")

    blocks20 = identification_jacobian(sample_joint_angles(20, rng)).blocks
    problem = Problem(blocks20, "O1")
    fast = median_time(lambda: exhaustive_all(problem, 15), max(3, repeats // 4))
    ref = median_time(lambda: _plain_exhaustive(blocks20, 15), 1)
    result.rows.append({"case": "exhaustive 15 of 20, p = 18, all five criteria (one pass)",
                        "median_s": fast, "reference_median_s": ref, "speedup": ref / fast,
                        "target": "<= 0.2 s", "meets_target": fast <= 0.2})

    blocks100 = identification_jacobian(sample_joint_angles(100, rng)).blocks
    problems = [Problem(blocks100, c) for c in CRITERIA]
    fast = median_time(lambda: [elimination(p, 50) for p in problems], repeats)
    ref = median_time(lambda: [_plain_elimination(blocks100, 50, c) for c in range(5)], 1)
    result.rows.append({"case": "elimination 50 of 100, p = 18, all five criteria",
                        "median_s": fast, "reference_median_s": ref, "speedup": ref / fast,
                        "target": "<= 0.050 s", "meets_target": fast <= 0.050})

    blocks10k = identification_jacobian(sample_joint_angles(10_000, rng)).blocks
    big = Problem(blocks10k, "O1")
    timing: dict[str, Any] = {}

    def run_greedy() -> None:
        start = time.perf_counter()
        timing["selected"] = greedy(big, 50).selected
        timing["greedy"] = time.perf_counter() - start

    run_greedy()
    g_fast = timing["greedy"]
    start_ids = list(timing["selected"][:4])
    steps = 2
    t0 = time.perf_counter()
    _plain_greedy_steps(blocks10k, start_ids, steps, 0)
    g_ref = (time.perf_counter() - t0) / steps * 50
    result.rows.append({"case": "greedy, 50 of 10,000 candidates, O1", "median_s": g_fast,
                        "reference_median_s": g_ref, "speedup": g_ref / g_fast,
                        "target": "<= 10 s", "meets_target": g_fast <= 10})
    t0 = time.perf_counter()
    exchange(big, 50, start=timing["selected"])
    x_fast = time.perf_counter() - t0
    result.rows.append({"case": "exchange from the greedy start, 50 of 10,000, O1",
                        "median_s": x_fast, "reference_median_s": float("nan"),
                        "speedup": float("nan"), "target": "<= 10 s",
                        "meets_target": x_fast <= 10})
    result.notes.append("greedy/exchange: one run each (seconds-long); the greedy reference "
                        f"(every candidate's stacked SVD) is timed for {steps} steps and "
                        "scaled to 50 steps; exchange has no plain counterpart")

    blocks30 = identification_jacobian(sample_joint_angles(30, rng)).blocks
    peaks = []
    for limit in (100_000, 400_000):
        tracemalloc.start()
        exhaustive_all(Problem(blocks30), 15, limit=limit)
        peaks.append(tracemalloc.get_traced_memory()[1] / 2**20)
        tracemalloc.stop()
    result.rows.append({"case": "exhaustive C(30,15) = 155,117,520 subsets: peak memory (MB)"
                        " after 100k and 400k subsets",
                        "median_s": float("nan"), "reference_median_s": float("nan"),
                        "speedup": float("nan"), "peak_mb": peaks,
                        "target": "bounded (independent of the subsets examined)",
                        "meets_target": peaks[1] <= 1.1 * peaks[0] + 1})
    result.notes.append("exhaustive memory: tracemalloc peak of numpy allocations; chunks "
                        "of 16,384 subsets, so the peak stays flat however many are examined")
    return result
