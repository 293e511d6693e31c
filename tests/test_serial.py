"""Serial robots from URDF and MJCF: loaders, error model, base set, calibration, CLI."""

import json

import mujoco
import numpy as np
import pandas as pd
import pytest

from sim.serial import load_robot
from sim.serial.examples import EXAMPLES, example_robot
from sim.transforms import pose_error
from study.calibration.fit import calibrate
from study.cli import main
from study.identification.serial_model import base_parameters, expected_count


def _mujoco_pose(model, data, q, base, site):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    def frame(pos, mat):
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = mat.reshape(3, 3), pos
        return out
    b, s = model.body(base).id, model.site(site).id
    return np.linalg.inv(frame(data.xpos[b], data.xmat[b])) @ frame(data.site_xpos[s],
                                                                    data.site_xmat[s])


def test_mjcf_chain_matches_mujoco_kinematics(arm_files):
    robot = load_robot(arm_files / "arm.xml", "base", "tcp")
    assert robot.chain.counts == (3, 1)
    model = mujoco.MjModel.from_xml_path(str(arm_files / "arm.xml"))
    data = mujoco.MjData(model)
    q = robot.sample_joints(20, np.random.default_rng(0))
    ours = robot.forward(q)
    for qi, pose in zip(q, ours, strict=True):
        np.testing.assert_allclose(pose, _mujoco_pose(model, data, qi, "base", "tcp"),
                                   atol=1e-12)


def test_urdf_chain_matches_mujoco_compiling_the_same_file(arm_files):
    """MuJoCo's own URDF parser (fixed joints kept as bodies) as the independent check."""
    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    assert [j.kind for j in robot.chain.joints] == ["revolute", "revolute", "prismatic",
                                                    "revolute"]
    assert robot.chain.limits[1].tolist() == pytest.approx([-np.pi, np.pi])
    text = (arm_files / "arm.urdf").read_text().replace(
        '<robot name="arm">', '<robot name="arm"><mujoco><compiler '
                              'fusestatic="false" discardvisual="true"/></mujoco>')
    for link in ("a", "b", "c", "d", "flange", "tcp"):      # MuJoCo wants mass on bodies
        text = text.replace(f'<link name="{link}"/>', f'<link name="{link}"><inertial><mass '
                            'value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
                            'ixz="0" iyz="0"/></inertial></link>')
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for qi in robot.sample_joints(10, rng):
        data.qpos[:] = qi
        mujoco.mj_kinematics(model, data)
        b, t = model.body("base").id, model.body("tcp").id
        world = np.eye(4)
        world[:3, :3], world[:3, 3] = data.xmat[t].reshape(3, 3), data.xpos[t]
        base = np.eye(4)
        base[:3, :3], base[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
        np.testing.assert_allclose(robot.forward(qi[None])[0], np.linalg.inv(base) @ world,
                                   atol=1e-6)              # MuJoCo stores quaternions in float


@pytest.mark.parametrize("name", ["arm.xml", "arm.urdf"])
def test_error_jacobian_matches_central_differences(arm_files, name):
    robot = load_robot(arm_files / name, "base", "tcp")
    rng = np.random.default_rng(2)
    q = robot.sample_joints(6, rng)
    errors = rng.normal(0, 1e-3, robot.n_errors)
    _, jac = robot.pose_and_jacobian(q, errors)
    h = 1e-7
    for i in range(robot.n_errors):
        step = np.zeros(robot.n_errors)
        step[i] = h
        numeric = pose_error(robot.forward(q, errors + step),
                             robot.forward(q, errors - step)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, i], numeric, atol=1e-7)


@pytest.mark.parametrize("name", ["arm.xml", "arm.urdf"])
@pytest.mark.parametrize("measure", ["pose", "position"])
def test_base_set_has_the_expected_size_and_reproduces_any_perturbation(arm_files, name,
                                                                         measure):
    robot = load_robot(arm_files / name, "base", "tcp")
    model = base_parameters(robot, measure)
    assert model.rank == model.full_rank == expected_count(robot, measure)   # 3R 1P: 20 / 17
    rng = np.random.default_rng(3)
    truth = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 1e-3, 2e-3)
    q = robot.sample_joints(12, rng)
    fit = calibrate(q, robot.forward(q, truth), model)
    fresh = robot.sample_joints(50, rng)
    gap = pose_error(robot.forward(fresh, fit.parameters), robot.forward(fresh, truth))
    rows = 6 if measure == "pose" else 3
    assert np.abs(gap[:, :rows]).max() < 1e-9 and fit.converged


@pytest.mark.parametrize("measure", ["pose", "position"])
def test_serial_blocks_under_every_convention_preset(arm_files, measure):
    """paper, raw and weighted (and a unit override) on an arm, written out by hand."""
    from study.identification.conventions import get_conventions

    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    model = base_parameters(robot, measure)
    q = robot.sample_joints(10, np.random.default_rng(5))
    si = model.blocks(q)                                  # rows m|rad, columns per m|rad
    rows = si.shape[1]
    length = robot.is_length[model.kept]
    expected = np.where(length, 2e-4, 3e-4)
    got = {name: model.convention_blocks(q, get_conventions(name), expected)
           for name in ("paper", "raw", "weighted")}
    np.testing.assert_array_equal(got["paper"], si)      # m and per m: SI as it is
    mm_rows = np.array([1e3] * 3 + [1.0] * 3)[:rows]
    np.testing.assert_allclose(got["raw"], si * mm_rows[:, None] * np.where(length, 1e-3, 1.0),
                               rtol=1e-15, atol=0)
    noise = np.array([1 / 0.2e-3] * 3 + [1 / np.radians(0.3)] * 3)[:rows]
    np.testing.assert_allclose(got["weighted"], si * noise[:, None] * expected, rtol=1e-14,
                               atol=0)
    unit = model.convention_blocks(q, get_conventions("raw", column_scaling="unit"))
    np.testing.assert_allclose(np.linalg.norm(unit.reshape(-1, model.rank), axis=0), 1.0,
                               rtol=1e-12)
    with pytest.raises(ValueError, match="expected deviation"):
        model.convention_blocks(q, get_conventions("weighted"))


