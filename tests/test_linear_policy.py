"""The torch-free learner: CEM, the linear candidate score, its file, env-train --algo cem."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import study.env  # noqa: F401  (registers the envs)
from study.cli import main
from study.env.linear_policy import (
    LinearScorePolicy,
    candidate_features,
    cross_entropy,
    feature_names,
    train_cem,
)


def test_cross_entropy_finds_a_quadratics_minimum_and_repeats_itself():
    target = np.array([0.7, -1.3, 2.0])

    def objective(w, it):
        return float(np.sum((w - target) ** 2))

    runs = [cross_entropy(objective, np.zeros(3), np.ones(3), 40, 30, 6,
                          np.random.default_rng(3), min_std=1e-3) for _ in range(2)]
    mean, curve = runs[0]
    np.testing.assert_allclose(mean, target, atol=0.02)
    assert curve[-1]["mean_policy"] < curve[0]["mean_policy"]
    assert mean.tobytes() == runs[1][0].tobytes()


def test_cross_entropy_refuses_an_elite_larger_than_the_population():
    with pytest.raises(ValueError, match="elite"):
        cross_entropy(lambda w, it: 0.0, np.zeros(2), np.ones(2), 1, 3, 4,
                      np.random.default_rng(0))


def test_the_policy_measures_the_best_scored_available_candidate():
    env = gym.make("posecal/PoseSelection-v1").unwrapped
    observation, info = env.reset(seed=2)
    features = candidate_features(observation)
    assert features.shape == (20, len(feature_names(4)))
    weights = np.zeros(features.shape[1])
    weights[1] = 1.0                                     # criterion_gain: observed-gain
    mask = info["action_mask"].astype(bool)
    mask_best = int(np.argmax(np.where(mask, observation["criterion_gain"], -np.inf)))
    assert LinearScorePolicy(weights)(env, observation, info) == mask_best
    info = {**info, "action_mask": info["action_mask"].copy()}
    info["action_mask"][mask_best] = 0                   # masked: never chosen
    assert LinearScorePolicy(weights)(env, observation, info) != mask_best
    with pytest.raises(ValueError, match="features"):
        LinearScorePolicy(np.ones(5))(env, observation, info)


def test_a_policy_file_round_trips_and_anything_else_is_refused(tmp_path):
    policy = LinearScorePolicy(np.linspace(-1, 1, 12), {"seed": 4})
    path = policy.save(tmp_path / "p.json")
    again = LinearScorePolicy.load(path)
    assert again.weights.tobytes() == policy.weights.tobytes() and again.settings == {"seed": 4}
    doc = json.loads(path.read_text())
    for bad in ("not json", json.dumps({**doc, "kind": "other"}),
                json.dumps({**doc, "weights": [1.0, float("nan")] * 6}), json.dumps([1, 2])):
        (tmp_path / "bad.json").write_text(bad)
        with pytest.raises(ValueError, match="not a linear-score policy file"):
            LinearScorePolicy.load(tmp_path / "bad.json")


def test_train_cem_is_deterministic_and_records_how_it_was_trained():
    runs = [train_cem("posecal/PoseSelection-v1", 1, seed=5, population=2, elite=1,
                      episodes=2) for _ in range(2)]
    assert runs[0].weights.tobytes() == runs[1].weights.tobytes()
    settings = runs[0].settings
    assert settings["algorithm"] == "cem" and len(settings["curve"]) == 1
    assert np.isfinite(settings["curve"][0]["mean_policy"])
    with pytest.raises(ValueError, match="PoseSelection-v1"):
        train_cem("posecal/ActivePose-v1", 1, seed=0)


def test_env_train_cem_then_env_eval_reads_the_file(tmp_path, capsys):
    out = tmp_path / "cem.json"
    assert main(["env-train", "--algo", "cem", "--steps", "36", "--population", "2",
                 "--elite", "1", "--episodes", "2", "--seed", "1", "--out", str(out)]) == 0
    assert "1 rounds" in capsys.readouterr().out
    assert main(["env-eval", "--policy", "observed-gain", "--policy", str(out), "--episodes",
                 "2", "--seed", "40", "--optimum-time-limit", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert str(out) in result["policies"]
