"""One `calibrate` for every robot: the platform's and a serial robot's go through one path.

The same options (weights, objective, accuracy_only, tolerances), the same result type, the
same checks of bad input; and a serial robot's Monte-Carlo trial under every convention
preset and both objectives.
"""

import numpy as np
import pytest

from sim.parameters import Parameters
from sim.serial import load_robot
from study.calibration import CalibrationResult, Rms, accuracy_only, calibrate
from study.identification.serial_model import base_parameters


@pytest.fixture()
def arm(arm_files):
    """The small URDF arm, its pose base set, noisy measurements of a perturbed copy (m)."""
    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    model = base_parameters(robot, "pose")
    rng = np.random.default_rng(7)
    truth = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 1e-3, 2e-3)
    q = robot.sample_joints(25, rng)
    measured = robot.forward(q, truth)
    measured[:, :3, 3] += rng.normal(0, 5e-5, (len(q), 3))          # 0.05 mm
    return robot, model, q, measured, truth


def test_a_serial_robot_gets_the_platforms_result_type(arm):
    robot, model, q, measured, _ = arm
    fit = calibrate(q, measured, model)
    assert isinstance(fit, CalibrationResult) and fit.model is model
    assert fit.parameters.shape == (robot.n_errors,)
    assert fit.compliance.shape == (robot.chain.n_joints,) and not fit.compliance.any()
    assert fit.residuals.shape == (len(q), 6) and fit.jacobian.shape == (6 * len(q), model.rank)
    # final is the residuals' RMS in mm and deg (the serial robot's m converted)
    t = np.sqrt(np.mean(np.sum(fit.residuals[:, :3] ** 2, axis=1))) * 1000
    assert fit.final.translation_mm == pytest.approx(t, rel=1e-12)
    assert fit.initial.translation_mm > 10 * fit.final.translation_mm
    assert fit.seconds > 0 and not fit.ill_conditioned and fit.residual_variance > 0


def test_the_platform_result_keeps_its_own_units_and_parameters():
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import simulate

    data = simulate("clean", 20, 0, seed=3)
    fit = calibrate(encoder_angles(data.poses), measured_poses(data.poses))
    assert isinstance(fit.parameters, Parameters) and fit.compliance.shape == (0,)
    assert isinstance(fit.final, Rms) and fit.final.translation_mm < 1.0     # mm


def test_fixed_weights_are_mm_and_deg_for_every_robot(arm):
    _, model, q, measured, _ = arm
    fixed = calibrate(q, measured, model, weights=(0.05, 0.2))
    np.testing.assert_array_equal(fixed.sigma, [5e-5] * 3 + [np.radians(0.2)] * 3)
    estimated = calibrate(q, measured, model)
    assert not np.allclose(estimated.sigma, fixed.sigma)         # re-estimated from the data
    assert estimated.sigma[0] == pytest.approx(5e-5, rel=0.5)  # near the 0.05 mm noise


def test_the_unweighted_objective_is_the_plain_sum_of_squares_for_a_serial_robot(arm):
    _, model, q, measured, _ = arm
    plain = calibrate(q, measured, model, objective="unweighted")
    assert plain.objective == "unweighted"
    np.testing.assert_array_equal(plain.sigma, np.ones(6))
    # the unweighted minimum: its plain residuals are no larger than the weighted fit's
    weighted = calibrate(q, measured, model)
    assert np.sum(plain.residuals ** 2) <= np.sum(weighted.residuals ** 2) * (1 + 1e-9)
    with pytest.raises(ValueError, match="unweighted objective takes no weights"):
        calibrate(q, measured, model, objective="unweighted", weights=(0.1, 0.1))


def test_accuracy_only_leaves_the_estimate_and_skips_the_rest(arm):
    _, model, q, measured, _ = arm
    full = calibrate(q, measured, model)
    with accuracy_only():
        quick = calibrate(q, measured, model)
    np.testing.assert_array_equal(quick.x, full.x)
    assert np.isnan(quick.std).all() and np.isnan(quick.residuals).all()
    assert np.isnan(quick.final.translation_mm) and np.isnan(quick.initial.rotation_deg)


