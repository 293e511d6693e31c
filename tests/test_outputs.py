"""The output guard: nothing pre-existing is overwritten, mixed or half-written."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.outputs import MARKER, OutputError, output_file, output_folder
from study.cli import main


def checksums(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture()
def hand_written(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "report.md").write_text("my notes\n")
    (folder / "poses.csv").write_text("id\n1\n")
    return folder


def test_folder_is_written_whole_and_replaced_whole(tmp_path):
    out = tmp_path / "out"
    with output_folder(out, "cmd", {"a": 1}) as staging:
        (staging / "x.txt").write_text("1")
        (staging / "stale.txt").write_text("old")
    assert json.loads((out / MARKER).read_text()) == {"command": "cmd", "inputs": {"a": 1},
                                                      "written": ["stale.txt", "x.txt"]}
    with output_folder(out, "cmd", {"a": 1}) as staging:      # same inputs: replaced whole
        (staging / "x.txt").write_text("2")
    assert (out / "x.txt").read_text() == "2" and not (out / "stale.txt").exists()
    with pytest.raises(OutputError, match="other inputs"), output_folder(out, "cmd", {"a": 2}):
        pass
    with (pytest.raises(OutputError, match="not this command's own"),
          output_folder(out, "other", {"a": 1})):
        pass
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no leftovers


def test_a_failed_run_leaves_the_old_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    with output_folder(out, "cmd", {}) as staging:
        (staging / "x.txt").write_text("kept")
    before = checksums(out)
    with pytest.raises(RuntimeError), output_folder(out, "cmd", {}) as staging:
        (staging / "x.txt").write_text("half")
        raise RuntimeError("boom")
    assert checksums(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_output_file_refuses_existing_and_renames_into_place(tmp_path):
    target = tmp_path / "a.npy"
    with output_file(target) as staging:
        assert staging.suffix == ".npy" and staging != target
        np.save(staging, np.ones(3))
    assert np.load(target).tolist() == [1, 1, 1]
    with pytest.raises(OutputError, match="exists"), output_file(target):
        pass
    with output_file(target, force=True) as staging:
        np.save(staging, np.zeros(2))
    assert np.load(target).tolist() == [0, 0]
    with pytest.raises(OutputError, match="empty"), output_file(""):
        pass
    with pytest.raises(OutputError, match="is a folder"), output_file(tmp_path):
        pass


@pytest.mark.parametrize("args", [
    ["simulate", "--poses", "5", "--verification", "0", "--out", "{mine}"],
    ["reproduce", "--no-figures", "--no-spread", "--out", "{mine}"],
    ["simulate", "--poses", "5", "--out", "{mine}/report.md"],
    ["simulate", "--poses", "5", "--out", ""],
    ["render", "--out", "{mine}/report.md"],
    ["render", "--out", "{mine}/picture.txt"],
    ["select", "{mine}", "-k", "3"],
])
def test_cli_refuses_to_overwrite_what_is_there(hand_written, capsys, args):
    before = checksums(hand_written)
    argv = [a.replace("{mine}", str(hand_written)) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert checksums(hand_written) == before


def test_simulate_into_its_own_folder_leaves_no_stale_verification(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["simulate", "--poses", "6", "--verification", "4", "--out", str(out)]) == 0
    assert (out / "verification.csv").exists()
    assert main(["simulate", "--poses", "6", "--verification", "0", "--out", str(out)]) == 2
    assert "other inputs" in capsys.readouterr().err
    assert main(["simulate", "--poses", "6", "--verification", "0", "--out", str(out),
                 "--force"]) == 0
    assert not (out / "verification.csv").exists()           # the old robot's set is gone


def test_select_export_is_not_overwritten_by_a_failing_run(tmp_path, capsys):
    from sim.dataset import write_dataset
    from sim.simulate import simulate

    write_dataset(simulate("clean", 10, 0, seed=1), tmp_path / "ds")
    keep = tmp_path / "keep.npy"
    np.save(keep, np.arange(3.0))
    before = checksums(tmp_path)
    assert main(["select", str(tmp_path / "ds"), "-k", "99", "--export-blocks", str(keep),
                 "--force"]) == 2
    assert main(["select", str(tmp_path / "ds"), "-k", "5", "--export-blocks",
                 str(keep)]) == 2
    assert "exists" in capsys.readouterr().err
    assert checksums(tmp_path) == before


READ_ONLY_COMMANDS = {
    "simulate": ["simulate", "--poses", "5", "--out", "{locked}/ds"],
    "reproduce": ["reproduce", "--no-figures", "--no-spread", "--out", "{locked}/results"],
    "import-ndi": ["import-ndi", "{blocks}", "{blocks}", "--out", "{locked}/ds"],
    "render": ["render", "--out", "{locked}/robot.png"],
    "select": ["select", "--blocks", "{blocks}", "-k", "5", "--export-blocks",
               "{locked}/b.npy"],
    "montecarlo": ["montecarlo", "--trials", "1", "--out", "{locked}/mc"],
}


@pytest.mark.parametrize("command", sorted(READ_ONLY_COMMANDS))
def test_read_only_folder_is_a_one_line_error(tmp_path, command):
    """CI runs as root: drop the capabilities that let root ignore permissions."""
    setpriv = ["setpriv", "--inh-caps=-all",
               "--bounding-set=-dac_override,-dac_read_search,-fowner", "--"]
    if subprocess.run([*setpriv, "true"], capture_output=True).returncode != 0:
        pytest.skip("setpriv not available")
    np.save(tmp_path / "blocks.npy", np.random.default_rng(0).standard_normal((12, 6, 18)))
    locked = tmp_path / "locked"
    locked.mkdir()
    argv = [a.replace("{locked}", str(locked)).replace("{blocks}", str(tmp_path / "blocks.npy"))
            for a in READ_ONLY_COMMANDS[command]]
    os.chmod(locked, 0o555)
    try:
        run = subprocess.run([*setpriv, sys.executable, "-m", "study", *argv],
                             capture_output=True, text=True, timeout=120,
                             env={**os.environ, "MUJOCO_GL": "egl"})
    finally:
        os.chmod(locked, 0o755)
    assert run.returncode == 2, run.stderr
    lines = [line for line in run.stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and "ermission denied" in lines[0], run.stderr
    assert list(locked.iterdir()) == []


def test_internal_errors_and_interrupts_are_one_line(monkeypatch, capsys):
    import study.cli as cli

    def boom(args):
        raise KeyError("unexpected")

    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with(parser(), "model", boom))
    assert cli.main(["model"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (KeyError" in err and "--debug" in err
    with pytest.raises(KeyError):
        cli.main(["--debug", "model"])
    monkeypatch.setattr(cli, "build_parser", lambda: _with(parser(), "model", interrupted))
    assert cli.main(["model"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


def _with(parser, command, func):
    """The parser with ``command`` bound to ``func``."""
    sub = next(a for a in parser._actions if a.dest == "command")
    sub.choices[command].set_defaults(func=func)
    return parser


@pytest.mark.parametrize("args, message", [
    (["simulate", "--out", "x", "--seed", "-1"], "--seed must be between 0 and 2^63 - 1"),
    (["simulate", "--out", "x", "--poses", "10000000"], "more than the 1,000,000 poses"),
    (["montecarlo", "--trials", "2", "--out", "x", "--workers", "99999999999"],
     "--workers must be between 1 and 256"),
    (["montecarlo", "--trials", "2", "--out", "x", "--workers", "0"], "--workers must be"),
    (["montecarlo", "--trials", "2", "--out", ""], "--out is empty"),
    (["montecarlo", "--trials", "2", "--out", "x", "--case", "50of100", "--searches",
      "exhaustive"], "exhaustive search is not feasible"),
    (["calibrate", "nowhere", "--poses", "9-3"], "reversed"),
    (["calibrate", "nowhere", "--poses", "0-99999999999"], "more than 1,000,000"),
])
def test_hostile_sizes_and_values_are_refused_before_any_work(tmp_path, capsys, args,
                                                              message):
    before = sorted(os.listdir(tmp_path))
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(args) == 2
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert sorted(os.listdir(tmp_path)) == before


def test_envs_refuse_a_step_after_the_episode_ended():
    import gymnasium as gym

    import study.env  # noqa: F401

    env = gym.make("posecal/PoseSelection-v0", pool_size=8, k=3).unwrapped
    _, info = env.reset(seed=0)
    done = False
    while not done:
        action = int(np.flatnonzero(info["action_mask"])[0])
        _, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    env.reset(seed=1)
    env.step(int(np.flatnonzero(env.action_masks())[0]))      # a new episode steps again


@pytest.mark.parametrize("edit, message", [
    (lambda t: t["true"].update(a1="long"), "true.a1 must be a finite number"),
    (lambda t: t["true"].update(a1=True), "true.a1 must be a finite number"),
    (lambda t: t["true"].pop("a1"), "lacks ['a1']"),
    (lambda t: t["nominal"].update(zz=1.0), "unknown parameters ['zz']"),
    (lambda t: t["extra_errors"].update(j1_tilt_deg=[1.0]), "must be a list of 2"),
    (lambda t: t["extra_errors"].update(marker_errors_mm=[[0, 0, "x"]] * 3),
     "marker_errors_mm[0][2]"),
    (lambda t: t["extra_errors"].update(gravity=9.81), "unknown extra error(s) ['gravity']"),
    (lambda t: t.update(seed="zero"), "seed must be an integer"),
    (lambda t: t.update(seed=-3), "seed must be an integer from 0 to 2^63 - 1"),
    (lambda t: t.update(scenario=7), "scenario must be a scenario's name"),
    (lambda t: t.update(noise_scale=-1.0), "noise_scale must be a finite number >= 0"),
    (lambda t: t["true"].update(a1=1e200), "true.a1 = 1e+200 is not a parameter"),
])
def test_truth_json_is_validated_whole(tmp_path, capsys, edit, message):
    from sim.dataset import write_dataset
    from sim.simulate import simulate

    write_dataset(simulate("clean", 6, 0, seed=1), tmp_path / "ds")
    path = tmp_path / "ds" / "truth.json"
    truth = json.loads(path.read_text())
    edit(truth)
    path.write_text(json.dumps(truth))
    before = checksums(tmp_path)
    assert main(["calibrate", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert checksums(tmp_path) == before


def test_empty_npy_is_a_one_line_error(tmp_path, capsys):
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    assert main(["select", "--blocks", str(empty), "-k", "3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a readable .npy" in err


def test_calibrate_refuses_non_rigid_poses_and_warns_about_degrees(caplog):
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import simulate
    from study.calibration import calibrate

    data = simulate("clean", 8, 0, seed=2)
    q, T = encoder_angles(data.poses), measured_poses(data.poses)
    scaled = T.copy()
    scaled[3, :3, :3] *= 1.01
    with pytest.raises(ValueError, match=r"measured poses \[3\] \(0-based\) are not rigid"):
        calibrate(q, scaled)
    mirrored = T.copy()
    mirrored[1, :3, 0] *= -1
    with pytest.raises(ValueError, match="not rigid"):
        calibrate(q, mirrored)
    with caplog.at_level("WARNING", logger="study.calibration"):
        calibrate(np.degrees(q), T)
    assert "degrees instead of radians?" in caplog.text


@pytest.mark.parametrize("column, value, message", [
    ("tx_mm", 1e300, "is not a measurement"), ("m2y_mm", -2e4, "is not a measurement"),
    ("error_mm", -0.1, "cannot be negative")])
def test_absurd_numbers_in_a_data_set_are_refused(tmp_path, capsys, column, value, message):
    from sim.dataset import write_dataset
    from sim.simulate import simulate

    write_dataset(simulate("clean", 6, 0, seed=1), tmp_path / "ds")
    path = tmp_path / "ds" / "poses.csv"
    text = path.read_text().splitlines()
    header = text[0].split(",")
    cells = text[2].split(",")
    cells[header.index(column)] = repr(value)
    text[2] = ",".join(cells)
    path.write_text("\n".join(text) + "\n")
    assert main(["calibrate", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "row 3" in err and message in err, err


def test_exhaustive_search_beyond_the_limit_is_refused_at_once(tmp_path, capsys):
    import time

    np.save(tmp_path / "b.npy", np.random.default_rng(0).standard_normal((60, 6, 18)))
    start = time.perf_counter()
    assert main(["select", "--blocks", str(tmp_path / "b.npy"), "-k", "30", "--search",
                 "exhaustive", "--no-bound"]) == 2
    assert time.perf_counter() - start < 5
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "C(60,30) = 1.18e+17 subsets" in err and "elimination" in err
    assert main(["select", "--blocks", str(tmp_path / "b.npy"), "-k", "58", "--search",
                 "exhaustive", "--no-bound", "--max-subsets", "1e4", "--json"]) == 0


def test_a_full_disk_is_one_line_and_leaves_nothing_half_written(tmp_path, capsys,
                                                                 monkeypatch):
    import errno

    import sim.dataset

    out = tmp_path / "ds"
    assert main(["simulate", "--poses", "5", "--verification", "0", "--out", str(out)]) == 0
    before = checksums(tmp_path)
    real = sim.dataset.write_dataset

    def full(dataset, directory):
        real(dataset, directory)                    # half the work, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(directory))

    monkeypatch.setattr(sim.dataset, "write_dataset", full)
    assert main(["simulate", "--poses", "5", "--verification", "0", "--out", str(out),
                 "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert checksums(tmp_path) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_error_hierarchy():
    from sim.dataset import DataSetError
    from sim.errors import InputError, PosecalError, RankDeficientError
    from sim.outputs import OutputError
    from study.calibration import calibrate
    from study.experiments.montecarlo import StudyFolderError

    for cls in (DataSetError, OutputError, StudyFolderError, RankDeficientError):
        assert issubclass(cls, InputError) and issubclass(cls, PosecalError)
        assert issubclass(cls, ValueError)          # existing `except ValueError` still works
    with pytest.raises(RankDeficientError):
        calibrate(np.zeros((6, 4)), np.tile(np.eye(4), (6, 1, 1)))


def test_truth_record_round_trips_exactly_and_rebuilds_the_mechanism(tmp_path):
    from sim.dataset import load_dataset, write_dataset
    from sim.scenarios import get_scenario
    from sim.simulate import simulate
    from sim.truth_record import TruthRecord

    data = simulate("paper", 5, 0, seed=3)
    write_dataset(data, tmp_path / "ds")
    on_disk = json.loads((tmp_path / "ds" / "truth.json").read_text())
    loaded = load_dataset(tmp_path / "ds").truth
    assert isinstance(loaded, TruthRecord) and loaded.to_dict() == on_disk
    assert TruthRecord.from_dict(on_disk).to_dict() == on_disk
    assert loaded.robot() == get_scenario("paper").sample_truth(
        np.random.default_rng(np.random.SeedSequence(3).spawn(3)[0]))
    assert loaded.model_options() == get_scenario("paper").model_options
    assert loaded.with_extra(study_seed=3).to_dict()["study_seed"] == 3


def _special_files(folder):
    """A character device (as root), a FIFO and a socket in ``folder``, by name."""
    import socket
    import stat

    made = {}
    if os.geteuid() == 0:
        os.mknod(folder / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
        made["null"] = "character device"
    os.mkfifo(folder / "fifo")
    made["fifo"] = "FIFO"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(folder / "sock"))
    made["sock"] = "socket"
    return made, sock


def test_the_guard_never_replaces_what_is_not_a_regular_file_or_folder(tmp_path):
    """A device node, a FIFO, a socket and a symlink survive --force untouched."""
    from sim.outputs import check_output_file, check_output_folder

    made, sock = _special_files(tmp_path)
    try:
        for name, kind in made.items():
            target = tmp_path / name
            before = target.lstat()
            for check in (lambda t: check_output_file(t, force=True),
                          lambda t: check_output_folder(t, "cmd", {}, force=True)):
                with pytest.raises(OutputError, match=f"is a {kind}"):
                    check(target)
            with pytest.raises(OutputError, match=f"is a {kind}"), output_file(target, True):
                pass
            after = target.lstat()
            assert (after.st_mode, after.st_ino, after.st_rdev) == (
                before.st_mode, before.st_ino, before.st_rdev)
    finally:
        sock.close()
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "theirs.txt").write_text("keep")
    link = tmp_path / "link"
    link.symlink_to(outside)
    with pytest.raises(OutputError, match="symbolic link"), output_folder(link, "cmd", {},
                                                                          force=True):
        pass
    file_link = tmp_path / "file_link"
    file_link.symlink_to(outside / "theirs.txt")
    with pytest.raises(OutputError, match="symbolic link"), output_file(file_link, True):
        pass
    assert (outside / "theirs.txt").read_text() == "keep" and link.is_symlink()


@pytest.mark.parametrize("force", [False, True])
def test_a_users_file_in_an_output_folder_survives_a_rerun(tmp_path, force):
    out = tmp_path / "out"
    with output_folder(out, "cmd", {"a": 1}) as staging:
        (staging / "x.txt").write_text("1")
    (out / "my_notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "chapter.tex").write_text("mine too")
    with output_folder(out, "cmd", {"a": 1 if not force else 2}, force=force) as staging:
        (staging / "x.txt").write_text("2")
    assert (out / "x.txt").read_text() == "2"
    assert (out / "my_notes.txt").read_text() == "mine"
    assert (out / "sub" / "chapter.tex").read_text() == "mine too"
    assert json.loads((out / MARKER).read_text())["written"] == ["x.txt"]
    # a user's file with the name of an output: refused, nothing changed
    (out / "y.txt").write_text("mine")
    before = checksums(out)
    with (pytest.raises(OutputError, match=r"holds \['y.txt'\], which this command did not"),
          output_folder(out, "cmd", {"a": 3}, force=True) as staging):
        (staging / "x.txt").write_text("3")
        (staging / "y.txt").write_text("ours")
    assert checksums(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no leftovers


def test_a_foreign_folder_with_force_keeps_its_files(tmp_path):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "thesis_chapter.tex").write_text("mine")
    with output_folder(out, "cmd", {}, force=True) as staging:
        (staging / "report.md").write_text("ours")
    assert (out / "thesis_chapter.tex").read_text() == "mine"
    assert (out / "report.md").read_text() == "ours"


def test_one_writer_per_output_folder_and_killed_runs_are_cleaned(tmp_path):
    """Two runs into one folder both reported success; a killed run's staging stayed forever."""
    out = tmp_path / "out"
    lock = tmp_path / ".out.lock"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        lock.write_text(str(holder.pid))
        with pytest.raises(OutputError, match=f"being written by another run .process "
                                              f"{holder.pid}"), output_folder(out, "cmd", {}):
            pass
        assert not out.exists() and lock.read_text() == str(holder.pid)
    finally:
        holder.kill()
        holder.wait()
    stale = tmp_path / ".out.abc123.partial"                  # a killed run's staging
    stale.mkdir()
    (stale / "half.txt").write_text("half")
    with output_folder(out, "cmd", {}) as staging:           # the dead holder's lock: taken
        (staging / "x.txt").write_text("1")
    assert (out / "x.txt").read_text() == "1"
    assert not stale.exists() and not lock.exists()


def test_outputs_get_the_modes_the_umask_gives(tmp_path):
    """Output files were 0600 and folders 0700 whatever the umask (mkstemp's and mkdtemp's)."""
    old = os.umask(0o022)
    try:
        with output_file(tmp_path / "a.txt") as staging:
            staging.write_text("1")
        with output_folder(tmp_path / "out", "cmd", {}) as staging:
            (staging / "x.txt").write_text("1")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o755
