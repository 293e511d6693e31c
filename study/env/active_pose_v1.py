"""``posecal/ActivePose-v1``: command joint angles, guided by what probe poses would add."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from study.env.base import (
    LOG_SV_RANGE,
    CalibrationEnv,
    CompiledInformationState,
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


class ActivePoseV1Env(CalibrationEnv):
    """Active calibration with a continuous pose choice that an agent can learn.

    ## Description
    As ``ActivePose-v0``: each episode draws a true robot (``self.np_random``); the agent
    commands joint angles; the mechanism is placed in MuJoCo (exactly, or servo-held, wired
    and settled in compliant scenarios such as ``paper``), checked (loop closure, wire
    tensions, visibility, fit error) and measured by the tracker and encoders, until ``k``
    poses are measured. What v1 adds is an observation that says where information is: a
    fixed set of probe poses (``probes`` of them, Latin-hypercube over the joint ranges,
    seeded by ``probe_seed``, or given as ``candidates=``), each with what it would add if
    measured next under the current information matrix (:mod:`study.env.features`), and
    the probe a greedy design would pick.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``: J1, J2, J4, J5 normalised to the joint ranges (as v0).

    ## Observation Space
    ``Dict`` of float32 boxes, all bounded:

    - ``measured`` ``(k, 4)`` in [-1, 1]: normalised angles of the poses measured so far
      (zero rows for the rest);
    - ``probe_logdet_gain`` ``(probes,)`` in [0, 1]: ``tanh(gain / p)`` of each probe's
      log-det gain;
    - ``probe_criterion_gain`` ``(probes,)`` in [-1, 1]: ``tanh`` of the log-ratio of the
      criterion if the probe were measured next (the index-mode reward it would earn);
    - ``probe_leverage`` ``(probes,)`` in [0, 1];
    - ``best_probe`` ``(4,)`` in [-1, 1]: the probe with the largest criterion gain, as an
      action (the greedy choice among the probes);
    - ``log_singular_values`` ``(p,)`` in [-12, 12]: of the measured poses' Jacobian,
      ascending; those below the rank tolerance read -12;
    - ``steps_left`` ``(1,)`` in [0, 1]: measurements left / k;
    - ``attempts_left`` ``(1,)`` in [0, 1]: steps left / max_steps;
    - ``last_rejected`` ``(1,)`` in {0, 1}: whether the last commanded pose was rejected.

    ## Rewards
    ``reward_mode="index"``: per measured pose ``log c(M_t + R) - log c(M_{t-1} + R)`` as in
    ``PoseSelection-v1`` (``R`` a thousandth of the probes' mean information, so the return
    is a log-ratio of criteria, a few units per episode for any criterion, spectrum or
    unit), plus ``full_rank_bonus`` once at full rank; a rejected pose gives
    ``invalid_action_penalty``; every step costs ``measurement_cost``.
    ``reward_mode="accuracy"``: 0 until the end (terminated or truncated), then minus the
    true translation accuracy (mm) of the calibrated model, ``-failure_penalty`` if the
    measured poses cannot be calibrated.

    ## Episode End
    Terminated after ``k`` measured poses; truncated after ``max_steps`` steps (default
    ``3 k``). At the end (either) ``info`` has ``is_success`` (full rank reached, and the
    calibration succeeded when scored) and, when ``score_episode`` (default: in accuracy
    mode), ``verification_translation_mm`` (``verification`` fresh poses measured through
    the same path), ``true_translation_mm`` and ``true_rotation_deg``.

    ## Arguments
    ``k`` (15), ``scenario`` ("clean"), ``criterion`` ("O1"), ``conventions`` ("paper"),
    ``spectrum`` (None), ``reward_mode`` ("index"), ``invalid_action_penalty`` (-0.1),
    ``full_rank_bonus`` (1), ``measurement_cost`` (0), ``failure_penalty`` (100),
    ``max_steps`` (None: 3 k), ``verification`` (30), ``probes`` (64), ``probe_seed`` (0),
    ``candidates`` (None: probe joint angles, rad, ``(n, 4)``), ``score_episode`` (None),
    ``render_mode`` (None, "ansi", "rgb_array"), ``robot``, ``base``, ``tool`` (None: the
    platform; a URDF or MJCF serial robot: actions and probes are its ``J`` joints over
    their limits, poses are measured by :meth:`sim.serial.measure.TrackedArm.measure`, rejected
    when they self-collide or the tracker does not see them), ``measure``, ``tool_offset``.

    ## Version History
    - v1: probe features, log-scale rewards, end-of-episode facts also on truncation.
    - v0: ``posecal/ActivePose-v0`` (unchanged).
    """

    state_class = CompiledInformationState

    def __init__(self, k: int = 15, scenario: str = "clean", criterion: str = "O1",
                 spectrum: str | None = None, reward_mode: str = "index",
                 invalid_action_penalty: float = -0.1, full_rank_bonus: float = 1.0,
                 measurement_cost: float = 0.0, failure_penalty: float = 100.0,
                 max_steps: int | None = None, verification: int = 30, probes: int = 64,
                 probe_seed: int = 0, candidates: np.ndarray | None = None,
                 score_episode: bool | None = None, render_mode: str | None = None,
                 conventions: str | Conventions = DEFAULT_PRESET, robot: str | None = None,
                 base: str | None = None, tool: str | None = None, measure: str = "pose",
                 tool_offset: Any = None) -> None:
        from study.env.robots import resolve_env_robot

        self.task = is_task(criterion)
        if self.task:
            criterion, spectrum, conventions = accuracy_settings(conventions, spectrum)
        self.robot = resolve_env_robot(robot, base, tool, measure, tool_offset, mechanism=True)
        rows, n_params = self.robot.rows, self.robot.n_params
        self._configure(k, scenario, criterion, spectrum, reward_mode, invalid_action_penalty,
                        failure_penalty, max_steps, render_mode, conventions, n_params, rows)
        self.n_params = n_params
        if candidates is not None:
            self.probe_theta = self.robot.check_joints(candidates)
        else:
            if probes < 1:
                raise ValueError(f"probes={probes} must be at least 1")
            self.probe_theta = self.robot.spread(int(probes), probe_seed, self.scenario)
        self.n_probes = self.probe_theta.shape[0]
        self.full_rank_bonus = float(full_rank_bonus)
        self.measurement_cost = float(measurement_cost)
        self.verification = int(verification)
        self.score_episode = (reward_mode == "accuracy" if score_episode is None
                              else bool(score_episode))
        # IA: O5 (gram) of blocks transformed by the region (probes and measurements alike)
        self._region_factor = region_factor(self.robot) if self.task else None
        # probes are read as commanded (no offsets, no noise): what the design can know
        probe_blocks = transform(self.robot.blocks(self.probe_theta, self.conventions),
                                 self._region_factor)
        check_k_reaches_full_rank(self.k, self.robot.blocks(self.robot.spread(
            max(4 * self.k, 24), 0, self.scenario), self.conventions))
        self._features = CandidateFeatures(probe_blocks, self.criterion, self.spectrum)
        self._probe_actions = self.robot.normalise(self.probe_theta)
        self._all_probes = np.ones(self.n_probes, dtype=bool)
        n, p = self.n_probes, n_params
        self.n_joints = self.robot.n_joints
        self._lo, self._hi = self.robot.lower, self.robot.upper
        j = self.n_joints
        self.action_space = spaces.Box(-1.0, 1.0, (j,), np.float32)
        self.observation_space = spaces.Dict({
            "measured": spaces.Box(-1.0, 1.0, (self.k, j), np.float32),
            "probe_logdet_gain": spaces.Box(0.0, 1.0, (n,), np.float32),
            "probe_criterion_gain": spaces.Box(-1.0, 1.0, (n,), np.float32),
            "probe_leverage": spaces.Box(0.0, 1.0, (n,), np.float32),
            "best_probe": spaces.Box(-1.0, 1.0, (j,), np.float32),
            "log_singular_values": spaces.Box(*LOG_SV_RANGE, (p,), np.float32),
            "steps_left": spaces.Box(0.0, 1.0, (1,), np.float32),
            "attempts_left": spaces.Box(0.0, 1.0, (1,), np.float32),
            "last_rejected": spaces.Box(0.0, 1.0, (1,), np.float32),
        })
        self._ready = False                            # reset() has drawn a robot

    # --- episode ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a robot; nothing measured."""
        super().reset(seed=seed)
        self.truth = self.robot.new_robot(self.scenario, self.np_random)
        self.theta: list[np.ndarray] = []
        self.readings: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []
        self.rejected: dict[str, int] = {}
        self._last_rejected = 0.0
        self._ready = True
        self._start_episode(self.n_params)
        self.rank = 0
        self._log_value = self._refresh()
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                                dict[str, Any]]:
        """Command the pose ``action`` and measure it."""
        self._check_can_step(self._ready)
        a = np.clip(np.asarray(action, dtype=float).reshape(self.n_joints), -1.0, 1.0)
        theta = self._lo + (a + 1.0) * 0.5 * (self._hi - self._lo)
        self.steps += 1
        reason, reading, pose, block = self._measure(theta)
        reward = -self.measurement_cost
        if reason:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            self._last_rejected = 1.0
            reward += self.invalid_action_penalty
            terms = reward_info(reward_cost=-self.measurement_cost,
                                reward_invalid=self.invalid_action_penalty)
        else:
            self._last_rejected = 0.0
            self.theta.append(theta)
            self.readings.append(reading)
            self.poses.append(pose)
            gain, bonus = self._add_information(block.T @ block)
            reward += gain
            reward += bonus
            terms = reward_info(reward_gain=gain, reward_cost=-self.measurement_cost,
                                reward_bonus=bonus)
        if self.reward_mode != "index":
            reward = 0.0
            terms = reward_info()
        info = self._info()
        info["rejected_reason"] = reason
        terminated = len(self.theta) >= self.k
        truncated = not terminated and self.steps >= self.max_steps
        self._done = terminated or truncated
        if self._done:
            self._finish_info(info)
            if self.reward_mode == "accuracy":
                reward = -float(info["true_translation_mm"])
        info.update(final_terms(terms, float(reward), self._done and
                                self.reward_mode == "accuracy"))
        return self._observation(), float(reward), terminated, truncated, info

    def _measure(self, theta: np.ndarray) -> tuple[str, Any, Any, Any]:
        """``(rejection reason or "", reading, tracker pose, block)`` of one commanded pose."""
        reason, reading, pose, block = self.robot.measure_one(
            self.truth, theta, self.scenario, self.conventions, self.np_random)
        if block is not None and self._region_factor is not None:
            block = transform(block[None], self._region_factor)[0]
        return reason, reading, pose, block

    def greedy_action(self) -> np.ndarray:
        """The best probe as an action (float32, shape ``(4,)``): the greedy baseline."""
        return self._best.copy()

    # --- helpers ------------------------------------------------------------------------
    def _refresh(self) -> float:
        """The probes' features; returns ``log c(M + R)``."""
        rows, crit, log_value = self._features.observe(self.state.matrix, self._all_probes)
        self._logdet, self._leverage, self._crit = rows[0], rows[1], rows[2]
        self._best = self._probe_actions[int(np.argmax(crit))].copy()
        return log_value

    def _finish_info(self, info: dict[str, Any]) -> None:
        """End-of-episode facts, on termination and on truncation alike."""
        success = self.rank >= self.n_params
        if self.score_episode:
            if success:
                info.update(self._calibrate())
                success = bool(info["calibrated"])
            else:
                info.update(failed_outcome(self.failure_penalty))
        info["is_success"] = bool(success)

    def _calibrate(self) -> dict[str, Any]:
        """Calibrate on the measured poses; true accuracy and verification RMS."""
        return self.robot.score(self.truth, np.array(self.readings), np.array(self.poses),
                                self.verification, self.failure_penalty, self.scenario,
                                self.np_random)

    def _observation(self) -> dict[str, np.ndarray]:
        measured = np.zeros((self.k, self.n_joints), dtype=np.float32)
        if self.theta:
            measured[: len(self.theta)] = self.robot.normalise(np.array(self.theta))
        return {"measured": measured, "probe_logdet_gain": self._logdet.copy(),
                "probe_criterion_gain": self._crit.copy(),
                "probe_leverage": self._leverage.copy(), "best_probe": self._best.copy(),
                "log_singular_values": self.state.log_sv.copy(),
                "steps_left": np.array([1.0 - len(self.theta) / self.k], dtype=np.float32),
                "attempts_left": np.array([1.0 - self.steps / self.max_steps],
                                          dtype=np.float32),
                "last_rejected": np.array([self._last_rejected], dtype=np.float32)}

    def _info(self) -> dict[str, Any]:
        info = {"index": float(self.state.value), "rank": int(self.rank),
                "measured": len(self.theta), "steps": int(self.steps)}
        if self.task:
            info.update(predicted_rms(self.state.value))
        return info

    def _status(self) -> str:
        name = TASK_NAME if self.task else self.criterion
        return (f"ActivePose-v1 | measured {len(self.theta)}/{self.k} | {name} "
                f"{self.state.value:.5g} | rank {self.rank} | rejected {self.rejected}\n")
