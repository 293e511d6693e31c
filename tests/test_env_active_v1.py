"""``posecal/ActivePose-v1``: probe features, log-scale rewards, end-of-episode facts."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import study.env  # noqa: F401 (registers the environments)
from study.cli import main
from study.env.features import CandidateFeatures
from study.env.policies import GreedyIndexPolicy, RandomPolicy, run_episode

ID = "posecal/ActivePose-v1"


def _play(env, seed, policy=None):
    obs, info = env.reset(seed=seed)
    policy = policy or RandomPolicy(np.random.default_rng(seed))
    trajectory, done = [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(env, obs, info))
        trajectory.append((obs, reward, terminated, truncated, info))
        done = terminated or truncated
    return trajectory


def test_passes_the_gymnasium_checker_and_stays_in_its_spaces():
    env = gym.make(ID, k=5)
    check_env(env.unwrapped, skip_render_check=True)
    for obs, reward, _, _, info in _play(env, 3):
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward) and np.isfinite(info["index"])
        assert {"index", "rank", "measured", "steps", "rejected_reason"} <= set(info)


def test_same_seed_same_bytes_and_seeds_differ():
    def rewards(seed):
        return [r for _, r, *_ in _play(gym.make(ID, k=5), seed)]

    assert rewards(11) == rewards(11) != rewards(12)


@pytest.mark.parametrize(("criterion", "spectrum"), [("O1", "gram"), ("O3", "singular"),
                                                     ("O5", "gram")])
def test_index_rewards_telescope_to_the_log_criterion(criterion, spectrum):
    env = gym.make(ID, k=5, criterion=criterion, spectrum=spectrum, full_rank_bonus=0.5,
                   measurement_cost=0.01, invalid_action_penalty=-0.2)
    trajectory = _play(env, 5)
    base = env.unwrapped
    f = CandidateFeatures(base._features.blocks, criterion, spectrum)
    final = f.log_criterion(f.spectrum_of(base.state.matrix)[0])
    start = f.log_criterion(f.spectrum_of(np.zeros_like(base.state.matrix))[0])
    rejected = sum(base.rejected.values())
    expected = (final - start + 0.5 * (base.rank >= base.state.n_params)
                - 0.01 * len(trajectory) - 0.2 * rejected)
    assert sum(r for _, r, *_ in trajectory) == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_best_probe_is_the_probe_with_the_largest_gain_and_greedy_beats_random():
    env = gym.make(ID, k=5)
    obs, _ = env.reset(seed=2)
    base = env.unwrapped
    best = int(np.argmax(obs["probe_criterion_gain"]))
    assert np.allclose(obs["best_probe"], base._probe_actions[best])
    greedy = [run_episode(env, GreedyIndexPolicy(), s)["index"] for s in range(4)]
    random = [run_episode(env, RandomPolicy(np.random.default_rng(s)), s)["index"]
              for s in range(4)]
    assert np.mean(greedy) > np.mean(random)


def test_accuracy_mode_scores_at_the_end_also_on_truncation():
    env = gym.make(ID, k=5, reward_mode="accuracy")
    trajectory = _play(env, 1, GreedyIndexPolicy())
    *middle, (_, reward, terminated, _, info) = trajectory
    assert all(r == 0.0 for _, r, *_ in middle) and terminated
    assert info["is_success"] and reward == pytest.approx(-info["true_translation_mm"])
    assert info["verification_translation_mm"] > 0 and info["true_rotation_deg"] > 0
    env = gym.make(ID, k=5, max_steps=2, reward_mode="accuracy", failure_penalty=50.0)
    *_, (_, reward, terminated, truncated, info) = _play(env, 1, GreedyIndexPolicy())
    assert truncated and not terminated and info["is_success"] is False
    assert reward == -50.0 and info["true_translation_mm"] == 50.0


def test_probe_settings_and_refusals():
    probes = np.radians([[10.0, -5.0, 20.0, 3.0], [-30.0, 20.0, -40.0, -10.0],
                         [0.0, 0.0, 0.0, 0.0]])
    env = gym.make(ID, k=5, candidates=probes)
    obs, _ = env.reset(seed=0)
    assert obs["probe_logdet_gain"].shape == (3,)
    a = gym.make(ID, k=5, probes=16, probe_seed=1).unwrapped.probe_theta
    b = gym.make(ID, k=5, probes=16, probe_seed=2).unwrapped.probe_theta
    assert a.shape == (16, 4) and not np.array_equal(a, b)
    with pytest.raises(ValueError, match="k=2 must be at least"):
        gym.make(ID, k=2)
    with pytest.raises(ValueError, match="k=4 must be at least 5: fewer generic poses"):
        gym.make(ID, k=4)                      # 4 poses reach rank 17 of 18 on this robot
    with pytest.raises(ValueError, match="k=4 must be at least 5"):
        gym.make("posecal/PoseSelection-v1", k=4)
    with pytest.raises(ValueError, match="probes=0"):
        gym.make(ID, probes=0)
    with pytest.raises(ValueError, match="joint angles"):
        gym.make(ID, candidates=np.zeros((3, 5)))


def test_env_eval_plays_active_pose_and_refuses_exchange(capsys):
    assert main(["env-eval", "--env", ID, "-k", "5", "--policy", "random", "--policy",
                 "greedy", "--episodes", "2", "--seed", "7", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seeds"] == [7, 8] and set(out["policies"]) == {"random", "greedy"}
    assert out["policies"]["greedy"]["true_translation_mm_mean"] > 0
    assert main(["env-eval", "--env", ID, "--policy", "exchange", "--episodes", "1"]) == 2
    assert "exchange needs a candidate pool" in capsys.readouterr().err
    assert main(["env-eval", "--env", "posecal/ActivePose-v0", "--policy", "greedy",
                 "--episodes", "1"]) == 2


@pytest.mark.parametrize("robot", [None, "ur10"])
def test_ia_predicts_the_measured_poses_accuracy_over_the_region(robot):
    """criterion="IA": the index is 1 / the predicted mean squared pose error over the
    robot's region of the poses actually measured (their readings), as the selection's IA."""
    from gymnasium.utils.env_checker import check_env

    from study.selection.accuracy import (
        POOL_CONVENTIONS,
        REGION_CONVENTIONS,
        accuracy_design,
    )

    kwargs = {} if robot is None else {"robot": robot}
    if robot is not None:
        pytest.importorskip("cmeel", reason="example-robot-data is not installed")
    env = gym.make("posecal/ActivePose-v1", criterion="IA", k=8, probes=24, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    base = env.unwrapped
    _, info = env.reset(seed=3)
    assert "predicted_rms_mm" not in info                  # nothing measured yet
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(base.greedy_action())
        done = terminated or truncated
    readings = np.array(base.readings)
    design = accuracy_design(base.robot.blocks(readings, POOL_CONVENTIONS),
                             base.robot.blocks(base.robot.accuracy_region(), REGION_CONVENTIONS))
    expected = design.predicted(np.arange(readings.shape[0]))[0]
    assert np.isfinite(expected)
    assert info["predicted_rms_mm"] == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="does not depend on the index conventions"):
        gym.make("posecal/ActivePose-v1", criterion="IA", conventions="raw")
