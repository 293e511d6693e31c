"""Joint compliance driven by gravity torques: the torques, the model, the calibration."""

import json

import mujoco
import numpy as np
import pytest

from sim.serial import load_robot
from sim.serial.compliance import gravity_torque, link_side
from study.cli import main

# two links on horizontal axes, point-like masses off the axes, a vertical first joint
ARM = """<mujoco><option gravity="0 0 -9.81"/><worldbody><body name="base">
<body name="l0" pos="0 0 0.2"><joint name="yaw" axis="0 0 1" range="-3 3"/>
<inertial pos="0.02 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
<body name="l1" pos="0 0 0.1"><joint name="shoulder" axis="0 1 0" range="-2 2"/>
<inertial pos="0.25 0 0.01" mass="2" diaginertia="0.01 0.01 0.01"/>
<body name="l2" pos="0.5 0 0"><joint name="elbow" axis="0 1 0" range="-2 2"/>
<inertial pos="0.2 0.01 0" mass="1.5" diaginertia="0.01 0.01 0.01"/>
<site name="tcp" pos="0.4 0 0"/></body></body></body></body></worldbody></mujoco>"""


def _potential(path, chain, q):
    """Gravity's potential energy (J) at joint values ``q`` (J,), by MuJoCo's body COMs."""
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    values = chain.frame_values(q[None])[0]
    for joint, value in zip(chain.joints, values, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(joint.name).id]] = value
    mujoco.mj_kinematics(model, data)
    return float(9.81 * np.sum(model.body_mass * data.xipos[:, 2]))


