"""One data-set format and loader for every robot, and one ``calibrate`` report on it.

The platform's folder and a serial robot's (``robot.json``) load through one
``load_dataset``; the folder's robot turns the tables into readings and poses in its own
units and types its truth; the report is one code path (recovery against the truth
projected onto the model, true accuracy over the robot's grid) for both.
"""

import json

import numpy as np
import pandas as pd
import pytest

from sim.dataset import PLATFORM, load_dataset, write_dataset
from sim.errors import DataSetError
from study.cli import main


@pytest.fixture()
def serial_set(arm_files, tmp_path):
    out = tmp_path / "arm_ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "20", "--verification", "6", "--seed", "3",
                 "--out", str(out)]) == 0
    return out


@pytest.fixture()
def platform_set(tmp_path):
    out = tmp_path / "platform_ds"
    assert main(["simulate", "--scenario", "clean", "--poses", "24", "--verification", "6",
                 "--seed", "2", "--out", str(out)]) == 0
    return out


def test_one_loader_reads_both_robots_in_their_units(serial_set, platform_set):
    from sim.serial.dataset import SerialTruth
    from sim.truth_record import TruthRecord

    platform = load_dataset(platform_set)
    assert platform.robot is PLATFORM and isinstance(platform.truth, TruthRecord)
    q, measured = platform.arrays()
    np.testing.assert_array_equal(measured[:, :3, 3],
                                  platform.poses[["tx_mm", "ty_mm", "tz_mm"]].to_numpy())
    assert np.allclose(np.degrees(q), platform.poses[["j1_deg", "j2_deg", "j4_deg",
                                                      "j5_deg"]].to_numpy(), rtol=1e-14)
    serial = load_dataset(serial_set)
    assert serial.robot.name == "arm" and isinstance(serial.truth, SerialTruth)
    assert serial.robot.reading_columns == ("j1_deg", "j2_deg", "j3_mm", "j4_deg")
    q, measured = serial.arrays()                  # m and rad; the prismatic joint in m
    np.testing.assert_allclose(measured[:, :3, 3] * 1000.0,
                               serial.poses[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(),
                               rtol=1e-14)
    np.testing.assert_allclose(q[:, 2] * 1000.0, serial.poses["j3_mm"].to_numpy(),
                               rtol=1e-14)
    assert serial.robot.mm_per_length == 1000.0 and platform.robot.mm_per_length == 1.0
    assert serial.verification_arrays()[0].shape == (6, 4)


def test_a_serial_data_set_round_trips_through_the_one_writer(serial_set, tmp_path):
    data = load_dataset(serial_set)
    written = write_dataset(data, tmp_path / "copy")
    assert sorted(p.name for p in written) == ["poses.csv", "robot.json", "truth.json",
                                               "verification.csv"]
    again = load_dataset(tmp_path / "copy")
    pd.testing.assert_frame_equal(again.poses, data.poses)
    pd.testing.assert_frame_equal(again.verification, data.verification)
    assert again.truth.to_dict() == data.truth.to_dict()
    assert again.robot.settings == data.robot.settings


@pytest.mark.parametrize("which", ["platform", "serial"])
def test_a_header_only_verification_file_means_no_verification_poses(
        which, serial_set, platform_set, capsys):
    from study.reporting.calibration_report import calibration_report

    folder = platform_set if which == "platform" else serial_set
    path = folder / "verification.csv"
    path.write_text(path.read_text().splitlines()[0] + "\n")
    data = load_dataset(folder)
    assert len(data.verification) == 0 and data.verification_arrays() is None
    with pytest.raises(DataSetError, match="no verification poses"):
        data.require_verification()
    assert "verification" not in calibration_report(folder)["rms"]
    assert main(["calibrate", str(folder)]) == 0
    assert "no verification poses in the data set" in capsys.readouterr().out


def test_simulate_writes_no_verification_file_without_verification_poses(arm_files,
                                                                         tmp_path):
    for extra in ([], ["--robot", str(arm_files / "arm.urdf"), "--base", "base",
                       "--tool", "tcp"]):
        out = tmp_path / f"none{len(extra)}"
        assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(out),
                     *extra]) == 0
        assert not (out / "verification.csv").exists()
        assert load_dataset(out).verification is None


