"""Hostile but realistic command lines: every one ends in one line ``error: ...``, exit 2,
and nothing that existed before is changed (checksums before and after).

The cases are generated per command from the options it takes and values that are wrong
for them (type, sign, size, unknown names, missing or wrong kinds of files).
"""

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from study.cli import main

NOT_INT = ["abc", "1.5", "", "1e3"]
NOT_POSITIVE = ["0", "-1"]
HUGE = ["99999999999"]
NOT_FLOAT = ["abc", "", "nan", "inf", "-inf"]


def _cases() -> list[tuple[str, list[str]]]:
    ds, blocks, npy_bad, txt, folder = "{ds}", "{blocks}", "{npy_bad}", "{txt}", "{folder}"
    out = "{new}"
    cases: list[tuple[str, list[str]]] = []

    def add(name: str, base: list[str], option: str, values: list[str]) -> None:
        for v in values:
            cases.append((f"{name} {option}={v!r}", [*base, option, v]))

    # model
    add("model", ["model"], "--model", ["nope", ""])
    add("model", ["model"], "--poses", NOT_INT + NOT_POSITIVE + HUGE)
    add("model", ["model"], "--seed", [*NOT_INT, "-1"])
    # select
    sel = ["select", ds, "-k", "6"]
    add("select", ["select", ds], "-k", NOT_INT + NOT_POSITIVE + ["99", "2"])
    add("select", sel, "--criterion", ["O9", "", "o"])
    add("select", sel, "--search", ["tabu", ""])
    add("select", sel, "--iterations", NOT_INT + NOT_POSITIVE)
    add("select", sel, "--seed", [*NOT_INT, "-5"])
    add("select", sel, "--conventions", ["metric", "", "paper,raw", ","])
    add("select", sel, "--length-unit", ["cm", ""])
    add("select", sel, "--spectrum", ["eigen"])
    add("select", sel, "--row-weighting", ["sigma"])
    add("select", sel, "--column-scaling", ["max"])
    add("select", sel, "--model", ["p18"])
    add("select", [*sel, "--criterion", "IA"], "--rotation-weight", ["-1", "nan", "abc"])
    cases += [("select IA blocks", ["select", "--blocks", blocks, "-k", "6", "--criterion",
                                    "IA"]),
              ("select IA conventions", [*sel, "--criterion", "IA", "--conventions", "raw"]),
              ("select IA platform region", [*sel, "--criterion", "IA", "--region", txt]),
              ("select region without IA", [*sel, "--region", txt])]
    add("select", [*sel, "--criterion", "GA"], "--search", ["greedy", "exact"])
    add("select", [*sel, "--criterion", "GA"], "--rotation-weight", ["-1", "nan"])
    cases += [("select GA blocks", ["select", "--blocks", blocks, "-k", "6", "--criterion",
                                    "GA"]),
              ("select GA conventions", [*sel, "--criterion", "GA", "--conventions", "raw"]),
              ("select GA starts", [*sel, "--criterion", "GA", "--search", "random",
                                    "--starts", "3"])]
    add("select", sel, "--export-blocks", [folder, ""])
    add("select", [*sel, "--search", "exhaustive"], "--max-subsets", ["abc", "10"])
    cases += [("select no input", ["select", "-k", "5"]),
              ("select both inputs", ["select", ds, "--blocks", blocks, "-k", "5"]),
              ("select missing blocks", ["select", "--blocks", "{missing}.npy", "-k", "5"]),
              ("select bad npy", ["select", "--blocks", npy_bad, "-k", "5"]),
              ("select text as npy", ["select", "--blocks", txt, "-k", "5"]),
              ("select blocks + unit", ["select", "--blocks", blocks, "-k", "5",
                                        "--length-unit", "mm"]),
              ("select missing folder", ["select", "{missing}", "-k", "5"]),
              ("select file as folder", ["select", txt, "-k", "5"])]
    # simulate
    sim = ["simulate", "--out", out]
    add("simulate", sim, "--scenario", ["dirty", ""])
    add("simulate", sim, "--poses", NOT_INT + NOT_POSITIVE + HUGE)
    add("simulate", sim, "--verification", [*NOT_INT, "-1", *HUGE])
    add("simulate", sim, "--seed", [*NOT_INT, "-1"])
    add("simulate", sim, "--noise-scale", [*NOT_FLOAT, "-0.5"])
    add("simulate", ["simulate"], "--out", ["", folder, txt])
    # calibrate
    add("calibrate", ["calibrate", ds], "--poses", ["9-3", "a-b", "0-99999999999", "1,,x",
                                                     "500"])
    add("calibrate", ["calibrate", ds], "--model", ["p18"])
    add("calibrate", ["calibrate", ds], "--objective", ["l1", ""])
    cases += [("calibrate missing", ["calibrate", "{missing}"]),
              ("calibrate file", ["calibrate", txt])]
    # reproduce
    rep = ["reproduce", "--no-figures", "--no-spread", "--out", out]
    add("reproduce", rep, "--scenario", ["dirty"])
    add("reproduce", rep, "--seed", [*NOT_INT, "-1"])
    add("reproduce", rep, "--conventions", ["metric", "paper,raw"])
    add("reproduce", rep, "--length-unit", ["km"])
    add("reproduce", rep, "--objective", ["huber"])
    add("reproduce", rep, "--model", ["big"])
    add("reproduce", ["reproduce", "--no-figures"], "--out", ["", folder, txt])
    # montecarlo
    mc = ["montecarlo", "--trials", "2", "--out", out]
    add("montecarlo", ["montecarlo", "--out", out], "--trials", NOT_INT + NOT_POSITIVE)
    add("montecarlo", mc, "--case", ["7of9", ""])
    add("montecarlo", mc, "--scenario", ["dirty"])
    add("montecarlo", mc, "--seed", [*NOT_INT, "-2"])
    add("montecarlo", mc, "--workers", NOT_INT + NOT_POSITIVE + HUGE)
    add("montecarlo", mc, "--searches", ["tabu", "elimination,,", ""])
    add("montecarlo", mc, "--criteria", ["O9", "", "O1,O1", "IA,,"])
    cases += [("montecarlo sweep criteria", [*mc, "--k-sweep", "--criteria", "IA"]),
              ("montecarlo GA exhaustive", [*mc, "--criteria", "O1,GA", "--searches",
                                            "elimination,exhaustive"]),
              ("montecarlo GA greedy", [*mc, "--criteria", "GA", "--searches", "greedy"])]
    add("montecarlo", [*mc, "--case", "50of100"], "--searches", ["exhaustive"])
    add("montecarlo", mc, "--conventions", ["metric", "paper,paper"])
    add("montecarlo", mc, "--objective", ["l1"])
    add("montecarlo", mc, "--dask", ["tcp://127.0.0.1:9", "tcp://nohost:x", "junk",
                                     "tls://127.0.0.1:8786", "inproc://x", "ucx://1.2.3.4:1",
                                     "tcp://127.0.0.1:0", "tcp://:8786"])
    add("montecarlo", [*mc, "--k-sweep"], "--sweep-pool", NOT_INT + NOT_POSITIVE + HUGE)
    add("montecarlo", [*mc, "--k-sweep"], "--sweep-ks", ["0", "2", "abc", "999"])
    add("montecarlo", ["montecarlo", "--trials", "2"], "--out", ["", folder, txt])
    # env-eval
    add("env-eval", ["env-eval"], "--episodes", NOT_INT + NOT_POSITIVE)
    add("env-eval", ["env-eval"], "--seed", ["-1"])
    add("env-eval", ["env-eval"], "--pool", [*NOT_POSITIVE, "abc"])
    add("env-eval", ["env-eval"], "-k", ["0", "2", "25"])
    add("env-eval", ["env-eval"], "--optimum-time-limit", ["-1", "nan", "inf", "abc"])
    cases += [("env-eval IA conventions", ["env-eval", "--criterion", "IA", "--conventions",
                                           "raw"]),
              ("env-eval IA v0", ["env-eval", "--criterion", "IA", "--env",
                                  "posecal/ActivePose-v0"])]
    add("env-eval", ["env-eval"], "--scenario", ["dirty"])
    add("env-eval", ["env-eval"], "--criterion", ["O7"])
    add("env-eval", ["env-eval"], "--conventions", ["metric"])
    add("env-eval", ["env-eval", "--env", "posecal/ActivePose-v1"], "--policy",
        ["observed-gain"])
    # import-ndi
    ndi = ["import-ndi", txt, txt, "--out", out]
    cases += [("import-ndi missing", ["import-ndi", "{missing}.csv", txt, "--out", out]),
              ("import-ndi not ndi", ndi)]
    add("import-ndi", ndi, "--tool", [*NOT_POSITIVE, "abc"])
    add("import-ndi", ndi, "--cutoff", [*NOT_FLOAT, "-1"])
    # render
    ren = ["render", "--out", "{new}.png"]
    add("render", ["render"], "--out", ["", folder, "{new}.txt", txt])
    add("render", ren, "--width", [*NOT_POSITIVE, "abc", "100000"])
    add("render", ren, "--height", ["0", "99999"])
    cases += [("render pose count", [*ren, "--pose", "1", "2"]),
              ("render pose nan", [*ren, "--pose", "nan", "0", "0", "0"]),
              ("render pose huge", [*ren, "--pose", "1e9", "0", "0", "0"]),
              ("render camera unknown", [*ren, "--camera", "top"]),
              ("render robot pose count", [*ren, "--robot", "ur10", "--pose", "1", "2"]),
              ("render robot overview camera", [*ren, "--robot", "ur10", "--camera",
                                                "overview"]),
              ("render robot pose outside limits",
               [*ren, "--robot", "ur10", "--pose", "0", "0", "0", "0", "0", "999"]),
              ("render robot pose nan",
               [*ren, "--robot", "ur10", "--pose", "0", "nan", "0", "0", "0", "0"])]
    # serial robots: model --robot, blocks, simulate/montecarlo --robot
    rob = ["--robot", "ur10"]
    cases += [("model robot missing", ["model", "--robot", "{missing}.urdf", "--base", "a",
                                       "--tool", "b"]),
              ("model robot no frames", ["model", "--robot", "{txt}"]),
              ("model robot not urdf", ["model", "--robot", "{txt}", "--base", "a", "--tool",
                                        "b"]),
              ("model robot unknown link", ["model", *rob, "--tool", "nope"]),
              ("model robot base below tool", ["model", *rob, "--base", "tool0", "--tool",
                                               "base_link"])]
    add("model", ["model", *rob], "--measure", ["orientation"])
    add("model", ["model", *rob], "--tool-offset", ["nan"])
    blk = ["blocks", *rob, "--out", "{new}.npy"]
    add("blocks", blk, "--poses", [*NOT_POSITIVE, "abc"])
    add("blocks", ["blocks", *rob], "--out", ["{new}.txt", "{folder}"])
    cases += [("blocks no robot", ["blocks", "--out", "{new}.npy"])]
    add("simulate", [*sim, *rob], "--poses", ["0", "abc"])
    add("simulate", [*sim, *rob], "--compliance", ["-1", "nan", "inf", "2e4", "abc"])
    # a serial robot's options without --robot: refused, never ignored
    cases += [(f"{cmd} platform {opt[0]}", [*head, *opt])
              for cmd, head in (("simulate", sim), ("montecarlo", mc),
                                ("env-eval", ["env-eval"]), ("model", ["model"]),
                                ("render", ren))
              for opt in (["--measure", "position"], ["--base", "b"], ["--tool", "t"],
                          ["--tool-offset", "0", "0", "0.1"])]
    cases += [("simulate robot compliance count", [*sim, *rob, "--compliance", "1", "2"]),
              ("simulate platform compliance", [*sim, "--compliance", "5"]),
              ("calibrate platform compliance", ["calibrate", ds, "--compliance"]),
              ("export platform compliance", ["export", ds, "--format", "yaml",
                                              "--compliance", "--out", "{new}.yaml"])]
    mcr = [*mc, *rob]
    add("montecarlo", mcr, "-k", ["2", "0", "500"])
    add("montecarlo", mcr, "--pool", ["0", "abc"])
    cases += [("montecarlo robot sweep pool below its minimum k",
               [*mcr, "--k-sweep", "--sweep-pool", "2"])]
    # export
    cases += [("export missing", ["export", "{missing}", "--format", "yaml", "--out",
                                  "{new}.yaml"]),
              ("export platform urdf", ["export", ds, "--format", "urdf", "--out",
                                        "{new}.urdf"]),
              ("export suffix", ["export", ds, "--format", "yaml", "--out", "{new}.txt"]),
              ("export onto a folder", ["export", ds, "--format", "yaml", "--out", folder])]
    add("export", ["export", ds, "--out", "{new}.yaml"], "--format", ["mjcf", "", "step"])
    imp = ["import-logs", *rob, "--joints", txt, "--tracker", txt, "--out", out]
    cases += [("import-logs not logs", imp),
              ("import-logs missing", ["import-logs", *rob, "--joints", "{missing}.csv",
                                       "--tracker", txt, "--out", out])]
    add("import-logs", imp, "--tolerance", ["0", "-1", "nan", "inf"])
    add("import-logs", imp, "--cutoff", ["0", "nan"])
    add("import-logs", imp, "--verification", ["-1"])
    add("import-logs", imp, "--match", ["nearest"])
    add("import-logs", [*imp, "--match", "time"], "--static-speed", ["0", "nan", "-1"])
    add("import-logs", [*imp, "--match", "time", "--static-speed", "1"], "--dwell",
        ["0", "inf"])
    pln = ["plan", *rob, "--out", out]
    add("plan", pln, "--poses", ["0", "500", "abc"])
    add("plan", [*pln, "--poses", "8"], "--pool", ["4", "abc"])
    add("plan", [*pln, "--poses", "8"], "--search", ["tabu"])
    add("plan", [*pln, "--poses", "8", "--criterion", "GA"], "--search", ["greedy", "exact"])
    add("plan", [*pln, "--poses", "8", "--pool", "60"], "--search", ["exhaustive"])
    add("plan", [*pln, "--poses", "8"], "--criterion", ["O9"])
    cases += [("verify platform", ["verify", ds, "--model", txt]),
              ("verify missing", ["verify", "{missing}", "--model", txt])]
    # env-train --algo cem (no extra needed, so it reaches our checks)
    cem = ["env-train", "--algo", "cem", "--out", "{new}.json"]
    cases += [("env-train cem zip", ["env-train", "--algo", "cem", "--out", "{new}.zip"]),
              ("env-train cem active", [*cem, "--env", "posecal/ActivePose-v1"]),
              ("env-train cem steps below a round", [*cem, "--steps", "100"]),
              ("env-train cem elite above population", [*cem, "--elite", "9",
                                                        "--population", "4"])]
    add("env-train cem", cem, "--population", ["0", "-2"])
    add("env-train cem", cem, "--episodes", ["0"])
    add("env-eval", ["env-eval"], "--policy", ["{txt}.json", "{missing}.json"])
    # bench
    cases += [("bench unknown", ["bench", "everything"])]
    add("bench", ["bench", "kinematics"], "--repeats", [*NOT_POSITIVE, "abc"])
    return cases


