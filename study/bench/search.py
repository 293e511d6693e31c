"""Search benchmarks: exact selection, multi-start exchange, and BLAS threads under load."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import numpy as np

from study.bench.timing import BenchResult

if TYPE_CHECKING:
    from study.selection import Problem

#: A seconds-long selection job for the thread benchmark: exchange, 2,000 -> 30.
EXCHANGE_JOB = """
import time, numpy as np
from sim.kinematics import sample_joint_angles
from study.identification.jacobian import identification_jacobian
from study.selection import Problem, exchange
problem = Problem(identification_jacobian(sample_joint_angles(2000,
                  np.random.default_rng(5))).blocks, "O1")
start = time.perf_counter()
exchange(problem, 30, np.random.default_rng(6), start="random")
print(time.perf_counter() - start)
"""
#: One Monte-Carlo trial of case A (5 criteria x 3 searches) in this process.
TRIAL_JOB = """
import time
from typing import TYPE_CHECKING
from study.experiments.trials import TrialSpec
spec = TrialSpec(scenario="paper", pool=20, k=15, searches=("elimination", "random",
                 "exhaustive"))
spec.run(0, 1)
start = time.perf_counter()
spec.run(1, 1)
print(time.perf_counter() - start)
"""


def _paper_problem(pool: int, seed: int, criterion: str = "O1") -> Problem:
    from sim.dataset import encoder_angles
    from sim.simulate import simulate_pools
    from study.identification.conventions import get_conventions
    from study.selection import Problem

    conventions = get_conventions("paper")
    (table,), _ = simulate_pools("paper", [pool], seed)
    return Problem(conventions.blocks(encoder_angles(table)).blocks, criterion,
                   conventions.spectrum)


def arm_problems(name: str, pool: int, seed: int) -> dict[str, Problem]:
    """O1 (paper conventions) and IA problems on a pool of poses a serial robot's tracker sees."""
    from sim.scenarios import get_scenario
    from study.env.robots import resolve_env_robot
    from study.identification.conventions import get_conventions
    from study.selection import Problem
    from study.selection.accuracy import POOL_CONVENTIONS, REGION_CONVENTIONS, accuracy_design

    robot = resolve_env_robot(name, None, None)
    q = robot.spread(pool, seed, get_scenario("clean"))
    conventions = get_conventions("paper")
    design = accuracy_design(robot.blocks(q, POOL_CONVENTIONS),
                             robot.blocks(robot.accuracy_region(), REGION_CONVENTIONS))
    return {"O1": Problem(robot.blocks(q, conventions), "O1", conventions.spectrum),
            "IA": Problem(design.blocks, "O5", "gram")}


def _arm_rows(time_limit: float, seed: int) -> tuple[list[dict], list[str]]:
    """Exact search, 20 of 100, on the UR10 and the Panda (when example-robot-data is here)."""
    from study.selection import exact

    rows: list[dict] = []
    try:
        problems = {name: arm_problems(name, 100, seed) for name in ("ur10", "panda")}
    except FileNotFoundError:
        return rows, ["example-robot-data not installed: the UR10 and Panda rows are left out"]
    for name, by_criterion in problems.items():
        for criterion, problem in by_criterion.items():
            t0 = time.perf_counter()
            found = exact(problem, 20, time_limit=time_limit)
            spent = time.perf_counter() - t0
            gap = found.info["gap"]
            verdict = "proved optimal" if found.info["exact"] else "stopped"
            rows.append({"case": f"exact {criterion}, 20 of 100, {name} ({problem.n_params} base "
                                 f"parameters): {verdict}, gap {100 * gap:.3g} %, "
                                 f"{found.info['nodes']} nodes",
                         "median_s": spent, "reference_median_s": float("nan"),
                         "speedup": float("nan"),
                         "target": "proved, or certified gap <= 0.1 %, within 60 s",
                         "meets_target": spent <= time_limit * 1.1 and gap <= 1e-3})
    return rows, ["arm pools: poses the tracker sees, free of self-collision (the envs' pools); "
                  "IA is O5 (gram) of the region-transformed blocks"]


def _spread_problem(seed: int) -> Problem:
    from study.selection import Problem

    rng = np.random.default_rng(seed)
    return Problem(rng.normal(size=(40, 6, 18)) * np.exp(rng.uniform(-3, 3, 18)), "O1")


