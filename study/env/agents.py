"""A per-candidate policy network for ``PoseSelection-v1`` (``rl`` extra: torch, sb3-contrib).

A flat MLP over the whole observation has to learn the same rule once per pool position.
Here one small network scores every candidate from its own features (joint angles, gains,
leverage, mask) and the pool-wide ones (spectrum, steps left); the scores are the action
logits, so the policy is the same for every position (permutation-equivariant). The value
function is an MLP over everything.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym

from study.env.torch_guard import keep_triton_out

keep_triton_out()                       # before torch: see study.env.torch_guard

import torch  # noqa: E402
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy  # noqa: E402
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor  # noqa: E402
from torch import nn  # noqa: E402

#: Observation keys with one row per candidate, and the pool-wide ones, in this order.
PER_CANDIDATE = ("candidates", "logdet_gain", "criterion_gain", "relative_gain", "leverage",
                 "action_mask")
POOL_WIDE = ("log_singular_values", "steps_left")


def _shape(space: gym.spaces.Space) -> tuple[int, ...]:
    if space.shape is None:
        raise TypeError(f"{type(space).__name__} has no shape")
    return tuple(int(s) for s in space.shape)


def _width(space: gym.spaces.Space) -> int:
    shape = _shape(space)
    return shape[1] if len(shape) == 2 else 1


class CandidateExtractor(BaseFeaturesExtractor):
    """Flattens the observation: per-candidate features first, then the pool-wide ones."""

    def __init__(self, observation_space: gym.spaces.Dict) -> None:
        spaces = observation_space.spaces
        self.n = _shape(spaces["action_mask"])[0]
        self.f = int(sum(_width(spaces[k]) for k in PER_CANDIDATE))
        self.g = int(sum(_shape(spaces[k])[0] for k in POOL_WIDE))
        super().__init__(observation_space, features_dim=self.n * self.f + self.g)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """``(batch, n * f + g)``."""
        per = torch.cat([obs[k].reshape(obs[k].shape[0], self.n, -1) for k in PER_CANDIDATE],
                        dim=-1)
        pool = torch.cat([obs[k] for k in POOL_WIDE], dim=-1)
        return torch.cat([per.flatten(1), pool], dim=-1)


class CandidateScorer(nn.Module):
    """Actor: one shared scorer per candidate; critic: an MLP over everything."""

    def __init__(self, n: int, f: int, g: int, hidden: int = 64) -> None:
        super().__init__()
        self.n, self.f, self.g = n, f, g
        self.score = nn.Sequential(nn.Linear(f + g, hidden), nn.Tanh(),
                                   nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1))
        self.value = nn.Sequential(nn.Linear(n * f + g, hidden), nn.Tanh(),
                                   nn.Linear(hidden, hidden), nn.Tanh())
        self.latent_dim_pi = n
        self.latent_dim_vf = hidden

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Actor latent (the candidates' scores) and critic latent."""
        return self.forward_actor(x), self.forward_critic(x)

    def forward_actor(self, x: torch.Tensor) -> torch.Tensor:
        """One score per candidate, ``(batch, n)``."""
        per = x[:, :self.n * self.f].reshape(-1, self.n, self.f)
        pool = x[:, self.n * self.f:]
        both = torch.cat([per, pool[:, None, :].expand(-1, self.n, -1)], dim=-1)
        return self.score(both).squeeze(-1)

    def forward_critic(self, x: torch.Tensor) -> torch.Tensor:
        """The critic's latent."""
        return self.value(x)


class CandidatePolicy(MaskableActorCriticPolicy):
    """MaskablePPO policy whose logits are the per-candidate scores."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CandidateExtractor)
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        extractor = cast(CandidateExtractor, self.features_extractor)
        # sb3 types the slot as its MlpExtractor; any module with latent_dim_pi/vf serves
        self.mlp_extractor = CandidateScorer(  # type: ignore[assignment]
            extractor.n, extractor.f, extractor.g)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()                  # the scores are the logits
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
