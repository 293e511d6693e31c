"""``posecal/ActivePose-v0``: choose joint angles to measure; MuJoCo places and measures."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sim.kinematics import JOINT_RANGES
from sim.placement import Mechanism
from sim.simulate import measure_poses
from study.env.base import (
    LOG_SV_RANGE,
    N_PARAMETERS,
    CalibrationEnv,
    episode_scores,
    normalise_angles,
)
from study.env.rewards import final_terms, reward_info
from study.identification.conventions import DEFAULT_PRESET, Conventions


class ActivePoseEnv(CalibrationEnv):
    """Active calibration with a continuous pose choice.

    ## Description
    Each episode draws a true robot (``self.np_random``). The agent commands joint angles;
    the mechanism is placed in MuJoCo (exactly, or servo-held and settled for compliant
    scenarios), its wires are checked and the tracker measures it with noise, ``k`` times.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``: J1, J2, J4, J5 normalised to the joint ranges.

    ## Observation Space
    ``Dict`` of float32 boxes: ``measured`` ``(k, 4)`` in [-1, 1] (normalised angles of the
    poses measured so far, zero rows for the rest), ``log_singular_values`` ``(18,)`` in
    [-12, 12] (as in ``PoseSelection-v0``), ``progress`` ``(1,)`` in [0, 1].

    ## Rewards
    As ``PoseSelection-v0`` (``reward_mode`` "index" or "accuracy"). A pose that cannot be
    measured (the loop does not close, no feasible wire tension, not visible, or fit error
    above the cut-off) gives ``invalid_action_penalty`` and is not counted.

    ## Starting State
    Nothing measured.

    ## Episode End
    Terminated after ``k`` measured poses; truncated after ``max_steps`` attempts (default
    ``3 k``).

    ## Arguments
    ``k`` (15), ``scenario`` ("clean"), ``criterion`` ("O1"), ``conventions`` ("paper", or a
    :class:`~study.identification.conventions.Conventions`), ``spectrum`` (None: the conventions'),
    ``reward_mode`` ("index"), ``invalid_action_penalty`` (-1.0), ``failure_penalty``
    (100.0), ``max_steps`` (None), ``render_mode`` (None, "ansi" or "rgb_array").

    ## Version History
    - v0: initial version.
    """

    def __init__(self, k: int = 15, scenario: str = "clean", criterion: str = "O1",
                 spectrum: str | None = None, reward_mode: str = "index",
                 invalid_action_penalty: float = -1.0, failure_penalty: float = 100.0,
                 max_steps: int | None = None, render_mode: str | None = None,
                 conventions: str | Conventions = DEFAULT_PRESET) -> None:
        self._configure(k, scenario, criterion, spectrum, reward_mode, invalid_action_penalty,
                        failure_penalty, max_steps, render_mode, conventions)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Dict({
            "measured": spaces.Box(-1.0, 1.0, (self.k, 4), np.float32),
            "log_singular_values": spaces.Box(*LOG_SV_RANGE, (N_PARAMETERS,), np.float32),
            "progress": spaces.Box(0.0, 1.0, (1,), np.float32),
        })
        self._mechanism: Mechanism | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a robot; nothing measured."""
        super().reset(seed=seed)
        self.truth = self.scenario.sample_truth(self.np_random)
        self._mechanism = Mechanism(self.truth, self.scenario.model_options)
        self.theta: list[np.ndarray] = []
        self.readings: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []
        self._start_episode()
        self.rejected: dict[str, int] = {}
        return self._observation(), self._info()

    def _measure(self, theta: np.ndarray) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """Measure one commanded pose: ``(rejection reason or "", reading, tracker pose)``."""
        assert self._mechanism is not None
        got = measure_poses(self._mechanism, self.scenario, theta[None], self.np_random)
        if got.rejected:
            return next(iter(got.rejected)), None, None
        return "", got.readings[0], got.poses[0]

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                                dict[str, Any]]:
        """Command the pose ``action`` and measure it."""
        self._check_can_step(self._mechanism is not None)
        a = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
        theta = lo + (a + 1.0) * 0.5 * (hi - lo)
        self.steps += 1
        reason, reading, pose = self._measure(theta)
        reward = 0.0
        terms = reward_info()
        if reading is None or pose is None:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            reward = self.invalid_action_penalty
            terms = reward_info(reward_invalid=reward)
        else:
            self.theta.append(theta)
            self.readings.append(reading)
            self.poses.append(pose)
            block = self.conventions.blocks(reading[None]).blocks[0]
            gain = self.state.add(block.T @ block)
            if self.reward_mode == "index":
                reward = gain
                terms = reward_info(reward_gain=gain)
        info = self._info()
        info["rejected_reason"] = reason
        reward, terminated, truncated = self._end_of_step(len(self.theta), reward, info)
        info.update(final_terms(terms, reward, terminated and self.reward_mode == "accuracy"))
        return self._observation(), reward, terminated, truncated, info

    def _calibrate(self) -> dict[str, Any]:
        from sim.parameters import DEFAULT_MODEL
        from study.calibration import AccuracyGrid

        return episode_scores(np.array(self.readings), np.array(self.poses), DEFAULT_MODEL,
                              lambda: AccuracyGrid(self.truth, 4, mechanism=self._mechanism),
                              self.failure_penalty)

    def _observation(self) -> dict[str, np.ndarray]:
        measured = np.zeros((self.k, 4), dtype=np.float32)
        if self.theta:
            measured[: len(self.theta)] = np.clip(normalise_angles(np.array(self.theta)), -1, 1)
        return {"measured": measured, "log_singular_values": self.state.log_sv.copy(),
                "progress": np.array([len(self.theta) / self.k], dtype=np.float32)}

    def _info(self) -> dict[str, Any]:
        return {"index": float(self.state.value), "measured": len(self.theta),
                "attempts": self.steps}

    def _status(self) -> str:
        return (f"ActivePose-v0 | measured {len(self.theta)}/{self.k} | {self.criterion} "
                f"{self.state.value:.5g} | rejected {self.rejected}\n")
