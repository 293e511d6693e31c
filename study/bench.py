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
    timing: dict[str, float] = {}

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


BENCHMARKS: dict[str, Callable[..., BenchResult]] = {"kinematics": bench_kinematics,
                                                     "select": bench_select}


def _reference_calibration(q: np.ndarray, measured: np.ndarray, model_name: str) -> None:
    """Plain calibration: pose-by-pose model and central-difference Jacobian, scipy LM."""
    from scipy.optimize import least_squares

    from sim.reference import forward_kinematics_one
    from sim.transforms import rotation_log

    model = get_model(model_name)
    base = Parameters.nominal().vector.copy()
    sigma = np.array([0.2] * 3 + [np.radians(0.3)] * 3)

    def fun(x: np.ndarray) -> np.ndarray:
        vec = base.copy()
        vec[model.indices] = x
        params = Parameters(vec)
        out = []
        for qi, Ti in zip(q, measured, strict=True):
            T = forward_kinematics_one(qi, params)
            out.append(np.concatenate([T[:3, 3] - Ti[:3, 3],
                                       rotation_log(T[:3, :3] @ Ti[:3, :3].T)]) / sigma)
        return np.concatenate(out)

    least_squares(fun, base[model.indices], jac="3-point", method="lm")


def bench_calibrate(repeats: int = 21, seed: int = 0) -> BenchResult:
    """One calibration (paper18, 100 poses) vs a pose-by-pose finite-difference reference."""
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import simulate
    from study.calibration import calibrate

    data = simulate("paper", 100, 0, seed=seed)
    q, measured = encoder_angles(data.poses), measured_poses(data.poses)
    fast = median_time(lambda: calibrate(q, measured), repeats)
    ref = median_time(lambda: _reference_calibration(q, measured, "paper18"), 1)
    result = BenchResult("calibrate")
    result.rows.append({"case": "calibration, paper18 (18 parameters), 100 poses, paper "
                                "scenario (two weighted LM solves)",
                        "median_s": fast, "reference_median_s": ref, "speedup": ref / fast,
                        "target": "<= 0.050 s", "meets_target": fast <= 0.050})
    result.notes.append("reference: scipy LM on residuals evaluated pose by pose with the "
                        "plain DH model (sim.reference) and a 3-point finite-difference "
                        "Jacobian, one solve, one run")
    return result


def _reference_exact(mechanism: object, theta: np.ndarray) -> None:
    """Plain exact placement: full mj_forward per Gauss-Newton step, numpy lstsq."""
    import mujoco

    m, d = mechanism.model, mechanism.data
    jac1, jac2 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for th in theta:
        d.qpos[:] = 0
        d.qpos[mechanism.encoder_q] = th
        d.qpos[mechanism.qadr["J3"]], d.qpos[mechanism.qadr["J2b"]] = -th[1], th[1]
        for _ in range(20):
            mujoco.mj_forward(m, d)
            r = d.site_xpos[mechanism.tip] - d.site_xpos[mechanism.j3b]
            if np.linalg.norm(r) < 1e-12:
                break
            mujoco.mj_jacSite(m, d, jac1, None, mechanism.tip)
            mujoco.mj_jacSite(m, d, jac2, None, mechanism.j3b)
            step, *_ = np.linalg.lstsq((jac1 - jac2)[:, mechanism.passive_d], r, rcond=None)
            d.qpos[mechanism.passive_q] -= step


def _reference_compliant(mechanism: object, theta: np.ndarray, tolerance: float) -> None:
    """Plain compliant placement: mj_step in Python from the exact pose until settled."""
    import mujoco

    exact = mechanism.place_exact(theta)
    m, d = mechanism.model, mechanism.data
    for q, th in zip(exact.qpos, theta, strict=True):
        mujoco.mj_resetData(m, d)
        d.qpos[mechanism.qorder] = q
        d.ctrl[:4] = th
        for _ in range(5000):
            mujoco.mj_step(m, d)
            if np.abs(d.qvel).max() < tolerance:
                break


