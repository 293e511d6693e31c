import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import FlattenObservation, RecordEpisodeStatistics, TimeLimit

import study.env  # noqa: F401 (registers the environments)
from study.cli import main
from study.env.policies import GreedyIndexPolicy, RandomPolicy, run_episode
from study.selection import Problem, greedy

IDS = ("posecal/PoseSelection-v0", "posecal/ActivePose-v0")


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def play(env, seed, actions=None):
    obs, info = env.reset(seed=seed)
    trace = [obs]
    rng = np.random.default_rng(0)
    done = False
    while not done:
        if env.action_space.shape == ():
            action = int(rng.choice(np.flatnonzero(info["action_mask"])))
        else:
            action = rng.uniform(-1, 1, 4).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append((obs, reward))
        done = terminated or truncated
    return trace


@pytest.mark.parametrize("env_id", IDS)
def test_reset_with_the_same_seed_gives_the_same_episode(env_id):
    env = gym.make(env_id, k=6) if "Active" in env_id else gym.make(env_id)
    a, b = play(env, 11), play(env, 11)
    assert len(a) == len(b)
    for x, y in zip(a[1:], b[1:], strict=True):
        assert x[1] == y[1]
        for key in x[0]:
            np.testing.assert_array_equal(x[0][key], y[0][key])
    first_truth = env.unwrapped.truth.params.vector.copy()
    play(env, 12)
    assert not np.array_equal(first_truth, env.unwrapped.truth.params.vector)


def test_masking_and_rewards():
    env = gym.make("posecal/PoseSelection-v0").unwrapped
    obs, info = env.reset(seed=3)
    assert info["action_mask"].dtype == np.int8
    assert np.array_equal(env.action_masks(), info["action_mask"].astype(bool))
    first = int(np.flatnonzero(info["action_mask"])[0])
    _, r1, *_ , info = env.step(first)
    before = env.state.value
    obs, r2, terminated, truncated, info = env.step(first)      # already chosen: no-op
    assert r2 == env.invalid_action_penalty and env.state.value == before
    assert info["measured"] == 1 and not info["action_mask"][first]
    total, done = r1, False
    while not done:
        action = int(np.flatnonzero(info["action_mask"])[0])
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        done = terminated or truncated
    assert terminated and info["measured"] == 15
    assert total == pytest.approx(info["index"])          # index gains telescope
    assert obs["log_singular_values"].dtype == np.float32


def test_greedy_policy_equals_the_engine_greedy_search():
    env = gym.make("posecal/PoseSelection-v0", criterion="O3")
    for seed in (0, 1, 2):
        final = run_episode(env, GreedyIndexPolicy(), seed)
        base = env.unwrapped
        index = np.flatnonzero(base.visible)
        engine = greedy(Problem(base._problem.blocks[index], "O3", base.spectrum), base.k)
        assert final["index"] == pytest.approx(engine.value, rel=1e-12)
        assert sorted(base.order) == sorted(index[engine.selected].tolist())


def test_accuracy_mode_rewards_negative_true_accuracy():
    env = gym.make("posecal/PoseSelection-v0", reward_mode="accuracy")
    final = run_episode(env, RandomPolicy(np.random.default_rng(1)), 5)
    assert final["calibrated"]
    assert final["return"] == pytest.approx(-final["true_translation_mm"])
    assert 0 < final["true_translation_mm"] < 5          # clean scenario: well calibrated


def test_vector_envs_and_wrappers():
    sync = gym.make_vec("posecal/PoseSelection-v0", num_envs=2, vectorization_mode="sync")
    obs, info = sync.reset(seed=0)
    assert obs["candidates"].shape == (2, 20, 4)
    actions = np.array([int(np.flatnonzero(m)[0]) for m in info["action_mask"]])
    sync.step(actions)
    sync.close()
    vec = gym.vector.AsyncVectorEnv([lambda: gym.make("posecal/PoseSelection-v0")] * 2)
    obs, info = vec.reset(seed=0)
    actions = np.array([int(np.flatnonzero(m)[0]) for m in info["action_mask"]])
    obs, reward, terminated, truncated, info = vec.step(actions)
    assert reward.shape == (2,)
    vec.close()
    env = RecordEpisodeStatistics(TimeLimit(FlattenObservation(
        gym.make("posecal/PoseSelection-v0")), max_episode_steps=5))
    obs, info = env.reset(seed=0)
    assert obs.ndim == 1 and obs.dtype == np.float32
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(
            int(np.flatnonzero(info["action_mask"])[0]))
        done = terminated or truncated
    assert truncated and info["episode"]["l"] == 5


