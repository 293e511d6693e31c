"""Baseline policies for ``PoseSelection-v0`` and an evaluation loop.

- :class:`RandomPolicy`: a uniformly random unmasked candidate (``np.random.Generator``).
- :class:`GreedyIndexPolicy`: the candidate that the selection engine's forward greedy
  search would add next (:func:`study.selection.greedy.next_pose`), so a greedy episode
  ends with exactly the engine's greedy selection.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from study.env.pose_selection import PoseSelectionEnv
from study.selection.core import Problem
from study.selection.greedy import next_pose


class RandomPolicy:
    """Uniform choice among the unmasked candidates."""

    name = "random"

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, env: gym.Env, observation: dict, info: dict) -> int:
        """Pick an action for the current state."""
        return int(self.rng.choice(np.flatnonzero(info["action_mask"])))


class GreedyIndexPolicy:
    """Forward greedy by the environment's criterion, among the unmasked candidates."""

    name = "greedy"

    def __call__(self, env: gym.Env, observation: dict, info: dict) -> int:
        """Pick an action for the current state."""
        base = env.unwrapped
        if not isinstance(base, PoseSelectionEnv):
            raise TypeError(f"the greedy policy plays PoseSelection environments, got "
                            f"{type(base).__name__}")
        assert base._problem is not None, "reset() the environment first"
        index = np.flatnonzero(base.visible)          # the measurable pool
        problem = Problem(base._problem.blocks[index], base.criterion, base.spectrum)
        chosen = [int(np.searchsorted(index, c)) for c in base.order]
        rank = problem.value_of(np.array(chosen))[1] if chosen else 0
        return int(index[next_pose(problem, chosen, base.state.matrix, rank)])


def run_episode(env: gym.Env, policy: Any, seed: int) -> dict[str, Any]:
    """Play one episode; return the final info plus the return."""
    observation, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = policy(env, observation, info)
        observation, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return {**info, "return": total}


def evaluate_policies(episodes: int, seed: int = 0, **env_kwargs: Any) -> pd.DataFrame:
    """Random vs greedy on the same episodes (same seeds), in accuracy reward mode.

    Returns one row per policy: mean final index, verification RMS and true accuracy.
    """
    import study.env  # noqa: F401 (registers the environments)

    rows = []
    for policy in (RandomPolicy(np.random.default_rng(seed)), GreedyIndexPolicy()):
        env = gym.make("posecal/PoseSelection-v0", reward_mode="accuracy", **env_kwargs)
        results = [run_episode(env, policy, seed + e) for e in range(episodes)]
        frame = pd.DataFrame(results)
        rows.append({"policy": policy.name, "episodes": episodes,
                     "final index": frame["index"].mean(),
                     "verification RMS (mm)": frame["verification_translation_mm"].mean(),
                     "true accuracy (mm)": frame["true_translation_mm"].mean(),
                     "true accuracy SD (mm)": frame["true_translation_mm"].std(ddof=1)
                     if episodes > 1 else float("nan"),
                     "calibrated (%)": 100 * frame["calibrated"].mean()})
        env.close()
    return pd.DataFrame(rows)
