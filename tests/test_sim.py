import filecmp
import warnings

import mujoco
import numpy as np
import pandas as pd
import pytest

from sim.dataset import DataSetError, load_dataset, read_poses, write_dataset
from sim.kinematics import sample_joint_angles
from sim.mjcf import MODELS_DIR, ModelOptions, build_model, platform_xml, scene_xml
from sim.parameters import Parameters
from sim.placement import Mechanism
from sim.scenarios import get_scenario
from sim.simulate import raw_fit_errors, simulate
from sim.tracker import THREE_MARKER_FIT_FACTOR, TrackerModel, measure, rigid_fit
from sim.truth import TOOL_DEFINITION, TrueRobot, coupler_correction, true_marker_positions


@pytest.fixture(scope="module")
def crooked():
    rng = np.random.default_rng(5)
    return TrueRobot(Parameters.nominal().perturbed(rng, 2.0), j1_tilt=(0.012, -0.02),
                     j4_tilt=(0.018, 0.01), bar2_delta=2.0,
                     marker_errors=rng.normal(size=(3, 3)) * 0.2)


def test_mujoco_exact_placement_equals_analytic_model(crooked):
    theta = sample_joint_angles(300, np.random.default_rng(1))
    placement = Mechanism(crooked).place_exact(theta)
    analytic, _ = true_marker_positions(theta, crooked)
    assert placement.accepted.all()
    assert np.abs(placement.markers - analytic).max() < 1e-6          # mm
    assert placement.loop_residual.max() < 1e-6                       # mm
    # the passive joint is the analytic four-bar solution
    psi = coupler_correction(theta[:, 1], crooked.params["a2"],
                             crooked.params["a2"] + crooked.bar2_delta, crooked.pivot_spacing)
    np.testing.assert_allclose(placement.qpos[:, 2], -theta[:, 1] + psi, atol=1e-9)
    assert np.abs(psi).max() > 1e-4        # the mismatch really rotates the coupler


def test_ideal_parallelogram_keeps_coupler():
    theta = sample_joint_angles(50, np.random.default_rng(2))
    placement = Mechanism().place_exact(theta)
    np.testing.assert_allclose(placement.qpos[:, 2], -theta[:, 1], atol=1e-10)
    np.testing.assert_allclose(placement.qpos[:, 5], theta[:, 1], atol=1e-10)


def test_model_steps_without_warnings_and_names_everything(crooked):
    model = build_model(crooked, scene=True)
    assert (model.njnt, model.neq, model.ntendon, model.nu) == (6, 1, 8, 12)
    assert model.nsite == 8 + 4 + 3 + 3      # anchors, wire attachments, markers, others
    assert model.nsensor == 4 + 1 + 3 + 8
    for kind, count in ((mujoco.mjtObj.mjOBJ_BODY, model.nbody),
                        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
                        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
                        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
                        (mujoco.mjtObj.mjOBJ_TENDON, model.ntendon),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
                        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
                        (mujoco.mjtObj.mjOBJ_EQUALITY, model.neq)):
        for i in range(1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0, count):
            assert mujoco.mj_id2name(model, kind, i), (kind, i)
    mech = Mechanism(crooked)
    theta = sample_joint_angles(5, np.random.default_rng(3))
    placement = mech.place_exact(theta)
    data = mujoco.MjData(model)
    for q, th in zip(placement.qpos, theta, strict=True):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q[[0, 1, 2, 3, 4, 5]][np.argsort(mech.qorder)]
        data.ctrl[:4] = th
        for _ in range(int(1.0 / model.opt.timestep)):
            mujoco.mj_step(model, data)
        assert not np.any(data.warning.number), data.warning.number
        assert np.all(np.isfinite(data.qpos))


def test_model_files_are_generator_output():
    assert (MODELS_DIR / "platform.xml").read_text() == platform_xml()
    assert (MODELS_DIR / "scene.xml").read_text() == scene_xml()
    text = (MODELS_DIR / "platform.xml").read_text()
    assert 'site1="bar2_tip" site2="coupler_j3b"' in text and "loop is closed" in text


