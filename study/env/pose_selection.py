"""``posecal/PoseSelection-v0``: choose, one at a time, which candidate poses to measure."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sim.simulate import spread_joint_angles
from study.env.base import (
    LOG_SV_RANGE,
    N_PARAMETERS,
    CompiledInformationState,
    PoolEnv,
)
from study.env.platform_pools import PoolStream
from study.env.rewards import final_terms, reward_info
from study.identification.conventions import DEFAULT_PRESET, Conventions


class PoseSelectionEnv(PoolEnv):
    """Active pose selection over a discrete candidate pool.

    ## Description
    Each episode draws a true robot (from the chosen scenario's error budget) and a pool of
    ``pool_size`` candidate poses spread over the joint ranges, all from ``self.np_random``.
    The agent picks the next pose to measure, ``k`` times. The tracker measures every
    candidate at reset; candidates it cannot see are masked from the start. For speed the
    pool is placed exactly (rigid mechanism, equal to MuJoCo's exact placement): the wire-held
    settling (which moves the joints, not the error: the encoders sit on the joints) and the
    scenario's bearing clearance are not simulated here (the episode's accuracy is scored
    against the same rigid robot). ``posecal/ActivePose-v0`` places every pose in MuJoCo
    with both.

    ## Action Space
    ``Discrete(pool_size)``: the candidate to measure next. Masked candidates (already
    chosen, or not visible) are a no-op: nothing is measured, the reward is
    ``invalid_action_penalty`` and the step counts only toward truncation. The mask is
    ``info["action_mask"]`` (int8) and :meth:`action_masks` (bool).

    ## Observation Space
    ``Dict`` of float32 boxes:

    - ``candidates`` ``(pool_size, 4)`` in [-1, 1]: joint angles J1, J2, J4, J5 normalised
      to the joint ranges;
    - ``chosen`` ``(pool_size,)`` in {0, 1}: measured so far;
    - ``log_singular_values`` ``(n_params,)`` in [-12, 12]: log10 of the singular values of
      the measured poses' stacked identification Jacobian (nominal parameters), ascending;
      zero singular values (below the rank tolerance, 1e-6 of the largest) are -12;
    - ``progress`` ``(1,)`` in [0, 1]: poses measured / k.

    ## Rewards
    - ``reward_mode="index"``: the gain in the criterion (O1..O5) at each step; while the
      measured set is rank deficient its value counts as 0, so the episode's return is the
      final criterion value.
    - ``reward_mode="accuracy"``: 0 until the end; then the measured poses are calibrated
      and the reward is minus the true accuracy (RMS translation error in mm of the
      identified model against the true robot over a workspace grid), or
      ``-failure_penalty`` if the measured set cannot be calibrated.

    ## Starting State
    Nothing measured; a new robot and pool each reset.

    ## Episode End
    Terminated when ``k`` poses are measured; truncated after ``max_steps`` steps (default
    ``3 k``) counting no-ops.

    ## Arguments
    ``pool_size`` (20), ``k`` (15), ``scenario`` ("clean"), ``criterion`` ("O1"),
    ``conventions`` ("paper"), ``spectrum`` (None: the conventions'), ``reward_mode``
    ("index"), ``invalid_action_penalty`` (-1.0), ``failure_penalty`` (100.0), ``max_steps``
    (None: 3 k), ``verification`` (30,
    poses for the verification RMS reported in ``info`` in accuracy mode),
    ``render_mode`` (None, "ansi" or "rgb_array").

    ## Version History
    - v0: initial version.
    """

    state_class = CompiledInformationState

    def __init__(self, pool_size: int = 20, k: int = 15, scenario: str = "clean",
                 criterion: str = "O1", spectrum: str | None = None,
                 reward_mode: str = "index", invalid_action_penalty: float = -1.0,
                 failure_penalty: float = 100.0, max_steps: int | None = None,
                 verification: int = 30, render_mode: str | None = None,
                 conventions: str | Conventions = DEFAULT_PRESET) -> None:
        self._configure(k, scenario, criterion, spectrum, reward_mode, invalid_action_penalty,
                        failure_penalty, max_steps, render_mode, conventions)
        if k > pool_size:
            raise ValueError(f"k={k} is larger than pool_size={pool_size}")
        self.pool_size = int(pool_size)
        self.verification = int(verification)
        self.n_params = N_PARAMETERS
        self.action_space = spaces.Discrete(self.pool_size)
        self.observation_space = spaces.Dict({
            "candidates": spaces.Box(-1.0, 1.0, (self.pool_size, 4), np.float32),
            "chosen": spaces.Box(0.0, 1.0, (self.pool_size,), np.float32),
            "log_singular_values": spaces.Box(*LOG_SV_RANGE, (self.n_params,), np.float32),
            "progress": spaces.Box(0.0, 1.0, (1,), np.float32),
        })
        self._problem = None
        self._pool_blocks = None
        self._stream = PoolStream(self.scenario, self.conventions, self._pool_theta, self.k)

    def _pool_theta(self) -> np.ndarray:
        """A pool's joint angles ``(pool_size, 4)`` (rad) from the episode's generator.

        A method, not a lambda: the env pickles (for vectorised envs and checkpoints).
        """
        return spread_joint_angles(self.pool_size, self.np_random)

    # --- episode --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a robot and a pool; nothing measured.

        Pools come in blocks (:class:`~study.env.platform_pools.PoolStream`): a seeded reset
        draws exactly one, as an unbatched reset would.
        """
        super().reset(seed=seed)
        if seed is not None:
            self._stream.restart()
        pool = self._stream.next(self.np_random)
        self.truth, self.theta, self.readings = pool.truth, pool.theta, pool.readings
        self.tracked_poses, self.visible = pool.tracked_poses, pool.visible
        self._candidates = pool.candidates
        self._pool_blocks = pool.blocks
        self._problem = None
        self.chosen_mask = np.zeros(self.pool_size, dtype=bool)
        self.order: list[int] = []
        self._start_episode()
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        """Measure candidate ``action`` (a masked one is a penalised no-op)."""
        blocks = self._pool_blocks
        self._check_can_step(blocks is not None)
        assert blocks is not None
        action = int(action)
        reward = 0.0
        terms = reward_info()
        if not self._count_step(action):
            reward = self.invalid_action_penalty
            terms = reward_info(reward_invalid=reward)
        else:
            self.chosen_mask[action] = True
            self.order.append(action)
            gain = self.state.add(blocks[action].T @ blocks[action])
            if self.reward_mode == "index":
                reward = gain
                terms = reward_info(reward_gain=gain)
        info = self._info()
        reward, terminated, truncated = self._end_of_step(len(self.order), reward, info)
        info.update(final_terms(terms, reward, terminated and self.reward_mode == "accuracy"))
        return self._observation(), reward, terminated, truncated, info

    # --- helpers --------------------------------------------------------------------------
    def _observation(self) -> dict[str, np.ndarray]:
        return {"candidates": self._candidates.copy(),
                "chosen": self.chosen_mask.astype(np.float32),
                "log_singular_values": self.state.log_sv.copy(),
                "progress": np.array([len(self.order) / self.k], dtype=np.float32)}

    def _info(self) -> dict[str, Any]:
        return {"action_mask": self.action_masks().astype(np.int8),
                "index": float(self.state.value), "measured": len(self.order)}

    def _status(self) -> str:
        chosen = " ".join(f"{i + 1}" for i in self.order)
        return (f"PoseSelection-v0 | measured {len(self.order)}/{self.k} | {self.criterion} "
                f"{self.state.value:.5g} | poses (1-based): {chosen}\n")
