"""Mimic joints (URDF ``<mimic>``) on a serial chain: driven by their master, no reading."""

import logging

import numpy as np
import pytest

from sim.serial import load_robot
from sim.transforms import pose_error
from study.calibration.fit import calibrate
from study.identification.serial_model import base_parameters, expected_count

_INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
             'ixz="0" iyz="0"/></inertial>')
# j3 follows j2 (a four-bar or a belt): -0.5 x j2 + 0.1 rad
MIMIC_URDF = f"""<robot name="belted">
<link name="base"/><link name="a">{_INERTIAL}</link><link name="b">{_INERTIAL}</link>
<link name="c">{_INERTIAL}</link><link name="d">{_INERTIAL}</link><link name="tcp"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
 <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
 <origin xyz="0.05 0 0.1" rpy="0 0.2 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2"/></joint>
<joint name="j3" type="revolute"><parent link="b"/><child link="c"/>
 <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2"/>MIMIC</joint>
<joint name="j4" type="revolute"><parent link="c"/><child link="d"/>
 <origin xyz="0.3 0.02 0" rpy="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3"/></joint>
<joint name="tip" type="fixed"><parent link="d"/><child link="tcp"/>
 <origin xyz="0.1 0.03 0.05"/></joint>
</robot>"""
TAG = '<mimic joint="j2" multiplier="-0.5" offset="0.1"/>'


def _write(tmp_path, tag=TAG, name="belted.urdf"):
    path = tmp_path / name
    path.write_text(MIMIC_URDF.replace("MIMIC", tag))
    return path


def test_a_mimic_joint_follows_its_master_and_has_no_reading(tmp_path):
    from sim.serial.dataset import reading_columns

    robot = load_robot(_write(tmp_path), "base", "tcp")
    free = load_robot(_write(tmp_path, "", "free.urdf"), "base", "tcp")  # j3 independent
    assert robot.chain.n_joints == 3 and robot.chain.n_frames == 4
    assert reading_columns(robot) == ["j1_deg", "j2_deg", "j4_deg"]
    assert robot.n_errors == free.n_errors == 30
    rng = np.random.default_rng(1)
    q = robot.sample_joints(50, rng)
    expanded = np.column_stack([q[:, :2], -0.5 * q[:, 1] + 0.1, q[:, 2]])
    errors = rng.normal(0, 1e-3, robot.n_errors)
    np.testing.assert_allclose(robot.forward(q, errors), free.forward(expanded, errors),
                               atol=1e-14)
    np.testing.assert_allclose(robot.chain.forward(q), free.chain.forward(expanded),
                               atol=1e-14)
    _, jac = robot.pose_and_jacobian(q, errors)
    _, free_jac = free.pose_and_jacobian(expanded, errors)
    np.testing.assert_allclose(jac, free_jac, atol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        robot.forward(expanded)


def test_the_true_mujoco_robot_moves_the_mimic_joint_with_its_master(tmp_path):
    from sim.serial.mujoco_truth import mujoco_tool_poses, true_mujoco_model

    robot = load_robot(_write(tmp_path), "base", "tcp")
    rng = np.random.default_rng(2)
    errors = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 2e-3, 3e-3)
    q = robot.sample_joints(20, rng)
    np.testing.assert_allclose(mujoco_tool_poses(true_mujoco_model(robot, errors), robot, q),
                               robot.forward(q, errors), atol=1e-9)


@pytest.mark.parametrize("measure", ["pose", "position"])
def test_noise_free_calibration_with_a_mimic_joint_reproduces_the_true_robot(tmp_path,
                                                                            measure):
    robot = load_robot(_write(tmp_path), "base", "tcp")
    model = base_parameters(robot, measure)
    # a mimic joint's frame is identified as any joint's (its axis sits elsewhere): 4 R + 6
    assert model.rank == expected_count(robot, measure) == (22 if measure == "pose" else 19)
    rng = np.random.default_rng(3)
    truth = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 1e-3, 2e-3)
    q = robot.sample_joints(40, rng)
    fit = calibrate(q, robot.forward(q, truth), model)
    fresh = robot.sample_joints(100, rng)
    gap = pose_error(robot.forward(fresh, fit.parameters), robot.forward(fresh, truth))
    rows = 6 if measure == "pose" else 3
    assert fit.converged and np.abs(gap[:, :rows]).max() < 1e-9


def test_a_mimic_joint_off_the_chain_stays_independent_with_a_warning(tmp_path, caplog):
    tag = '<mimic joint="finger_left" multiplier="1"/>'
    with caplog.at_level(logging.WARNING):
        robot = load_robot(_write(tmp_path, tag), "base", "tcp")
    assert robot.chain.n_joints == 4
    assert "not on the chain" in caplog.text


