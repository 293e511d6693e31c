"""``posecal/PoseSelection-v1``: features, log-scale rewards, pool settings, evaluation."""

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import study.env  # noqa: F401 (registers the environments)
from study.cli import main
from study.env.features import CandidateFeatures
from study.env.policies import GreedyIndexPolicy, RandomPolicy, run_episode
from study.selection import Problem, greedy

ID = "posecal/PoseSelection-v1"


def _play(env, seed, policy=None):
    obs, info = env.reset(seed=seed)
    policy = policy or RandomPolicy(np.random.default_rng(seed))
    trajectory, done = [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(env, obs, info))
        trajectory.append((obs, reward, info))
        done = terminated or truncated
    return trajectory


def test_passes_the_gymnasium_checker_and_stays_in_its_spaces():
    env = gym.make(ID, k=6)
    check_env(env.unwrapped, skip_render_check=True)
    for obs, reward, info in _play(env, 3):
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward) and np.isfinite(info["index"])
        assert np.array_equal(obs["action_mask"].astype(np.int8), info["action_mask"])


def test_same_seed_same_bytes_and_seeds_differ():
    a = [r for _, r, _ in _play(gym.make(ID), 11)]
    b = [r for _, r, _ in _play(gym.make(ID), 11)]
    c = [r for _, r, _ in _play(gym.make(ID), 12)]
    assert a == b and a != c


@pytest.mark.parametrize("criterion", ["O1", "O2", "O3", "O4", "O5"])
@pytest.mark.parametrize("spectrum", ["singular", "gram"])
def test_rewards_telescope_to_the_log_criterion_and_share_one_scale(criterion, spectrum):
    env = gym.make(ID, criterion=criterion, spectrum=spectrum, full_rank_bonus=0.5,
                   measurement_cost=0.01)
    trajectory = _play(env, 5)
    base = env.unwrapped
    f = CandidateFeatures(base.pool_problem().blocks, criterion, spectrum)
    final = f.log_criterion(f.spectrum_of(base.state.matrix)[0])
    start = f.log_criterion(f.spectrum_of(np.zeros_like(base.state.matrix))[0])
    expected = final - start + 0.5 - 0.01 * 6
    total = sum(r for _, r, _ in trajectory)
    assert total == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert -10 < total < 60          # log-ratios: the same few-unit scale for every index


def test_first_step_already_rewards_and_gains_predict_it():
    env = gym.make(ID, criterion="O3", spectrum="singular")
    obs, _ = env.reset(seed=2)
    action = int(np.argmax(np.where(obs["action_mask"] > 0, obs["criterion_gain"], -9)))
    _, reward, _, _, _ = env.step(action)
    assert reward != 0
    assert np.tanh(reward) == pytest.approx(obs["criterion_gain"][action], abs=1e-6)


def test_pool_seed_separates_the_pool_from_the_robot():
    """pool_seed varies the pools with the robots held (and the reverse); a seeded reset
    repeats its episode (it did not: the pool stream moved on, and gymnasium's checker
    failed)."""
    from gymnasium.utils.env_checker import check_env

    one = gym.make(ID, pool_seed=7).unwrapped
    two = gym.make(ID, pool_seed=8).unwrapped
    one.reset(seed=1)
    two.reset(seed=1)
    assert np.array_equal(one.truth.params.vector, two.truth.params.vector)   # same robot
    assert not np.array_equal(one.theta, two.theta)                           # other pool
    first, robot = one.theta.copy(), one.truth.params.vector.copy()
    two.reset(seed=2)
    one.reset(seed=1)
    assert np.array_equal(first, one.theta)                  # the same episode again
    assert np.array_equal(robot, one.truth.params.vector)
    assert not np.array_equal(robot, two.truth.params.vector)
    one.reset()
    assert not np.array_equal(first, one.theta)              # unseeded: the stream moves on
    check_env(gym.make(ID, pool_seed=7).unwrapped, skip_render_check=True)


def test_fixed_pool_and_given_candidates():
    env = gym.make(ID, fixed_pool=True, pool_seed=3).unwrapped
    env.reset(seed=0)
    first = env.theta.copy()
    env.reset(seed=1)
    assert np.array_equal(first, env.theta)
    given = first[:12]
    mine = gym.make(ID, candidates=given, k=5).unwrapped
    obs, _ = mine.reset(seed=4)
    assert mine.pool_size == 12 and obs["candidates"].shape == (12, 4)
    assert np.array_equal(mine.theta, given)


def test_bring_your_own_blocks_and_refusals():
    rng = np.random.default_rng(0)
    blocks = rng.normal(size=(15, 3, 8))
    env = gym.make(ID, blocks=blocks, k=4)
    trajectory = _play(env, 0)
    assert trajectory[-1][2]["rank"] == 8 and trajectory[-1][2]["is_success"]
    with pytest.raises(ValueError, match="accuracy"):
        gym.make(ID, blocks=blocks, k=4, reward_mode="accuracy")
    with pytest.raises(ValueError, match="full rank"):
        gym.make(ID, blocks=blocks, k=2)
    with pytest.raises(ValueError, match="full rank"):
        gym.make(ID, k=2)
    with pytest.raises(ValueError, match="not both"):
        gym.make(ID, blocks=blocks, candidates=np.zeros((5, 4)))
    with pytest.raises(ValueError, match="k=30"):
        gym.make(ID, k=30)


