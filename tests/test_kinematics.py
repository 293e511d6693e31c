import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.kinematics import (
    JOINT_RANGES,
    forward_kinematics,
    joint_jacobian,
    pose_and_jacobian,
    sample_joint_angles,
)
from sim.parameters import Parameters
from sim.reference import forward_kinematics_one, jacobian_central_differences
from sim.transforms import pose_error, rotation_exp, rotation_log


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_zero_configuration_base_and_tracker_frames():
    T = forward_kinematics(np.zeros((1, 4)), frame="base")[0]
    np.testing.assert_allclose(T[:3, 3], [400.0, 0.0, 560.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
    Tt = forward_kinematics(np.zeros((1, 4)))[0]
    # tracker frame: x_T = x_W, y_T = z_W, z_T = -y_W, base origin at (0, -500, -1500) mm
    np.testing.assert_allclose(Tt[:3, 3], [400.0, 60.0, -1500.0], atol=1e-12)


@pytest.mark.parametrize("theta", np.radians([-40.0, -7.5, 12.0, 30.0]))
def test_single_joint_moves(theta):
    c, s = np.cos(theta), np.sin(theta)
    cases = {
        0: ([400 * c + 560 * s, 0.0, -400 * s + 560 * c], theta),   # J1 swings all about y
        1: ([400.0, -400 * s, 160 + 400 * c], 0.0),                # parallelogram translates
        2: ([400 * c, 0.0, 560 - 400 * s], theta),                 # J4 at (0, 0, 560)
        3: ([350 + 50 * c, 0.0, 560 - 50 * s], theta),             # J5 at (350, 0, 560)
    }
    for joint, (position, pitch) in cases.items():
        q = np.zeros((1, 4))
        q[0, joint] = theta
        T = forward_kinematics(q, frame="base")[0]
        np.testing.assert_allclose(T[:3, 3], position, atol=1e-9, err_msg=f"joint {joint}")
        np.testing.assert_allclose(T[:3, :3], ry(pitch), atol=1e-12, err_msg=f"joint {joint}")


def test_nominal_orientation_is_pure_pitch_everywhere():
    q = sample_joint_angles(500, np.random.default_rng(3))
    R = forward_kinematics(q, frame="base")[:, :3, :3]
    pitch = q[:, 0] + q[:, 2] + q[:, 3]
    expected = np.stack([ry(a) for a in pitch])
    np.testing.assert_allclose(R, expected, atol=1e-14)
    # roll and yaw are zero to machine precision
    np.testing.assert_allclose(R[:, 1, :], np.tile([0.0, 1.0, 0.0], (500, 1)), atol=1e-15)


def test_vectorised_fk_equals_pose_by_pose_reference():
    rng = np.random.default_rng(7)
    q = sample_joint_angles(50, rng)
    params = Parameters.nominal().perturbed(rng, scale=3.0)
    fast = forward_kinematics(q, params)
    slow = np.stack([forward_kinematics_one(qi, params) for qi in q])
    np.testing.assert_allclose(fast, slow, atol=1e-9, rtol=0)


def column_relative_error(a, b):
    num = np.linalg.norm((a - b).reshape(-1, a.shape[-1]), axis=0)
    den = np.linalg.norm(a.reshape(-1, a.shape[-1]), axis=0)
    return num / den


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_analytic_jacobian_matches_central_differences(seed):
    rng = np.random.default_rng(seed)
    q = sample_joint_angles(20, rng)
    params = Parameters.nominal().perturbed(rng, scale=5.0)   # far from nominal
    _, jac = pose_and_jacobian(q, params)
    num = jacobian_central_differences(q, params, step=1e-5)
    err = column_relative_error(jac, num)
    assert err.max() < 1e-6, err


def test_joint_jacobian_matches_differences():
    rng = np.random.default_rng(4)
    q = sample_joint_angles(10, rng)
    params = Parameters.nominal().perturbed(rng)
    jac = joint_jacobian(q, params)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        up, down = forward_kinematics(q + dq, params), forward_kinematics(q - dq, params)
        err = pose_error(up, down) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], err, atol=1e-5)


def test_rotation_log_exp_round_trip_including_large_angles():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(200, 3))
    w *= (rng.uniform(0, np.pi - 1e-3, 200) / np.linalg.norm(w, axis=1))[:, None]
    w[:5] *= 1e-12
    np.testing.assert_allclose(rotation_log(rotation_exp(w)), w, atol=1e-9)
    R = Rotation.random(50, random_state=1).as_matrix()
    np.testing.assert_allclose(rotation_log(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-9)


def test_bad_joint_angles_rejected():
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        forward_kinematics(np.zeros((3, 5)))
    q = np.zeros((3, 4))
    q[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"row\(s\) \[1\]"):
        forward_kinematics(q)
    with pytest.raises(ValueError, match="unknown frame"):
        forward_kinematics(np.zeros((1, 4)), frame="world")


def test_sampling_inside_ranges_and_seeded():
    a = sample_joint_angles(1000, np.random.default_rng(2))
    b = sample_joint_angles(1000, np.random.default_rng(2))
    assert a.tobytes() == b.tobytes()
    assert np.all(a >= JOINT_RANGES[:, 0]) and np.all(a <= JOINT_RANGES[:, 1])


@pytest.mark.parametrize("tilts", [(None, None), ((0.01, -0.02), (0.003, 0.004))])
def test_compiled_chain_equals_op_by_op_products(tilts):
    """sim.chain reassociates the products: same frames as multiplying op by op."""
    from sim.kinematics import FIRST_JOINT_OP, build_chain, chain_frames, final_frame

    rng = np.random.default_rng(7)
    q = np.concatenate([sample_joint_angles(12, rng), rng.normal(0, 0.01, (12, 1))], axis=1)
    p = Parameters.nominal().perturbed(rng, scale=3.0).vector
    ops = build_chain(*tilts)
    np.testing.assert_allclose(final_frame(q, p, ops=ops), chain_frames(q, p, ops=ops)[-1],
                               atol=1e-10, rtol=0)
    np.testing.assert_allclose(final_frame(q, p, ops=ops, first_op=FIRST_JOINT_OP),
                               chain_frames(q, p, first_op=FIRST_JOINT_OP, ops=ops)[-1],
                               atol=1e-10, rtol=0)
    poses, _ = pose_and_jacobian(q[:, :4], p)
    np.testing.assert_allclose(poses, chain_frames(q[:, :4], p)[-1], atol=1e-10, rtol=0)
