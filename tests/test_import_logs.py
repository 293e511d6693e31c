"""``import-logs``: recorded-style joint and tracker logs (gaps, duplicates, missing
transforms, clock offsets) -> a data set, with every skipped sample counted by reason.

The logs are written from a simulated UR10 data set, so the imported poses are known: the
matched rows must be those poses, and ``calibrate`` on the import must give what it gives on
the simulated set itself (the same rows, the same numbers).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from study.cli import main


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("logs")
    assert main(["simulate", "--robot", "ur10", "--poses", "30", "--verification", "0",
                 "--seed", "4", "--out", str(root / "sim")]) == 0
    poses = pd.read_csv(root / "sim" / "poses.csv")
    joints = [c for c in poses.columns if c.endswith("_deg")]
    return root, poses, joints


def _write(path, frame):
    frame.to_csv(path, index=False, float_format="%.12g")
    return str(path)


def _plain_tracker_log(poses):
    """A plain tracker log (frame, x_mm .. qz, error_mm) of a poses table's rows."""
    tracker = poses[["id", "tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz", "error_mm"]]
    return tracker.rename(columns={"id": "frame", "tx_mm": "x_mm", "ty_mm": "y_mm",
                                   "tz_mm": "z_mm", "q0": "qw"})


def _import(root, name, joints_csv, tracker_csv, *extra):
    out = root / name
    code = main(["import-logs", "--robot", "ur10", "--joints", joints_csv, "--tracker",
                 tracker_csv, "--out", str(out), *extra])
    return code, out