def test_the_serial_report_is_the_platforms_recovery_and_accuracy(serial_set):
    """Recovery against the projection over the accuracy poses, as every other command."""
    from study.calibration.accuracy import truth_reference
    from study.calibration.dataset_fit import dataset_fit
    from study.reporting.calibration_report import calibration_report

    report = calibration_report(serial_set)
    assert report["robot"] == "arm" and report["recovery_reference"] == "projected"
    assert report["model_error"]["translation_mm"] < 1e-9        # an exact base set
    assert report["accuracy_over"] == "256 random joint values inside the limits"
    fit = dataset_fit(serial_set)
    _, grid = truth_reference(fit.data)
    projected = grid.projection(fit.model)
    shown = fit.model.shown()
    np.testing.assert_allclose([p["true"] for p in report["parameters"]],
                               projected * shown.factors, rtol=1e-9, atol=1e-12)
    assert report["true_accuracy"]["translation_mm"] == pytest.approx(
        grid.score(fit.result).translation_mm, rel=1e-12)
    z = np.array([p["z"] for p in report["parameters"]])
    assert report["recovery_mean_z2"] == pytest.approx(np.mean(z ** 2), rel=1e-12)


def test_outlier_rejection_reaches_the_platform(platform_set):
    from study.reporting.calibration_report import calibration_report

    poses = pd.read_csv(platform_set / "poses.csv")
    poses.loc[5, "tx_mm"] += 5.0                     # one pose 5 mm off (noise ~0.1 mm)
    poses.to_csv(platform_set / "poses.csv", index=False)
    report = calibration_report(platform_set, reject_outliers=True)
    assert [o["id"] for o in report["outliers"]] == [int(poses.loc[5, "id"])]
    assert report["n_poses"] == len(poses) - 1
    kept = calibration_report(platform_set)
    assert "outliers" not in kept and kept["n_poses"] == len(poses)
    assert report["rms"]["final"]["translation_mm"] < 0.5 * kept["rms"]["final"][
        "translation_mm"]


def test_robot_kind_options_are_refused_in_one_line(serial_set, platform_set, capsys):
    from sim.serial.dataset import serial_robot_of

    assert main(["calibrate", str(serial_set), "--model", "full"]) == 2
    err = capsys.readouterr().err.strip()
    assert "'full' names a model of the platform" in err and "\n" not in err
    assert main(["calibrate", str(platform_set), "--compliance"]) == 2
    assert "compliance is built for serial robots" in capsys.readouterr().err
    with pytest.raises(DataSetError, match="platform's data set"):
        serial_robot_of(load_dataset(platform_set))
    assert main(["verify", str(platform_set), "--model", str(serial_set / "robot.json")]) == 2
    assert "platform's data set" in capsys.readouterr().err


def test_a_robot_json_naming_a_missing_robot_is_refused_on_load(serial_set):
    path = serial_set / "robot.json"
    doc = json.loads(path.read_text())
    doc["robot"] = "/nowhere/arm.urdf"
    path.write_text(json.dumps(doc))
    with pytest.raises(DataSetError, match=r"robot file '/nowhere/arm\.urdf' not found"):
        load_dataset(serial_set)


def test_the_library_simulates_a_serial_data_set_as_simulate_writes_it(arm_files, tmp_path):
    """sim.serial.simulate: the same tables and truth as the CLI, without the base values."""
    from sim.scenarios import get_scenario
    from sim.serial.simulate import run_settings, simulate_serial
    from study.identification.serial_model import measured_setup

    out = tmp_path / "cli"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "15", "--verification", "4", "--seed", "5",
                 "--out", str(out)]) == 0
    written = load_dataset(out)
    source = str((arm_files / "arm.urdf").resolve())
    arm, _ = measured_setup(source, "base", "tcp", None, "pose")
    settings = run_settings(source, "base", "tcp", None, "pose", "clean", 5, 1.0)
    data = simulate_serial(arm, settings, get_scenario("clean"), 15, 4,
                           np.random.default_rng(5))
    pd.testing.assert_frame_equal(data.poses, written.poses, rtol=1e-9)
    pd.testing.assert_frame_equal(data.verification, written.verification, rtol=1e-9)
    np.testing.assert_array_equal(data.truth.errors, written.truth.errors)
    assert data.truth.base_values is None and written.truth.base_values is not None
    write_dataset(data, tmp_path / "lib")                   # loads back without base values
    again = load_dataset(tmp_path / "lib")
    assert again.truth.base_values is None and again.robot.settings == settings


def test_montecarlo_case_means_its_pool_and_k_for_a_serial_robot_too(arm_files, tmp_path):
    """--case was silently replaced by the serial defaults (20 of 100) with --robot."""
    out = tmp_path / "mc"
    assert main(["montecarlo", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--case", "15of20", "--trials", "1", "--workers", "1",
                 "--searches", "random", "--out", str(out)]) == 0
    spec = json.loads((out / "study.json").read_text())["spec"]
    assert (spec["pool"], spec["k"]) == (20, 15)
