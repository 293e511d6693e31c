"""``posecal/PoseSelection-v1``: pose selection an agent can learn across pools."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sim.simulate import spread_joint_angles
from study.env.base import (
    LOG_SV_RANGE,
    CompiledInformationState,
    PoolEnv,
    check_k_reaches_full_rank,
)
from study.env.features import CandidateFeatures
from study.env.rewards import final_terms, reward_info
from study.env.robots import failed_outcome
from study.env.task_accuracy import (
    TASK_NAME,
    accuracy_settings,
    is_task,
    predicted_rms,
    region_factor,
    transform,
)
from study.identification.conventions import DEFAULT_PRESET, Conventions


class PoseSelectionV1Env(PoolEnv):
    """Choose, one at a time, which of a pool of candidate poses to measure (learnable).

    ## Description
    As ``PoseSelection-v0`` (a true robot and a pool of candidates per episode, ``k``
    measurements), with an observation that carries what each candidate would add if
    measured next (:mod:`study.env.features`), rewards on a log scale comparable across
    criteria, spectra and robots, and pools that can be seeded apart from the robot, fixed,
    or brought by the user (joint angles or Jacobian blocks).

    ## Action Space
    ``Discrete(pool_size)``. A masked candidate (measured, or not visible) is a no-op with
    ``invalid_action_penalty``; the mask is ``observation["action_mask"]``,
    ``info["action_mask"]`` (int8) and :meth:`action_masks`.

    ## Observation Space
    ``Dict`` of float32 boxes, all bounded:

    - ``candidates`` ``(pool_size, 4)`` in [-1, 1]: joint angles J1 J2 J4 J5 over the joint
      ranges (zeros with ``blocks=``);
    - ``logdet_gain`` ``(pool_size,)`` in [0, 1]: ``tanh(gain / p)`` of the log-det gain;
    - ``criterion_gain`` ``(pool_size,)`` in [-1, 1]: ``tanh`` of the log-ratio of the
      criterion if the candidate is measured next (the reward it would earn);
    - ``leverage`` ``(pool_size,)`` in [0, 1];
    - ``relative_gain`` ``(pool_size,)`` in [0, 1]: criterion gain over the best available
      one's (1 marks the greedy choice);
    - ``action_mask`` ``(pool_size,)`` in {0, 1}: candidates that may be chosen;
    - ``log_singular_values`` ``(p,)`` in [-12, 12]: log10 singular values of the measured
      poses' Jacobian, ascending; those below the rank tolerance read -12;
    - ``steps_left`` ``(1,)`` in [0, 1]: measurements left / k.

    Gains are of the unmasked candidates; masked ones read 0.

    ## Rewards
    ``reward_mode="index"``: per measurement, ``log c(M_t + R) - log c(M_{t-1} + R)``
    (``c`` the criterion, ``R`` a prior of 1e-3 of the pool's mean information matrix), so
    the return is the log of the final criterion over the prior's, the same scale for
    O1..O5, either spectrum and any units (a few units per episode); plus ``full_rank_bonus``
    once when the measured set first identifies every parameter, minus ``measurement_cost``
    per measurement. ``reward_baseline="mean"`` subtracts the mean gain of the available
    candidates from each step's reward (credit for choosing well, not for the state; the
    return then no longer telescopes). ``reward_mode="accuracy"``: 0 until the end, then
    minus the true accuracy (mm) of the calibrated model (``-failure_penalty`` if it cannot
    be calibrated).

    ## Episode End
    Terminated after ``k`` measurements; truncated after ``max_steps`` steps (default
    ``3 k``). At the end (either), ``info`` has ``is_success`` (full rank reached, and the
    calibration succeeded when scored) and, when ``score_episode`` (default: in accuracy
    mode; pass True in index mode to evaluate, at about 10 ms an episode),
    ``verification_translation_mm``, ``true_translation_mm`` and ``true_rotation_deg``.

    ## Arguments
    See the README's table: ``pool_size`` (20), ``k`` (6), ``scenario`` ("clean"),
    ``criterion`` ("O1"), ``conventions`` ("paper"), ``spectrum`` (None), ``reward_mode``
    ("index"), ``invalid_action_penalty`` (-1), ``full_rank_bonus`` (1), ``measurement_cost``
    (0), ``failure_penalty`` (100), ``max_steps`` (None: 3 k), ``verification`` (30),
    ``pool_seed`` (None: the pool comes from the reset seed; an int: pools from their own
    generator, seeded by ``(pool_seed, seed)`` at ``reset(seed=seed)`` and continued by
    unseeded resets, so robots and pools vary separately), ``fixed_pool`` (False),
    ``candidates`` (None), ``blocks`` (None), ``render_mode`` (None, "ansi", "rgb_array"),
    ``score_episode`` (None: in accuracy mode), ``reward_baseline`` ("none" or "mean"),
    ``robot``, ``base``, ``tool`` (None: the platform; a URDF or MJCF serial robot and its
    frames, :mod:`study.env.robots`), ``measure`` ("pose" or "position"),
    ``tool_offset`` (None).

    ## Version History
    - v1: candidate features, log-scale rewards, pool seeding and bring-your-own pools.
    - v0: ``posecal/PoseSelection-v0`` (unchanged).
    """

    state_class = CompiledInformationState

    def __init__(self, pool_size: int = 20, k: int = 6, scenario: str = "clean",
                 criterion: str = "O1", spectrum: str | None = None,
                 reward_mode: str = "index", invalid_action_penalty: float = -1.0,
                 full_rank_bonus: float = 1.0, measurement_cost: float = 0.0,
                 failure_penalty: float = 100.0, max_steps: int | None = None,
                 verification: int = 30, pool_seed: int | None = None,
                 fixed_pool: bool = False, candidates: np.ndarray | None = None,
                 blocks: np.ndarray | None = None, render_mode: str | None = None,
                 conventions: str | Conventions = DEFAULT_PRESET,
                 score_episode: bool | None = None, reward_baseline: str = "none",
                 robot: str | None = None, base: str | None = None, tool: str | None = None,
                 measure: str = "pose", tool_offset: Any = None) -> None:
        if candidates is not None and blocks is not None:
            raise ValueError("give candidates= (joint angles) or blocks=, not both")
        from study.env.robots import resolve_env_robot

        self.task = is_task(criterion)
        if self.task:
            criterion, spectrum, conventions = accuracy_settings(conventions, spectrum,
                                                                 blocks)
        self.robot = resolve_env_robot(robot, base, tool, measure, tool_offset)
        if not self.robot.given_pools and (candidates is not None or blocks is not None or
                                           pool_seed is not None or fixed_pool):
            raise ValueError("robot= draws its own pools: drop candidates=, blocks=, "
                             "pool_seed= and fixed_pool=")
        self._given_blocks = None if blocks is None else self._check_blocks(blocks)
        self._given_theta = (None if candidates is None
                             else self.robot.check_joints(candidates))
        rows, n_params = (self._given_blocks.shape[1:] if self._given_blocks is not None
                          else (self.robot.rows, self.robot.n_params))
        self._configure(k, scenario, criterion, spectrum, reward_mode, invalid_action_penalty,
                        failure_penalty, max_steps, render_mode, conventions, n_params, rows)
        # IA: O5 (gram) of blocks transformed by the region
        self._region_factor = region_factor(self.robot) if self.task else None
        given = self._given_blocks if self._given_blocks is not None else self._given_theta
        if given is not None:
            pool_size = given.shape[0]
        if self._given_blocks is not None and reward_mode == "accuracy":
            raise ValueError("reward_mode='accuracy' needs a simulated robot; blocks= has "
                             "none (give candidates= joint angles instead)")
        if k > pool_size:
            raise ValueError(f"k={k} is larger than pool_size={pool_size}")
        check_k_reaches_full_rank(self.k, self._given_blocks if self._given_blocks is not None
                                  else self.robot.blocks(self.robot.spread(
                                      max(4 * self.k, 24), 0, self.scenario), self.conventions))
        self.pool_size = int(pool_size)
        self.n_params = int(n_params)
        self.score_episode = (reward_mode == "accuracy" if score_episode is None
                              else bool(score_episode)) and self._given_blocks is None
        if reward_baseline not in ("none", "mean"):
            raise ValueError(f"unknown reward_baseline {reward_baseline!r}; use 'none' or "
                             "'mean'")
        self.reward_baseline = reward_baseline
        self.full_rank_bonus = float(full_rank_bonus)
        self.measurement_cost = float(measurement_cost)
        self.verification = int(verification)
        self.fixed_pool = bool(fixed_pool)
        self.pool_seed = pool_seed
        self._pool_rng = np.random.default_rng(pool_seed) if pool_seed is not None else None
        self._fixed_theta: np.ndarray | None = None
        if self.fixed_pool and self._given_theta is None and self._given_blocks is None:
            self._fixed_theta = spread_joint_angles(self.pool_size,
                                                    np.random.default_rng(pool_seed or 0))
        n = self.pool_size
        self.n_joints = self.robot.n_joints
        self.action_space = spaces.Discrete(n)
        self.observation_space = spaces.Dict({
            "candidates": spaces.Box(-1.0, 1.0, (n, self.n_joints), np.float32),
            "logdet_gain": spaces.Box(0.0, 1.0, (n,), np.float32),
            "criterion_gain": spaces.Box(-1.0, 1.0, (n,), np.float32),
            "leverage": spaces.Box(0.0, 1.0, (n,), np.float32),
            "relative_gain": spaces.Box(0.0, 1.0, (n,), np.float32),
            "action_mask": spaces.Box(0.0, 1.0, (n,), np.float32),
            "log_singular_values": spaces.Box(*LOG_SV_RANGE, (self.n_params,), np.float32),
            "steps_left": spaces.Box(0.0, 1.0, (1,), np.float32),
        })
        self._features: CandidateFeatures | None = None
        self._problem = None
        self._pool_blocks = None
        self._open = np.zeros(n, dtype=bool)
        self._stream = (self.robot.pool_source(self.pool_size, self.k, self.scenario,
                                               self.conventions, self._pool_theta)
                        if self._given_blocks is None else None)

    # --- settings -----------------------------------------------------------------------
    @staticmethod
    def _check_blocks(blocks: Any) -> np.ndarray:
        from study.selection.core import check_blocks

        return check_blocks(blocks)

    def _pool_theta(self) -> np.ndarray:
        if self._given_theta is not None:
            return self._given_theta
        if self._fixed_theta is not None:
            return self._fixed_theta
        rng = self._pool_rng if self._pool_rng is not None else self.np_random
        return spread_joint_angles(self.pool_size, rng)

    # --- episode ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a robot (and a pool, unless fixed or given); nothing measured.

        The platform's pools come in blocks (:class:`~study.env.platform_pools.PoolStream`):
        a seeded reset draws exactly one, as an unbatched reset would.
        """
        super().reset(seed=seed)
        if seed is not None and self.pool_seed is not None:
            # a seeded episode is a function of (pool_seed, seed): reset(seed=s) repeats it
            self._pool_rng = np.random.default_rng([self.pool_seed, seed])
        rng = self.np_random
        ridge = None
        if self._given_blocks is not None:
            self.visible = np.ones(self.pool_size, dtype=bool)
            blocks = self._given_blocks
            self.theta = np.zeros((self.pool_size, self.n_joints))
            self._candidates = np.zeros((self.pool_size, self.n_joints), dtype=np.float32)
        else:
            assert self._stream is not None
            if seed is not None:
                self._stream.restart()
            pool = self._stream.next(rng)
            self.truth, self.theta, self.readings = pool.truth, pool.theta, pool.readings
            self.tracked_poses, self.visible = pool.tracked_poses, pool.visible
            self._candidates = pool.candidates
            blocks, ridge = pool.blocks, pool.ridge
        if self._region_factor is not None:
            # the prior follows from the transformed blocks (it is linear in them)
            blocks, ridge = transform(blocks, self._region_factor), None
        self._features = CandidateFeatures(blocks, self.criterion, self.spectrum, ridge)
        self._pool_blocks = self._features.blocks
        self._problem = None
        self._start_episode(self.n_params)
        self.chosen_mask = np.zeros(self.pool_size, dtype=bool)
        self._open = self.visible.copy()
        self.order: list[int] = []
        self.rank = 0
        self._log_value = self._refresh()
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        """Measure candidate ``action`` (a masked one is a penalised no-op)."""
        features = self._features
        self._check_can_step(features is not None)
        assert features is not None
        action = int(action)
        reward = 0.0
        terms = reward_info()
        if not self._count_step(action):
            reward = self.invalid_action_penalty
            terms = reward_info(reward_invalid=reward)
        else:
            baseline = (float(self._gains[self._open].mean())
                        if self.reward_baseline == "mean" else 0.0)
            self.chosen_mask[action] = True
            self._open[action] = False
            self.order.append(action)
            gain, bonus = self._add_information(features.info_of(action))
            reward = gain - baseline - self.measurement_cost + bonus
            terms = reward_info(reward_gain=gain, reward_baseline=-baseline,
                                reward_cost=-self.measurement_cost, reward_bonus=bonus)
            if self.reward_mode != "index":
                reward = 0.0
                terms = reward_info()
        info = self._info()
        reward, terminated, truncated = self._end_of_step(len(self.order), reward, info)
        info.update(final_terms(terms, reward, terminated and self.reward_mode == "accuracy"))
        if terminated or truncated:
            self._finish_info(info, terminated)
        return self._observation(), reward, terminated, truncated, info

    # --- helpers ------------------------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        """Candidates that may be chosen (bool, shape ``(pool_size,)``)."""
        return self._open.copy()

    def _refresh(self) -> float:
        """The open candidates' features; returns ``log c(M + R)``."""
        assert self._features is not None
        rows, self._gains, log_value = self._features.observe(self.state.matrix, self._open)
        self._logdet, self._leverage, self._crit, self._relative = rows
        return log_value

    def _observation(self) -> dict[str, np.ndarray]:
        return {"candidates": self._candidates.copy(), "logdet_gain": self._logdet.copy(),
                "criterion_gain": self._crit.copy(), "leverage": self._leverage.copy(),
                "relative_gain": self._relative.copy(),
                "action_mask": self._open.astype(np.float32),
                "log_singular_values": self.state.log_sv.copy(),
                "steps_left": np.array([1.0 - len(self.order) / self.k], dtype=np.float32)}

    def _info(self) -> dict[str, Any]:
        info = {"action_mask": self._open.astype(np.int8),
                "index": float(self.state.value), "rank": int(self.rank),
                "measured": len(self.order), "steps": int(self.steps)}
        if self.task:
            info.update(predicted_rms(self.state.value))
        return info

    def _calibrate(self) -> dict[str, Any]:
        """Calibrate on the measured poses and score them against the episode's robot."""
        ids = np.array(sorted(self.order))
        return self.robot.score(self.truth, self.readings[ids], self.tracked_poses[ids],
                                self.verification, self.failure_penalty, self.scenario,
                                self.np_random)

    def _finish_info(self, info: dict[str, Any], terminated: bool) -> None:
        """End-of-episode facts, on termination and on truncation alike."""
        success = self.rank >= self.n_params
        if self.score_episode and "true_translation_mm" not in info:
            info.update(self._calibrate() if success else failed_outcome(self.failure_penalty))
        if "calibrated" in info:
            success = success and bool(info["calibrated"])
        info["is_success"] = bool(success)

    def _status(self) -> str:
        chosen = " ".join(f"{i + 1}" for i in self.order)
        name = TASK_NAME if self.task else self.criterion
        return (f"PoseSelection-v1 | measured {len(self.order)}/{self.k} | {name} "
                f"{self.state.value:.5g} | rank {self.rank} | poses (1-based): {chosen}\n")