def test_active_pose_penalises_unmeasurable_poses():
    env = gym.make("posecal/ActivePose-v0", k=4).unwrapped
    env.reset(seed=0)
    # a corner of the joint box that the tracker cannot see or the wires cannot hold
    rewards = []
    for action in ([1, 1, 1, 1], [-1, -1, -1, -1], [1, -1, 1, -1], [0, 0, 0, 0]):
        _, reward, _, _, info = env.step(np.array(action, dtype=np.float32))
        rewards.append((reward, info["rejected_reason"]))
    assert all((r == env.invalid_action_penalty) == bool(reason) for r, reason in rewards)
    assert info["attempts"] == 4


def test_render_modes():
    env = gym.make("posecal/PoseSelection-v0", render_mode="ansi")
    env.reset(seed=0)
    assert "PoseSelection-v0" in env.render()
    env = gym.make("posecal/PoseSelection-v0", render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no OpenGL context here
        pytest.skip(f"headless OpenGL unavailable: {exc}")
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8


def test_env_eval_cli(capsys):
    assert main(["env-eval", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "random" in out and "greedy" in out and "true accuracy (mm)" in out
    assert main(["env-eval", "--episodes", "0"]) == 2


def test_readme_env_example_runs(capsys):
    from pathlib import Path

    text = (Path(__file__).parent.parent / "README.md").read_text()
    start = text.index("```python\nimport gymnasium as gym")
    code = text[start + len("```python\n"):text.index("```", start + 10)]
    exec(compile(code, "README example", "exec"), {})
    out = capsys.readouterr().out
    assert out.count("true accuracy (mm):") == 5


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"reward_mode": "fun"}, "unknown reward_mode"), ({"render_mode": "human"},
                                                      "unknown render_mode"),
    ({"k": 2}, "at least 3"), ({"k": 30}, "larger than pool_size"),
    ({"criterion": "O9"}, "unknown criterion"), ({"scenario": "moon"}, "unknown scenario")])
def test_bad_environment_settings(kwargs, message):
    from study.env import ActivePoseEnv, PoseSelectionEnv

    with pytest.raises(ValueError, match=message):
        PoseSelectionEnv(**kwargs)
    if "pool_size" not in message:
        with pytest.raises(ValueError, match=message):
            ActivePoseEnv(**kwargs)


ALL_ENVS = ("posecal/PoseSelection-v0", "posecal/PoseSelection-v1", "posecal/ActivePose-v0",
            "posecal/ActivePose-v1")


def _act(env, rng):
    if isinstance(env.action_space, gym.spaces.Discrete):
        return int(rng.choice(np.flatnonzero(env.unwrapped.action_masks())))
    return rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)


@pytest.mark.parametrize("env_id", ALL_ENVS)
@pytest.mark.parametrize("mode", ["index", "accuracy"])
def test_the_reward_is_the_sum_of_the_terms_in_info(env_id, mode):
    """Reward terms were folded into one number; now each is in info, as gymnasium's MuJoCo
    v5 envs report theirs, and they add up to the reward."""
    from study.env.rewards import REWARD_TERMS

    env = gym.make(env_id, k=6, reward_mode=mode, disable_env_checker=True)
    rng = np.random.default_rng(0)
    env.reset(seed=11)
    seen = set()
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(_act(env, rng))
        assert set(REWARD_TERMS) <= set(info)
        assert sum(info[name] for name in REWARD_TERMS) == pytest.approx(reward, abs=1e-12)
        seen |= {name for name in REWARD_TERMS if info[name] != 0.0}
        if terminated or truncated:
            break
    assert terminated
    if mode == "index":
        assert "reward_gain" in seen and "reward_accuracy" not in seen, seen
    else:
        assert "reward_accuracy" in seen and seen <= {"reward_accuracy", "reward_invalid"}


@pytest.mark.parametrize("env_id", ALL_ENVS)
def test_an_env_pickles_mid_episode_and_continues_the_same(env_id):
    """PoseSelection-v0 did not pickle (a lambda in __init__)."""
    import pickle

    env = gym.make(env_id, k=6, disable_env_checker=True)
    rng = np.random.default_rng(1)
    env.reset(seed=5)
    env.step(_act(env, rng))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(3):
        action = _act(env, rng)
        one, two = env.step(action), copy.step(action)
        assert one[1] == two[1] and one[2:4] == two[2:4]
        for key in one[0]:
            assert np.array_equal(one[0][key], two[0][key]), key