def test_noise_free_calibration_recovers_the_true_base_parameters(arm_files):
    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    model = base_parameters(robot, "pose")
    rng = np.random.default_rng(4)
    truth = np.zeros(robot.n_errors)
    truth[model.kept] = rng.normal(0, 1e-3, model.rank)
    q = robot.sample_joints(15, rng)
    fit = calibrate(q, robot.forward(q, truth), model)
    np.testing.assert_allclose(fit.x, truth[model.kept], atol=1e-9, rtol=0)
    with pytest.raises(ValueError, match="rank-deficient design"):
        calibrate(q[:2], robot.forward(q[:2], truth), model)


def test_loaders_refuse_bad_input_in_one_line(arm_files, tmp_path):
    with pytest.raises(ValueError, match="no link named 'nope'"):
        load_robot(arm_files / "arm.urdf", "base", "nope")
    with pytest.raises(ValueError, match="does not descend from"):
        load_robot(arm_files / "arm.urdf", "tcp", "base")
    with pytest.raises(ValueError, match="no body or site named"):
        load_robot(arm_files / "arm.xml", "base", "nope")
    with pytest.raises(FileNotFoundError, match="not found"):
        load_robot(tmp_path / "missing.urdf", "a", "b")
    (tmp_path / "bad.urdf").write_text("<robot><link")
    with pytest.raises(ValueError, match="not readable XML"):
        load_robot(tmp_path / "bad.urdf", "a", "b")
    (tmp_path / "arm.step").write_text("x")
    with pytest.raises(ValueError, match=r"use a \.urdf"):
        load_robot(tmp_path / "arm.step", "a", "b")
    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        robot.forward(np.zeros((2, 3)))


