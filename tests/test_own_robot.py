"""Calibrate your own robot, end to end, on a simulated UR10 and Panda:

``plan`` -> the planned poses measured on a true robot and written as real logs (a joint CSV
with time stamps, a tracker CSV with a clock offset and dropped samples) -> ``import-logs``
-> ``calibrate`` -> ``export --format urdf`` -> ``verify``: the exported URDF scores the
calibrated RMS on held-out poses, and beats the nominal URDF.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from study.cli import main


@pytest.mark.parametrize("robot", ["ur10", "panda"])
def test_plan_measure_import_calibrate_export_verify(robot, tmp_path, capsys):
    from sim.scenarios import get_scenario
    from sim.serial.dataset import read_settings, reading_columns
    from sim.serial.spec import REVOLUTE
    from sim.transforms import matrix_to_quaternion
    from study.identification.serial_model import measured_setup

    plan = tmp_path / "plan"
    assert main(["plan", "--robot", robot, "--poses", "40", "--pool", "120", "--out",
                 str(plan)]) == 0
    meta = json.loads((plan / "plan.json").read_text())
    arm, _ = measured_setup(meta["robot"], meta["base"], meta["tool"], None, "pose")
    columns = reading_columns(arm.seen)
    targets = np.radians(pd.read_csv(plan / "plan.csv")[columns].to_numpy())
    rng = np.random.default_rng(11)
    held_out = arm.seen.sample_joints(60, rng)
    held_out = held_out[~arm.colliding(held_out)]
    truth = arm.sample_truth(get_scenario("clean"), rng)
    shot = arm.measure(truth, np.vstack([targets, held_out]), get_scenario("clean"), rng)
    n = shot.q.shape[0]
    planned = int(np.sum([np.any(np.all(np.isclose(q, targets), axis=1)) for q in shot.q]))
    assert planned >= 30                                   # most planned poses are seen
    # the logs: joints at 2 Hz with time stamps; the tracker 40 ms late, three samples lost
    revolute = np.array([j.kind == REVOLUTE for j in arm.seen.chain.joints])
    shown = np.where(revolute, np.degrees(shot.readings), shot.readings * 1000.0)
    times = 0.5 * np.arange(n)
    pd.DataFrame(shown, columns=columns).assign(t=times).to_csv(tmp_path / "joints.csv",
                                                                index=False)
    quat = matrix_to_quaternion(shot.measured[:, :3, :3])
    tracker = pd.DataFrame({"t": times + 0.04, "x_mm": shot.measured[:, 0, 3] * 1000.0,
                            "y_mm": shot.measured[:, 1, 3] * 1000.0,
                            "z_mm": shot.measured[:, 2, 3] * 1000.0, "qw": quat[:, 0],
                            "qx": quat[:, 1], "qy": quat[:, 2], "qz": quat[:, 3],
                            "error_mm": shot.fit_error_mm})
    tracker.drop(index=[3, 17, 25]).to_csv(tmp_path / "tracker.csv", index=False,
                                           float_format="%.12g")
    data = tmp_path / "data"
    held = n - planned
    assert main(["import-logs", "--robot", robot, "--joints", str(tmp_path / "joints.csv"),
                 "--tracker", str(tmp_path / "tracker.csv"), "--match", "time",
                 "--tolerance", "0.05", "--verification", str(held), "--out",
                 str(data)]) == 0
    skipped = json.loads((data / "robot.json").read_text())["imported_from"]["skipped"]
    assert skipped == {"no tracker sample within 0.05 s": 3}
    capsys.readouterr()
    assert main(["calibrate", str(data), "--json"]) == 0
    calibrated = json.loads(capsys.readouterr().out)["rms"]["verification"]
    assert main(["export", str(data), "--format", "urdf", "--out",
                 str(tmp_path / "calibrated.urdf")]) == 0
    capsys.readouterr()
    assert main(["verify", str(data), "--model", str(tmp_path / "calibrated.urdf"),
                 "--json"]) == 0
    exported = json.loads(capsys.readouterr().out)["rms"]
    assert exported["translation_mm"] == pytest.approx(calibrated["translation_mm"],
                                                       abs=1e-6)
    assert main(["verify", str(data), "--model", read_settings(data).robot, "--json"]) == 0
    nominal = json.loads(capsys.readouterr().out)["rms"]
    assert nominal["translation_mm"] > 2 * exported["translation_mm"]
