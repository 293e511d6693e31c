"""Baseline policies for the pose-selection environments and an evaluation loop.

- :class:`RandomPolicy`: a uniformly random unmasked candidate, or uniform joint angles in
  the continuous envs (``np.random.Generator``).
- :class:`GreedyIndexPolicy`: the candidate that the selection engine's forward greedy
  search would add next (:func:`study.selection.greedy.next_pose`), so a greedy episode
  ends with exactly the engine's greedy selection; in ``ActivePose-v1`` the best probe.
- :class:`ExchangePolicy`: the engine's exchange subset of the measurable pool (from the
  greedy subset), measured in ascending order.
- :class:`SavedPolicy`: a stable-baselines3 model file (``.zip``; the optional ``rl`` extra).

Both ``PoseSelection-v0`` and ``-v1`` expose the pool as ``pool_problem()``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import pandas as pd

from study.env.episode import run_episode as run_episode  # re-exported: the episode loop
from study.selection.core import Problem
from study.selection.greedy import next_pose

#: The baseline policies ``env-eval --policy`` knows by name.
BASELINES: tuple[str, ...] = ("random", "greedy", "observed-gain", "exchange")


class Policy(Protocol):
    """Anything that picks an action from the environment's state."""

    name: str

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> Any:
        """The next action."""
        ...


def _pool(env: gym.Env) -> tuple[Any, Problem, np.ndarray]:
    """The base env, its measurable pool as a Problem, and the pool's positions."""
    base: Any = env.unwrapped
    getter = getattr(base, "pool_problem", None)
    if getter is None:
        raise TypeError(f"this policy needs a candidate pool (PoseSelection-v0/v1, or "
                        f"ActivePose-v1's probes for greedy); {type(base).__name__} has none")
    problem = getter()
    index = np.flatnonzero(base.visible)
    return base, Problem(problem.blocks[index], base.criterion, base.spectrum), index


class RandomPolicy:
    """Uniform choice among the unmasked candidates, or uniform joint angles (ActivePose)."""

    name = "random"

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> Any:
        """Pick an action for the current state."""
        if "action_mask" not in info:                  # continuous: the whole action box
            space = env.action_space
            assert isinstance(space, gym.spaces.Box)
            return self.rng.uniform(space.low, space.high).astype(space.dtype)
        return int(self.rng.choice(np.flatnonzero(info["action_mask"])))


class GreedyIndexPolicy:
    """Forward greedy by the environment's criterion.

    Among the unmasked candidates, or among ``ActivePose-v1``'s probe poses (its
    :meth:`greedy_action`).
    """

    name = "greedy"

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> Any:
        """Pick an action for the current state."""
        greedy_action = getattr(env.unwrapped, "greedy_action", None)
        if greedy_action is not None:
            return greedy_action()
        base, problem, index = _pool(env)
        chosen = [int(np.searchsorted(index, c)) for c in base.order]
        rank = problem.value_of(np.array(chosen))[1] if chosen else 0
        return int(index[next_pose(problem, chosen, base.state.matrix, rank)])


class ObservedGainPolicy:
    """The open candidate with the largest observed ``criterion_gain``; no learning.

    ``PoseSelection-v1``'s observation carries each candidate's one-step gain of the
    criterion (with the env's prior): this baseline reads it off, so it is what an agent
    gets for free from its own input. A learned policy has learnt something only if it beats
    this one.
    """

    name = "observed-gain"

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> int:
        """Pick an action for the current state."""
        if not isinstance(observation, dict) or "criterion_gain" not in observation:
            raise ValueError(f"--policy {self.name} needs an observation with "
                             "'criterion_gain' (posecal/PoseSelection-v1)")
        gains = np.where(info["action_mask"].astype(bool), observation["criterion_gain"],
                         -np.inf)
        return int(np.argmax(gains))


class ExchangePolicy:
    """The exchange subset (from greedy) of the measurable pool, measured in order."""

    name = "exchange"

    def __init__(self) -> None:
        self._plan: list[int] = []

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> int:
        """Pick an action for the current state."""
        from study.selection import exchange

        base, problem, index = _pool(env)
        if not base.order:                        # a new episode: plan it
            self._plan = [int(index[i]) for i in exchange(problem, base.k).selected]
        return next(i for i in self._plan if i not in base.order)


