import hashlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sim.errors import InputError
from study.cli import main
from study.experiments.montecarlo import StudyFolderError, run_study
from study.experiments.statistics import answer_table, bootstrap_ci, describe, paired_vs_random
from study.experiments.trials import SweepSpec, TrialSpec

SPEC = TrialSpec(scenario="clean", pool=10, k=6, verification=20, criteria=("O1", "O3"),
                 searches=("elimination", "random", "exhaustive"), random_iterations=10,
                 grid_points=3)


def digest(folder: Path) -> str:
    return hashlib.sha256((folder / "trials.csv").read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc_ref")
    report = run_study(SPEC, 4, seed=5, out=out, workers=1)
    return out, report


def test_table_shape_and_order(reference):
    out, report = reference
    table = report.table
    assert len(table) == 4 * (1 + 2 * 3)
    assert table["trial"].tolist() == sorted(table["trial"].tolist())
    assert set(table["method"]) == {"random selection", "elimination", "random", "exhaustive"}
    assert table["trial_seed"].nunique() == 4
    parquet = pd.read_parquet(out / "trials.parquet")
    pd.testing.assert_frame_equal(parquet, table)
    # elimination never beats exhaustive on its own criterion
    for _, g in table[table["criterion"] != "-"].groupby(["trial", "criterion"]):
        values = g.set_index("method")["criterion_value"]
        assert values["exhaustive"] >= values["elimination"] * (1 - 1e-12)


def test_one_and_two_workers_give_the_same_bytes(reference, tmp_path):
    out, _ = reference
    run_study(SPEC, 4, seed=5, out=tmp_path / "two", workers=2)
    assert digest(tmp_path / "two") == digest(out)


def test_interrupted_then_resumed_equals_uninterrupted(reference, tmp_path):
    out, _ = reference
    partial = run_study(SPEC, 4, seed=5, out=tmp_path / "r", workers=1, stop_after=2)
    assert partial.table.empty and len(partial.computed) == 2
    resumed = run_study(SPEC, 4, seed=5, out=tmp_path / "r", workers=1)
    assert sorted(resumed.computed) == [2, 3] and resumed.skipped == [0, 1]
    assert digest(tmp_path / "r") == digest(out)


#: A small study run in a child process by the fault tests (6 trials, seed 9).
SMALL_STUDY = dict(scenario="clean", pool=10, k=6, verification=20, criteria=("O1",),
                   grid_points=3)


def _study_process(out: Path, **popen: object) -> subprocess.Popen:
    script = (f"from study.experiments.montecarlo import run_study\n"
              f"from study.experiments.trials import TrialSpec\n"
              f"run_study(TrialSpec(**{SMALL_STUDY!r}), 6, seed=9, out={str(out)!r}, "
              "workers=1)\n")
    return subprocess.Popen([sys.executable, "-c", script], **popen)


def test_killed_process_then_resumed_equals_uninterrupted(tmp_path):
    out = tmp_path / "killed"
    settings = SMALL_STUDY
    proc = _study_process(out)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("trials/trial_*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)              # no chance to clean up
    proc.wait()
    done_before = len(list(out.glob("trials/trial_*.json")))
    assert done_before >= 2
    spec = TrialSpec(**settings)
    resumed = run_study(spec, 6, seed=9, out=out, workers=1)
    run_study(spec, 6, seed=9, out=tmp_path / "fresh", workers=1)
    assert len(resumed.skipped) == done_before
    assert digest(out) == digest(tmp_path / "fresh")


def test_dask_cluster_gives_the_same_bytes(reference, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from study.experiments import runner

    out, _ = reference
    clients = []

    def counted(*args, **kwargs):
        clients.append(real(*args, **kwargs))
        return clients[-1]

    real = runner.dask_client
    monkeypatch.setattr(runner, "dask_client", counted)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        run_study(SPEC, 4, seed=5, out=tmp_path / "dask", dask=cluster.scheduler_address)
    assert digest(tmp_path / "dask") == digest(out)
    # the probe's client runs the trials: one connection, closed at the end
    assert len(clients) == 1 and clients[0].status == "closed"


def test_bad_input(reference, tmp_path, capsys):
    out, _ = reference
    with pytest.raises(ValueError, match="positive integer"):
        run_study(SPEC, 0, seed=5, out=tmp_path / "zero")
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    other = TrialSpec(scenario="clean", pool=10, k=5, verification=20, criteria=("O1",),
                      grid_points=3)
    with pytest.raises(StudyFolderError, match="another study"):
        run_study(other, 4, seed=5, out=out)
    with pytest.raises(StudyFolderError, match="another study"):
        run_study(SPEC, 4, seed=6, out=out)
    after = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert before == after
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "notes.txt").write_text("mine")
    with pytest.raises(StudyFolderError, match="not empty"):
        run_study(SPEC, 2, seed=5, out=stray)
    assert main(["montecarlo", "--trials", "0", "--out", str(tmp_path / "x")]) == 2
    assert main(["montecarlo", "--trials", "2", "--dask", "tcp://127.0.0.1:9",
                 "--out", str(tmp_path / "y")]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err


def test_statistics_on_synthetic_data():
    rng = np.random.default_rng(0)
    lo, hi = bootstrap_ci(rng.normal(5.0, 1.0, 400), np.mean, np.random.default_rng(1))
    assert lo < 5.0 < hi and hi - lo < 0.3
    trials = 60
    base = rng.normal(10, 1, trials)
    rows = []
    for t in range(trials):
        rows.append({"trial": t, "method": "random selection", "criterion": "-",
                     "true_translation_mm": base[t]})
        rows.append({"trial": t, "method": "good", "criterion": "O1",
                     "true_translation_mm": base[t] - 0.5 + rng.normal(0, 0.1)})
        rows.append({"trial": t, "method": "same", "criterion": "O2",
                     "true_translation_mm": base[t] + rng.normal(0, 0.1)})
    table = pd.DataFrame(rows)
    paired = paired_vs_random(table).set_index("method")
    assert paired.loc["good", "verdict"] == "better than random"
    assert paired.loc["good", "median_difference"] == pytest.approx(-0.5, abs=0.05)
    assert paired.loc["same", "verdict"] == "no significant difference"
    answer = answer_table(table, "synthetic")
    assert list(answer["verdict"]) == ["better than random", "no significant difference"]
    described = describe(table)
    assert set(described["method"]) == {"random selection", "good", "same"}


def test_k_sweep_records_every_k(tmp_path):
    spec = SweepSpec(scenario="clean", pool=30, ks=(4, 8, 20), verification=20,
                     criteria=("O1",), grid_points=3)
    report = run_study(spec, 2, seed=3, out=tmp_path / "sweep", workers=1)
    table = report.table
    assert len(table) == 2 * 2 * 3
    assert set(table["k"]) == {4, 8, 20}
    ok = table[table["identifiable"]]
    assert ok["true_translation_mm"].notna().all()
    assert table[~table["identifiable"]]["true_translation_mm"].isna().all()


def test_readme_example_runs_as_written(tmp_path):
    text = (Path(__file__).parent.parent / "README.md").read_text()
    start = text.index("```python\n# my_study.py")
    code = text[start + len("```python\n"):text.index("```", start + 10)]
    script = tmp_path / "my_study.py"
    script.write_text(code)
    env = dict(os.environ, MC_OUT=str(tmp_path / "mine"))
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "my_rule" in done.stdout
    table = pd.read_csv(tmp_path / "mine" / "trials.csv")
    assert "my_rule" in set(table["method"])


def test_robustness_table_names_verdicts_that_depend_on_the_conventions():
    from study.experiments.statistics import robustness_table

    answer = pd.DataFrame({
        "conventions": ["paper", "raw", "paper", "raw"], "method": ["elimination"] * 4,
        "criterion": ["O1", "O1", "O2", "O2"],
        "verdict": ["better than random", "better than random", "no significant difference",
                    "worse than random"]})
    table = robustness_table(answer).set_index("criterion")
    assert table.loc["O1", "holds under all"] == "better than random"
    assert table.loc["O2", "holds under all"] == "depends on the conventions"
    assert table.loc["O2", "raw"] == "worse than random"


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split()[2] == "Z")


def _start_study(out: Path, own_group: bool = False) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "study", "montecarlo", "--scenario", "clean", "--trials", "40",
           "--seed", "3", "--workers", "2", "--searches", "elimination,exhaustive", "--out",
           str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"}, start_new_session=own_group)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("trials/trial_*.json")):
        time.sleep(0.05)
    return proc


@pytest.mark.parametrize("to_group", [False, True], ids=["parent", "terminal"])
def test_ctrl_c_stops_at_once_keeps_finished_trials(tmp_path, to_group):
    """A terminal's Ctrl-C signals the whole group (workers too): that printed a two-line
    resource_tracker warning about leaked semaphores (tqdm's lock in each worker)."""
    out = tmp_path / "mc"
    proc = _start_study(out, own_group=to_group)
    workers = _children(proc.pid)
    start = time.time()
    if to_group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.time() - start < 5
    assert proc.returncode == 130 and "interrupted" in err.splitlines(), err
    assert "resource_tracker" not in err and "Traceback" not in err, err
    kept = len(list(out.glob("trials/trial_*.json")))
    assert 1 <= kept < 40
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)]


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    proc = _start_study(tmp_path / "mc")
    deadline = time.time() + 30
    while time.time() < deadline and not _children(proc.pid):
        time.sleep(0.05)
    workers = [w for w in _children(proc.pid) if "resource_tracker" not in
               Path(f"/proc/{w}/cmdline").read_text()]
    assert workers
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)]


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n",
                                   (100).to_bytes(8, "little") + b"half a greeting"])