def test_end_of_episode_info_also_on_truncation():
    env = gym.make(ID, k=6, max_steps=3, score_episode=True).unwrapped
    env.reset(seed=1)
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(int(np.flatnonzero(
            env.action_masks())[0]))
    assert truncated and not terminated
    assert info["is_success"] is False and "true_translation_mm" in info
    done = _play(gym.make(ID, score_episode=True), 1)[-1][2]
    assert done["is_success"] and done["true_translation_mm"] > 0
    assert done["verification_translation_mm"] > 0 and "true_rotation_deg" in done


def test_greedy_policy_ends_with_the_engines_greedy_subset():
    env = gym.make(ID, k=6)
    final = run_episode(env, GreedyIndexPolicy(), 8)
    base = env.unwrapped
    index = np.flatnonzero(base.visible)
    problem = Problem(base.pool_problem().blocks[index], base.criterion, base.spectrum)
    assert sorted(base.order) == sorted(index[greedy(problem, 6).selected].tolist())
    assert final["index"] == pytest.approx(greedy(problem, 6).value)


def test_renders_without_the_user_setting_mujoco_gl():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    code = ("import gymnasium as gym, study.env\n"
            "e = gym.make('posecal/PoseSelection-v1', render_mode='rgb_array')\n"
            "e.reset(seed=0)\n"
            "try:\n    print(e.render().shape)\n"
            "except Exception as exc:\n    print(type(exc).__name__, exc)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "(240, 320, 3)" or (out.startswith("RenderError") and "install" in out)


def test_env_eval_json(capsys):
    assert main(["env-eval", "--env", ID, "--policy", "random", "--policy", "exchange",
                 "--episodes", "3", "--seed", "40", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == ID and out["seeds"] == [40, 41, 42]
    for name in ("random", "exchange"):
        entry = out["policies"][name]
        assert set(entry) >= {"index_mean", "index_std", "true_translation_mm_mean",
                              "true_rotation_deg_mean", "episodes"}
    assert out["policies"]["exchange"]["index_mean"] > out["policies"]["random"]["index_mean"]
    assert main(["env-eval", "--policy", "nope", "--episodes", "1"]) == 2
    assert main(["env-eval", "--policy", "missing.zip", "--episodes", "1"]) == 2


def test_readme_sb3_example_runs_when_the_rl_extra_is_installed(tmp_path):
    pytest.importorskip("sb3_contrib", reason="the optional rl extra is not installed")
    from pathlib import Path

    text = (Path(__file__).parent.parent / "README.md").read_text()
    start = text.index("```python\n# sb3_example.py")
    code = text[start + len("```python\n"):text.index("```", start + 10)]
    script = tmp_path / "sb3_example.py"
    script.write_text(code)
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path,
                          env=dict(os.environ, STEPS="256"), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "final O1:" in done.stdout


def test_mean_baseline_rewards_credit_the_choice_not_the_state():
    env = gym.make(ID, reward_baseline="mean").unwrapped
    env.reset(seed=6)
    gains = env._gains[env.action_masks()]
    best = int(np.flatnonzero(env.action_masks())[np.argmax(gains)])
    _, reward, _, _, _ = env.step(best)
    assert reward == pytest.approx(gains.max() - gains.mean(), rel=1e-9)
    with pytest.raises(ValueError, match="reward_baseline"):
        gym.make(ID, reward_baseline="median")


def test_candidate_network_trains_and_plays_masked_actions(tmp_path):
    pytest.importorskip("sb3_contrib", reason="the optional rl extra is not installed")
    from study.env.policies import SavedPolicy
    from study.env.training import train

    path = train(ID, "maskable-ppo", 256, 0, tmp_path / "agent.zip", network="candidate")
    env = gym.make(ID)
    policy = SavedPolicy(path, env)
    obs, info = env.reset(seed=3)
    action = policy(env, obs, info)
    assert info["action_mask"][action] == 1
    with pytest.raises(ValueError, match="candidate network"):
        train(ID, "ppo", 64, 0, tmp_path / "x.zip", network="candidate")


def test_the_observed_gain_baseline_reads_the_observation_and_nothing_else():
    """The no-learning baseline a learned agent must beat: argmax of criterion_gain."""
    from study.env.policies import ObservedGainPolicy, run_episode

    env = gym.make(ID)
    policy = ObservedGainPolicy()
    obs, info = env.reset(seed=3)
    for _ in range(env.unwrapped.k):
        action = policy(env, obs, info)
        open_ = info["action_mask"].astype(bool)
        assert open_[action]
        assert obs["criterion_gain"][action] == obs["criterion_gain"][open_].max()
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated
    out = run_episode(gym.make(ID, score_episode=True), policy, 10000)
    assert out["true_translation_mm"] > 0
    with pytest.raises(ValueError, match="needs an observation with 'criterion_gain'"):
        policy(gym.make("posecal/PoseSelection-v0"), np.zeros(3), {"action_mask": np.ones(3)})


def test_env_eval_json_carries_every_episode_for_paired_tests(capsys):
    import json

    from study.cli import main

    assert main(["env-eval", "--env", ID, "--policy", "observed-gain", "--policy", "greedy",
                 "--episodes", "4", "--seed", "10000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for name in ("observed-gain", "greedy"):
        row = out["policies"][name]
        per = row["per_episode"]
        assert len(per["index"]) == len(per["true_translation_mm"]) == 4
        assert np.mean(per["index"]) == pytest.approx(row["index_mean"], rel=1e-12)
        assert np.mean(per["true_translation_mm"]) == pytest.approx(
            row["true_translation_mm_mean"], rel=1e-12)


def test_training_after_an_egl_render_does_not_crash(tmp_path):
    """torch probed triton when the optimizer was built; triton's LLVM crashed (SIGSEGV) a
    process that had rendered with EGL (Mesa's LLVM): the rl tests after the render tests."""
    import os
    import subprocess
    import sys

    pytest.importorskip("sb3_contrib", reason="the optional rl extra is not installed")
    code = ("import gymnasium as gym, study.env\n"
            "env = gym.make('posecal/PoseSelection-v1', render_mode='rgb_array')\n"
            "env.reset(seed=0); env.step(0); env.render()\n"
            "from study.env.training import train\n"
            f"train('posecal/PoseSelection-v1', 'maskable-ppo', 64, 0, {str(tmp_path / 'a.zip')!r},"
            " network='candidate')\n"
            "print('trained')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0 and "trained" in out.stdout, out.stderr[-800:]


@pytest.mark.parametrize("criterion", ["O1", "O2"])
def test_env_eval_optimum_is_the_pools_brute_force_best_and_regret_is_measured_from_it(
        criterion):
    """The optimum of each episode's final index equals enumeration; no policy beats it."""
    import itertools

    import gymnasium as gym

    from study.env.policies import episode_optimum, evaluate

    kwargs = {"pool_size": 12, "k": 5, "criterion": criterion, "scenario": "clean"}
    env = gym.make("posecal/PoseSelection-v1", **kwargs)
    for seed in (0, 1):
        best = episode_optimum(env, seed, time_limit=30.0)
        env.reset(seed=seed)
        problem = env.unwrapped.pool_problem()
        visible = np.flatnonzero(env.unwrapped.visible)
        brute = max(problem.value_of(visible[list(s)])[0]
                    for s in itertools.combinations(range(visible.size), 5))
        assert best["proved"] and best["value"] == pytest.approx(brute, rel=1e-9)
    env.close()
    result = evaluate("posecal/PoseSelection-v1", ["random", "greedy", "exchange"], 3,
                      optimum_time_limit=30.0, **kwargs)
    assert result["optimum"]["proved_share"] == 1.0
    for entry in result["policies"].values():
        assert min(entry["per_episode"]["regret"]) >= -1e-9
        assert 0.0 <= entry["regret_share_mean"] <= 1.0
    assert (result["policies"]["exchange"]["regret_mean"]
            <= result["policies"]["random"]["regret_mean"])


def test_pose_selection_for_predicted_accuracy():
    """criterion='IA': the env's index is O5 of the region-transformed pool, i.e. 1 / MSE."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from study.selection.accuracy import (
        POOL_CONVENTIONS,
        REGION_CONVENTIONS,
        accuracy_design,
    )

    env = gym.make("posecal/PoseSelection-v1", criterion="IA", pool_size=14, k=6)
    check_env(env.unwrapped, skip_render_check=True)
    base = env.unwrapped
    obs, info = env.reset(seed=4)
    raw = base.robot.blocks(base.readings, POOL_CONVENTIONS)
    region = base.robot.blocks(base.robot.accuracy_region(), REGION_CONVENTIONS)
    design = accuracy_design(raw, region)
    np.testing.assert_allclose(base.pool_problem().blocks, design.blocks, rtol=1e-9,
                               atol=1e-12)
    done = False
    while not done:
        gain = np.where(info["action_mask"] > 0, obs["criterion_gain"], -np.inf)
        obs, _, terminated, truncated, info = env.step(int(np.argmax(gain)))
        done = terminated or truncated
    assert info["predicted_rms_mm"] == pytest.approx(design.predicted(base.order)[0],
                                                     rel=1e-6)
    with pytest.raises(ValueError, match="does not depend on the index conventions"):
        gym.make("posecal/PoseSelection-v1", criterion="IA", conventions="raw")
    with pytest.raises(ValueError, match="blocks= has no robot"):
        gym.make("posecal/PoseSelection-v1", criterion="IA", blocks=raw, k=6)