def test_compliant_placement_sags_like_gravity_over_kp():
    theta = sample_joint_angles(40, np.random.default_rng(4))
    exact, _ = true_marker_positions(theta, TrueRobot())
    sag = []
    for kp in (3000.0, 6000.0):
        placement = Mechanism(options=ModelOptions(servo_kp=kp)).place_compliant(theta)
        assert placement.accepted.all(), placement.rejected_counts
        assert placement.loop_residual.max() < 1e-3
        sag.append(np.linalg.norm(placement.markers - exact, axis=2).mean())
    assert sag[0] > 0.3                                  # mm: a real, unmodelled error
    assert sag[0] / sag[1] == pytest.approx(2.0, rel=0.1)   # static error ~ torque / kp


def test_compliant_rejections_are_counted():
    theta = sample_joint_angles(6, np.random.default_rng(5))
    placement = Mechanism().place_compliant(theta, velocity_tolerance=0.0)
    assert not placement.accepted.any()
    assert placement.rejected_counts == {"did not settle": 6}
    assert np.isnan(placement.markers).all()


def test_wire_tensions_pull_only_and_infeasible_is_reported():
    mech = Mechanism()
    placement = mech.place_exact(sample_joint_angles(20, np.random.default_rng(6)))
    tensions, feasible = mech.wire_tensions(placement.qpos)
    assert feasible.mean() > 0.8 and np.all(tensions >= 5.0 - 1e-9)
    _, none = mech.wire_tensions(placement.qpos, min_tension=500.0, max_tension=400.0)
    assert not none.any()


def test_fit_error_mean_matches_three_marker_theory():
    sigma, n = 0.2, 4000
    rng = np.random.default_rng(7)
    poses = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    poses[:, :3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]     # markers face the camera
    poses[:, :3, 3] = [0.0, 0.0, -1500.0]
    markers = np.einsum("nij,mj->nmi", poses[:, :3, :3], TOOL_DEFINITION) + poses[:, None, :3, 3]
    model = TrackerModel(sigma_lateral_mm=sigma, sigma_depth_mm=sigma, outlier_probability=0.0)
    out = measure(markers, poses, rng, model)
    errors = out.fit_error
    expected = THREE_MARKER_FIT_FACTOR * sigma * np.linalg.norm(markers, axis=2).mean() / 1500
    tolerance = 4 * errors.std() / np.sqrt(n)          # 4 standard errors
    assert abs(errors.mean() - expected) < tolerance
    cut = out.passes_filter(0.2)
    assert np.array_equal(cut, errors <= 0.2)


def test_rigid_fit_recovers_a_known_pose():
    rng = np.random.default_rng(8)
    from scipy.spatial.transform import Rotation
    rot = Rotation.random(10, random_state=3).as_matrix()
    t = rng.normal(size=(10, 3)) * 100
    measured = np.einsum("nij,mj->nmi", rot, TOOL_DEFINITION) + t[:, None]
    poses, rms = rigid_fit(TOOL_DEFINITION, measured)
    np.testing.assert_allclose(poses[:, :3, :3], rot, atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, 3], t, atol=1e-9)
    assert rms.max() < 1e-9


def test_paper_scenario_fit_error_floor_is_the_marker_definition_error():
    # noise-free, every pose's fit error is the marker-definition floor the budget states;
    # the noise adds to it (the paper's 0.23 mm mean is compared in the README, not here)
    floor = get_scenario("paper").marker_error_std_mm
    exact = raw_fit_errors("paper", 200, seed=0, noise_scale=0.0)
    assert np.allclose(exact, floor, rtol=1e-9)
    errors = raw_fit_errors("paper", 1000, seed=0)
    assert floor < errors.mean() < floor + 0.1
    assert np.mean(errors > 0.30) < 0.15                  # the cut-off drops a few