def test_model_and_blocks_commands(arm_files, tmp_path, capsys):
    robot = str(arm_files / "arm.urdf")
    assert main(["model", "--robot", robot, "--base", "base", "--tool", "tcp", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rank"] == out["expected"] == 20 and len(out["identifiable_set"]) == 20
    assert main(["model", "--robot", robot, "--base", "base", "--tool", "tcp", "--measure",
                 "position"]) == 0
    assert "rank 17" in capsys.readouterr().out
    assert main(["model", "--robot", robot, "--base", "base", "--tool", "tcp", "--model",
                 "full"]) == 2                         # the platform's models: refused
    assert "drop --model" in capsys.readouterr().err
    assert main(["model", "--json"]) == 0              # the same keys where they mean the same
    platform = json.loads(capsys.readouterr().out)
    shared = {"robot", "model", "n_parameters", "rank", "n_poses", "identifiable_set",
              "condition_number", "dropped"}
    assert shared <= set(platform) and shared - {"model"} <= set(out)
    assert set(platform["dropped"][0]) == set(out["dropped"][0])
    npy = tmp_path / "b.npy"
    assert main(["blocks", "--robot", robot, "--base", "base", "--tool", "tcp", "--poses",
                 "30", "--seed", "1", "--out", str(npy)]) == 0
    blocks = np.load(npy)
    meta = json.loads(npy.with_suffix(".json").read_text())
    assert blocks.shape == (30, 6, 20) and len(meta["columns"]) == 20
    assert np.asarray(meta["joints"]).shape == (30, 4)
    assert main(["select", "--blocks", str(npy), "-k", "8", "--search", "greedy"]) == 0
    assert main(["blocks", "--robot", robot, "--base", "base", "--tool", "tcp", "--out",
                 str(npy)]) == 2                                 # exists: --force needed
    assert main(["model", "--robot", robot]) == 2
    assert "--robot needs --base" in capsys.readouterr().err


@pytest.mark.parametrize(("name", "pose", "position"), [("ur10", 30, 27), ("ur5", 30, 27),
                                                        ("panda", 34, 31)])
def test_example_robots_have_the_textbook_base_counts(name, pose, position):
    """Robots nobody here wrote (example-robot-data URDFs): 4R + 6 and 4R + 3."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    assert name in EXAMPLES
    path, base, tool = example_robot(name)
    robot = load_robot(path, base, tool)
    assert base_parameters(robot, "pose").rank == pose
    # a measured point off the last axis (on it, that joint's offset is invisible)
    offset = load_robot(path, base, tool, tool_offset=np.array([0.05, 0.03, 0.02]))
    assert base_parameters(offset, "position").rank == position
    assert base_parameters(robot, "position").rank < position
    model = base_parameters(robot, "pose")
    rng = np.random.default_rng(5)
    truth = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 1e-3, 1.7e-3)
    q = robot.sample_joints(25, rng)
    fit = calibrate(q, robot.forward(q, truth), model)
    fresh = robot.sample_joints(100, rng)
    assert np.abs(pose_error(robot.forward(fresh, fit.parameters),
                             robot.forward(fresh, truth))).max() < 1e-9
    # the true base parameters: the same from any other pose set, to 1e-9
    other = calibrate(fresh, robot.forward(fresh, truth), model)
    np.testing.assert_allclose(fit.x, other.x, atol=1e-9, rtol=0)


def test_ur10_montecarlo_smoke(tmp_path, capsys):
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    out = tmp_path / "ur10"
    assert main(["montecarlo", "--robot", "ur10", "-k", "8", "--pool", "20", "--trials", "2",
                 "--workers", "1", "--out", str(out)]) == 0
    import pandas as pd

    table = pd.read_csv(out / "trials.csv")
    assert table["trial"].nunique() == 2 and table["converged"].all()
    assert (out / "summary.md").read_text().startswith("# Monte-Carlo study: ur10 (pose")


def test_an_example_name_wins_over_a_folder_of_that_name(tmp_path, capsys, monkeypatch):
    # the README's order: `montecarlo --robot ur10 ... --out ur10` makes ./ur10, and the
    # next command's `--robot ur10` must still mean the example robot
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    import gymnasium as gym

    import study.env  # noqa: F401 (registers the environments)

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur10").mkdir()
    (tmp_path / "ur10" / "trials.csv").write_text("trial\n")
    assert main(["model", "--robot", "ur10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rank"] == 30
    env = gym.make("posecal/PoseSelection-v1", robot="ur10", pool_size=20, k=6)
    env.reset(seed=0)
    assert env.unwrapped.n_params == 30
    with pytest.raises(ValueError, match="needs base= and tool="):
        gym.make("posecal/PoseSelection-v1", robot=str(tmp_path / "ur10"))


def test_montecarlo_on_a_urdf_robot_gives_the_platform_tables_and_resumes(arm_files, tmp_path,
                                                                          capsys):
    robot = str(arm_files / "arm.urdf")
    out = tmp_path / "mc"
    cmd = ["montecarlo", "--robot", robot, "--base", "base", "--tool", "tcp", "-k", "8",
           "--pool", "16", "--trials", "2", "--workers", "1", "--out", str(out)]
    assert main(cmd) == 0
    assert "2 trials computed, 0 already done" in capsys.readouterr().out
    for name in ("trials.csv", "answer.csv", "robustness.csv", "summary.md"):
        assert (out / name).exists(), name
    import pandas as pd

    table = pd.read_csv(out / "trials.csv")
    assert set(table["method"]) == {"random selection", "elimination", "random"}
    assert (table["true_translation_mm"] > 0).all() and table["converged"].all()
    assert "arm (pose measurements), clean scenario" in (out / "summary.md").read_text()
    assert main(cmd) == 0
    assert "0 trials computed, 2 already done" in capsys.readouterr().out
    assert main([*cmd[:-2], "-k", "2", "--out", str(tmp_path / "small")]) == 2
    assert "cannot identify the 20 base parameters" in capsys.readouterr().err
    sweep = ["montecarlo", "--robot", robot, "--base", "base", "--tool", "tcp", "--k-sweep",
             "--sweep-pool", "16", "--sweep-ks", "4", "8", "16", "--trials", "2", "--workers",
             "1", "--out", str(tmp_path / "sweep")]
    assert main(sweep) == 0
    rows = pd.read_csv(tmp_path / "sweep" / "trials.csv")
    assert sorted(rows["k"].unique()) == [4, 8, 16] and rows["identifiable"].all()
    full = rows[rows["k"] == 16]                   # the whole pool: every order gives one fit
    assert full.groupby("trial")["true_translation_mm"].nunique().eq(1).all()
    assert (tmp_path / "sweep" / "sweep.csv").exists()
    assert main([*sweep[:-1], str(tmp_path / "bad"), "--sweep-ks", "4", "40"]) == 2
    at = sweep.index("--sweep-ks")
    default = [*sweep[:at], *sweep[at + 4:-1], str(tmp_path / "default")]
    assert main(default) == 0                       # no --sweep-ks: from the robot's minimum
    rows = pd.read_csv(tmp_path / "default" / "trials.csv")
    assert sorted(rows["k"].unique()) == [4, 5, 6, 8, 10, 15, 16]


def test_default_sweep_ks_start_at_the_robots_minimum_and_end_at_the_pool() -> None:
    from study.experiments.trials import default_sweep_ks

    assert default_sweep_ks(200, 4) == (4, 5, 6, 8, 10, 15, 20, 30, 50, 75, 100)
    assert default_sweep_ks(100, 5) == (5, 6, 8, 10, 15, 20, 30, 50, 75, 100)
    assert default_sweep_ks(100, 12) == (12, 15, 20, 30, 50, 75, 100)
    assert default_sweep_ks(40, 7) == (7, 8, 10, 15, 20, 30, 40)
    with pytest.raises(ValueError, match="--sweep-pool 6"):
        default_sweep_ks(6, 10)


@pytest.mark.parametrize(("measure", "offset"), [("pose", None),
                                                 ("position", (0.05, 0.03, 0.02))])
def test_ur10_base_parameter_zscores_are_standard_normal(measure, offset):
    """100 true UR10s, 20 tracked poses each: mean z^2 in [0.9, 1.1], 95 % intervals cover."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from study.experiments.worlds import RobotSpec
    from study.experiments.zscores import zscore_check

    path, base, tool = example_robot("ur10")
    spec = RobotSpec(str(path), base, tool, offset, measure, self_collision=False)
    check = zscore_check(20, range(1000, 1100), robot=spec)
    assert 0.9 <= check.mean_z2 <= 1.1, check.mean_z2
    assert 0.93 <= check.coverage_95 <= 0.97, check.coverage_95


def test_self_collision_by_mujoco_contacts(tmp_path):
    from sim.serial.collision import self_collision

    xml = """<mujoco><worldbody><body name="base"><geom type="box" size="0.2 0.2 0.2"/>
    <body name="l1"><joint name="j1" axis="0 0 1" range="-3 3"/>
    <geom type="capsule" fromto="0 0 0.25 0.5 0 0.25" size="0.05"/>
    <body name="l2" pos="0.5 0 0.25"><joint name="j2" axis="0 0 1" range="-3.1 3.1"/>
    <geom type="capsule" fromto="0 0 0 0.6 0 0" size="0.05"/><site name="tip" pos="0.6 0 0"/>
    </body></body></body></worldbody></mujoco>"""
    path = tmp_path / "fold.xml"
    path.write_text(xml)
    robot = load_robot(path, "base", "tip")
    checker = self_collision(path, robot.chain)
    assert checker is not None
    hits = checker.colliding(np.array([[0.0, 0.0], [1.0, -0.5], [0.0, 3.1], [2.0, -3.1]]))
    assert hits.tolist() == [False, False, True, True]     # folded back onto the base


def test_example_robots_collision_geometry_is_used():
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from sim.serial.collision import self_collision

    for name in ("ur10", "panda"):
        path, base, tool = example_robot(name)
        robot = load_robot(path, base, tool)
        checker = self_collision(path, robot.chain)
        assert checker is not None and not checker.colliding(np.zeros(robot.chain.n_joints))[0]
        share = checker.colliding(robot.sample_joints(200, np.random.default_rng(0))).mean()
        assert 0.01 < share < 0.8, (name, share)


def test_pose_selection_env_on_a_serial_robot(arm_files, capsys):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import study.env  # noqa: F401 (registers the environments)
    from study.env.policies import GreedyIndexPolicy, RandomPolicy, run_episode

    robot = str(arm_files / "arm.urdf")
    env = gym.make("posecal/PoseSelection-v1", robot=robot, base="base", tool="tcp",
                   pool_size=16, k=6, score_episode=True)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["candidates"].shape == (16, 4) and obs["log_singular_values"].shape == (20,)
    greedy = [run_episode(env, GreedyIndexPolicy(), s) for s in range(4)]
    random = [run_episode(env, RandomPolicy(np.random.default_rng(s)), s) for s in range(4)]
    assert np.mean([g["index"] for g in greedy]) > np.mean([r["index"] for r in random])
    end = greedy[0]
    assert end["is_success"] and 0 < end["true_translation_mm"] < 5
    assert end["verification_translation_mm"] > 0
    with pytest.raises(ValueError, match="robot= draws its own pools"):
        gym.make("posecal/PoseSelection-v1", robot=robot, base="base", tool="tcp",
                 fixed_pool=True)
    with pytest.raises(ValueError, match="needs base= and tool="):
        gym.make("posecal/PoseSelection-v1", robot=robot)
    assert main(["env-eval", "--robot", robot, "--base", "base", "--tool", "tcp", "--pool",
                 "16", "-k", "6", "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["policies"]) == {"random", "greedy"}
    assert main(["env-eval", "--env", "posecal/ActivePose-v1", "--robot", robot, "--base",
                 "base", "--tool", "tcp", "-k", "6", "--episodes", "2", "--json"]) == 0
    active = json.loads(capsys.readouterr().out)
    assert set(active["policies"]) == {"random", "greedy"}
    assert active["policies"]["greedy"]["success_rate"] > 0
    assert main(["env-eval", "--env", "posecal/ActivePose-v0", "--policy", "random",
                 "--robot", robot, "--base", "base", "--tool", "tcp", "--episodes", "1"]) == 2
    assert "--robot plays the v1 envs" in capsys.readouterr().err


def test_simulate_and_calibrate_a_serial_data_set(arm_files, tmp_path, capsys):
    robot = str(arm_files / "arm.xml")
    out = tmp_path / "ds"
    assert main(["simulate", "--robot", robot, "--base", "base", "--tool", "tcp", "--poses",
                 "25", "--verification", "10", "--seed", "2", "--out", str(out)]) == 0
    for name in ("poses.csv", "verification.csv", "robot.json", "truth.json"):
        assert (out / name).exists(), name
    capsys.readouterr()
    assert main(["calibrate", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["converged"] and report["n_parameters"] == 20 and report["n_poses"] == 25
    assert 0 < report["true_accuracy"]["translation_mm"] < 1
    assert report["rms"]["verification"]["translation_mm"] > 0
    assert report["objective"] == "weighted" and report["stop_reason"] != "MAX_EVALUATIONS"
    # the platform's report schema: the same keys, one formatter
    platform = tmp_path / "platform"
    assert main(["simulate", "--poses", "12", "--verification", "5", "--out",
                 str(platform)]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(platform), "--json"]) == 0
    platform_report = json.loads(capsys.readouterr().out)
    assert set(report) == set(platform_report)              # one schema
    assert (report["measure"], platform_report["measure"]) == ("pose", "pose")
    assert set(report["parameters"][0]) == set(platform_report["parameters"][0])
    truth = json.loads((out / "truth.json").read_text())
    z = [(p["identified"] - p["true"]) / p["std"] for p in report["parameters"]]
    assert report["recovery_mean_z2"] == pytest.approx(np.mean(np.square(z)), rel=1e-12)
    assert report["parameters"][0]["true"] == pytest.approx(
        truth["base_values"][0] * (1000.0 if report["parameters"][0]["unit"] == "mm"
                                   else np.degrees(1.0)), rel=1e-12)
    assert main(["calibrate", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ill-conditioned" not in text and "true accuracy over 256 random joint values" in text
    assert main(["calibrate", str(out), "--json", "--objective", "unweighted"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["objective"] == "unweighted" and plain["converged"]
    assert 0 < plain["true_accuracy"]["translation_mm"] < 1
    assert plain["parameters"][0]["identified"] != report["parameters"][0]["identified"]
    assert main(["calibrate", str(out), "--model", "full"]) == 2
    err = capsys.readouterr().err
    assert "names a model of the platform" in err and "drop --model" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["calibrate", str(out), "--poses", "0-2"]) == 2      # 3 poses: rank-deficient
    exact = tmp_path / "exact"
    assert main(["simulate", "--robot", robot, "--base", "base", "--tool", "tcp", "--poses",
                 "25", "--verification", "0", "--noise-scale", "0", "--out", str(exact)]) == 0
    capsys.readouterr()
    for objective in ("weighted", "unweighted"):
        assert main(["calibrate", str(exact), "--json", "--objective", objective]) == 0
        exact_report = json.loads(capsys.readouterr().out)
        # noise-free: the truth, exactly
        assert exact_report["true_accuracy"]["translation_mm"] < 1e-6
    text = (out / "poses.csv").read_text().splitlines()
    (out / "poses.csv").write_text("\n".join([text[0], text[1].replace(text[1].split(",")[2],
                                                                      "abc"), *text[2:]]))
    assert main(["calibrate", str(out)]) == 2
    # the platform's validator and row numbers: the first data line is row 2, as a
    # spreadsheet shows it
    assert "poses.csv, row 2, column j2_deg: 'abc' is not a finite number" in \
        capsys.readouterr().err


def test_calibrate_a_serial_data_set_on_pose_ids(arm_files, tmp_path, capsys):
    """--poses names ids (as on the platform), not row positions."""
    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "30", "--verification", "0", "--seed", "4",
                 "--out", str(out)]) == 0
    frame = pd.read_csv(out / "poses.csv")
    shifted = frame.assign(id=frame["id"] + 100).iloc[::-1]        # ids 129..100
    shifted.to_csv(out / "poses.csv", index=False)
    capsys.readouterr()
    assert main(["calibrate", str(out), "--json", "--poses", "100-124"]) == 0
    by_id = json.loads(capsys.readouterr().out)
    frame.iloc[:25].assign(id=np.arange(25)).to_csv(out / "poses.csv", index=False)
    assert main(["calibrate", str(out), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert by_id["n_poses"] == first["n_poses"] == 25
    assert [p["identified"] for p in by_id["parameters"]] == [
        p["identified"] for p in first["parameters"]]
    assert main(["calibrate", str(out), "--poses", "0,99"]) == 2
    assert "pose id(s) [99] not in" in capsys.readouterr().err


@pytest.mark.parametrize("damage, message", [
    ({"measure": "orientation"}, "measure 'orientation' is not one of"),
    ({"tool": 3}, "'tool' must be a non-empty string"),
    ({"tool_offset_m": [0.0, 1.0]}, "tool_offset_m must be a list of 3 numbers"),
    ({"robot": "/nowhere/arm.urdf"}, "robot file '/nowhere/arm.urdf' not found"),
    ({"tool": "no_such_frame"}, "cannot load the robot"),
])
def test_a_malformed_robot_json_is_one_line(arm_files, tmp_path, capsys, damage, message):
    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "25", "--out", str(out)]) == 0
    settings = json.loads((out / "robot.json").read_text())
    (out / "robot.json").write_text(json.dumps({**settings, **damage}))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    for command in (["calibrate", str(out)], ["select", str(out), "-k", "20"]):
        assert main(command) == 2, command
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before      # nothing altered


@pytest.mark.parametrize("damage, message", [
    (lambda t: {**t, "errors": t["errors"][:-1]}, "errors must be a list of"),
    (lambda t: {**t, "base_values": [float("nan")] * len(t["base_values"])},
     "base_values holds NaN or inf"),
    (lambda t: {**t, "error_names": [f"x{i}" for i in range(len(t["errors"]))]},
     "not those of the robot in robot.json"),
    (lambda t: {k: v for k, v in t.items() if k != "base_values"},
     "'base_parameters' and 'base_values' go together"),
    (lambda t: {k: v for k, v in t.items() if k != "errors"}, "missing key 'errors'"),
    (lambda t: [1, 2], "must hold a JSON object"),
])
def test_a_malformed_serial_truth_is_one_line(arm_files, tmp_path, capsys, damage, message):
    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "25", "--out", str(out)]) == 0
    truth = json.loads((out / "truth.json").read_text())
    (out / "truth.json").write_text(json.dumps(damage(truth)))
    capsys.readouterr()
    assert main(["calibrate", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("measure", ["pose", "position"])
def test_select_on_a_serial_data_set_under_every_preset(arm_files, tmp_path, capsys, measure):
    """select DIR reads a serial data set through the same command as the platform's."""
    from study.identification.conventions import get_conventions
    from study.identification.dataset_blocks import dataset_blocks
    from study.selection import select

    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "30", "--measure", measure, "--seed", "1",
                 "--out", str(out)]) == 0
    robot = load_robot(arm_files / "arm.urdf", "base", "tcp")
    model = base_parameters(robot, measure)
    capsys.readouterr()
    for preset in ("paper", "raw", "weighted"):
        assert main(["select", str(out), "-k", str(model.rank), "--conventions", preset,
                     "--json", "--no-bound"]) == 0
        body = json.loads(capsys.readouterr().out)
        pool = dataset_blocks(out, conventions=get_conventions(preset))
        assert pool.blocks.shape == (30, 6 if measure == "pose" else 3, model.rank)
        assert pool.names == model.names and list(pool.ids) == list(range(30))
        direct = select(pool.blocks, model.rank, "O1", "elimination",
                        rng=np.random.default_rng(0), spectrum=get_conventions(preset).spectrum,
                        with_bound=False, progress=False)
        assert body["selected"] == direct.to_dict()["selected"]
        assert body["conventions"]["name"] == preset
    paper = dataset_blocks(out).blocks
    weighted = dataset_blocks(out, conventions=get_conventions("weighted")).blocks
    assert not np.allclose(paper, weighted)          # the preset reaches the serial blocks
    assert main(["select", str(out), "-k", "5", "--model", "full"]) == 2
    assert "drop --model" in capsys.readouterr().err


def test_active_pose_env_on_a_serial_robot(arm_files):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import study.env  # noqa: F401 (registers the environments)
    from study.env.policies import GreedyIndexPolicy, run_episode

    robot = str(arm_files / "arm.urdf")
    env = gym.make("posecal/ActivePose-v1", robot=robot, base="base", tool="tcp", k=6,
                   probes=32, score_episode=True)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (4,) and env.unwrapped.n_params == 20
    end = run_episode(env, GreedyIndexPolicy(), 0)
    assert end["is_success"] and end["measured"] == 6 and 0 < end["true_translation_mm"] < 5
    with pytest.raises(ValueError, match="needs base= and tool="):
        gym.make("posecal/ActivePose-v1", robot=robot)


@pytest.mark.parametrize("name", ["arm.xml", "arm.urdf"])
def test_mujoco_model_of_the_true_robot_equals_the_error_model(arm_files, name):
    """MjSpec edits of the robot file give the same true robot as the compiled chain."""
    from sim.serial.mujoco_truth import mujoco_tool_poses, true_mujoco_model

    if name == "arm.urdf":              # MuJoCo wants inertia on moving URDF links
        text = (arm_files / "arm.urdf").read_text()
        for link in ("a", "b", "c", "d", "flange", "tcp"):
            text = text.replace(f'<link name="{link}"/>', f'<link name="{link}"><inertial>'
                                '<mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                                'ixy="0" ixz="0" iyz="0"/></inertial></link>')
        (arm_files / name).write_text(text)
    robot = load_robot(arm_files / name, "base", "tcp")
    rng = np.random.default_rng(8)
    errors = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 2e-3, 3e-3)
    model = true_mujoco_model(robot, errors)
    q = robot.sample_joints(20, rng)
    np.testing.assert_allclose(mujoco_tool_poses(model, robot, q), robot.forward(q, errors),
                               atol=1e-9)
    assert np.abs(mujoco_tool_poses(model, robot, q) - robot.forward(q)).max() > 1e-4


def test_mujoco_model_of_a_true_ur10_equals_the_error_model():
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from sim.serial.mujoco_truth import mujoco_tool_poses, true_mujoco_model

    path, base, tool = example_robot("ur10")
    robot = load_robot(path, base, tool, tool_offset=np.array([0.05, 0.0, 0.02]))
    rng = np.random.default_rng(9)
    errors = rng.normal(0, 1, robot.n_errors) * np.where(robot.is_length, 1e-3, 1e-3)
    q = robot.sample_joints(20, rng)
    np.testing.assert_allclose(mujoco_tool_poses(true_mujoco_model(robot, errors), robot, q),
                               robot.forward(q, errors), atol=1e-9)


@pytest.mark.parametrize(("relative", "base", "tool"), [
    ("so_arm_description/urdf/so101.urdf", "base_link", "moving_jaw_so101_v1_link"),
    ("icub_description/robots/icub.urdf", "base_link", "l_gripper"),
    ("quadruped_description/urdf/quadruped.urdf", "base_link", "FL_shank"),
    ("tiago_pro_description/robots/tiago_pro.urdf", "base_footprint",
     "gripper_left_fingertip_left_link")])
def test_other_example_robots_have_textbook_counts(relative, base, tool):
    """Micro-radian roundings (so101, icub), missing limits (quadruped), and a chain where a
    first greedy pass stops one short of the rank (TIAGo Pro, position)."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from sim.serial.examples import robots_folder

    robot = load_robot(robots_folder() / relative, base, tool,
                       tool_offset=np.array([0.031, 0.027, 0.019]))
    for measure in ("pose", "position"):
        model = base_parameters(robot, measure)
        assert model.rank == model.full_rank == expected_count(robot, measure)


def test_mujoco_truth_falls_back_to_kinematics_when_mujoco_refuses_the_geometry(arm_files):
    from sim.serial.collision import self_collision
    from sim.serial.mujoco_truth import mujoco_tool_poses, true_mujoco_model

    text = (arm_files / "arm.urdf").read_text().replace(
        '<link name="b"/>', '<link name="b"><collision><geometry><mesh '
                            'filename="package://nowhere/b.dae"/></geometry></collision>'
                            '</link>')
    path = arm_files / "meshy.urdf"
    path.write_text(text)
    robot = load_robot(path, "base", "tcp")
    assert self_collision(path, robot.chain) is None          # logged, not checked
    errors = np.random.default_rng(3).normal(0, 1e-3, robot.n_errors)
    q = robot.sample_joints(5, np.random.default_rng(4))
    np.testing.assert_allclose(mujoco_tool_poses(true_mujoco_model(robot, errors), robot, q),
                               robot.forward(q, errors), atol=1e-9)


def _pick_first(blocks, k, rng):
    """A selection rule for the test below: the first k positions."""
    return list(range(k))


def test_one_trial_spec_for_both_robots_with_rules_and_exhaustive(arm_files):
    """TrialSpec(robot=...) runs the platform's trial on a serial robot: rules, exhaustive."""
    from study.experiments.trials import RULES, SweepSpec, TrialSpec, register_rule
    from study.experiments.worlds import RobotSpec

    register_rule("first", _pick_first)
    try:
        robot = RobotSpec(str(arm_files / "arm.urdf"), "base", "tcp")
        spec = TrialSpec(scenario="clean", pool=12, k=6, verification=10,
                         criteria=("O1", "O3"), searches=("elimination", "exhaustive"),
                         rules=("first",), robot=robot)
        spec.check()
        rows = spec.run(0, 5)
        assert pd.DataFrame(rows).equals(pd.DataFrame(spec.run(0, 5)))   # pure in the seed
        methods = [(r["method"], r["criterion"]) for r in rows]
        assert methods == [("random selection", "-"), ("elimination", "O1"),
                           ("exhaustive", "O1"), ("elimination", "O3"), ("exhaustive", "O3"),
                           ("first", "O1")]
        assert all(r["identifiable"] and r["true_translation_mm"] > 0 for r in rows)
        exhaustive = [r for r in rows if r["method"] == "exhaustive"]
        elimination = [r for r in rows if r["method"] == "elimination"]
        for ex, el in zip(exhaustive, elimination, strict=True):
            assert ex["criterion_value"] >= el["criterion_value"] - 1e-12   # the optimum
    finally:
        RULES.pop("first", None)
    with pytest.raises(ValueError, match="cannot identify the 20 base parameters"):
        TrialSpec(scenario="clean", pool=12, k=3, robot=robot).check()
    with pytest.raises(ValueError, match="exhaustive search is not feasible"):
        TrialSpec(scenario="clean", pool=40, k=6, searches=("exhaustive",),
                  robot=robot).check()
    with pytest.raises(ValueError, match="cannot identify"):
        SweepSpec(scenario="clean", pool=20, ks=(3, 10), robot=robot).check()
    sweep = SweepSpec(scenario="clean", pool=15, ks=(4, 8), verification=10,
                      criteria=("O1",), robot=robot)
    sweep.check()
    rows = sweep.run(1, 3)
    assert {(r["method"], r["k"]) for r in rows} == {("random selection", 4),
                                                     ("random selection", 8),
                                                     ("elimination", 4), ("elimination", 8)}


def test_lack_of_fit_on_a_serial_data_set(arm_files, tmp_path, capsys):
    """The platform's lack-of-fit test reaches serial pose data: it passes on the model's
    own data and fails when the tracker's fit errors claim a tenth of the real noise."""
    out = tmp_path / "ds"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "40", "--seed", "3", "--out", str(out)]) == 0
    frame = pd.read_csv(out / "poses.csv")
    assert "error_mm" in frame and (frame["error_mm"] > 0).all()
    capsys.readouterr()
    assert main(["calibrate", str(out), "--json"]) == 0
    honest = json.loads(capsys.readouterr().out)["lack_of_fit"]
    assert honest is not None and honest["p_value"] > 1e-3 and 0.5 < honest["statistic"] < 2
    frame.assign(error_mm=frame["error_mm"] / 10).to_csv(out / "poses.csv", index=False)
    assert main(["calibrate", str(out), "--json", "--objective", "unweighted"]) == 0
    claimed = json.loads(capsys.readouterr().out)["lack_of_fit"]
    assert not claimed["adequate"] and claimed["statistic"] > 50       # about 100
    position = tmp_path / "position"
    assert main(["simulate", "--robot", str(arm_files / "arm.urdf"), "--base", "base",
                 "--tool", "tcp", "--poses", "30", "--measure", "position",
                 "--out", str(position)]) == 0
    assert "error_mm" not in pd.read_csv(position / "poses.csv")
    capsys.readouterr()
    assert main(["calibrate", str(position), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["lack_of_fit"] is None


def test_adequacy_check_on_both_robots(arm_files):
    """The lack-of-fit calibration check runs on the platform and a serial robot alike."""
    from study.experiments.adequacy import adequacy_check
    from study.experiments.worlds import RobotSpec

    platform = adequacy_check(30, range(12))
    arm = adequacy_check(30, range(12), RobotSpec(str(arm_files / "arm.urdf"), "base", "tcp"))
    for check in (platform, arm):
        assert check.robots == 12 and check.statistics.shape == (12,)
        assert np.all(np.isfinite(check.statistics)) and 0.6 < check.median_f < 1.6
    assert platform.adequate >= 10 / 12 and platform.label == "platform"
    assert arm.label == "arm.urdf"


def test_a_tracker_anywhere_is_registered_before_the_solve(tmp_path):
    """Real trackers stand anywhere and marker bodies sit at any angle: from the nominal
    start LM lands far from the data on most placements; a rigid registration (Kabsch) first
    lets it reach the noise on all. Simulated data (nominal within millimetres) are not
    registered: their results are unchanged."""
    import warnings

    from scipy.spatial.transform import Rotation

    from sim.serial.dataset import serial_robot_of
    from study.calibration.dataset_fit import dataset_fit
    from study.calibration.fit import calibrate
    from study.calibration.serial_residuals import registration_start
    from study.cli import main

    assert main(["simulate", "--robot", "ur10", "--poses", "30", "--verification", "0",
                 "--out", str(tmp_path / "ds")]) == 0
    calibration = dataset_fit(tmp_path / "ds")
    seen, model, q, measured, fit = (serial_robot_of(calibration.data), calibration.model,
                                     calibration.q, calibration.measured, calibration.result)
    assert not registration_start(seen, q, measured, "pose").any()     # near: untouched
    noise = fit.final                                    # mm, deg
    rng = np.random.default_rng(0)
    plain_failed = 0
    for _ in range(6):
        tracker, marker = np.eye(4), np.eye(4)
        tracker[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 1.5).as_matrix()
        tracker[:3, 3] = rng.uniform(-3.0, 3.0, 3)
        marker[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 1.5).as_matrix()
        moved = tracker @ measured @ marker
        registered = calibrate(q, moved, model).final
        assert registered.translation_mm < 1.5 * noise.translation_mm
        assert registered.rotation_deg < 1.5 * noise.rotation_deg
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plain = calibrate(q, moved, model, start=np.zeros(seen.n_errors))
        plain_failed += plain.final.translation_mm > 100 * noise.translation_mm
    assert plain_failed >= 2                                          # why it is needed


def test_outlier_poses_are_dropped_and_reported(tmp_path, capsys):
    """Three poses off by 8 mm (a marker swapped, a bumped tracker): `--reject-outliers`
    drops exactly those, says so, and the fit is the clean one's; without it they spoil the
    calibration. A clean data set loses no pose."""
    import json

    from study.cli import main

    ds = tmp_path / "ds"
    assert main(["simulate", "--robot", "ur10", "--poses", "40", "--verification", "20",
                 "--seed", "6", "--out", str(ds)]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(ds), "--reject-outliers", "--json"]) == 0
    clean = json.loads(capsys.readouterr().out)
    assert clean["outliers"] == [] and clean["n_poses"] == 40
    poses = pd.read_csv(ds / "poses.csv")
    bad_ids = poses["id"].iloc[[4, 17, 31]].tolist()
    poses.loc[poses["id"].isin(bad_ids), "tx_mm"] += 8.0
    poses.to_csv(ds / "poses.csv", index=False, float_format="%.10g")
    assert main(["calibrate", str(ds), "--json"]) == 0
    spoiled = json.loads(capsys.readouterr().out)
    assert main(["calibrate", str(ds), "--reject-outliers", "--json"]) == 0
    robust = json.loads(capsys.readouterr().out)
    assert sorted(o["id"] for o in robust["outliers"]) == sorted(bad_ids)
    assert robust["n_poses"] == 37
    ver = "verification"
    assert robust["rms"][ver]["translation_mm"] < 1.5 * clean["rms"][ver]["translation_mm"]
    assert spoiled["rms"][ver]["translation_mm"] > 3 * robust["rms"][ver]["translation_mm"]
    assert main(["calibrate", str(ds), "--reject-outliers"]) == 0
    assert "outliers: id " in capsys.readouterr().out


def test_position_rows_are_weighted_by_their_distance_from_the_tracker():
    """Noise growing with distance: the noise is estimated at the median distance."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from study.calibration.serial_residuals import distance_scale
    from study.identification.serial_model import measured_setup

    path, base, tool = example_robot("ur10")
    arm, model = measured_setup(str(path), base, tool, (0.05, 0.03, 0.02), "position")
    seen = arm.seen
    rng = np.random.default_rng(11)
    truth = arm.sample_truth(None, rng)
    q = seen.sample_joints(400, rng)
    exact = seen.forward(q, truth)
    distance = np.linalg.norm(exact[:, :3, 3], axis=1)
    scale = distance / np.median(distance)
    np.testing.assert_allclose(distance_scale(exact, "position"), scale)
    np.testing.assert_array_equal(distance_scale(exact, "pose"), np.ones(len(q)))
    measured = exact.copy()
    measured[:, :3, 3] += rng.standard_normal((len(q), 3)) * 1e-4 * scale[:, None]
    fit = calibrate(q, measured, model)
    np.testing.assert_allclose(fit.noise, 1e-4, rtol=0.1)
    model_points = seen.forward(q, fit.parameters)[:, :3, 3]
    np.testing.assert_allclose(fit.residuals, model_points - measured[:, :3, 3], atol=1e-15)
    # each pose's rows are divided by its row sigma times its distance scale
    _, jac = seen.pose_and_jacobian(q, fit.parameters)
    weighted = fit.jacobian.reshape(len(q), 3, model.rank)
    used = distance_scale(measured, "position")          # of the measured points
    np.testing.assert_allclose(weighted * fit.sigma[None, :, None] * used[:, None, None],
                               jac[:, :3][:, :, model.kept], rtol=1e-9, atol=1e-12)


def test_a_base_set_that_cannot_reproduce_the_truth_is_reported_as_a_model_error(tmp_path,
                                                                                 capsys):
    """Panda position data at a point on the last axis: the base set leaves ~10 um."""
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    for name, extra in (("on_axis", []), ("offset", ["--tool-offset", "0.05", "0.03", "0.02"])):
        assert main(["simulate", "--robot", "panda", "--measure", "position", "--poses", "30",
                     "--verification", "0", "--seed", "2", *extra,
                     "--out", str(tmp_path / name)]) == 0
    truth = json.loads((tmp_path / "on_axis" / "truth.json").read_text())
    assert truth["base_fit_residual"]["translation_mm"] > 1e-3
    capsys.readouterr()
    assert main(["calibrate", str(tmp_path / "on_axis"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["recovery_reference"] == "projected"
    assert report["model_error"]["translation_mm"] > 1e-3
    assert main(["calibrate", str(tmp_path / "offset"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["recovery_reference"] == "projected"
    assert report["model_error"]["translation_mm"] < 1e-9
    bad = json.loads((tmp_path / "offset" / "truth.json").read_text())
    bad["base_fit_residual"] = {"translation_mm": -1}
    (tmp_path / "offset" / "truth.json").write_text(json.dumps(bad))
    assert main(["calibrate", str(tmp_path / "offset")]) == 2
    assert "base_fit_residual" in capsys.readouterr().err