class SavedPolicy:
    """A stable-baselines3 model saved as ``FILE.zip`` (MaskablePPO, PPO or SAC).

    Discrete actions are taken deterministically with the action mask; continuous ones are
    sampled (stochastic: deterministic continuous policies scored below random on
    ``ActivePose``), and the name says which.
    """

    def __init__(self, path: str | Path, env: gym.Env) -> None:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"policy file {str(path)!r} not found")
        from study.env.training import require_rl

        require_rl("a saved policy")
        from study.env.torch_guard import keep_triton_out

        keep_triton_out()
        import sb3_contrib
        import stable_baselines3

        self.discrete = isinstance(env.action_space, gym.spaces.Discrete)
        if self.discrete:
            import study.env.agents  # noqa: F401 (so a candidate-network model unpickles)
        loaders: list[Any] = ([sb3_contrib.MaskablePPO] if self.discrete else []) + [
            stable_baselines3.PPO, stable_baselines3.SAC]
        for loader in loaders:
            try:
                self.model = loader.load(str(path), device="cpu")
                break
            except Exception:
                continue
        else:
            raise ValueError(f"{str(path)!r} is not a MaskablePPO, PPO or SAC model file")
        self.name = f"{path.name} ({'deterministic' if self.discrete else 'stochastic'})"

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> Any:
        """Pick an action for the current state."""
        if self.discrete:
            action, _ = self.model.predict(observation, deterministic=True,
                                           action_masks=info["action_mask"].astype(bool))
            return int(action)
        action, _ = self.model.predict(observation, deterministic=False)
        return action


def make_policy(name: str, env: gym.Env, seed: int) -> Policy:
    """A baseline (:data:`BASELINES`), a model (``FILE.zip``) or a score (``FILE.json``).

    ``FILE.json`` is a linear candidate score (:mod:`study.env.linear_policy`).
    """
    if name == "random":
        return RandomPolicy(np.random.default_rng(seed))
    if name == "greedy":
        return GreedyIndexPolicy()
    if name == "exchange":
        return ExchangePolicy()
    if name == "observed-gain":
        return ObservedGainPolicy()
    if name.endswith(".zip"):
        return SavedPolicy(name, env)
    if name.endswith(".json"):
        from study.env.linear_policy import LinearScorePolicy

        policy = LinearScorePolicy.load(name)
        policy.name = name
        return policy
    raise ValueError(f"unknown policy {name!r}; use {', '.join(BASELINES)}, a FILE.zip "
                     "(stable-baselines3) or a FILE.json (env-train --algo cem)")


#: Most subsets ``env-eval`` enumerates for an episode's optimum of O2 or O4 (no bound).
OPTIMUM_MAX_SUBSETS = 200_000


def episode_optimum(env: gym.Env, seed: int, time_limit: float) -> dict[str, Any]:
    """The best final index of episode ``seed``'s pool: exact search, proved or bounded.

    The pool is the episode's measurable candidates after ``reset(seed=seed)``; the value is
    the environment's own index of ``k`` of them (the same criterion, spectrum and blocks).
    O1, O3, O5: branch and bound (:mod:`study.selection.exact`) with ``time_limit``
    seconds; O2, O4: exhaustive when at most :data:`OPTIMUM_MAX_SUBSETS` subsets, else
    nothing (``value`` NaN).

    Returns
    -------
    dict
        ``value`` (the best subset's index), ``bound`` (certified upper bound, NaN if
        none), ``proved`` (bool) and ``search``.
    """
    from math import comb

    from study.selection import BOUNDED_CRITERIA, run_search

    env.reset(seed=seed)
    base, problem, _ = _pool(env)
    k = int(base.k)
    if problem.criterion in BOUNDED_CRITERIA:
        found = run_search(problem, k, "exact", time_limit=time_limit)
        return {"value": float(found.value),
                "bound": float("nan") if found.bound is None else float(found.bound),
                "proved": bool(found.info["exact"]), "search": "exact"}
    if comb(problem.n_poses, k) <= OPTIMUM_MAX_SUBSETS:
        found = run_search(problem, k, "exhaustive", max_subsets=OPTIMUM_MAX_SUBSETS)
        return {"value": float(found.value), "bound": float(found.value), "proved": True,
                "search": "exhaustive"}
    return {"value": float("nan"), "bound": float("nan"), "proved": False, "search": "none"}