def test_same_seed_same_bytes(tmp_path):
    for name in ("a", "b"):
        write_dataset(simulate("paper", 12, 5, seed=11), tmp_path / name)
    for f in ("poses.csv", "verification.csv", "truth.json"):
        assert filecmp.cmp(tmp_path / "a" / f, tmp_path / "b" / f, shallow=False), f
    write_dataset(simulate("paper", 12, 5, seed=12), tmp_path / "c")
    assert not filecmp.cmp(tmp_path / "a" / "poses.csv", tmp_path / "c" / "poses.csv",
                           shallow=False)


def test_noise_scale_zero_is_noise_free():
    data = simulate("clean", 30, 0, seed=2, noise_scale=0.0)
    assert data.poses["error_mm"].max() < 1e-9
    assert data.truth.noise_scale == 0.0


def test_pool_is_filtered_and_rejections_recorded():
    data = simulate("paper", 60, 10, seed=3)
    assert data.poses["error_mm"].max() <= 0.30
    assert len(data.poses) == 60 and len(data.verification) == 10
    assert sum(data.truth.rejected["poses"].values()) > 0


def _write(tmp_path, frame):
    path = tmp_path / "poses.csv"
    frame.to_csv(path, index=False)
    return path


@pytest.fixture
def good_frame(tmp_path):
    write_dataset(simulate("clean", 5, 0, seed=0), tmp_path / "ds")
    return pd.read_csv(tmp_path / "ds" / "poses.csv")


def test_loader_accepts_good_and_names_row_and_column(tmp_path, good_frame):
    assert len(read_poses(_write(tmp_path, good_frame))) == 5
    bad = good_frame.astype({"ty_mm": object})
    bad.loc[2, "ty_mm"] = "abc"
    with pytest.raises(DataSetError, match=r"poses.csv, row 4, column ty_mm: 'abc'"):
        read_poses(_write(tmp_path, bad))
    with pytest.raises(DataSetError, match="missing column"):
        read_poses(_write(tmp_path, good_frame.drop(columns=["q0"])))
    dup = good_frame.copy()
    dup.loc[3, "id"] = dup.loc[1, "id"]
    with pytest.raises(DataSetError, match=r"row 5, column id: .* appears twice"):
        read_poses(_write(tmp_path, dup))
    quat = good_frame.copy()
    quat.loc[0, "q0"] = 3.0
    with pytest.raises(DataSetError, match=r"row 2, columns q0\.\.qz: quaternion norm"):
        read_poses(_write(tmp_path, quat))
    nan = good_frame.copy()
    nan.loc[1, "j2_deg"] = np.nan
    with pytest.raises(DataSetError, match="row 3, column j2_deg"):
        read_poses(_write(tmp_path, nan))
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "nowhere")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (tmp_path / "empty.csv").write_text("")
        with pytest.raises(DataSetError, match="not a readable CSV"):
            read_poses(tmp_path / "empty.csv")


def test_tensioned_wires_take_the_load_off_the_servos():
    theta = sample_joint_angles(30, np.random.default_rng(9))
    exact, _ = true_marker_positions(theta, TrueRobot())
    mech = Mechanism(options=ModelOptions(servo_kp=700.0))
    servo_only = mech.place_compliant(theta)
    with_wires = mech.place_compliant(theta, wires=True)
    _, feasible = mech.wire_tensions(mech.place_exact(theta).qpos)
    assert np.array_equal(with_wires.accepted, feasible & servo_only.accepted)
    assert all(r == "no feasible wire tension" for r, ok in
               zip(with_wires.reasons, feasible, strict=True) if not ok)
    keep = with_wires.accepted
    sag_servo = np.linalg.norm(servo_only.markers[keep] - exact[keep], axis=2).mean()
    sag_wires = np.linalg.norm(with_wires.markers[keep] - exact[keep], axis=2).mean()
    assert sag_wires < 0.2 * sag_servo