CASES = _cases()


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from sim.dataset import write_dataset
    from sim.simulate import simulate

    root = tmp_path_factory.mktemp("world")
    write_dataset(simulate("clean", 12, 4, seed=1), root / "ds")
    np.save(root / "blocks.npy", np.random.default_rng(0).standard_normal((12, 6, 18)))
    (root / "bad.npy").write_bytes(b"\x93NUMPY garbage")
    (root / "notes.txt").write_text("not data\n")
    (root / "folder").mkdir()
    (root / "folder" / "mine.md").write_text("mine\n")
    return root


def checksums(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_there_are_at_least_150_cases():
    assert len(CASES) >= 150 and len({tuple(a) for _, a in CASES}) == len(CASES)


@pytest.mark.parametrize("name, args", CASES, ids=[n for n, _ in CASES])
def test_bad_command_line_is_one_clean_line(world, capsys, name, args):
    subs = {"{ds}": str(world / "ds"), "{blocks}": str(world / "blocks.npy"),
            "{npy_bad}": str(world / "bad.npy"), "{txt}": str(world / "notes.txt"),
            "{folder}": str(world / "folder"), "{missing}": str(world / "missing"),
            "{new}": str(world / "new")}
    argv = []
    for a in args:
        for key, value in subs.items():
            a = a.replace(key, value)
        argv.append(a)
    before = checksums(world)
    cwd = os.getcwd()
    os.chdir(world)
    try:
        code = main(argv)
    finally:
        os.chdir(cwd)
    captured = capsys.readouterr()
    after = checksums(world)
    created = [p for p in (world / "new", world / "new.png") if p.exists()]
    for path in created:                     # keep one failure from failing the next cases
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    err = "\n".join(line for line in captured.err.splitlines()
                    if not line.startswith(("exhaustive C(", "case ", "trials")))
    assert code == 2, (argv, captured.out[-300:], captured.err[-500:])
    assert err.count("\n") == 0 and err.startswith("error: "), (argv, captured.err[-500:])
    assert not created, argv
    assert after == before, argv


def _api_cases():
    import gymnasium as gym

    import study.env  # noqa: F401
    from sim.scenarios import get_scenario
    from sim.serial.simulate import simulate_serial
    from sim.simulate import simulate, simulate_pools
    from study.calibration import calibrate
    from study.experiments.trials import TrialSpec
    from study.identification.conventions import Conventions, get_conventions
    from study.identification.jacobian import identification_jacobian
    from study.selection import select

    rng = np.random.default_rng(0)
    clean = get_scenario("clean")
    blocks = rng.standard_normal((12, 6, 18))
    q = rng.uniform(-0.3, 0.3, (6, 4))
    eye = np.tile(np.eye(4), (6, 1, 1))
    return [
        ("select k str", lambda: select(blocks, "5")),
        ("select k float", lambda: select(blocks, 5.5)),
        ("select k bool", lambda: select(blocks, True)),
        ("select k big", lambda: select(blocks, 99)),
        ("select k small", lambda: select(blocks, 2)),
        ("select criterion", lambda: select(blocks, 5, "O6")),
        ("select search", lambda: select(blocks, 5, search="annealing")),
        ("select spectrum", lambda: select(blocks, 5, spectrum="eigen")),
        ("select random no rng", lambda: select(blocks, 5, search="random")),
        ("select iterations str", lambda: select(blocks, 5, search="random", rng=rng,
                                                 iterations="x")),
        ("select with_bound str", lambda: select(blocks, 5, with_bound="no")),
        ("select exchange start", lambda: select(blocks, 5, search="exchange", start="x")),
        ("select 2-d blocks", lambda: select(blocks[0], 5)),
        ("select nan blocks", lambda: select(np.where(blocks > 2.5, np.nan, blocks), 5)),
        ("select empty", lambda: select(np.zeros((0, 6, 18)), 1)),
        ("select text", lambda: select([["a"]], 1)),
        ("select rank deficient", lambda: select(np.zeros((12, 6, 18)), 5)),
        ("select huge exhaustive", lambda: select(rng.standard_normal((60, 6, 18)), 30,
                                                  search="exhaustive", with_bound=False)),
        ("calibrate shapes", lambda: calibrate(q, eye[:3])),
        ("calibrate nan", lambda: calibrate(q, np.where(eye == 1, np.nan, eye))),
        ("calibrate too few", lambda: calibrate(q[:2], eye[:2])),
        ("calibrate objective", lambda: calibrate(q, eye, objective="l2")),
        ("calibrate weights", lambda: calibrate(q, eye, weights="robust")),
        ("calibrate weights neg", lambda: calibrate(q, eye, weights=(-1, 1))),
        ("calibrate not rigid", lambda: calibrate(q, eye * 2)),
        ("calibrate model", lambda: calibrate(q, eye, "p18")),
        ("calibrate max_nfev", lambda: calibrate(q, eye, max_nfev="x")),
        ("calibrate q shape", lambda: calibrate(q[:, :3], eye)),
        ("jacobian model", lambda: identification_jacobian(q, model="huge")),
        ("jacobian weighting", lambda: identification_jacobian(q, row_weighting="x")),
        ("jacobian scaling", lambda: identification_jacobian(q, column_scaling="x")),
        ("jacobian unit", lambda: identification_jacobian(q, length_unit="in")),
        ("conventions preset", lambda: get_conventions("si")),
        ("conventions field", lambda: get_conventions("paper", colour="red")),
        ("conventions spectrum", lambda: Conventions(spectrum="x")),
        ("simulate scenario", lambda: simulate("dirty", 5)),
        ("simulate poses", lambda: simulate("clean", 0)),
        ("simulate verification", lambda: simulate("clean", 5, -1)),
        ("simulate noise", lambda: simulate("clean", 5, noise_scale=float("nan"))),
        ("simulate pools", lambda: simulate_pools("clean", [])),
        ("simulate_serial poses", lambda: simulate_serial(None, None, clean, 0, 0, rng)),
        ("simulate_serial poses float", lambda: simulate_serial(None, None, clean, 2.5, 0,
                                                                rng)),
        ("simulate_serial verification", lambda: simulate_serial(None, None, clean, 5, -1,
                                                                 rng)),
        ("simulate_serial noise", lambda: simulate_serial(None, None, clean, 5, 0, rng,
                                                          float("nan"))),
        ("simulate_serial seed", lambda: simulate_serial(None, None, clean, 5, 0, 7)),
        ("trialspec k", lambda: TrialSpec(k=30).check()),
        ("trialspec search", lambda: TrialSpec(searches=("tabu",)).check()),
        ("trialspec criterion", lambda: TrialSpec(criteria=("O8",)).check()),
        ("trialspec objective", lambda: TrialSpec(objective="l1").check()),
        ("trialspec conventions", lambda: TrialSpec(conventions=("paper",)).check()),
        ("trialspec rule", lambda: TrialSpec(rules=("nobody",)).check()),
        ("env k", lambda: gym.make("posecal/PoseSelection-v0", k=2)),
        ("env k > pool", lambda: gym.make("posecal/PoseSelection-v0", pool_size=5, k=6)),
        ("env criterion", lambda: gym.make("posecal/PoseSelection-v0", criterion="O0")),
        ("env reward", lambda: gym.make("posecal/PoseSelection-v0", reward_mode="speed")),
        ("env conventions", lambda: gym.make("posecal/PoseSelection-v0", conventions="si")),
        ("env scenario", lambda: gym.make("posecal/ActivePose-v0", scenario="dirty")),
        ("env render", lambda: gym.make("posecal/ActivePose-v0", render_mode="video")),
        ("env step first", lambda: gym.make("posecal/PoseSelection-v0").unwrapped.step(0)),
    ]


API_CASES = _api_cases()


def test_api_and_command_cases_number_at_least_150():
    assert len(CASES) + len(API_CASES) >= 150


@pytest.mark.filterwarnings("ignore:.*render_mode:UserWarning")   # gymnasium's, before ours
@pytest.mark.parametrize("name, call", API_CASES, ids=[n for n, _ in API_CASES])
def test_bad_python_api_call_is_a_clear_one_line_error(name, call):
    with pytest.raises((ValueError, TypeError, RuntimeError)) as info:
        call()
    message = str(info.value)
    assert message and "\n" not in message and len(message) < 400, (name, message)


@pytest.mark.parametrize("ids", ["", " ", "1,", ",", "1,,2"])
def test_an_empty_or_malformed_pose_id_list_is_refused(tmp_path, capsys, ids):
    """--poses "" or "1," was read as "all poses" or silently shortened."""
    from study.cli import main

    out = tmp_path / "ds"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(out), "--poses", ids]) == 2
    err = capsys.readouterr().err
    assert "cannot read pose ids" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--starts", "1000000000", "--starts must be between 1 and 10,000"),
    ("--max-subsets", "nan", "--max-subsets must be a finite number"),
    ("--max-subsets", "inf", "--max-subsets must be a finite number"),
])
def test_select_refuses_unbounded_search_options_at_once(tmp_path, capsys, option, value,
                                                         message):
    """These ran until killed or were accepted as meaningless; now refused before work."""
    from study.cli import main

    npy = tmp_path / "b.npy"
    np.save(npy, np.random.default_rng(0).normal(size=(12, 6, 4)))
    search = ["--search", "greedy"] if option == "--starts" else ["--search", "exhaustive"]
    assert main(["select", "--blocks", str(npy), "-k", "5", *search, option, value]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_inputs_that_are_not_regular_files_or_too_large_are_refused(tmp_path, capsys):
    """A FIFO as --blocks or --robot blocked forever; poses.csv linked to /dev/zero was read
    until memory ran out; a huge file was read whole. Now: one line, before reading."""
    import os

    from study.cli import main

    fifo = tmp_path / "blocks.npy"
    os.mkfifo(fifo)
    assert main(["select", "--blocks", str(fifo), "-k", "3"]) == 2
    assert "is a FIFO, not a regular file" in capsys.readouterr().err
    robot = tmp_path / "arm.urdf"
    os.mkfifo(robot)
    assert main(["model", "--robot", str(robot), "--base", "a", "--tool", "b"]) == 2
    assert "robot file" in capsys.readouterr().err
    data = tmp_path / "ds"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(data)]) == 0
    (data / "poses.csv").unlink()
    (data / "poses.csv").symlink_to("/dev/zero")
    capsys.readouterr()
    assert main(["calibrate", str(data)]) == 2
    err = capsys.readouterr().err
    assert "is a character device, not a regular file" in err and len(err.splitlines()) == 1
    (data / "poses.csv").unlink()
    with (data / "poses.csv").open("wb") as handle:   # sparse: no disk used
        handle.truncate(600 * 2**20)
    assert main(["calibrate", str(data)]) == 2
    assert "600 MB, more than the 500 MB" in capsys.readouterr().err