@pytest.mark.parametrize(("tag", "message"), [
    ('<mimic joint="j2" multiplier="abc"/>', "multiplier='abc' is not a finite number"),
    ('<mimic joint="j2" offset="nan"/>', "offset='nan' is not a finite number"),
    ('<mimic joint="j2" multiplier="1e9"/>', "of at most 1000"),
])
def test_a_broken_mimic_tag_is_one_line_naming_the_joint(tmp_path, tag, message):
    with pytest.raises(ValueError, match=message) as info:
        load_robot(_write(tmp_path, tag), "base", "tcp")
    assert "joint 'j3' mimic" in str(info.value) and "\n" not in str(info.value)


def test_a_mimic_of_a_mimic_is_refused_in_one_line(tmp_path):
    text = MIMIC_URDF.replace("MIMIC", TAG).replace(
        '<axis xyz="1 0 0"/><limit lower="-3" upper="3"/></joint>',
        '<axis xyz="1 0 0"/><limit lower="-3" upper="3"/><mimic joint="j3"/></joint>')
    path = tmp_path / "chained.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match="mimics 'j3', which is not an actuated joint"):
        load_robot(path, "base", "tcp")


def test_simulate_and_calibrate_a_robot_with_a_mimic_joint(tmp_path, capsys):
    """The CLI's data set has no mimic column; calibration reaches the tracker's noise."""
    import json

    import pandas as pd

    from study.cli import main

    path = _write(tmp_path)
    out = tmp_path / "data"
    assert main(["simulate", "--robot", str(path), "--base", "base", "--tool", "tcp",
                 "--poses", "40", "--seed", "2", "--out", str(out)]) == 0
    columns = pd.read_csv(out / "poses.csv").columns
    assert "j3_deg" not in columns and {"j1_deg", "j2_deg", "j4_deg"} <= set(columns)
    capsys.readouterr()
    assert main(["calibrate", str(out), "--json"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["converged"], found
    assert found["true_accuracy"]["translation_mm"] < 0.2 * found["rms"]["initial"][
        "translation_mm"]
    # the exported URDF keeps the mimic tag and reproduces the calibrated model
    exported = tmp_path / "calibrated.urdf"
    assert main(["export", str(out), "--format", "urdf", "--out", str(exported)]) == 0
    assert '<mimic joint="j2"' in exported.read_text()
    capsys.readouterr()
    assert main(["verify", str(out), "--model", str(exported), "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)["rms"]
    assert abs(scored["translation_mm"] - found["rms"]["verification"]["translation_mm"]) < 1e-6


MIMIC_XML = """<mujoco><worldbody><body name="base">
<body name="a" pos="0 0 0.3"><joint name="j1" axis="0 0 1" range="-3 3"/><geom size="0.02"/>
<body name="b" pos="0.05 0 0.1"><joint name="j2" axis="0 1 0" range="-2 2"/><geom size="0.02"/>
<body name="c" pos="0.4 0 0"><joint name="j3" axis="0 1 0" range="-2 2"/><geom size="0.02"/>
<body name="d" pos="0.3 0.02 0"><joint name="j4" axis="1 0 0" range="-3 3"/><geom size="0.02"/>
<site name="tcp" pos="0.1 0.03 0.05"/></body></body></body></body></body></worldbody>
<equality>EQUALITY</equality></mujoco>"""


def test_an_mjcf_joint_equality_is_a_mimic_joint(tmp_path, caplog):
    linear = tmp_path / "linear.xml"
    linear.write_text(MIMIC_XML.replace(
        "EQUALITY", '<joint joint1="j3" joint2="j2" polycoef="0.1 -0.5 0 0 0"/>'))
    free = tmp_path / "free.xml"
    free.write_text(MIMIC_XML.replace("EQUALITY", ""))
    robot = load_robot(linear, "base", "tcp")
    assert robot.chain.joints[2].mimic == ("j2", -0.5, 0.1)
    q = robot.sample_joints(20, np.random.default_rng(4))
    expanded = np.column_stack([q[:, :2], -0.5 * q[:, 1] + 0.1, q[:, 2]])
    np.testing.assert_allclose(robot.forward(q), load_robot(free, "base", "tcp").forward(
        expanded), atol=1e-14)
    curved = tmp_path / "curved.xml"
    curved.write_text(MIMIC_XML.replace(
        "EQUALITY", '<joint joint1="j3" joint2="j2" polycoef="0 1 0.2 0 0"/>'))
    with caplog.at_level(logging.WARNING):
        assert load_robot(curved, "base", "tcp").chain.n_joints == 4
    assert "not linear" in caplog.text