def test_dask_address_that_is_not_a_scheduler_fails_fast(tmp_path, reply):
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        if reply:
            conn.sendall(reply)
        time.sleep(6)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    start = time.time()
    with pytest.raises(ValueError, match="no Dask scheduler answered"):
        run_study(SPEC, 2, seed=5, out=tmp_path / "mc", dask=f"tcp://127.0.0.1:{port}")
    assert time.time() - start < 5
    assert not (tmp_path / "mc").exists()                 # refused before anything is written
    server.close()


def test_a_killed_worker_is_a_one_line_error_and_the_study_resumes(tmp_path):
    out = tmp_path / "mc"
    proc = _start_study(out)
    workers = [w for w in _children(proc.pid) if "resource_tracker" not in
               Path(f"/proc/{w}/cmdline").read_text()]
    assert workers
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    last = [line for line in err.splitlines() if line.startswith("error: ")]
    assert last and "a worker process died" in last[-1] and "resume" in last[-1]
    assert list(out.glob("trials/trial_*.json"))


def test_a_second_run_into_a_busy_study_folder_fails_in_one_line(tmp_path, capsys):
    """One writer per folder: while a run writes, a second one is refused (a lock beside the
    folder naming the writer); the first one's table is the uninterrupted one, and the
    second command, run again afterwards, resumes and finds everything done."""
    out = tmp_path / "shared"
    first = _study_process(out, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("trials/trial_*.json")):
        time.sleep(0.05)
    assert first.poll() is None, "the first run ended before the second could start"
    second = ["montecarlo", "--scenario", "clean", "--pool", "10", "-k", "6", "--trials", "6",
              "--seed", "9", "--out", str(out)]
    settings = SMALL_STUDY
    with pytest.raises(InputError, match="is being written by another run .process "
                                         f"{first.pid}."):
        run_study(TrialSpec(**settings), 6, seed=9, out=out, workers=1)
    assert main(second) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is being written by another run" in err[0], err
    _, first_err = first.communicate(timeout=300)
    assert first.returncode == 0, first_err
    run_study(TrialSpec(**settings), 6, seed=9, out=tmp_path / "alone", workers=1)
    assert digest(out) == digest(tmp_path / "alone")
    assert not run_study(TrialSpec(**settings), 6, seed=9, out=out, workers=1).computed
    assert not list(tmp_path.glob(".shared.lock"))