def _urdf(joints: str, links: int) -> str:
    names = "".join(f'<link name="l{i}"/>' for i in range(links))
    return f'<robot name="bad">{names}{joints}</robot>'


def _joint(name, parent, child, xyz="0 0 0.1", axis="0 0 1"):
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/>'
            '<limit lower="-1" upper="1"/></joint>')


@pytest.mark.parametrize(("text", "tool", "message"), [
    (_urdf(_joint("j1", "l0", "l1") + _joint("j2", "l3", "l2") + _joint("j3", "l2", "l3"),
           4), "l3", "form a cycle"),
    (_urdf(_joint("j1", "l0", "l1") + _joint("j2", "l0", "l1"), 2), "l1",
     "is the child of two joints"),
    (_urdf("".join(_joint(f"j{i}", f"l{i}", f"l{i + 1}") for i in range(500)), 501), "l500",
     "at most 64"),
    (_urdf(_joint("j1", "l0", "l1", xyz="1e200 0 0"), 2), "l1", "more than 100 m"),
    (_urdf(_joint("j1", "l0", "l1", axis="0 0 0"), 2), "l1", "has no direction"),
    (_urdf(_joint("j1", "l0", "l1") + _joint("j1", "l1", "l2"), 3), "l2", "appear twice"),
    (_urdf(_joint("j1", "l0", "l1").replace('lower="-1" upper="1"',
                                            'lower="-1e300" upper="1e300"'), 2), "l1",
     "go beyond 1000"),
])
def test_hostile_urdf_files_are_refused_in_one_line(tmp_path, capsys, text, tool, message):
    """These hung (a loop, 500 joints) or ended in an internal error (1e200, a zero axis)."""
    from study.cli import main

    robot = tmp_path / "bad.urdf"
    robot.write_text(text)
    assert main(["model", "--robot", str(robot), "--base", "l0", "--tool", tool]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_huge_tool_offset_is_refused(tmp_path, capsys):
    from study.cli import main

    robot = tmp_path / "arm.urdf"
    robot.write_text(_urdf(_joint("j1", "l0", "l1") + _joint("j2", "l1", "l2", axis="0 1 0"),
                           3))
    assert main(["model", "--robot", str(robot), "--base", "l0", "--tool", "l2",
                 "--tool-offset", "1e200", "0", "0"]) == 2
    assert "more than 10 m from the tool frame" in capsys.readouterr().err


def test_an_mjcf_with_nan_is_one_line_and_leaves_no_mujoco_log(tmp_path, capsys, monkeypatch):
    """It was an IndexError (exit 1) and MuJoCo wrote MUJOCO_LOG.TXT into the working folder."""
    from study.cli import main

    (tmp_path / "nan.xml").write_text(
        '<mujoco><worldbody><body name="b0" pos="0 0 nan"><joint name="j0" type="hinge" '
        'axis="0 0 1" range="-1 1"/><geom size="0.01" mass="0.1"/><body name="b1" '
        'pos="0 0 0.1"><joint name="j1" type="hinge" axis="0 1 0" range="-1 1"/>'
        '<geom size="0.01" mass="0.1"/></body></body></worldbody></mujoco>')
    monkeypatch.chdir(tmp_path)
    assert main(["model", "--robot", "nan.xml", "--base", "world", "--tool", "b1"]) == 2
    err = capsys.readouterr().err
    assert "body 'b0' has position" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_outputs_never_overwrite_the_commands_inputs_or_an_unnamed_sidecar(tmp_path, capsys):
    """select --export-blocks DIR/poses.csv --force overwrote the data set it read; blocks
    --out DIR/truth.npy --force replaced DIR/truth.json, a file the user never named."""
    from study.cli import main

    data = tmp_path / "ds"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(data)]) == 0
    poses = (data / "poses.csv").read_bytes()
    capsys.readouterr()
    assert main(["select", str(data), "-k", "10", "--export-blocks", str(data / "poses.csv"),
                 "--force"]) == 2
    assert "is one of this command's inputs" in capsys.readouterr().err
    assert (data / "poses.csv").read_bytes() == poses
    robot = tmp_path / "arm.urdf"
    robot.write_text(_urdf(_joint("j1", "l0", "l1") + _joint("j2", "l1", "l2", axis="0 1 0"),
                           3))
    truth = (data / "truth.json").read_bytes()
    command = ["blocks", "--robot", str(robot), "--base", "l0", "--tool", "l2", "--poses",
               "20", "--out", str(data / "truth.npy"), "--force"]
    assert main(command) == 2
    assert "is not a blocks description" in capsys.readouterr().err
    assert (data / "truth.json").read_bytes() == truth and not (data / "truth.npy").exists()
    own = [*command[:-3], "--out", str(tmp_path / "b.npy")]
    assert main(own) == 0 and main([*own, "--force"]) == 0    # its own description: replaced