def bench_exact(repeats: int = 3, seed: int = 0, time_limit: float = 60.0) -> BenchResult:
    """Exact (branch-and-bound) selection against exhaustive search and the targets."""
    from study.selection import exact, exhaustive

    result = BenchResult("exact")
    small = _paper_problem(20, seed)
    times, proved = [], []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        found = exact(small, 15, time_limit=time_limit)
        times.append(time.perf_counter() - t0)
        proved.append(found.info["exact"])
    t0 = time.perf_counter()
    reference = exhaustive(small, 15)
    ref = time.perf_counter() - t0
    fast = float(np.median(times))
    same = bool(np.array_equal(found.selected, reference.selected))
    result.rows.append({"case": "exact O1, 15 of 20, paper pool (vs exhaustive O1)",
                        "median_s": fast, "reference_median_s": ref, "speedup": ref / fast,
                        "target": ">= 5x faster than exhaustive, same subset",
                        "meets_target": ref / fast >= 5 and same and all(proved)})
    for label, make in (("paper pools (seeds S..S+2)", lambda s: _paper_problem(40, s)),
                        ("random blocks, column scales over 2.6 decades",
                         _spread_problem)):
        times, gaps = [], []
        for s in range(seed, seed + 3):
            t0 = time.perf_counter()
            found = exact(make(s), 20, time_limit=time_limit)
            times.append(time.perf_counter() - t0)
            gaps.append(found.info["gap"])
        result.rows.append({"case": f"exact O1, 20 of 40, {label}: proved optimal "
                                    f"{sum(g == 0 for g in gaps)}/3, worst gap "
                                    f"{100 * max(gaps):.3g} %",
                            "median_s": float(np.median(times)),
                            "reference_median_s": float("nan"), "speedup": float("nan"),
                            "target": "proved optimal in <= 60 s (median)",
                            "meets_target": float(np.median(times)) <= 60
                            and all(g == 0 for g in gaps)})
    big = _paper_problem(100, seed)
    t0 = time.perf_counter()
    found = exact(big, 50, time_limit=time_limit)
    spent = time.perf_counter() - t0
    result.rows.append({"case": f"exact O1, 50 of 100, paper case B pool: "
                                f"{'proved optimal' if found.info['exact'] else 'stopped'}, "
                                f"gap {100 * found.info['gap']:.3g} %, "
                                f"{found.info['nodes']} nodes",
                        "median_s": spent, "reference_median_s": float("nan"),
                        "speedup": float("nan"),
                        "target": "proved, or certified gap <= 0.1 %, within 60 s",
                        "meets_target": spent <= 60 and found.info["gap"] <= 1e-3})
    arm_rows, arm_notes = _arm_rows(time_limit, seed)
    result.rows += arm_rows
    result.notes += arm_notes
    result.notes.append("exact: branch and bound with the node relaxation certified by its "
                        "linearisation; the exhaustive reference is one run of the one-pass "
                        "enumeration restricted to O1")
    return result


def bench_multistart(repeats: int = 1, seed: int = 0) -> BenchResult:
    """Exchange with 10 independent starts, 50 of 10,000 candidates."""
    from sim.kinematics import sample_joint_angles
    from study.identification.jacobian import identification_jacobian
    from study.selection import Problem, multi_start

    rng = np.random.default_rng(seed)
    big = Problem(identification_jacobian(sample_joint_angles(10_000, rng)).blocks, "O1")
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        found = multi_start(big, 50, "exchange", 10, np.random.default_rng(seed))
        times.append(time.perf_counter() - t0)
    fast = float(np.median(times))
    result = BenchResult("multistart")
    result.rows.append({"case": "exchange, 10 starts (greedy + 9 random), 50 of 10,000, O1; "
                                f"best start {found.info['best_start']}",
                        "median_s": fast, "reference_median_s": float("nan"),
                        "speedup": float("nan"), "target": "<= 10 s",
                        "meets_target": fast <= 10})
    return result


def _timed_job(code: str, env: dict[str, str]) -> float:
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def bench_threads(repeats: int = 3, seed: int = 0) -> BenchResult:
    """Exchange and one Monte-Carlo trial with a second CPU-bound process running.

    Each job runs in a fresh process, ``OPENBLAS_NUM_THREADS`` unset (the library's own
    limit applies) and set to 1; medians over ``repeats`` runs.
    """
    base = {k: v for k, v in os.environ.items()
            if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                         "POSECAL_BLAS_THREADS")}
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    result = BenchResult("threads")
    try:
        for name, code in (("exchange 30 of 2,000 from a random start", EXCHANGE_JOB),
                           ("one Monte-Carlo trial, case A", TRIAL_JOB)):
            unset = float(np.median([_timed_job(code, base) for _ in range(repeats)]))
            one = float(np.median([_timed_job(code, {**base, "OPENBLAS_NUM_THREADS": "1"})
                                   for _ in range(repeats)]))
            result.rows.append({"case": f"{name}, a busy process beside it: "
                                        "OPENBLAS_NUM_THREADS unset / set to 1",
                                "median_s": unset, "reference_median_s": one,
                                "speedup": one / unset, "target": "unset <= 1.3x set",
                                "meets_target": unset <= 1.3 * one})
    finally:
        busy.kill()
        busy.wait()
    result.notes.append("ratio column: time with the variable set to 1 over time unset (>= "
                        "0.77 meets the target); the library limits BLAS to one thread "
                        "itself (sim/threads.py)")
    return result
