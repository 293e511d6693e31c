"""``export``: a calibration written back into the robot's URDF, and as YAML.

The round trip is the test: the exported URDF, loaded with the harness's own loader and with
MuJoCo's URDF import, reproduces the calibrated model's poses (in the tracker frame) to
1e-9 m on random joint values; every element the export does not own is left as it was.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from sim.serial.export import error_transform, matrix_rpy, origin_of
from sim.serial.robot import load_robot
from sim.serial.spec import rpy_matrix
from study.cli import main


def _joint_to(root: ET.Element, child: str) -> ET.Element:
    return next(j for j in root.findall("joint") if j.find("child").get("link") == child)


@pytest.fixture(scope="module", params=[("pose", None), ("position", "0.03 -0.02 0.05")],
                ids=["pose", "position+offset"])
def exported(request, tmp_path_factory):
    measure, offset = request.param
    root = tmp_path_factory.mktemp(f"export_{measure}")
    extra = ["--tool-offset", *offset.split()] if offset else []
    assert main(["simulate", "--robot", "ur10", "--measure", measure, "--poses", "40",
                 "--verification", "0", "--seed", "5", *extra, "--out",
                 str(root / "ds")]) == 0
    out = root / "ur10_calibrated.urdf"
    assert main(["export", str(root / "ds"), "--format", "urdf", "--out", str(out)]) == 0
    return root, out


def _calibrated(root: Path):
    from sim.serial.dataset import serial_robot_of
    from study.calibration.dataset_fit import dataset_fit

    calibration = dataset_fit(root / "ds")
    return serial_robot_of(calibration.data), calibration.result


def test_the_exported_urdf_reproduces_the_calibrated_poses(exported):
    root, out = exported
    seen, fit = _calibrated(root)
    tree = ET.parse(out).getroot()
    to_tracker = origin_of(_joint_to(tree, "tracker"))          # base -> tracker
    back = load_robot(out, "base_link", "tool0_measured")
    q = seen.sample_joints(300, np.random.default_rng(2))
    expected = seen.forward(q, fit.parameters)                       # tracker frame, m
    got = np.linalg.inv(to_tracker) @ back.forward(q)
    assert np.abs(got[:, :3, 3] - expected[:, :3, 3]).max() < 1e-9
    assert np.abs(got[:, :3, :3] - expected[:, :3, :3]).max() < 1e-9


def test_mujoco_reads_the_exported_urdf_to_the_same_poses(exported, tmp_path):
    import mujoco

    root, out = exported
    seen, fit = _calibrated(root)
    doc = ET.parse(out)
    robot = doc.getroot()
    for link in robot.findall("link"):               # meshes live elsewhere: geometry off
        for child in list(link):
            if child.tag in ("visual", "collision"):
                link.remove(child)
        if link.find("inertial") is None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", {"value": "0.01"})
            ET.SubElement(inertial, "inertia", {k: "1e-6" if k in ("ixx", "iyy", "izz")
                                                else "0" for k in
                                                ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")})
    mj = ET.SubElement(robot, "mujoco")
    ET.SubElement(mj, "compiler", {"fusestatic": "false", "discardvisual": "true"})
    path = tmp_path / "for_mujoco.urdf"
    doc.write(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    names = [j.name for j in seen.chain.joints]
    addresses = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                 for n in names]

    def pose(body: str) -> np.ndarray:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        m = np.eye(4)
        m[:3, :3] = data.xmat[b].reshape(3, 3)
        m[:3, 3] = data.xpos[b]
        return m

    q = seen.sample_joints(50, np.random.default_rng(3))
    expected = seen.forward(q, fit.parameters)
    worst = 0.0
    for row, values in enumerate(q):
        data.qpos[:] = 0.0
        data.qpos[addresses] = values
        mujoco.mj_kinematics(model, data)
        got = np.linalg.inv(pose("tracker")) @ pose("tool0_measured")
        worst = max(worst, float(np.abs(got - expected[row]).max()))
    assert worst < 1e-9, worst


def test_everything_the_export_does_not_own_is_unchanged(exported):
    root, out = exported
    seen, _ = _calibrated(root)
    source = Path(seen.chain.source)
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    before = ET.parse(source, parser=parser).getroot()
    after = ET.parse(out, parser=ET.XMLParser(target=ET.TreeBuilder(
        insert_comments=True))).getroot()
    chain_joints = {j.name for j in seen.chain.joints[1:]}
    old = [e for e in before]
    new = [e for e in after][:len(old)]
    assert [e.tag for e in old] == [e.tag for e in new]          # comments kept, in place
    for a, b in zip(old, new, strict=True):
        if a.tag == "joint" and a.get("name") in chain_joints:
            assert a.find("axis").attrib == b.find("axis").attrib
            assert a.find("limit").attrib == b.find("limit").attrib
            continue
        assert ET.tostring(a) == ET.tostring(b), a.get("name")
    added = [e for e in after][len(old):]
    assert [e.tag for e in added] == ["link", "link", "joint", "joint"]


def test_rpy_and_error_transforms_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(500):
        rpy = rng.uniform(-np.pi, np.pi, 3)
        rpy[1] = rng.uniform(-1.5, 1.5)
        r = rpy_matrix(rpy)
        assert np.abs(rpy_matrix(matrix_rpy(r)) - r).max() < 1e-14
    r = rpy_matrix(np.array([0.3, np.pi / 2, -0.2]))                 # gimbal lock
    assert np.abs(rpy_matrix(matrix_rpy(r)) - r).max() < 1e-12
    e = np.array([1e-3, -2e-3, 5e-4, 1e-3, 2e-3, -3e-3])
    m = error_transform(e)
    assert np.allclose(m[:3, 3], e[:3]) and np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3))


def test_yaml_export_and_refusals(exported, tmp_path, capsys):
    root, _ = exported
    out = tmp_path / "cal.yaml"
    assert main(["export", str(root / "ds"), "--format", "yaml", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith('dataset: "') and "parameters:\n  - name: " in text
    assert text.count("    std: ") == text.count("  - name: ") > 10
    capsys.readouterr()
    assert main(["export", str(root / "ds"), "--format", "yaml", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err                    # no --force: kept
    assert main(["export", str(root / "ds"), "--format", "urdf", "--out",
                 str(tmp_path / "x.yaml")]) == 2
    assert "must end in .urdf" in capsys.readouterr().err
    platform = tmp_path / "p"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out",
                 str(platform)]) == 0
    capsys.readouterr()
    assert main(["export", str(platform), "--format", "urdf", "--out",
                 str(tmp_path / "p.urdf")]) == 2
    assert "platform's data set" in capsys.readouterr().err
    assert main(["export", str(platform), "--format", "yaml", "--out",
                 str(tmp_path / "p.yaml")]) == 0
    assert "  - name: " in (tmp_path / "p.yaml").read_text()


def test_verify_scores_the_export_as_calibrate_does_and_registers_the_nominal(exported,
                                                                               capsys):
    """The exported file, scored as written, gives calibrate's own verification RMS; the
    nominal file is registered on the pool (12 or 9 parameters) and scores worse."""
    import json

    root, _ = exported
    assert main(["simulate", "--robot", "ur10", "--poses", "40", "--verification", "25",
                 "--seed", "8", "--out", str(root / "held")]) == 0
    assert main(["export", str(root / "held"), "--format", "urdf", "--out",
                 str(root / "held.urdf")]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(root / "held"), "--json"]) == 0
    calibrated = json.loads(capsys.readouterr().out)["rms"]["verification"]
    assert main(["verify", str(root / "held"), "--model", str(root / "held.urdf"),
                 "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)
    assert scored["mode"].startswith("as written") and scored["n_poses"] == 25
    assert scored["rms"]["translation_mm"] == pytest.approx(calibrated["translation_mm"],
                                                            rel=1e-9)
    assert scored["rms"]["rotation_deg"] == pytest.approx(calibrated["rotation_deg"], rel=1e-9)
    assert len(scored["poses"]) == 25 and len(scored["worst"]) == 5
    from sim.serial.dataset import read_settings

    source = read_settings(root / "held").robot
    assert main(["verify", str(root / "held"), "--model", source, "--json"]) == 0
    registered = json.loads(capsys.readouterr().out)
    assert registered["mode"].startswith("registered on 40 pool poses")
    assert registered["rms"]["translation_mm"] > 3 * scored["rms"]["translation_mm"]
    assert main(["verify", str(root / "held"), "--model", str(root / "held.urdf")]) == 0
    assert "RMS" in capsys.readouterr().out


def test_verify_refuses_bad_models_in_one_line(tmp_path, capsys):
    held = tmp_path / "held"
    assert main(["simulate", "--robot", "ur10", "--poses", "20", "--verification", "5",
                 "--out", str(held)]) == 0
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link")
    other = tmp_path / "other.urdf"
    other.write_text('<robot name="o"><link name="base_link"/><link name="tool0"/><joint '
                     'name="j" type="revolute"><parent link="base_link"/><child '
                     'link="tool0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>'
                     '</robot>')
    for model, message in ((tmp_path / "nothere.urdf", "robot file"),
                           (bad, "not readable XML"), (other, "are not the data set's"),
                           (tmp_path, "is a folder")):
        capsys.readouterr()
        assert main(["verify", str(held), "--model", str(model)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (model, err)


def test_the_platforms_calibrated_mjcf_reproduces_the_calibrated_kinematics(tmp_path, capsys):
    """MuJoCo reading the exported MJCF, joints set to reading + offset (the loop closed in
    closed form), puts the markers where the calibrated kinematics puts them."""
    import mujoco

    from sim.dataset import encoder_angles, load_dataset, measured_poses
    from sim.kinematics import forward_kinematics, sample_joint_angles
    from sim.mjcf import MARKER_SITES
    from sim.truth import TOOL_DEFINITION, TrueRobot, closed_loop_angles
    from study.calibration import calibrate

    data_dir = tmp_path / "platform"
    assert main(["simulate", "--scenario", "paper", "--poses", "20", "--verification", "0",
                 "--out", str(data_dir)]) == 0
    out = tmp_path / "calibrated.xml"
    assert main(["export", str(data_dir), "--format", "mjcf", "--out", str(out)]) == 0
    assert "encoder reading + offset" in capsys.readouterr().out
    data = load_dataset(data_dir)
    params = calibrate(encoder_angles(data.poses), measured_poses(data.poses)).parameters
    model = mujoco.MjModel.from_xml_path(str(out))
    state = mujoco.MjData(model)
    q = sample_joint_angles(25, np.random.default_rng(1)) * 0.8
    offsets = np.array([params[f"offset{j}"] for j in (1, 2, 4, 5)])
    angles = closed_loop_angles(q + offsets, TrueRobot(params=params))
    names = ("J1", "J2", "J3", "J4", "J5", "J2b")
    address = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
               for n in names]
    tracker = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tracker")
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in MARKER_SITES]
    expected = forward_kinematics(q, params)                       # tracker frame, mm
    worst = 0.0
    for row in range(len(q)):
        state.qpos[:] = 0.0
        state.qpos[address] = angles[row]
        mujoco.mj_kinematics(model, state)
        r, x = state.xmat[tracker].reshape(3, 3), state.xpos[tracker]
        got = (state.site_xpos[sites] - x) @ r * 1000.0            # in the tracker frame, mm
        want = TOOL_DEFINITION @ expected[row, :3, :3].T + expected[row, :3, 3]
        worst = max(worst, float(np.abs(got - want).max()))
    assert worst < 1e-9, worst                                      # mm
    capsys.readouterr()
    assert main(["export", str(tmp_path / "platform"), "--format", "mjcf", "--out",
                 str(tmp_path / "x.urdf")]) == 2
    assert "must end in .xml" in capsys.readouterr().err