def test_damaged_or_foreign_trial_files_are_recomputed(reference, tmp_path):
    """[{"trial": 2}] counted as finished (an empty row entered the statistics); 5 or another
    trial's rows were internal errors. Each is now recomputed, and the table is the same."""
    ref_out, _ = reference
    out = tmp_path / "mc"
    run_study(SPEC, 4, seed=5, out=out, workers=1)
    trials = out / "trials"
    other = (trials / "trial_000001.json").read_text()
    (trials / "trial_000002.json").write_text('[{"trial": 2}]')
    (trials / "trial_000003.json").write_text("5")
    (trials / "trial_000000.json").write_text(other)          # trial 1's rows
    report = run_study(SPEC, 4, seed=5, out=out, workers=1)
    assert sorted(report.computed) == [0, 2, 3]
    assert digest(out) == digest(ref_out)


def test_a_server_that_stalls_mid_handshake_is_refused_in_bounded_time():
    """A length word a scheduler could send, then silence: Client(timeout=5) waited forever."""
    import socket
    import threading

    from study.experiments.runner import dask_client

    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held = []

    def serve() -> None:
        conn, _ = server.accept()
        conn.sendall((100).to_bytes(8, "little"))
        held.append(conn)                      # kept open and silent

    threading.Thread(target=serve, daemon=True).start()
    start = time.time()
    with pytest.raises(ValueError, match="did not finish a Dask handshake within 1 s"):
        dask_client(f"tcp://127.0.0.1:{server.getsockname()[1]}", connect_seconds=1)
    assert time.time() - start < 4
    server.close()


def test_a_scheduler_without_workers_is_refused_before_anything_is_written(tmp_path,
                                                                          monkeypatch):
    """It waited forever for a worker."""
    from study.experiments import runner

    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(runner, "DASK_WORKER_WAIT_SECONDS", 1.0)
    expected = re.escape("has no workers (waited 1 s); start some with `dask worker")
    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, \
            pytest.raises(ValueError, match=expected):
        run_study(SPEC, 2, seed=5, out=tmp_path / "mc", dask=cluster.scheduler_address)
    assert not (tmp_path / "mc").exists()


def test_a_stopped_pool_is_off_the_exit_hooks_list():
    """Python 3.11's exit hook wrote to a stopped pool's closing wakeup pipe ("Bad file
    descriptor" after Ctrl-C, about one run in 30); a stopped pool's manager is taken off
    its list (read before shutdown(), which drops the executor's reference)."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import process as futures_process
    from multiprocessing import get_context

    from study.experiments.runner import _stop_pool

    pool = ProcessPoolExecutor(1, mp_context=get_context("spawn"))
    pool.submit(int, "1").result(timeout=60)
    manager = pool._executor_manager_thread
    assert manager in futures_process._threads_wakeups
    _stop_pool(pool)
    assert manager not in futures_process._threads_wakeups
    manager.join(timeout=10)
    assert not manager.is_alive()