def test_frame_matching_counts_gaps_and_missing_transforms(source, capsys):
    root, poses, joints = source
    joint_log = poses[["id", *joints]].rename(columns={"id": "frame"})
    # a gap: tracker rows 3 and 4 lost; an extra tracker frame no joint sample has
    tracker = _plain_tracker_log(poses)
    extra = tracker.iloc[[0]].assign(frame=999)
    tracker = pd.concat([tracker.drop(index=[3, 4]), extra])
    code, out = _import(root, "by_frame", _write(root / "j.csv", joint_log),
                        _write(root / "t.csv", tracker), "--verification", "5")
    assert code == 0, capsys.readouterr().err
    stdout = capsys.readouterr().out
    assert "imported 28 poses (23 calibration, 5 verification)" in stdout
    settings = json.loads((out / "robot.json").read_text())
    assert settings["imported_from"]["skipped"] == {
        "no tracker sample for the joint frame": 2, "tracker sample without a joint sample": 1}
    imported = pd.concat([pd.read_csv(out / "poses.csv"), pd.read_csv(out / "verification.csv")])
    kept = poses.drop(index=[3, 4]).reset_index(drop=True)
    assert np.allclose(imported[joints].to_numpy(), kept[joints].to_numpy(), atol=1e-8)
    assert np.allclose(imported[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(),
                       kept[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(), atol=1e-7)


def test_time_matching_with_a_clock_offset_and_late_samples(source, capsys):
    root, poses, joints = source
    joint_log = poses[joints].assign(t=poses["id"] * 0.5)
    tracker = poses[["tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz"]].rename(
        columns={"tx_mm": "x_mm", "ty_mm": "y_mm", "tz_mm": "z_mm", "q0": "qw"})
    t = poses["id"] * 0.5 + 0.003                       # a 3 ms clock offset
    t[[7, 8]] += 0.2                                    # two samples far too late
    tracker = tracker.assign(t=t)
    code, out = _import(root, "by_time", _write(root / "jt.csv", joint_log),
                        _write(root / "tt.csv", tracker), "--match", "time",
                        "--tolerance", "0.01", "--measure", "pose")
    assert code == 0, capsys.readouterr().err
    skipped = json.loads((out / "robot.json").read_text())["imported_from"]["skipped"]
    assert skipped == {"no tracker sample within 0.01 s": 2,
                       "tracker sample without a joint sample": 2}
    assert len(pd.read_csv(out / "poses.csv")) == 28


def test_an_import_calibrates_as_the_simulated_set_does(source, capsys):
    root, poses, joints = source
    joint_log = poses[["id", *joints]].rename(columns={"id": "frame"})
    tracker = _plain_tracker_log(poses)
    code, out = _import(root, "whole", _write(root / "jw.csv", joint_log),
                        _write(root / "tw.csv", tracker))
    assert code == 0
    capsys.readouterr()
    assert main(["calibrate", str(root / "sim"), "--json"]) == 0
    simulated = json.loads(capsys.readouterr().out)
    assert main(["calibrate", str(out), "--json"]) == 0
    imported = json.loads(capsys.readouterr().out)
    for a, b in zip(simulated["parameters"], imported["parameters"], strict=True):
        assert a["name"] == b["name"]
        assert a["identified"] == pytest.approx(b["identified"], rel=1e-6, abs=1e-9)
    assert imported["rms"]["final"]["translation_mm"] == pytest.approx(
        simulated["rms"]["final"]["translation_mm"], rel=1e-6)


def test_an_ndi_export_with_missing_transforms_and_bad_logs(source, tmp_path, capsys):
    _, poses, joints = source
    joint_log = poses[["id", *joints]].rename(columns={"id": "frame"})
    rows = [["Port", "Frame", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error", "State"]]
    for i, r in poses.iterrows():
        values = [r.q0, r.qx, r.qy, r.qz, r.tx_mm, r.ty_mm, r.tz_mm, r.error_mm]
        cells = [f"{v:.12g}" for v in values]
        if i in (2, 9):
            cells[4] = "MISSING"
        rows.append(["1", str(int(r.id)), *cells, "OK"])
    ndi = tmp_path / "ndi.csv"
    ndi.write_text("\n".join(",".join(c) for c in rows) + "\n")
    code, out = _import(tmp_path, "ndi", _write(tmp_path / "j.csv", joint_log), str(ndi))
    assert code == 0, capsys.readouterr().err
    skipped = json.loads((out / "robot.json").read_text())["imported_from"]["skipped"]
    assert skipped == {"tracker transform missing": 2,
                       "no tracker sample for the joint frame": 2}
    # repeated frames, a missing joint column, the wrong key for --match: one line each
    bad = [(joint_log.assign(frame=[0, *joint_log["frame"][1:-1], 0]), "appears twice"),
           (joint_log.drop(columns=[joints[2]]), f"joint '{joints[2][:-4]}' needs one"),
           (joint_log.rename(columns={"frame": "t"}), "--match frame needs a 'frame'"),
           (joint_log.assign(frame=[-1, *joint_log["frame"][1:]]), "is not a frame number"),
           (joint_log.assign(frame=[2.0**60, *joint_log["frame"][1:]]),
            "is not a frame number")]
    for k, (frame, message) in enumerate(bad):
        capsys.readouterr()
        code, out = _import(tmp_path, f"bad{k}", _write(tmp_path / f"b{k}.csv", frame),
                            str(ndi))
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and message in err[0], (k, err)
        assert not out.exists()


def test_static_poses_are_found_in_streams(source, tmp_path, capsys):
    """A stream at 100 Hz: each pose held 1 s (with encoder jitter), 0.5 s moves between
    them; the tracker at 50 Hz sees the held pose (and a wrong one mid-move). Each hold
    becomes one pose: the mean readings and the mean tracker pose; the rest is counted."""
    _, poses, joints = source
    held = poses.iloc[:8]
    rng = np.random.default_rng(0)
    t_j, q_j, t_t, rows_t = [], [], [], []
    t = 0.0
    for k, (_, row) in enumerate(held.iterrows()):
        for step in range(100):                                    # hold
            t_j.append(t + 0.01 * step)
            q_j.append(row[joints].to_numpy(float) + rng.normal(0, 1e-4, len(joints)))
        for step in range(0, 100, 2):
            t_t.append(t + 0.01 * step + 0.001)
            rows_t.append(row)
        t += 1.0
        if k + 1 < len(held):                                      # move to the next pose
            nxt = held.iloc[k + 1][joints].to_numpy(float)
            for step in range(50):
                t_j.append(t + 0.01 * step)
                q_j.append(row[joints].to_numpy(float) + (nxt - row[joints].to_numpy(
                    float)) * step / 50)
            for step in range(10, 40, 2):                          # the tracker, mid-move
                t_t.append(t + 0.01 * step)
                rows_t.append(row + pd.Series({"tx_mm": 50.0}).reindex(row.index,
                                                                       fill_value=0.0))
            t += 0.5
    joint_log = pd.DataFrame(q_j, columns=joints).assign(t=t_j)
    tracker = pd.DataFrame(rows_t)[["tx_mm", "ty_mm", "tz_mm", "q0", "qx", "qy", "qz"]]
    tracker = tracker.rename(columns={"tx_mm": "x_mm", "ty_mm": "y_mm", "tz_mm": "z_mm",
                                      "q0": "qw"}).assign(t=t_t)
    code, out = _import(tmp_path, "static", _write(tmp_path / "j.csv", joint_log),
                        _write(tmp_path / "t.csv", tracker), "--match", "time",
                        "--static-speed", "1", "--dwell", "0.5")
    assert code == 0, capsys.readouterr().err
    imported = pd.read_csv(out / "poses.csv")
    assert len(imported) == 8
    assert np.allclose(imported[joints].to_numpy(), held[joints].to_numpy(), atol=1e-3)
    assert np.allclose(imported[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(),
                       held[["tx_mm", "ty_mm", "tz_mm"]].to_numpy(), atol=1e-6)
    skipped = json.loads((out / "robot.json").read_text())["imported_from"]["skipped"]
    assert skipped["moving (a joint faster than --static-speed)"] > 0
    # the 15 mid-move samples of each of the 7 moves, and the first sample of each hold
    # after a move (the hold's first joint sample still ends a fast step)
    assert skipped["tracker sample outside every static pose"] == 7 * 15 + 7
    capsys.readouterr()
    code, _ = _import(tmp_path, "frame_static", _write(tmp_path / "j2.csv", joint_log),
                      _write(tmp_path / "t2.csv", tracker), "--static-speed", "1")
    assert code == 2 and "--match time" in capsys.readouterr().err


def test_import_checks_the_plans_robot_file(source, tmp_path, capsys):
    """A URDF whose joints changed since the plan (its hash differs): one line, nothing
    written; the unchanged file imports."""
    import shutil

    from sim.serial.examples import resolve_robot

    _, poses, joints = source
    urdf, base, tool = resolve_robot("ur10", None, None)
    mine = tmp_path / "ur10.urdf"
    shutil.copy(urdf, mine)
    plan = tmp_path / "plan"
    assert main(["plan", "--robot", str(mine), "--base", base, "--tool", tool, "--poses",
                 "8", "--pool", "30", "--out", str(plan)]) == 0
    joint_log = poses[["id", *joints]].rename(columns={"id": "frame"})
    args = ["import-logs", "--robot", str(mine), "--base", base, "--tool", tool, "--joints",
            _write(tmp_path / "j.csv", joint_log), "--tracker",
            _write(tmp_path / "t.csv", _plain_tracker_log(poses)), "--plan", str(plan)]
    assert main([*args, "--out", str(tmp_path / "ok")]) == 0
    mine.write_text(mine.read_text().replace('name="elbow_joint" type="revolute"',
                                             'name="elbow_joint"  type="revolute"'))
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "changed")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has changed since" in err[0]
    assert not (tmp_path / "changed").exists()