def bench_sim(repeats: int = 5, seed: int = 0, n_poses: int = 2000) -> BenchResult:
    """Exact placement + tracker, and compliant settling, in poses per second."""
    from sim.placement import Mechanism
    from sim.scenarios import get_scenario
    from sim.tracker import measure, rigid_fit

    scenario = get_scenario("paper")
    rng = np.random.default_rng(seed)
    truth = scenario.sample_truth(rng)
    mechanism = Mechanism(truth, scenario.model_options)
    theta = sample_joint_angles(n_poses, rng)

    def exact_and_tracker() -> None:
        placement = mechanism.place_exact(theta)
        body, _ = rigid_fit(truth.markers, placement.markers)
        measure(placement.markers, body, np.random.default_rng(1), scenario.tracker)

    fast = median_time(exact_and_tracker, repeats)
    ref = median_time(lambda: _reference_exact(mechanism, theta[:500]), 1) * n_poses / 500
    result = BenchResult("sim")
    result.rows.append({"case": f"exact placement + tracker, {n_poses} poses (poses/s = "
                                f"{n_poses / fast:,.0f})",
                        "median_s": fast, "reference_median_s": ref, "speedup": ref / fast,
                        "target": ">= 10,000 poses/s", "meets_target": n_poses / fast >= 10_000})
    n_c = 500
    fast_c = median_time(lambda: mechanism.place_compliant(theta[:n_c]), max(1, repeats // 2))
    ref_c = median_time(lambda: _reference_compliant(mechanism, theta[:50], 1e-4), 1) * n_c / 50
    result.rows.append({"case": f"compliant settling, {n_c} poses (poses/s = "
                                f"{n_c / fast_c:,.0f})",
                        "median_s": fast_c, "reference_median_s": ref_c,
                        "speedup": ref_c / fast_c, "target": ">= 2,000 poses/s",
                        "meets_target": n_c / fast_c >= 2000})
    result.notes.append("exact reference: Gauss-Newton with a full mj_forward per step and "
                        "numpy lstsq, timed on 500 poses and scaled; compliant reference: "
                        "mj_step in a Python loop from the exact pose until every joint speed "
                        "< 1e-4 rad/s, timed on 50 poses and scaled")
    return result


BENCHMARKS.update({"calibrate": bench_calibrate, "sim": bench_sim})


def bench_montecarlo(repeats: int = 1, seed: int = 0, trials: int = 16) -> BenchResult:
    """Case A, five criteria, three searches: measured on ``trials`` trials, extrapolated.

    Runs the real command path (two worker processes) on a short study twice, once with
    ``trials // 4`` and once with ``trials`` trials; the difference gives the steady rate
    per trial without the pool's start-up, which is added once to the 1,000-trial estimate.
    """
    import shutil
    import tempfile
    from pathlib import Path

    from study.experiments.montecarlo import run_study
    from study.experiments.trials import TrialSpec

    spec = TrialSpec(scenario="paper")
    times = {}
    for n in (max(2, trials // 4), trials):
        folder = Path(tempfile.mkdtemp(prefix="posecal_bench_mc_"))
        try:
            start = time.perf_counter()
            run_study(spec, n, seed, folder, workers=2)
            times[n] = time.perf_counter() - start
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    small, large = sorted(times)
    per_trial = (times[large] - times[small]) / (large - small)
    startup = max(times[small] - per_trial * small, 0.0)
    estimate = startup + 1000 * per_trial
    result = BenchResult("montecarlo")
    result.rows.append({"case": f"1,000 trials of case A (paper scenario, 5 criteria x "
                                f"elimination/random/exhaustive, 2 workers), extrapolated: "
                                f"{per_trial:.3f} s per trial, start-up {startup:.1f} s",
                        "median_s": estimate, "reference_median_s": float("nan"),
                        "speedup": float("nan"), "target": "<= 600 s",
                        "meets_target": estimate <= 600})
    result.notes.append(f"measured {small} and {large} trials end to end: "
                        f"{times[small]:.1f} s and {times[large]:.1f} s")
    return result


BENCHMARKS["montecarlo"] = bench_montecarlo


def bench_env(repeats: int = 7, seed: int = 0, steps: int = 3000) -> BenchResult:
    """``PoseSelection-v0`` in index mode: steps per second with random valid actions."""
    import gymnasium as gym

    import study.env  # noqa: F401 (registers the environments)

    env = gym.make("posecal/PoseSelection-v0")
    rng = np.random.default_rng(seed)

    def run() -> None:
        _, info = env.reset(seed=seed)
        for _ in range(steps):
            action = int(rng.choice(np.flatnonzero(info["action_mask"])))
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                _, info = env.reset()

    fast = median_time(run, repeats)
    result = BenchResult("env")
    result.rows.append({"case": f"PoseSelection-v0 (index mode, 15 of 20), {steps} steps "
                                f"including resets (steps/s = {steps / fast:,.0f})",
                        "median_s": fast, "reference_median_s": float("nan"),
                        "speedup": float("nan"), "target": ">= 5,000 steps/s",
                        "meets_target": steps / fast >= 5000})
    result.notes.append("through gym.make (with its wrappers), random unmasked actions; every "
                        "reset draws a new robot and pool")
    return result


BENCHMARKS["env"] = bench_env


def bench_zscores(repeats: int = 1, seeds: int = 200, first_seed: int = 1000) -> BenchResult:
    """Honest standard deviations: z-scores on the clean scenario, 15 and 20 poses, 2 models.

    Seeds start at 1000, outside the tests' range. ``repeats`` is unused (a statistical
    check, not a timing).
    """
    from study.experiments.zscores import zscore_check

    result = BenchResult("zscores")
    for model in ("paper18", "full"):
        for n in (15, 20):
            check = zscore_check(n, model, range(first_seed, first_seed + seeds), progress=True)
            result.rows.append({
                "case": f"clean scenario, {model}, {n} poses, {seeds} robots: mean z^2 "
                        f"{check.mean_z2:.3f}, KS p {check.ks_p:.3f}, 95 % t-intervals cover "
                        f"{100 * check.coverage_95:.1f} %",
                "mean_z2": check.mean_z2, "ks_p": check.ks_p, "coverage_95": check.coverage_95,
                "target": "mean z^2 in [0.9, 1.1], KS p > 0.01, coverage 93-97 %",
                "meets_target": check.passes()})
    result.notes.append("std: group-wise sandwich covariance with the Student-t variance "
                        "factor of Satterthwaite's degrees of freedom (study.calibration.fit)")
    return result


BENCHMARKS["zscores"] = bench_zscores
