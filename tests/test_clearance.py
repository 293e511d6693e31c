"""Bearing clearance from the static load, and recovery against the projected truth."""

from __future__ import annotations

import numpy as np
import pytest

from sim.clearance import clearance_tilts, tilt_points, tilt_poses
from sim.encoders import EncoderModel
from sim.parameters import MODELS
from sim.placement import Mechanism
from sim.scenarios import Scenario, get_scenario
from sim.simulate import measure_poses, simulate, spread_joint_angles
from sim.statics import joint_loads
from sim.tracker import TrackerModel, rigid_fit
from sim.truth import true_tool_poses

BOUND = np.radians(0.25)


def _cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))


def test_tilt_follows_the_sign_of_the_bending_moment_and_never_exceeds_the_bound():
    rng = np.random.default_rng(0)
    axes = rng.standard_normal((50, 5, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    moments = rng.standard_normal((50, 5, 3)) * 10.0 ** rng.uniform(-3, 3, (50, 5, 1))
    tilt = clearance_tilts(moments, axes, BOUND, 0.1)
    assert np.array_equal(clearance_tilts(-moments, axes, BOUND, 0.1), -tilt)
    assert np.abs(np.sum(tilt * axes, axis=-1)).max() < 1e-15      # perpendicular to the axis
    assert np.linalg.norm(tilt, axis=-1).max() < BOUND
    big = clearance_tilts(axes[..., [1, 2, 0]] * 1e4, axes, BOUND, 0.1)
    perpendicular = np.linalg.norm(np.cross(axes[..., [1, 2, 0]], axes), axis=-1) > 0.1
    assert np.allclose(np.linalg.norm(big, axis=-1)[perpendicular], BOUND, rtol=1e-6)
    assert np.allclose(clearance_tilts(3.0 * axes, axes, BOUND, 0.1), 0.0)   # axial: none
    small = clearance_tilts(np.zeros_like(axes), axes, BOUND, 0.1)
    assert np.array_equal(small, np.zeros_like(axes))              # smooth through zero load
    with pytest.raises(ValueError, match="transition moment"):
        clearance_tilts(moments, axes, BOUND, 0.0)
    with pytest.raises(ValueError, match="clearance tilt"):
        clearance_tilts(moments, axes, -1.0, 0.1)


@pytest.fixture(scope="module")
def paper_robot():
    sc = get_scenario("paper")
    truth = sc.sample_truth(np.random.default_rng(3))
    mechanism = Mechanism(truth, sc.model_options)
    placement = mechanism.place_exact(spread_joint_angles(60, np.random.default_rng(4)))
    return sc, truth, mechanism, placement


def test_joint_loads_balance_the_mechanism(paper_robot):
    _, _, mechanism, placement = paper_robot
    anchors, axes, moments = joint_loads(mechanism, placement.qpos)
    # the wires hold gravity in the linkage's motion space, so no joint carries a moment
    # about its own axis (the passive J3 never can); a wrong subtree, sign or loop force
    # breaks this
    axial = np.sum(moments * axes, axis=-1)
    bending = np.linalg.norm(moments, axis=-1)
    assert 0.5 < np.median(bending) < 50                             # N m: a 5 kg linkage
    assert np.abs(axial).max() < 1e-6 * np.median(bending)      # the servos carry ~nothing
    assert np.abs(axial[:, 2]).max() < 1e-12                         # passive J3: nothing
    ref_anchors, ref_axes = mechanism.joint_axes(placement.qpos)
    assert np.allclose(anchors, ref_anchors) and np.allclose(axes, ref_axes)


def test_clearance_side_follows_the_load_pose_by_pose(paper_robot):
    _, truth, mechanism, placement = paper_robot
    _, axes, moments = joint_loads(mechanism, placement.qpos)
    _, tilts = mechanism.clearance_tilts(placement.qpos)
    assert np.linalg.norm(tilts, axis=-1).max() <= truth.clearance
    bending = moments - np.sum(moments * axes, axis=-1, keepdims=True) * axes
    assert _cos(tilts, bending).min() > 1 - 1e-12                  # same side as the load
    opposite = 0
    for j in range(5):                                              # poses with opposite loads
        c = _cos(bending[:, None, j], bending[None, :, j])
        i, k = np.nonzero(c < -0.5)
        if i.size:
            opposite += 1
            assert np.all(_cos(tilts[i, j], tilts[k, j]) < -0.5)
    assert opposite >= 1
    _, again = mechanism.clearance_tilts(placement.qpos)
    assert np.array_equal(tilts, again)                              # same pose, same tilt


def test_measured_poses_equal_the_accuracy_grid_truth_at_the_same_angles(paper_robot):
    # the compliant, wire-held measurement and the grid's exact placement give one truth:
    # the clearance is the same function of the pose in both (a rank decision on the soft
    # loop's redundant row once made the tensions, and the tilts, jump between them)
    from dataclasses import replace

    from sim.transforms import pose_error

    sc, truth, _, _ = paper_robot
    sc = replace(sc, encoder=EncoderModel(resolution_deg=0.0))
    rigid_body = type(truth)(truth.params, truth.j1_tilt, truth.j4_tilt, truth.bar2_delta,
                             np.zeros((3, 3)), clearance=truth.clearance)
    mech = Mechanism(rigid_body, sc.model_options)
    got = measure_poses(mech, sc, spread_joint_angles(20, np.random.default_rng(8)),
                        np.random.default_rng(1), noise_scale=0.0)
    placed = mech.place_exact(got.theta, markers=False)
    anchors, tilts = mech.clearance_tilts(placed.qpos)
    expect = tilt_poses(true_tool_poses(got.theta, rigid_body), anchors, tilts)
    error = pose_error(got.poses, expect)
    assert np.abs(error[:, :3]).max() < 2e-3                        # mm: the soft loop's give
    assert np.abs(error[:, 3:]).max() < 1e-5                        # rad


def test_measured_clearance_is_a_function_of_the_pose_not_of_the_noise(paper_robot):
    sc, truth, mechanism, _ = paper_robot
    commanded = spread_joint_angles(8, np.random.default_rng(5))
    one = measure_poses(mechanism, sc, commanded, np.random.default_rng(1), noise_scale=0.0)
    two = measure_poses(mechanism, sc, commanded, np.random.default_rng(2), noise_scale=0.0)
    assert np.array_equal(one.markers, two.markers)
    rigid = Mechanism(type(truth)(truth.params, truth.j1_tilt, truth.j4_tilt, truth.bar2_delta,
                                  truth.marker_errors), sc.model_options)
    plain = measure_poses(rigid, sc, commanded, np.random.default_rng(1), noise_scale=0.0)
    assert np.array_equal(plain.theta, one.theta)
    moved = np.linalg.norm(one.poses[:, :3, 3] - plain.poses[:, :3, 3], axis=1)
    assert 0.3 < np.sqrt(np.mean(moved**2)) < 20                    # mm, lever arms ~0.5 m
    _, fit_one = rigid_fit(truth.markers, one.markers)
    _, fit_plain = rigid_fit(truth.markers, plain.markers)
    assert np.allclose(fit_one, fit_plain, atol=1e-9)               # a rigid motion


def test_tilt_poses_moves_a_pose_as_tilt_points_moves_its_points():
    rng = np.random.default_rng(1)
    poses = np.tile(np.eye(4), (4, 1, 1))
    poses[:, :3, 3] = rng.standard_normal((4, 3)) * 100
    anchors = rng.standard_normal((4, 5, 3)) * 100
    tilts = rng.standard_normal((4, 5, 3)) * 0.01
    body = rng.standard_normal((3, 3)) * 50
    points = np.einsum("nij,mj->nmi", poses[:, :3, :3], body) + poses[:, None, :3, 3]
    moved = tilt_poses(poses, anchors, tilts)
    expect = tilt_points(points, anchors, tilts)
    got = np.einsum("nij,mj->nmi", moved[:, :3, :3], body) + moved[:, None, :3, 3]
    assert np.allclose(got, expect, atol=1e-10)


def test_the_accuracy_grid_holds_the_clearance():
    from study.calibration.accuracy import AccuracyGrid, workspace_grid

    truth = get_scenario("paper").sample_truth(np.random.default_rng(0))
    with_clearance = AccuracyGrid(truth, 3)
    rigid = AccuracyGrid(truth, 3, clearance=False)
    assert np.array_equal(rigid.true_poses, true_tool_poses(workspace_grid(3), truth))
    moved = np.linalg.norm(with_clearance.true_poses[:, :3, 3] - rigid.true_poses[:, :3, 3],
                           axis=1)
    assert moved.min() > 0.1 and moved.max() < 20
    # the paper18 model cannot absorb the clearance: its model error is larger with it
    assert with_clearance.model_error("paper18").translation_mm > \
        rigid.model_error("paper18").translation_mm


def _absorbable(perturbed: tuple[str, ...], tilt_deg: float) -> Scenario:
    return Scenario("absorbable", "errors the full model holds, noise-free", perturbed,
                    axis_tilt_std_deg=tilt_deg, misalignment_std_deg=0.5,
                    tracker=TrackerModel(outlier_probability=0.0),
                    encoder=EncoderModel(resolution_deg=0.0))


@pytest.mark.parametrize(("model", "tilt"), [("paper18", 0.0), ("full", 0.8)])
def test_noise_free_recovery_against_the_projection_is_exact(model, tilt):
    from sim.dataset import encoder_angles, measured_poses
    from study.calibration import calibration_outcome

    data = simulate(_absorbable(MODELS[model].parameter_names, tilt), 30, seed=11,
                    noise_scale=0.0)
    truth = data.truth.robot()
    out = calibration_outcome(encoder_angles(data.poses), measured_poses(data.poses), model,
                              "weighted", truth=truth)
    assert out.recovery is not None and out.recovery_rms is not None
    assert out.recovery_rms["lengths_mm"] < 1e-6 and out.recovery_rms["angles_deg"] < 1e-6
    assert out.model_error is not None and out.model_error.translation_mm < 1e-6
    named = truth.params.to_vector(MODELS[model])
    if tilt:                       # the tilts move the named parameters, not the fit
        assert np.abs(named - out.recovery["true"]).max() > 1e-3
    else:                          # the model is exact: the projection is the truth
        assert np.abs(named - out.recovery["true"]).max() < 1e-8


def test_recovery_reference_is_the_projection_in_the_calibrations_own_metric():
    from sim.dataset import encoder_angles, measured_poses
    from study.calibration import AccuracyGrid, calibration_outcome

    data = simulate("paper", 20, 0, seed=21)
    truth = data.truth.robot()
    grid = AccuracyGrid(truth, 4)
    out = calibration_outcome(encoder_angles(data.poses), measured_poses(data.poses),
                              "paper18", "weighted", truth=truth, grid=grid)
    sigma = out.result.sigma
    assert out.recovery is not None and out.model_error is not None
    assert np.array_equal(out.recovery["true"], grid.projection("paper18", sigma))
    other = grid.projection("paper18", sigma * np.array([1, 1, 1, 10, 10, 10]))
    assert np.abs(other - out.recovery["true"]).max() > 1e-3   # the metric matters here
    assert grid.model_error("paper18", sigma).translation_mm > 0.1


def test_paper_std_is_honest_against_the_projection_at_20_poses():
    # 30 robots not used for any magnitude (seeds 2000-2029); README: 200 robots, 0.93
    from sim.dataset import encoder_angles, measured_poses
    from study.calibration import AccuracyGrid, calibrate

    z2 = []
    for seed in range(2000, 2030):
        data = simulate("paper", 20, 0, seed=seed)
        result = calibrate(encoder_angles(data.poses), measured_poses(data.poses))
        reference = AccuracyGrid(data.truth.robot(), 4).projection("paper18", result.sigma)
        z2.append(((result.x - reference) / result.std) ** 2)
    assert 0.6 < np.mean(z2) < 1.6


def test_closed_loop_angles_equal_mujocos_exact_placement():
    from sim.truth import closed_loop_angles

    for seed in range(4):
        truth = get_scenario("paper").sample_truth(np.random.default_rng(seed))
        theta = spread_joint_angles(80, np.random.default_rng(seed + 10))
        placed = Mechanism(truth).place_exact(theta, markers=False)
        assert np.abs(closed_loop_angles(theta, truth) - placed.qpos).max() < 1e-10
