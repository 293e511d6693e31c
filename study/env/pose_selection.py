"""``posecal/PoseSelection-v0``: choose, one at a time, which candidate poses to measure."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.errors import RankDeficientError
from sim.kinematics import JOINT_RANGES
from sim.scenarios import get_scenario
from sim.simulate import spread_joint_angles
from sim.tracker import measure
from sim.truth import true_marker_positions
from study.identification.conventions import DEFAULT_PRESET, Conventions, get_conventions
from study.identification.indices import (
    CRITERIA,
    check_criterion,
    check_spectrum,
    criterion_of_spectrum,
)
from study.selection.core import Problem

LOG_SV_RANGE = (-12.0, 12.0)
#: Pools drawn at most per reset before giving up (a pool with fewer than k measurable
#: candidates is drawn again).
MAX_POOL_DRAWS = 20


def configure(env: gym.Env, k: int, scenario: str, criterion: str, spectrum: str | None,
              reward_mode: str, invalid_action_penalty: float, failure_penalty: float,
              max_steps: int | None, render_mode: str | None,
              conventions: str | Conventions = DEFAULT_PRESET) -> None:
    """Check and store the settings both environments share (one-line errors)."""
    if reward_mode not in ("index", "accuracy"):
        raise ValueError(f"unknown reward_mode {reward_mode!r}; use 'index' or 'accuracy'")
    if render_mode is not None and render_mode not in env.metadata["render_modes"]:
        raise ValueError(f"unknown render_mode {render_mode!r}; use "
                         f"{env.metadata['render_modes']} or None")
    if k < 3:
        raise ValueError(f"k={k} must be at least 3 (18 parameters, 6 rows per pose)")
    env.k = int(k)
    env.scenario = get_scenario(scenario)
    env.criterion = check_criterion(criterion)
    if spectrum is not None:
        check_spectrum(spectrum)
    env.conventions = get_conventions(conventions, spectrum=spectrum)
    env.spectrum = env.conventions.spectrum
    env.reward_mode = reward_mode
    env.invalid_action_penalty = float(invalid_action_penalty)
    env.failure_penalty = float(failure_penalty)
    env.max_steps = int(max_steps or 3 * k)
    env.render_mode = render_mode


class InformationState:
    """The measured poses' information matrix, its log singular values and criterion value.

    Parameters
    ----------
    criterion : str
        ``"O1"`` .. ``"O5"``.
    spectrum : str
        ``"singular"`` or ``"gram"``.
    n_params : int
        Columns of the identification Jacobian.
    """

    def __init__(self, criterion: str, spectrum: str, n_params: int = 18) -> None:
        self.column = CRITERIA.index(criterion)
        self.spectrum = spectrum
        self.n_params = n_params
        self.reset()

    def reset(self) -> None:
        """Nothing measured."""
        self.matrix = np.zeros((self.n_params, self.n_params))
        self.value = 0.0
        self.log_sv = np.full(self.n_params, LOG_SV_RANGE[0], dtype=np.float32)

    def add(self, info: np.ndarray) -> float:
        """Add one pose's information matrix ``(p, p)``; return the gain in the criterion.

        While the set is rank deficient its criterion counts as 0.
        """
        self.matrix = self.matrix + info
        lam = np.maximum(np.linalg.eigvalsh(self.matrix), 1e-300)
        value = criterion_of_spectrum(lam, self.column, self.spectrum)
        self.log_sv = np.clip(0.5 * np.log10(lam), *LOG_SV_RANGE).astype(np.float32)
        new_value = value if value == value else 0.0        # NaN (rank deficient) -> 0
        gain, self.value = new_value - self.value, new_value
        return gain


def episode_outcome(readings: np.ndarray, poses: np.ndarray, truth: Any,
                    failure_penalty: float) -> tuple[dict[str, Any], Any]:
    """Calibrate on measured poses and score the result against the true robot.

    Parameters
    ----------
    readings : ndarray, shape (n, 4)
        Encoder readings (rad).
    poses : ndarray, shape (n, 4, 4)
        Tracker poses (mm).
    truth : TrueRobot
        The episode's robot.
    failure_penalty : float
        Reported as the true translation error (mm) when the poses cannot be calibrated.

    Returns
    -------
    outcome : dict
        ``calibrated``, ``true_translation_mm``, ``true_rotation_deg``.
    parameters : Parameters or None
        The identified parameters (None if calibration was impossible).
    """
    from study.calibration.accuracy import AccuracyGrid
    from study.calibration.outcome import calibration_outcome

    try:
        out = calibration_outcome(readings, poses, grid=AccuracyGrid(truth, 4))
    except RankDeficientError:                  # these poses cannot be calibrated
        return {"calibrated": False, "true_translation_mm": float(failure_penalty),
                "true_rotation_deg": 0.0}, None
    acc = out.true_accuracy
    return {"calibrated": True, "true_translation_mm": acc.translation_mm,
            "true_rotation_deg": acc.rotation_deg}, out.result.parameters


def _normalise(theta: np.ndarray) -> np.ndarray:
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    return (2.0 * (theta - lo) / (hi - lo) - 1.0).astype(np.float32)


class PoseSelectionEnv(gym.Env):
    """Active pose selection over a discrete candidate pool.

    ## Description
    Each episode draws a true robot (from the chosen scenario's error budget) and a pool of
    ``pool_size`` candidate poses spread over the joint ranges, all from ``self.np_random``.
    The agent picks the next pose to measure, ``k`` times. The tracker measures every
    candidate at reset; candidates it cannot see are masked from the start. For speed the
    pool is placed exactly (rigid mechanism, equal to MuJoCo's exact placement): the wire-held
    settling (which moves the joints, not the error: the encoders sit on the joints) and the
    scenario's joint play are not simulated here. ``posecal/ActivePose-v0`` places every pose
    in MuJoCo with both.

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
      zero singular values are -12;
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

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"],
                                          "render_fps": 4}

    def __init__(self, pool_size: int = 20, k: int = 15, scenario: str = "clean",
                 criterion: str = "O1", spectrum: str | None = None,
                 reward_mode: str = "index", invalid_action_penalty: float = -1.0,
                 failure_penalty: float = 100.0, max_steps: int | None = None,
                 verification: int = 30, render_mode: str | None = None,
                 conventions: str | Conventions = DEFAULT_PRESET) -> None:
        configure(self, k, scenario, criterion, spectrum, reward_mode, invalid_action_penalty,
                  failure_penalty, max_steps, render_mode, conventions)
        if k > pool_size:
            raise ValueError(f"k={k} is larger than pool_size={pool_size}")
        self.pool_size = int(pool_size)
        self.verification = int(verification)
        self.n_params = 18
        self.action_space = spaces.Discrete(self.pool_size)
        self.observation_space = spaces.Dict({
            "candidates": spaces.Box(-1.0, 1.0, (self.pool_size, 4), np.float32),
            "chosen": spaces.Box(0.0, 1.0, (self.pool_size,), np.float32),
            "log_singular_values": spaces.Box(*LOG_SV_RANGE, (self.n_params,), np.float32),
            "progress": spaces.Box(0.0, 1.0, (1,), np.float32),
        })
        self._problem: Problem | None = None

    # --- episode --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None,
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a robot and a pool; nothing measured."""
        super().reset(seed=seed)
        rng = self.np_random
        for _ in range(MAX_POOL_DRAWS):
            self.truth = self.scenario.sample_truth(rng)
            self.theta = spread_joint_angles(self.pool_size, rng)
            markers, bodies = true_marker_positions(self.theta, self.truth)
            tracked = measure(markers, bodies, rng, self.scenario.tracker)
            self.visible = tracked.passes_filter(self.scenario.tracker.cutoff_mm)
            if self.visible.sum() >= self.k:     # rarely fewer: draw again from the stream
                break
        else:
            raise RuntimeError(f"{MAX_POOL_DRAWS} pools of {self.pool_size} candidates in a row "
                               f"had fewer than k={self.k} measurable poses under scenario "
                               f"{self.scenario.name!r}; use a larger pool_size or smaller k")
        self._candidates = np.clip(_normalise(self.theta), -1.0, 1.0)
        self.tracked_poses = tracked.poses
        self.readings = self.scenario.encoder.read(self.theta, self.truth.offsets, rng)
        blocks = self.conventions.blocks(self.readings).blocks
        self._problem = Problem(blocks, self.criterion, self.spectrum)
        self.chosen_mask = np.zeros(self.pool_size, dtype=bool)
        self.order: list[int] = []
        self.state = InformationState(self.criterion, self.spectrum, self.n_params)
        self.steps = 0
        self._done = False
        return self._observation(), self._info()

    def action_masks(self) -> np.ndarray:
        """Candidates that may be chosen (bool, shape ``(pool_size,)``)."""
        return self.visible & ~self.chosen_mask

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        """Measure candidate ``action`` (a masked one is a penalised no-op)."""
        if self._problem is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated); call reset() "
                               "before step()")
        action = int(action)
        self.steps += 1
        reward = 0.0
        if not 0 <= action < self.pool_size or not self.action_masks()[action]:
            reward = self.invalid_action_penalty
        else:
            self.chosen_mask[action] = True
            self.order.append(action)
            gain = self.state.add(self._problem.info[action])
            if self.reward_mode == "index":
                reward = gain
        terminated = len(self.order) >= self.k
        truncated = not terminated and self.steps >= self.max_steps
        self._done = terminated or truncated
        info = self._info()
        if terminated and self.reward_mode == "accuracy":
            outcome = self._calibrate()
            info.update(outcome)
            reward = -outcome["true_translation_mm"]
        return self._observation(), float(reward), terminated, truncated, info

    # --- helpers --------------------------------------------------------------------------
    def _observation(self) -> dict[str, np.ndarray]:
        return {"candidates": self._candidates.copy(),
                "chosen": self.chosen_mask.astype(np.float32),
                "log_singular_values": self.state.log_sv.copy(),
                "progress": np.array([len(self.order) / self.k], dtype=np.float32)}

    def _info(self) -> dict[str, Any]:
        return {"action_mask": self.action_masks().astype(np.int8),
                "index": float(self.state.value), "measured": len(self.order)}

    def _calibrate(self) -> dict[str, Any]:
        """Calibrate on the measured poses; true accuracy and verification RMS."""
        from study.calibration import model_errors, rms_of

        ids = np.array(sorted(self.order))
        out, params = episode_outcome(self.readings[ids], self.tracked_poses[ids],
                                          self.truth, self.failure_penalty)
        out["verification_translation_mm"] = 0.0
        if params is not None and self.verification:
            rng = self.np_random
            theta = spread_joint_angles(self.verification, rng)
            markers, bodies = true_marker_positions(theta, self.truth)
            tracked = measure(markers, bodies, rng, self.scenario.tracker)
            keep = tracked.passes_filter(self.scenario.tracker.cutoff_mm)
            readings = self.scenario.encoder.read(theta, self.truth.offsets, rng)
            ver = rms_of(model_errors(readings[keep], tracked.poses[keep], params))
            out["verification_translation_mm"] = ver.translation_mm
        return out

    def _ansi(self) -> str:
        chosen = " ".join(f"{i + 1}" for i in self.order)
        return (f"PoseSelection-v0 | measured {len(self.order)}/{self.k} | {self.criterion} "
                f"{self.state.value:.5g} | poses (1-based): {chosen}\n")

    def render(self) -> str | np.ndarray | None:
        """``ansi``: a status line; ``rgb_array``: the mechanism at the last measured pose."""
        if self.render_mode == "ansi":
            return self._ansi()
        if self.render_mode == "rgb_array":
            import os

            os.environ.setdefault("MUJOCO_GL", "egl")
            from sim.render import render_image

            theta = self.theta[self.order[-1]] if self.order else np.zeros(4)
            return render_image(np.degrees(theta), self.truth, width=320, height=240)
        return None
