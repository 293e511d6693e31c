"""Pictures: the framing camera, the kept scene, serial robots from their files, env frames."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import study.env  # noqa: F401  (registers the envs)
from sim.framing import Framing, frame_points
from sim.render import SceneView, overlay_text, platform_view
from sim.simulate import spread_joint_angles


@pytest.fixture(scope="module")
def platform() -> SceneView:
    view = platform_view(width=160, height=120)
    try:
        view.draw(np.zeros(4))
    except Exception as exc:  # no OpenGL context on this machine
        pytest.skip(f"headless OpenGL (MUJOCO_GL=egl) unavailable: {exc}")
    return view


def _image_coordinates(framing: Framing, points: np.ndarray, aspect: float,
                       fovy: float) -> tuple[np.ndarray, np.ndarray]:
    forward, right, up = framing.basis()
    rel = points - framing.lookat
    depth = framing.distance + rel @ forward
    t = np.tan(np.radians(fovy) / 2)
    return (rel @ right) / (depth * t * aspect), (rel @ up) / (depth * t)


@pytest.mark.parametrize("azimuth, elevation", [(0.0, -10.0), (135.0, -30.0), (300.0, -20.0)])
def test_framing_sees_every_point_and_is_as_close_as_it_can_be(azimuth, elevation):
    points = np.random.default_rng(3).normal(size=(40, 3)) * [1.0, 0.3, 0.6] + [2.0, -1.0, 0.5]
    framing = frame_points(points, 4 / 3, 45.0, azimuth, elevation, margin=0.06)
    u, v = _image_coordinates(framing, points, 4 / 3, 45.0)
    assert (framing.distance + (points - framing.lookat) @ framing.basis()[0] > 0).all()
    assert max(np.abs(u).max(), np.abs(v).max()) <= 0.94 + 1e-6
    # tight: a point touches the frame less the margin, and the image is centred
    assert max(np.abs(u).max(), np.abs(v).max()) > 0.93
    assert abs(u.max() + u.min()) < 0.02 or abs(v.max() + v.min()) < 0.02


def test_framing_uses_mujocos_free_camera_convention(platform):
    """The camera MuJoCo draws looks where :class:`Framing` computes (same forward and up)."""
    platform.draw(np.zeros(4))
    camera = platform._renderer.scene.camera[0]
    forward, _, up = platform.framing.basis()
    np.testing.assert_allclose(camera.forward, forward, atol=1e-6)
    np.testing.assert_allclose(camera.up, up, atol=1e-6)


def test_platform_tool_points_are_the_robots_tool_in_the_tracker_frame(platform):
    from sim.truth import TrueRobot, true_tool_poses

    theta = spread_joint_angles(6, np.random.default_rng(1))
    world = platform.tool_points(theta)
    platform.set_pose(theta[0])
    rotation = platform.data.xmat[platform.tracker_body].reshape(3, 3)
    in_tracker = (world - platform.data.xpos[platform.tracker_body]) @ rotation
    expected = true_tool_poses(theta, TrueRobot())[:, :3, 3] / 1000.0
    np.testing.assert_allclose(in_tracker, expected, atol=1e-6)


def test_the_platform_fills_at_least_forty_percent_of_the_frame_height(platform):
    shares = []
    for theta in spread_joint_angles(10, np.random.default_rng(7)):
        rows = np.flatnonzero(platform.segmentation(theta).any(axis=1))
        shares.append((rows.max() - rows.min() + 1) / platform.height)
    assert np.median(shares) >= 0.40, shares


def test_frames_after_the_first_reuse_the_scene_and_follow_the_pose(platform):
    first = platform.draw(np.radians([20.0, 15.0, -25.0, 10.0]))
    renderer = platform._renderer
    again = platform.draw(np.radians([20.0, 15.0, -25.0, 10.0]))
    moved = platform.draw(np.radians([-30.0, 5.0, 10.0, 40.0]))
    assert platform._renderer is renderer
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    np.testing.assert_array_equal(first, again)
    assert np.abs(first.astype(int) - moved.astype(int)).mean() > 0.5


def test_overlay_writes_only_its_corner():
    image = np.full((120, 160, 3), 200, dtype=np.uint8)
    out = overlay_text(image, ["step 3/6", "O1 0.1234"])
    changed = np.any(out != image, axis=2)
    rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
    assert rows.size and rows.max() < 40 and cols.max() < 100
    assert image[0, 0, 0] == 200                  # the input is not altered


def _serial_example(name: str):
    pytest.importorskip("cmeel", reason="example-robot-data is not installed")
    from sim.serial.examples import example_robot
    from sim.serial.measure import measured_chain
    from sim.serial.robot import load_robot

    path, base, tool = example_robot(name)
    robot = load_robot(str(path), base, tool, None)
    return robot, measured_chain(robot)


@pytest.mark.parametrize("name", ["ur10", "panda"])
def test_serial_robot_is_drawn_from_its_file_with_the_tracker_where_the_harness_puts_it(
        platform, name):
    from sim.serial.render import serial_view

    robot, seen = _serial_example(name)
    view = serial_view(robot, seen, 160, 120)
    q = robot.sample_joints(5, np.random.default_rng(2))
    world = view.tool_points(q)
    view.set_pose(q[0])
    rotation = view.data.xmat[view.tracker_body].reshape(3, 3)
    in_tracker = (world - view.data.xpos[view.tracker_body]) @ rotation
    np.testing.assert_allclose(in_tracker, seen.forward(q)[:, :3, 3], atol=1e-9)
    image = view.draw(q[0])
    assert image.shape == (120, 160, 3) and image.std() > 5
    assert view.segmentation(q[0]).mean() > 0.005          # the robot's meshes are drawn
    view.close()


@pytest.mark.parametrize("env_id, kwargs", [
    ("posecal/PoseSelection-v0", {}), ("posecal/ActivePose-v0", {}),
    ("posecal/PoseSelection-v1", {}), ("posecal/ActivePose-v1", {}),
    ("posecal/PoseSelection-v1", {"robot": "ur10"})])
def test_env_frames_show_the_episode_and_survive_pickling(platform, env_id, kwargs):
    if "robot" in kwargs:
        _serial_example(kwargs["robot"])
    env = gym.make(env_id, render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    at_reset = env.render()
    inner = env.unwrapped
    picture = inner.picture
    for _ in range(2):
        action = (int(np.flatnonzero(inner.action_masks())[0]) if hasattr(inner, "action_masks")
                  else env.action_space.sample())
        env.step(action)
    frame = env.render()
    assert inner.picture is picture                      # the scene is kept
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert np.abs(frame.astype(int) - at_reset.astype(int)).mean() > 0.5
    copy = pickle.loads(pickle.dumps(inner))
    np.testing.assert_array_equal(copy.render(), frame)  # rebuilt, same picture
    copy.close()
    env.close()
    assert inner.picture is None


def test_env_frame_marks_the_pose_just_measured(platform):
    """The latest candidate's mark (red) is drawn where its tool point projects."""
    from study.env.drawing import EpisodePicture

    pool = spread_joint_angles(8, np.random.default_rng(4))
    picture = EpisodePicture(lambda: platform)
    plain = platform.draw(pool[3])
    marked = picture.frame(pool[3], [], pool=pool, open_candidates=np.zeros(8, bool),
                           chosen=[3])
    red = (marked[..., 0].astype(int) - marked[..., 1] > 80) & (
        plain[..., 0].astype(int) - plain[..., 1] <= 80)
    assert red.sum() > 3


@pytest.mark.parametrize("env_id, kwargs", [("posecal/PoseSelection-v1", {}),
                                            ("posecal/ActivePose-v1", {"robot": "ur10"})])
def test_gymnasiums_checker_passes_with_rgb_array(platform, env_id, kwargs):
    from gymnasium.utils.env_checker import check_env

    if "robot" in kwargs:
        _serial_example(kwargs["robot"])
    env = gym.make(env_id, render_mode="rgb_array", **kwargs).unwrapped
    check_env(env, skip_render_check=False)
    env.close()
