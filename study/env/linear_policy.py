"""A torch-free learner for PoseSelection-v1: a linear candidate score, trained by CEM.

:class:`LinearScorePolicy` measures next the available candidate with the largest
``w . f(candidate)``; the features ``f`` (:data:`FEATURES`) are the observation's own
per-candidate gains and the candidate's joint values and their squares. :func:`train_cem`
fits ``w`` by the cross-entropy method on the episodes' **true accuracy** (the RMS pose error
of the calibration at the episode's end, mm): each iteration draws ``population`` weight
vectors from a Gaussian, plays each on the same ``episodes`` training pools (common random
numbers: the differences are the weights', not the pools'), and refits the Gaussian to the
``elite`` best. It starts at the observed-gain policy (all weight on ``criterion_gain``).
The policy file is JSON (weights, feature names, settings, the training curve).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

#: The observation's per-candidate scalars the score reads.
GAIN_FEATURES = ("logdet_gain", "criterion_gain", "leverage", "relative_gain")
#: Every feature, for a robot with ``J`` joints (the candidates' normalised joint values
#: ``q_j`` and their squares follow the gains).
FEATURES = (*GAIN_FEATURES, "q_j", "q_j^2")
#: The weights' file format (``kind`` in the JSON).
KIND = "posecal-linear-score"


def candidate_features(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Per-candidate features ``(pool, 4 + 2 J)`` of a PoseSelection-v1 observation."""
    q = np.asarray(observation["candidates"], dtype=float)
    gains = [np.asarray(observation[name], dtype=float) for name in GAIN_FEATURES]
    return np.column_stack([*gains, q, q**2])


def feature_names(n_joints: int) -> list[str]:
    """The names of :func:`candidate_features`' columns."""
    return [*GAIN_FEATURES, *(f"q{j + 1}" for j in range(n_joints)),
            *(f"q{j + 1}^2" for j in range(n_joints))]