@pytest.mark.parametrize("search", ["elimination", "exact", "exhaustive", "exchange", "greedy",
                                    "random"])
def test_k_equal_to_the_pool_is_the_whole_pool(tmp_path, capsys, search):
    """select DIR -k 20 on a 20-pose pool failed with numpy's "array must not contain infs
    or NaNs" (the relaxation's barrier at w = 1)."""
    import json

    from study.cli import main

    npy = tmp_path / "b.npy"
    np.save(npy, np.random.default_rng(1).normal(size=(9, 6, 5)))
    for criterion in ("O1", "O3", "O5"):
        assert main(["select", "--blocks", str(npy), "-k", "9", "--search", search,
                     "--criterion", criterion, "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["selected"] == list(range(9))
        assert out["bound"] == pytest.approx(out["value"], rel=1e-12)


def test_a_zero_range_mjcf_joint_is_refused(tmp_path, capsys):
    from study.cli import main

    (tmp_path / "z.xml").write_text(
        '<mujoco><worldbody><body name="b0"><joint name="j0" type="hinge" axis="0 0 1" '
        'limited="true" range="0 0"/><geom size="0.01" mass="0.1"/></body></worldbody>'
        '</mujoco>')
    assert main(["model", "--robot", str(tmp_path / "z.xml"), "--base", "world",
                 "--tool", "b0"]) == 2
    err = capsys.readouterr().err
    assert "range" in err and len(err.strip().splitlines()) == 1, err     # MuJoCo's or ours


@pytest.mark.parametrize(("edit", "message"), [
    (lambda text: text.replace("tx_mm", "ty_mm", 1), "appear twice in the header"),
    (lambda text: text.replace("\n0,", "\n-4,", 1), "-4 is not a pose id"),
    (lambda text: text.replace("\n0,", "\n12345678901234567890,", 1), "is not a pose id"),
])
def test_poses_tables_with_repeated_columns_or_impossible_ids_are_refused(tmp_path, capsys,
                                                                           edit, message):
    """They were accepted (pandas renames a repeated column; ids were any integer)."""
    from study.cli import main

    out = tmp_path / "ds"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(out)]) == 0
    path = out / "poses.csv"
    path.write_text(edit(path.read_text()))
    capsys.readouterr()
    assert main(["calibrate", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_huge_seeds_and_a_nan_cutoff_are_refused(tmp_path, capsys):
    from study.cli import main

    assert main(["simulate", "--poses", "12", "--seed", str(10**23), "--out",
                 str(tmp_path / "x")]) == 2
    assert "--seed must be between 0 and 2^63 - 1" in capsys.readouterr().err
    for cutoff in ("nan", "inf", "-1"):
        assert main(["import-ndi", "a.csv", "b.csv", "--cutoff", cutoff, "--out",
                     str(tmp_path / "y")]) == 2
        assert "--cutoff must be a finite fit error > 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_blocks_refuses_an_existing_output_before_any_work(tmp_path, capsys, monkeypatch):
    """`blocks --poses 200000` onto an existing file was refused only after all the work."""
    import study.identification.serial_model as serial_model
    from study.cli import blocks as blocks_command
    from study.cli import main

    out = tmp_path / "b.npy"
    assert main(["blocks", "--robot", "ur10", "--poses", "30", "--out", str(out)]) == 0
    reference = out.read_bytes()
    monkeypatch.setattr(blocks_command, "CHUNK_ROWS", 7)      # chunks and a bar: same bytes
    assert main(["blocks", "--robot", "ur10", "--poses", "30", "--out", str(out),
                 "--force"]) == 0
    assert out.read_bytes() == reference

    def no_work(*_args, **_kwargs):
        raise AssertionError("the blocks were computed before the output was checked")

    monkeypatch.setattr(serial_model, "base_parameters", no_work)
    capsys.readouterr()
    assert main(["blocks", "--robot", "ur10", "--poses", "200000", "--out", str(out)]) == 2
    assert "exists; use another name, or --force" in capsys.readouterr().err
