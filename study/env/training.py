"""Train a stable-baselines3 agent on a posecal environment (the optional ``rl`` extra).

``maskable-ppo`` (sb3-contrib) for the discrete pose-selection envs, with the env's action
mask; ``ppo`` and ``sac`` for the continuous ``ActivePose``. Every agent runs on the CPU.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from sim.errors import PosecalError
from study.choices import ALGORITHMS as ALGORITHMS

#: The algorithms ``env-train --algo`` knows.


class MissingExtraError(PosecalError, ImportError):
    """An optional extra is not installed; the message says how to install it."""


def require_rl(what: str) -> None:
    """Raise :class:`MissingExtraError` unless the ``rl`` extra is installed."""
    try:
        from study.env.torch_guard import keep_triton_out

        keep_triton_out()
        import sb3_contrib  # noqa: F401
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise MissingExtraError(f"{what} needs the rl extra: pip install 'posecal[rl]' "
                                "(sb3-contrib, stable-baselines3, torch)") from None


def make_training_env(env_id: str, algo: str, **env_kwargs: Any) -> gym.Env:
    """The environment as the algorithm needs it (masked for MaskablePPO)."""
    import study.env  # noqa: F401 (registers the environments)

    env = gym.make(env_id, **env_kwargs)
    if algo == "maskable-ppo":
        from sb3_contrib.common.wrappers import ActionMasker

        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise ValueError(f"maskable-ppo needs a discrete action space; {env_id} is "
                             "continuous (use --algo ppo or sac)")
        env = ActionMasker(env, lambda e: e.unwrapped.action_masks())  # type: ignore[attr-defined]
    return env


#: Policy networks: stable-baselines3's MLP over the whole observation, or the per-candidate
#: scorer of :mod:`study.env.agents` (PoseSelection-v1 with maskable-ppo).
NETWORKS: tuple[str, ...] = ("mlp", "candidate")


def train(env_id: str, algo: str, steps: int, seed: int, out: str | Path,
          progress: bool = False, network: str = "mlp", **env_kwargs: Any) -> Path:
    """Train ``algo`` for ``steps`` environment steps; save the model to ``out`` (.zip).

    Parameters
    ----------
    env_id : str
        A registered posecal environment.
    algo : {"maskable-ppo", "ppo", "sac"}
        The algorithm, default hyper-parameters of stable-baselines3.
    steps : int
        Environment steps.
    seed : int
        Seeds the algorithm and the first reset (the envs draw later episodes from it).
    out : path
        The model file.
    progress : bool
        A progress bar over the steps.
    network : {"mlp", "candidate"}
        The policy network (see :data:`NETWORKS`).
    **env_kwargs
        Passed to ``gym.make``.

    Returns
    -------
    Path
        The saved model.
    """
    require_rl("training")
    if Path(out).suffix != ".zip":
        raise ValueError(f"the model file {str(out)!r} must end in .zip")
    if algo not in ALGORITHMS or algo == "cem":
        raise ValueError(f"unknown algorithm {algo!r} for stable-baselines3; choose one of "
                         f"{[a for a in ALGORITHMS if a != 'cem']} (cem: train_cem)")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if network not in NETWORKS:
        raise ValueError(f"unknown network {network!r}; choose one of {list(NETWORKS)}")
    if network == "candidate" and (algo != "maskable-ppo" or not env_id.endswith(
            "PoseSelection-v1")):
        raise ValueError("the candidate network is for maskable-ppo on PoseSelection-v1")
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    env = make_training_env(env_id, algo, **env_kwargs)
    cls: Any = {"maskable-ppo": MaskablePPO, "ppo": PPO, "sac": SAC}[algo]
    policy: Any = "MultiInputPolicy"
    if network == "candidate":
        from study.env.agents import CandidatePolicy

        policy = CandidatePolicy
    model = cls(policy, env, seed=seed, verbose=0, device="cpu")

    class Bar(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=steps, desc=f"{algo} on {env_id}", unit="step",
                            disable=not progress)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    model.learn(total_timesteps=steps, callback=Bar())
    out = Path(out)
    if out.suffix != ".zip":
        raise ValueError(f"the model file {str(out)!r} must end in .zip")
    model.save(str(out))
    env.close()
    return out