def test_gravity_torques_are_minus_the_potential_gradient(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    robot = load_robot(path, "base", "tcp")
    q = robot.sample_joints(6, np.random.default_rng(0))
    tau = gravity_torque(robot.chain).of(q)
    h = 1e-6
    for i, qi in enumerate(q):
        for j in range(3):
            up, down = qi.copy(), qi.copy()
            up[j] += h
            down[j] -= h
            numeric = -(_potential(path, robot.chain, up)
                        - _potential(path, robot.chain, down)) / (2 * h)
            assert tau[i, j] == pytest.approx(numeric, abs=1e-6)
    assert np.all(tau[:, 0] == 0.0) and np.abs(tau[:, 1]).max() > 1.0
    np.testing.assert_array_equal(link_side(q, None, tau), q)
    np.testing.assert_allclose(link_side(q, np.array([0, 1e-5, 2e-5]), tau),
                               q + tau * [0, 1e-5, 2e-5])


def test_a_mimic_joint_loads_its_master_through_the_multiplier(tmp_path):
    from test_mimic import MIMIC_URDF, TAG

    path = tmp_path / "belted.urdf"
    path.write_text(MIMIC_URDF.replace("MIMIC", TAG))
    robot = load_robot(path, "base", "tcp")
    from sim.serial.collision import urdf_for_mujoco

    xml = tmp_path / "belted_mj.xml"
    xml.write_text(urdf_for_mujoco(path, geometry=False, inertia=True))
    q = robot.sample_joints(4, np.random.default_rng(1))
    tau = gravity_torque(robot.chain).of(q)
    h = 1e-6
    for qi, ti in zip(q, tau, strict=True):
        up, down = qi.copy(), qi.copy()
        up[1] += h
        down[1] -= h
        model = mujoco.MjModel.from_xml_string(xml.read_text())

        def energy(values, model=model):
            data = mujoco.MjData(model)
            for joint, v in zip(robot.chain.joints, robot.chain.frame_values(values[None])[0],
                                strict=True):
                data.qpos[model.jnt_qposadr[model.joint(joint.name).id]] = v
            mujoco.mj_kinematics(model, data)
            return float(9.81 * np.sum(model.body_mass * data.xipos[:, 2]))

        assert ti[1] == pytest.approx(-(energy(up) - energy(down)) / (2 * h), abs=1e-6)


def test_a_robot_without_masses_is_refused_in_one_line(tmp_path):
    from study.identification.serial_model import base_parameters, with_compliance

    bare = ('<robot name="bare"><link name="base"/><link name="a"/><link name="tcp"/>'
            '<joint name="j" type="revolute"><parent link="base"/><child link="a"/>'
            '<axis xyz="0 1 0"/><limit lower="-1" upper="1"/></joint>'
            '<joint name="t" type="fixed"><parent link="a"/><child link="tcp"/>'
            '<origin xyz="0.3 0 0"/></joint></robot>')
    path = tmp_path / "bare.urdf"
    path.write_text(bare)
    robot = load_robot(path, "base", "tcp")
    with pytest.raises(ValueError, match="carry no mass") as info:
        with_compliance(base_parameters(robot, "position"))
    assert "\n" not in str(info.value)
    assert main(["simulate", "--robot", str(path), "--base", "base", "--tool", "tcp",
                 "--compliance", "5", "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def compliant_ur10(tmp_path_factory):
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    out = tmp_path_factory.mktemp("c") / "ur10"
    assert main(["simulate", "--robot", "ur10", "--poses", "60", "--seed", "3",
                 "--compliance", "5", "--out", str(out)]) == 0
    return out


def test_calibrating_the_compliance_recovers_it_and_the_accuracy(compliant_ur10, capsys):
    """UR10 with 5 urad/(N m) in every joint, 60 poses: the rigid model misses by 0.4 mm."""
    truth = json.loads((compliant_ur10 / "truth.json").read_text())
    assert truth["compliance"] == pytest.approx([5e-6] * 6)
    capsys.readouterr()
    assert main(["calibrate", str(compliant_ur10), "--json"]) == 0
    rigid = json.loads(capsys.readouterr().out)
    assert main(["calibrate", str(compliant_ur10), "--compliance", "--json"]) == 0
    soft = json.loads(capsys.readouterr().out)
    rows = {p["name"]: p for p in soft["parameters"] if p["name"].endswith(".compliance")}
    # the vertical first joint carries no torque, the wrist joints too little
    assert sorted(rows) == ["elbow_joint.compliance", "shoulder_lift_joint.compliance"]
    # the reference is the truth projected onto the model: 5, moved by the wrist joints'
    # compliance the model leaves out (a model error of ~0.3 um)
    for row in rows.values():
        assert row["unit"] == "urad/Nm" and row["true"] == pytest.approx(5.0, rel=1e-3)
        assert abs(row["z"]) < 4 and row["std"] < 2.5
    assert soft["true_accuracy"]["translation_mm"] < 0.4 * rigid["true_accuracy"][
        "translation_mm"]
    assert rigid["lack_of_fit"]["adequate"] is False and soft["lack_of_fit"]["adequate"]
    # against the projection: the soft model reproduces the truth, the rigid one misses by
    # what the sag does to the best rigid fit
    assert soft["model_error"]["translation_mm"] < 1e-3
    assert rigid["model_error"]["translation_mm"] > 0.2


def test_export_lists_the_compliances_in_yaml_and_says_the_urdf_has_none(compliant_ur10,
                                                                       tmp_path, capsys):
    yaml_file = tmp_path / "cal.yaml"
    assert main(["export", str(compliant_ur10), "--format", "yaml", "--compliance", "--out",
                 str(yaml_file)]) == 0
    assert 'name: "shoulder_lift_joint.compliance"' in yaml_file.read_text()
    capsys.readouterr()
    assert main(["export", str(compliant_ur10), "--format", "urdf", "--compliance", "--out",
                 str(tmp_path / "cal.urdf")]) == 0
    assert "compliances are not in the URDF" in capsys.readouterr().out


def test_compliance_standard_deviations_are_honest_over_ur10s():
    """60 compliant UR10s (5 urad/(N m)), 40 poses: every parameter's z-score, pooled."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from sim.serial.examples import example_robot
    from study.experiments.worlds import RobotSpec
    from study.experiments.zscores import zscore_check

    path, base, tool = example_robot("ur10")
    check = zscore_check(40, range(1000, 1060), robot=RobotSpec(str(path), base, tool,
                                                                self_collision=False),
                         compliance=5e-6)
    assert check.z.shape[1] == 32
    assert 0.85 <= check.mean_z2 <= 1.15, check.mean_z2
    assert 0.93 <= check.coverage_95 <= 0.97, check.coverage_95
    assert np.mean(check.z[:, -2:] ** 2) < 1.6


def test_plan_for_compliance_chooses_with_the_compliance_columns(tmp_path, capsys):
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from study.selection.plan import COMPLIANCE_COLUMN_SCALE, planning_blocks

    for flag, name in (([], "rigid"), (["--compliance"], "soft")):
        assert main(["plan", "--robot", "ur10", "--poses", "12", "--pool", "40", *flag,
                     "--out", str(tmp_path / name)]) == 0
    rigid = json.loads((tmp_path / "rigid" / "plan.json").read_text())
    soft = json.loads((tmp_path / "soft" / "plan.json").read_text())
    assert len(soft["parameters"]) == len(rigid["parameters"]) + 2 and soft["compliance"]
    assert soft["parameters"][-1] == "elbow_joint.compliance"
    from sim.serial.examples import example_robot
    from study.identification.serial_model import measured_setup, with_compliance

    path, base, tool = example_robot("ur10")
    _, model = measured_setup(str(path), base, tool, None, "pose")
    soft_model = with_compliance(model)
    q = model.robot.sample_joints(5, np.random.default_rng(0))
    raw, scaled = soft_model.blocks(q), planning_blocks(soft_model, q)
    np.testing.assert_array_equal(scaled[:, :, :30], raw[:, :, :30])
    np.testing.assert_allclose(scaled[:, :, 30:], raw[:, :, 30:] * COMPLIANCE_COLUMN_SCALE)
