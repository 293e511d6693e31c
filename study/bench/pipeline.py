"""Pipeline benchmarks: calibration, simulation, Monte-Carlo trials, envs, z-scores."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sim.kinematics import sample_joint_angles
from sim.parameters import Parameters, get_model
from sim.placement import Mechanism
from study.bench.timing import BenchResult, median_time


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


def _reference_exact(mechanism: Mechanism, theta: np.ndarray) -> None:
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


def _reference_compliant(mechanism: Mechanism, theta: np.ndarray, tolerance: float) -> None:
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


def bench_env(repeats: int = 7, seed: int = 0, steps: int = 3000) -> BenchResult:
    """The pose-selection envs: steps per second with random valid actions, resets included."""
    import gymnasium as gym

    import study.env  # noqa: F401 (registers the environments)

    result = BenchResult("env")
    cases: tuple[tuple[str, dict[str, Any], str, int, int], ...] = (
        ("posecal/PoseSelection-v0", {}, "index mode, 15 of 20", 10_000, steps),
        ("posecal/PoseSelection-v1", {"k": 15}, "index mode, 15 of 20", 10_000, steps),
        ("posecal/PoseSelection-v1", {}, "index mode, 6 of 20", 10_000, steps),
        ("posecal/PoseSelection-v1", {"score_episode": True},
         "index mode + true accuracy at every episode's end, 6 of 20", 1000, steps // 5),
        ("posecal/ActivePose-v0", {"scenario": "paper", "reward_mode": "accuracy"},
         "paper scenario, accuracy mode, k 15", 300, steps // 10),
        ("posecal/ActivePose-v1", {"scenario": "paper", "reward_mode": "accuracy"},
         "paper scenario, accuracy mode, k 15, 30 verification poses", 300, steps // 10))
    for env_id, kwargs, label, target, n in cases:
        env = gym.make(env_id, **kwargs)
        rng = np.random.default_rng(seed)

        def run(env: gym.Env = env, rng: np.random.Generator = rng, n: int = n) -> None:
            _, info = env.reset(seed=seed)
            for _ in range(n):
                if "action_mask" in info:
                    allowed = np.flatnonzero(info["action_mask"])
                    action: Any = int(allowed[rng.integers(allowed.size)])
                else:
                    action = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
                _, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    _, info = env.reset()

        fast = median_time(run, repeats)
        result.rows.append({"case": f"{env_id.split('/')[1]} ({label}), {n} steps including "
                                    f"resets (steps/s = {n / fast:,.0f})",
                            "median_s": fast, "reference_median_s": float("nan"),
                            "speedup": float("nan"), "target": f">= {target:,} steps/s",
                            "meets_target": n / fast >= target})
        env.close()
    result.notes.append("through gym.make (with its wrappers), random unmasked actions (uniform "
                        "joint angles for ActivePose); every reset draws a new robot (and "
                        "pool)")
    return result


def bench_zscores(repeats: int = 1, seeds: int = 200, first_seed: int = 1000) -> BenchResult:
    """Honest standard deviations: z-scores on the clean scenario, 15 and 20 poses, 2 models.

    Seeds start at 1000, outside the tests' range. ``repeats`` is unused (a statistical
    check, not a timing).
    """
    from study.experiments.zscores import zscore_check

    result = BenchResult("zscores")
    for model in ("paper18", "full"):
        for n in (15, 20):
            check = zscore_check(n, range(first_seed, first_seed + seeds), model, progress=True)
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


def bench_adequacy(repeats: int = 1, seeds: int = 100, first_seed: int = 0) -> BenchResult:
    """Is the lack-of-fit test calibrated? Its verdicts where the model is exact (clean).

    The platform and a UR10 (pose measurements, and without the tracker's fit-error
    cut-off), 40 poses, ``seeds`` robots each. ``repeats`` is unused (a statistical check).
    """
    from sim.serial.examples import example_robot
    from study.calibration.lack_of_fit import ALPHA
    from study.experiments.adequacy import adequacy_check
    from study.experiments.worlds import RobotSpec

    result = BenchResult("adequacy")
    path, base, tool = example_robot("ur10")
    ur10 = RobotSpec(str(path), base, tool)
    for label, robot, cutoff in (("platform", None, None), ("UR10", ur10, None),
                                 ("UR10, no fit-error cut-off", ur10, 10.0)):
        check = adequacy_check(40, range(first_seed, first_seed + seeds), robot,
                               cutoff_mm=cutoff, progress=True)
        result.rows.append({
            "case": f"clean scenario, {label}, 40 poses, {seeds} robots: adequate "
                    f"{100 * check.adequate:.0f} %, mean F {check.mean_f:.3f}, median F "
                    f"{check.median_f:.3f}",
            "adequate": check.adequate, "mean_f": check.mean_f, "median_f": check.median_f,
            "target": f"adequate about {100 * (1 - ALPHA):.0f} %, mean F about 1",
            "meets_target": bool(check.adequate >= 1 - 3 * ALPHA)})
    result.notes.append("F: residual variance over what the tracker's reported fit errors "
                        "explain (study.calibration.lack_of_fit)")
    return result
