"""One episode of an env under a policy: the loop every evaluation and learner shares."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym


def run_episode(env: gym.Env, policy: Callable[[gym.Env, Any, dict], Any], seed: int,
                ) -> dict[str, Any]:
    """Play one episode; return the final info plus the return."""
    observation, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = policy(env, observation, info)
        observation, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return {**info, "return": total}