def test_bad_input_is_refused_the_same_way_for_a_serial_robot(arm):
    _, model, q, measured, _ = arm
    bad = measured.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at pose\(s\) \[3\]"):
        calibrate(q, bad, model)
    with pytest.raises(ValueError, match="must have shape"):
        calibrate(q, measured[:-1], model)
    with pytest.raises(TypeError, match="max_nfev"):
        calibrate(q, measured, model, max_nfev=0)
    with pytest.raises(ValueError, match="unknown objective"):
        calibrate(q, measured, model, objective="robust")
    with pytest.raises(ValueError, match="unknown weights"):
        calibrate(q, measured, model, weights="guess")
    with pytest.raises(ValueError, match="tol must lie"):
        calibrate(q, measured, model, tol=2.0)


@pytest.mark.parametrize("objective", ["weighted", "unweighted"])
def test_a_serial_trial_runs_under_every_convention_preset(arm_files, objective):
    from study.experiments.trials import TrialSpec, run_trial
    from study.experiments.worlds import RobotSpec
    from study.identification.conventions import get_conventions

    path = arm_files / "arm.urdf"
    spec = TrialSpec(scenario="clean", pool=16, k=8, verification=10, criteria=("O1", "O3"),
                     searches=("elimination",), objective=objective,
                     conventions=tuple(get_conventions(c) for c in ("paper", "raw",
                                                                   "weighted")),
                     robot=RobotSpec(str(path), "base", "tcp"))
    rows = run_trial(0, 5, spec)
    # "-": the random baseline, the same under every convention
    assert {r["conventions"] for r in rows} == {"-", "paper", "raw", "weighted"}
    assert all(r["converged"] and r["true_translation_mm"] > 0 for r in rows)
    # the weighted preset's blocks carry the error budget's deviations: they differ
    assert len({r["criterion_value"] for r in rows
                if r["method"] == "elimination" and r["criterion"] == "O1"}) == 3


def test_lack_of_fit_takes_any_robots_calibration(arm):
    from sim.units import MM_PER_M
    from study.calibration.lack_of_fit import calibration_lack_of_fit, lack_of_fit

    robot, model, q, measured, _ = arm
    fit = calibrate(q, measured, model)
    fit_error = np.full(len(q), 0.05)
    got = calibration_lack_of_fit(fit, measured, fit_error)
    to_mm = np.array([MM_PER_M] * 3 + [1.0] * 3)
    in_mm = measured.copy()
    in_mm[:, :3, 3] *= MM_PER_M
    by_hand = lack_of_fit(fit.residuals * to_mm, fit.jacobian, fit.sigma * to_mm, in_mm,
                          fit_error)
    assert got.statistic == by_hand.statistic and got.p_value == by_hand.p_value
    points = calibrate(q, measured, base_parameters(robot, "position"))
    with pytest.raises(ValueError, match="pose measurements"):
        calibration_lack_of_fit(points, measured, fit_error)


def test_one_pool_opener_for_every_data_set(arm_files, tmp_path):
    from study.cli import main
    from study.identification.dataset_blocks import dataset_blocks, open_pool
    from study.selection.accuracy import dataset_design

    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "12", "--verification", "0",
                 "--out", str(out)]) == 0
    pool = open_pool(out)
    assert pool.robot == "arm" and pool.readings.shape == (12, 4)
    assert pool.data.robot.settings.measure == "pose"
    blocks = dataset_blocks(out)
    np.testing.assert_array_equal(blocks.blocks, pool.model.blocks(pool.readings))  # paper: SI
    with pytest.raises(ValueError, match="model of the platform"):
        dataset_design(str(out), model="full")             # refused, not ignored
    platform = tmp_path / "platform"
    assert main(["simulate", "--poses", "10", "--verification", "0", "--out",
                 str(platform)]) == 0
    assert open_pool(platform).robot == "platform" and open_pool(platform).model == "paper18"


def test_one_outcome_scores_a_serial_calibration_against_its_truth(arm):
    from study.calibration import calibration_outcome
    from study.calibration.accuracy import SerialAccuracy

    robot, model, q, measured, truth = arm
    grid = SerialAccuracy(robot, truth, np.random.default_rng(1), poses=64)
    out = calibration_outcome(q, measured, model, verification=(q[:5], measured[:5]),
                              truth=truth, grid=grid)
    assert out.model_error.translation_mm < 1e-9                 # the base set is exact
    assert 0 < out.accuracy().translation_mm < 0.2                # 0.05 mm noise, 25 poses
    z = out.recovery["z"]
    assert np.all(np.isfinite(z)) and np.mean(z ** 2) < 10
    assert out.recovered()["lengths_mm"] > 0 and out.verified().translation_mm > 0
    with pytest.raises(ValueError, match="pass grid="):
        calibration_outcome(q, measured, model, truth=truth)
