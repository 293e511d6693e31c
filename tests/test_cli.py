import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from study.cli import main
from study.cli import main as cli_main


def test_model_json(capsys):
    assert main(["model", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "paper18"
    assert out["n_parameters"] == 18 == len(out["parameters"])
    assert out["rank"] == 18
    assert out["full_chain_rank"] == 22
    assert set(out["parameters"][0]) >= {"name", "unit", "nominal"}


def test_model_full_table(capsys):
    assert main(["model", "--model", "full"]) == 0
    text = capsys.readouterr().out
    assert "rank of 'full': 22 of 22" in text
    assert "| alpha1" in text


def test_bad_arguments_give_one_line_errors(capsys):
    assert main(["model", "--poses", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --poses must be a positive integer, got 0"
    assert main(["model", "--model", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'nope'" in err


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "study", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for command in ("model", "bench"):
        assert command in out
    sub = subprocess.run([sys.executable, "-m", "study", "model", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "--json" in sub


def test_render_writes_a_png(tmp_path):
    from sim.render import render_png

    try:
        path = render_png(tmp_path / "robot.png", [10.0, -5.0, 20.0, 0.0], width=160,
                          height=120)
    except Exception as exc:  # no OpenGL context on this machine
        pytest.skip(f"headless OpenGL (MUJOCO_GL=egl) unavailable: {exc}")
    import matplotlib.pyplot as plt

    image = plt.imread(path)
    assert image.shape[:2] == (120, 160)
    assert image[..., :3].std() > 0.01        # not a blank frame


def _can_render() -> bool:
    from sim.render import render_image

    try:
        render_image(width=32, height=24)
    except Exception:
        return False
    return True


def test_every_command_has_a_working_success_path(tmp_path, capsys):
    """Smoke: simulate -> calibrate -> select, reproduce, montecarlo (and its resume, and a
    k-sweep), env-eval, model, render and a benchmark, each through the CLI entry point;
    import-ndi's success path is in test_ndi.py. A command added without a smoke run here
    fails the last assertion."""
    import importlib.util
    import json

    from study.cli import COMMANDS, build_parser

    ran = set()

    def main(argv):
        ran.add(argv[0])
        return cli_main(argv)

    ds = tmp_path / "ds"
    assert main(["simulate", "--scenario", "clean", "--poses", "12", "--verification", "5",
                 "--out", str(ds)]) == 0
    assert (ds / "truth.json").exists() and "wrote" in capsys.readouterr().out
    assert main(["calibrate", str(ds), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["converged"] and report["n_poses"] == 12 and "true_accuracy" in report
    assert main(["select", str(ds), "-k", "6", "--search", "exhaustive", "--json"]) == 0
    chosen = json.loads(capsys.readouterr().out)
    assert len(chosen["selected"]) == 6 and chosen["conventions"]["name"] == "paper"
    assert main(["reproduce", "--no-figures", "--no-spread", "--out",
                 str(tmp_path / "results")]) == 0
    summary = json.loads((tmp_path / "results" / "summary.json").read_text())
    assert summary["conventions"]["name"] == "paper" and "calibration_vs_paper" in summary
    capsys.readouterr()
    mc = ["montecarlo", "--scenario", "clean", "--trials", "2", "--workers", "1",
          "--searches", "elimination", "--out", str(tmp_path / "mc")]
    assert main(mc) == 0
    assert "2 trials computed, 0 already done" in capsys.readouterr().out
    assert main(mc) == 0
    assert "0 trials computed, 2 already done" in capsys.readouterr().out
    assert (tmp_path / "mc" / "robustness.csv").exists()
    assert main(["env-eval", "--episodes", "2", "--pool", "8", "-k", "5"]) == 0
    assert "greedy" in capsys.readouterr().out
    assert main(["bench", "calibrate", "--repeats", "1", "--json"]) == 0
    bench = json.loads(capsys.readouterr().out)
    assert bench["name"] == "calibrate" and bench["rows"][0]["median_s"] > 0
    sweep = ["montecarlo", "--k-sweep", "--scenario", "clean", "--trials", "2", "--workers",
             "1", "--sweep-pool", "12", "--sweep-ks", "4", "8", "--out", str(tmp_path / "sw")]
    assert main(sweep) == 0
    assert (tmp_path / "sw" / "sweep.csv").exists() and (tmp_path / "sw" / "summary.md").exists()
    assert main(["model", "--poses", "30"]) == 0
    assert "rank of 'paper18': 18 of 18" in capsys.readouterr().out
    assert main(["export", str(ds), "--format", "yaml", "--out", str(tmp_path / "c.yaml")]) == 0
    assert "parameters:" in (tmp_path / "c.yaml").read_text()
    ur10 = tmp_path / "ur10"
    assert main(["simulate", "--robot", "ur10", "--poses", "30", "--verification", "5",
                 "--out", str(ur10)]) == 0
    assert main(["export", str(ur10), "--format", "urdf", "--out",
                 str(tmp_path / "ur10.urdf")]) == 0
    capsys.readouterr()
    assert main(["verify", str(ur10), "--model", str(tmp_path / "ur10.urdf")]) == 0
    assert "as written" in capsys.readouterr().out
    table = pd.read_csv(ur10 / "poses.csv").rename(columns={"id": "frame"})
    table.to_csv(tmp_path / "joints.csv", index=False)
    table.rename(columns={"tx_mm": "x_mm", "ty_mm": "y_mm", "tz_mm": "z_mm", "q0": "qw"}
                 ).to_csv(tmp_path / "tracker.csv", index=False)
    assert main(["import-logs", "--robot", "ur10", "--joints", str(tmp_path / "joints.csv"),
                 "--tracker", str(tmp_path / "tracker.csv"), "--out",
                 str(tmp_path / "imported")]) == 0
    assert "imported 30 poses" in capsys.readouterr().out
    assert main(["plan", "--robot", "ur10", "--poses", "8", "--pool", "30", "--out",
                 str(tmp_path / "plan")]) == 0
    assert (tmp_path / "plan" / "plan.png").stat().st_size > 0
    arm = tmp_path / "arm.xml"
    arm.write_text('<mujoco><worldbody><body name="b"><body name="l1"><joint name="j1" '
                   'axis="0 0 1" range="-2 2"/><geom size="0.1"/><body name="l2" pos="0.4 0 '
                   '0"><joint name="j2" axis="0 1 0" range="-1 1"/><geom size="0.1"/><site '
                   'name="t" pos="0.3 0 0.1"/></body></body></body></worldbody></mujoco>')
    assert main(["blocks", "--robot", str(arm), "--base", "b", "--tool", "t", "--poses",
                 "12", "--out", str(tmp_path / "arm.npy")]) == 0
    assert np.load(tmp_path / "arm.npy").shape == (12, 6, 14)
    png = tmp_path / "robot.png"
    status = main(["render", "--out", str(png), "--width", "64", "--height", "48"])
    if _can_render():
        assert status == 0 and png.stat().st_size > 0, capsys.readouterr().err
        arm_png = tmp_path / "arm.png"          # a serial robot, drawn from its own file
        assert main(["render", "--robot", str(arm), "--base", "b", "--tool", "t", "--out",
                     str(arm_png), "--width", "64", "--height", "48"]) == 0
        assert arm_png.stat().st_size > 0
    else:                               # no OpenGL here: one line that says so, no file
        assert status != 0 and capsys.readouterr().err.count("\n") == 1
        assert not png.exists()
    agent = tmp_path / "agent.zip"
    # its own process: with the rl extra, torch's triton probe crashed a process that had
    # rendered with EGL (study/env/torch_guard.py now keeps triton out; tested there)
    ran.add("env-train")
    done = subprocess.run([sys.executable, "-m", "study", "env-train", "--steps", "64",
                           "--out", str(agent)], capture_output=True, text=True)
    status, err = done.returncode, done.stderr
    if importlib.util.find_spec("sb3_contrib") is None:     # the optional rl extra
        assert status == 2 and "pip install 'posecal[rl]'" in err and not agent.exists()
    else:
        assert status == 0 and agent.exists(), err
    commands = {m.__name__.rsplit(".", 1)[1].replace("_", "-") for m in COMMANDS}
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == commands
    assert commands - ran == {"import-ndi"}


def test_a_closed_stdout_ends_quietly(tmp_path):
    """`python -m study model --json | head -0`: no error message, exit 141 (SIGPIPE)."""
    import os
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "study", "model", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    proc.stdout.close()                         # the reader is gone before anything is written
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 141, err
    assert err.decode().strip() == ""


def test_json_output_is_strict_json(tmp_path, capsys):
    """--json never prints bare NaN or Infinity (a greedy selection's bound, a missing std)."""
    import json

    from study.cli import main

    def strict(text):
        def refuse(constant):
            raise AssertionError(f"{constant} in JSON output")
        return json.loads(text, parse_constant=refuse)

    out = tmp_path / "ds"
    assert main(["simulate", "--poses", "12", "--verification", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    for command in (["select", str(out), "-k", "10", "--search", "greedy", "--json"],
                    ["calibrate", str(out), "--json"], ["model", "--json"]):
        assert main(command) == 0, command
        strict(capsys.readouterr().out)


def test_render_larger_than_the_scene_framebuffer(tmp_path):
    """--width 961 --height 721 said "install EGL" although EGL works: the framebuffer was
    the scene file's 960 x 720."""
    from sim.render import render_image

    try:
        render_image(width=16, height=16)
    except Exception as exc:  # no OpenGL context on this machine
        pytest.skip(f"headless OpenGL (MUJOCO_GL=egl) unavailable: {exc}")
    assert render_image(width=961, height=721).shape == (721, 961, 3)
