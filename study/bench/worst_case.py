"""``bench ga``: GA's Woodbury candidate screen against direct evaluation, and its searches."""

from __future__ import annotations

import time

import numpy as np

from study.bench.timing import BenchResult, median_time
from study.selection.accuracy import AccuracyDesign


def _designs(seed: int) -> tuple[dict[str, AccuracyDesign], list[str]]:
    """IA's designs of a 100-pose pool: the platform and, when installed, the UR10."""
    from sim.scenarios import get_scenario
    from study.env.robots import resolve_env_robot
    from study.selection.accuracy import POOL_CONVENTIONS, REGION_CONVENTIONS, accuracy_design

    designs: dict[str, AccuracyDesign] = {}
    notes: list[str] = []
    for name in ("platform", "ur10"):
        try:
            robot = resolve_env_robot(None if name == "platform" else name, None, None)
        except FileNotFoundError:
            notes.append("example-robot-data not installed: the UR10 rows are left out")
            continue
        q = robot.spread(100, seed, get_scenario("clean"))
        designs[name] = accuracy_design(robot.blocks(q, POOL_CONVENTIONS),
                                        robot.blocks(robot.accuracy_region(),
                                                     REGION_CONVENTIONS))
    return designs, notes


def bench_worst_case(repeats: int = 5, seed: int = 0) -> BenchResult:
    """One exchange position's 80 candidates, Woodbury vs direct; GA's exchange and bound."""
    from study.selection.worst_case import WorstCase
    from study.selection.worst_case_search import select_worst_case

    result = BenchResult("ga")
    designs, result.notes = _designs(seed)
    for name, design in designs.items():
        problem = WorstCase(design)
        members = np.arange(20)
        rest, outside = members[1:], np.arange(20, 100)
        inverse, errors = problem.inverse(rest), problem.errors(rest)
        info_rest = problem.info[rest].sum(axis=0)

        def woodbury(problem: WorstCase = problem, inverse: np.ndarray = inverse,
                     errors: np.ndarray = errors, outside: np.ndarray = outside) -> np.ndarray:
            return problem.updated_worst(inverse, errors, outside, +1.0)

        def direct(problem: WorstCase = problem, info_rest: np.ndarray = info_rest,
                   outside: np.ndarray = outside) -> np.ndarray:
            return np.max(problem.errors_of(info_rest[None] + problem.info[outside]), axis=1)

        agree = float(np.max(np.abs(woodbury() / direct() - 1.0)))
        fast, slow = median_time(woodbury, repeats), median_time(direct, repeats)
        result.rows.append({
            "case": f"GA, {name}: worst error of 19 poses plus each of 80 candidates "
                    f"({problem.n_region} region poses, {problem.n_params} parameters), "
                    f"Woodbury vs each covariance directly (agree to {agree:.1g})",
            "median_s": fast, "reference_median_s": slow, "speedup": slow / fast,
            "target": "faster than direct", "meets_target": fast < slow})
        t0 = time.perf_counter()
        found = select_worst_case(design, 20, "exchange")
        spent = time.perf_counter() - t0
        result.rows.append({
            "case": f"GA, {name}: exchange 20 of 100 (two starts) and its certified bound "
                    f"(gap {found.gap:.3g}, bound {found.info['bound_seconds']:.2g} s)",
            "median_s": spent, "reference_median_s": float("nan"), "speedup": float("nan"),
            "target": "<= 60 s", "meets_target": spent <= 60})
    result.notes.append("pools: 100 poses the tracker sees (seed 0, clean), IA's region "
                        "(the accuracy poses); one run of the whole search")
    return result