@dataclass
class LinearScorePolicy:
    """Measure the available candidate with the largest ``weights . features``.

    Attributes
    ----------
    weights : ndarray, shape (4 + 2 J,)
        One weight per :func:`feature_names` entry.
    settings : dict
        How it was trained (env, algorithm settings, the curve); saved with it.
    """

    weights: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)
    name: str = "linear-score"

    def __call__(self, env: gym.Env, observation: Any, info: dict) -> int:
        """Pick an action for the current state."""
        if not isinstance(observation, dict) or "criterion_gain" not in observation:
            raise ValueError("a linear-score policy needs PoseSelection-v1's observation "
                             "(candidate gains)")
        features = candidate_features(observation)
        if features.shape[1] != self.weights.size:
            raise ValueError(f"the policy has {self.weights.size} weights; this env's "
                             f"candidates have {features.shape[1]} features (another robot?)")
        score = features @ self.weights
        return int(np.argmax(np.where(info["action_mask"].astype(bool), score, -np.inf)))

    def save(self, path: str | Path) -> Path:
        """Write the policy as JSON; returns the path."""
        path = Path(path)
        n_joints = (self.weights.size - len(GAIN_FEATURES)) // 2
        path.write_text(json.dumps({"kind": KIND, "features": feature_names(n_joints),
                                    "weights": self.weights.tolist(),
                                    "settings": self.settings}, indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> LinearScorePolicy:
        """Read a policy :meth:`save` wrote (a one-line error for anything else)."""
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: not a linear-score policy file ({exc})") from None
        weights = np.asarray(doc.get("weights", []) if isinstance(doc, dict) else [], float)
        if (not isinstance(doc, dict) or doc.get("kind") != KIND or weights.ndim != 1
                or weights.size < len(GAIN_FEATURES) + 2 or not np.all(np.isfinite(weights))):
            raise ValueError(f"{path}: not a linear-score policy file (env-train --algo cem "
                             "writes them)")
        return cls(weights, dict(doc.get("settings", {})))


def _mean_true_error(env: gym.Env, policy: LinearScorePolicy, seeds: list[int]) -> float:
    from study.env.episode import run_episode

    return float(np.mean([run_episode(env, policy, s)["true_translation_mm"] for s in seeds]))


def cross_entropy(objective: Any, mean: np.ndarray, std: np.ndarray, iterations: int,
                  population: int, elite: int, rng: np.random.Generator,
                  min_std: float = 0.02, progress: Any = None) -> tuple[np.ndarray, list]:
    """Minimise ``objective(w, iteration)`` by the cross-entropy method.

    Parameters
    ----------
    objective : callable
        ``objective(weights (d,), iteration) -> float``; the same ``iteration`` for every
        member of one population (so it may draw common random numbers from it).
    mean, std : ndarray, shape (d,)
        The starting Gaussian.
    iterations, population, elite : int
        Rounds, draws per round and how many of the best refit the Gaussian.
    rng : numpy.random.Generator
        The draws.
    min_std : float
        Floor of every std (keeps the search from collapsing on noise).
    progress : callable, optional
        Called once per round with ``(round, best value, mean value)``.

    Returns
    -------
    mean : ndarray, shape (d,)
        The final Gaussian's mean.
    curve : list of dict
        Per round: ``best``, ``median`` (of the population) and ``mean_policy`` (the
        objective at the refitted mean, same ``iteration``).
    """
    if not 1 <= elite <= population:
        raise ValueError(f"elite must be in 1..population ({population}), got {elite}")
    mean, std = np.asarray(mean, float).copy(), np.asarray(std, float).copy()
    curve = []
    for it in range(iterations):
        draws = mean + std * rng.standard_normal((population, mean.size))
        values = np.array([objective(w, it) for w in draws])
        best = draws[np.argsort(values, kind="stable")[:elite]]
        mean, std = best.mean(axis=0), np.maximum(best.std(axis=0), min_std)
        row = {"best": float(values.min()), "median": float(np.median(values)),
               "mean_policy": float(objective(mean, it))}
        curve.append(row)
        if progress is not None:
            progress(it, row)
    return mean, curve


def train_cem(env_id: str, iterations: int, seed: int, population: int = 16,
              elite: int = 4, episodes: int = 60, progress: bool = False,
              **env_kwargs: Any) -> LinearScorePolicy:
    """Fit a :class:`LinearScorePolicy` on true accuracy by CEM (see the module docstring).

    Parameters
    ----------
    env_id : str
        ``posecal/PoseSelection-v1`` (the features are its observation's).
    iterations, population, elite : int
        CEM rounds, weight vectors per round, and the best that refit the Gaussian.
    episodes : int
        Training pools per round (the same for the whole population; fresh each round).
    seed : int
        Seeds the draws and the training pools (seeds from 10^9 up, away from
        ``env-eval``'s defaults).
    progress : bool
        A progress bar over the rounds.
    **env_kwargs
        The env's settings (``score_episode`` is forced on).
    """
    import study.env  # noqa: F401 (registers the environments)

    if not env_id.startswith("posecal/PoseSelection-v1"):
        raise ValueError(f"--algo cem learns PoseSelection-v1's candidate scores; {env_id} "
                         "has none")
    for name, value in (("iterations", iterations), ("population", population),
                        ("episodes", episodes)):
        if value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    env = gym.make(env_id, **{**env_kwargs, "score_episode": True}).unwrapped
    observation, _ = env.reset(seed=0)
    d = candidate_features(observation).shape[1]
    rng = np.random.default_rng(seed)
    pools = rng.integers(10**9, 2 * 10**9, size=(iterations, episodes))
    start = np.zeros(d)
    start[GAIN_FEATURES.index("criterion_gain")] = 1.0         # the observed-gain policy

    def objective(weights: np.ndarray, it: int) -> float:
        return _mean_true_error(env, LinearScorePolicy(weights), [int(s) for s in pools[it]])

    bar = tqdm(total=iterations, desc="cem", unit="round", disable=not progress)

    def report(it: int, row: dict) -> None:
        bar.update(1)
        bar.set_postfix(mean_policy_mm=f"{row['mean_policy']:.4f}")

    try:
        weights, curve = cross_entropy(objective, start, np.full(d, 0.5), iterations,
                                       population, elite, rng, progress=report)
    finally:
        bar.close()
        env.close()
    settings = {"env": env_id, "env_kwargs": dict(env_kwargs),
                "algorithm": "cem", "seed": seed, "iterations": iterations,
                "population": population, "elite": elite, "episodes": episodes,
                "objective": "mean true translation error at the episode's end (mm)",
                "curve": curve}
    return LinearScorePolicy(weights, settings)