def evaluation_kwargs(env_id: str) -> dict[str, Any]:
    """Settings that make an env report true accuracy at the end of every episode."""
    return {"score_episode": True} if env_id.endswith("-v1") else {"reward_mode": "accuracy"}


def evaluate(env_id: str, policies: list[str], episodes: int, seed: int = 0,
             optimum_time_limit: float | None = None, **env_kwargs: Any) -> dict[str, Any]:
    """Every policy on the same episodes: episode ``i`` is ``reset(seed=seed + i)``.

    With ``optimum_time_limit`` (seconds per episode; candidate-pool envs), each episode's
    best achievable final index (:func:`episode_optimum`) and each policy's regret:
    ``optimum - index`` and its share of the optimum.

    Returns
    -------
    dict
        ``{"env", "seeds", "policies": {name: {"index_mean", "index_std",
        "true_translation_mm_mean", "true_rotation_deg_mean", "return_mean",
        "success_rate", "episodes", "per_episode": {"index", "true_translation_mm",
        "true_rotation_deg", "return": [one value per seed]}}}}`` (for paired tests); with
        the optimum also ``"optimum": {"proved_share", "per_episode": {"value", "bound",
        "proved"}}`` and per policy ``regret_mean``, ``regret_share_mean`` and per-episode
        ``regret``, ``regret_share``.
    """
    import study.env  # noqa: F401 (registers the environments)

    seeds = [seed + e for e in range(episodes)]
    out: dict[str, Any] = {"env": env_id, "seeds": seeds, "policies": {}}
    optimum = None
    if optimum_time_limit is not None:
        env = gym.make(env_id, **{**evaluation_kwargs(env_id), **env_kwargs})
        best = pd.DataFrame([episode_optimum(env, s, optimum_time_limit) for s in seeds])
        env.close()
        optimum = best["value"].to_numpy(float)
        out["optimum"] = {"proved_share": float(best["proved"].mean()),
                          "search": sorted(set(best["search"])),
                          "time_limit_s": optimum_time_limit,
                          "per_episode": {"value": optimum.tolist(),
                                          "bound": best["bound"].astype(float).tolist(),
                                          "proved": best["proved"].astype(bool).tolist()}}
    for name in policies:
        env = gym.make(env_id, **{**evaluation_kwargs(env_id), **env_kwargs})
        policy = make_policy(name, env, seed)
        frame = pd.DataFrame([run_episode(env, policy, s) for s in seeds])
        env.close()
        success = frame["is_success"] if "is_success" in frame else frame.get("calibrated")
        out["policies"][policy.name] = {
            "index_mean": float(frame["index"].mean()),
            "index_std": float(frame["index"].std(ddof=1)) if episodes > 1 else 0.0,
            "true_translation_mm_mean": float(frame["true_translation_mm"].mean()),
            "true_rotation_deg_mean": float(frame["true_rotation_deg"].mean()),
            "return_mean": float(frame["return"].mean()),
            "success_rate": float(success.mean()) if success is not None else float("nan"),
            "episodes": episodes,
            "per_episode": {column: frame[column].astype(float).tolist()   # paired tests
                            for column in ("index", "true_translation_mm",
                                           "true_rotation_deg", "return")}}
        if optimum is not None:
            regret = optimum - frame["index"].to_numpy(float)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = regret / optimum
            entry = out["policies"][policy.name]
            entry["regret_mean"] = float(np.nanmean(regret)) if np.any(
                np.isfinite(regret)) else float("nan")
            entry["regret_share_mean"] = float(np.nanmean(share)) if np.any(
                np.isfinite(share)) else float("nan")
            entry["per_episode"]["regret"] = regret.tolist()
            entry["per_episode"]["regret_share"] = share.tolist()
    return out
