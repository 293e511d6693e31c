"""What both environments share: settings, the information state, the episode's outcome."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from sim.errors import RankDeficientError
from sim.kinematics import JOINT_RANGES
from sim.parameters import DEFAULT_MODEL, get_model
from sim.scenarios import Scenario, get_scenario
from sim.simulate import measure_rigid, spread_joint_angles
from sim.threads import limit_blas_threads
from sim.truth import TrueRobot
from study.env.drawing import PictureMixin
from study.identification.conventions import DEFAULT_PRESET, Conventions, get_conventions
from study.identification.identifiability import SVD_RANK_RTOL
from study.identification.indices import (
    CRITERIA,
    GRAM_RANK_RTOL,
    check_criterion,
    check_spectrum,
    criterion_of_spectrum,
)
from study.selection.core import Problem

if TYPE_CHECKING:
    pass

#: Range of the observed log10 singular values; zero singular values sit at the bottom.
LOG_SV_RANGE = (-12.0, 12.0)
REWARD_MODES: tuple[str, ...] = ("index", "accuracy")
#: The episode calibration's solver tolerance: half the solver evaluations of
#: ``calibrate``'s 1e-15, and the true accuracy it scores moves by at most 2e-7 mm (clean
#: scenario, 6 or 15 poses) and 2e-5 mm (paper scenario, 6 poses; 40 robots each).
SCORING_TOLERANCE = 1e-12
#: Parameters the environments identify (the default calibration model's).
N_PARAMETERS = get_model(DEFAULT_MODEL).n_parameters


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

    def __init__(self, criterion: str, spectrum: str, n_params: int = N_PARAMETERS) -> None:
        self.column = CRITERIA.index(criterion)
        self.spectrum = spectrum
        self.n_params = n_params
        self.reset()

    def reset(self) -> None:
        """Nothing measured."""
        self.matrix = np.zeros((self.n_params, self.n_params))
        self.eigenvalues: np.ndarray = np.zeros(self.n_params)
        self.value = 0.0
        self.log_sv = np.full(self.n_params, LOG_SV_RANGE[0], dtype=np.float32)
        self.rank = 0

    def add(self, info: np.ndarray) -> float:
        """Add one pose's information matrix ``(p, p)``; return the gain in the criterion.

        While the set is rank deficient its criterion counts as 0.
        """
        self.matrix = self.matrix + info
        self.eigenvalues, self.rank, self.log_sv = self._spectrum(self.matrix)
        value = criterion_of_spectrum(np.maximum(self.eigenvalues, 1e-300), self.column,
                                      self.spectrum)
        new_value = value if value == value else 0.0        # NaN (rank deficient) -> 0
        gain, self.value = new_value - self.value, new_value
        return gain


    @staticmethod
    def _spectrum(matrix: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
        """Eigenvalues (ascending), rank and observed log10 singular values (float32)."""
        eigenvalues = np.linalg.eigvalsh(matrix)
        s = np.sqrt(np.maximum(eigenvalues, 1e-300))
        kept = (s > GRAM_RANK_RTOL * s[-1]) & (eigenvalues[-1] > 0)   # as indices.ranks
        # singular values below the rank tolerance are zeros (their digits are rounding)
        log_sv = np.where(kept, np.log10(s).clip(*LOG_SV_RANGE), LOG_SV_RANGE[0])
        return eigenvalues, int(np.count_nonzero(kept)), log_sv.astype(np.float32)


class CompiledInformationState(InformationState):
    """:class:`InformationState` with its spectrum from one compiled call (the v1 step)."""

    @staticmethod
    def _spectrum(matrix: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
        from study.env.kernels import spectrum_summary

        log_sv = np.empty(matrix.shape[0], dtype=np.float32)
        eigenvalues, rank = spectrum_summary(matrix, GRAM_RANK_RTOL, *LOG_SV_RANGE, log_sv)
        return eigenvalues, rank, log_sv


class CalibrationEnv(PictureMixin, gym.Env):
    """Base of the active-calibration environments: settings, checks and rendering.

    Subclasses call :meth:`_configure` first in ``__init__``.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"],  # noqa: RUF012
                                "render_fps": 4}
    k: int
    scenario: Scenario
    criterion: str
    conventions: Conventions
    spectrum: str
    reward_mode: str
    invalid_action_penalty: float
    failure_penalty: float
    max_steps: int
    truth: TrueRobot
    state: InformationState
    rank: int
    full_rank_bonus: float
    _log_value: float
    #: The information state's class (the v1 pool env's spectrum is compiled).
    state_class: type[InformationState] = InformationState
    steps: int
    _done: bool
    #: The v1 envs' robot (None: the platform).
    robot: Any = None
    #: Joint values of the poses measured so far (a list; the pool envs: the pool's array).
    theta: Any

    def _configure(self, k: int, scenario: str, criterion: str, spectrum: str | None,
                   reward_mode: str, invalid_action_penalty: float, failure_penalty: float,
                   max_steps: int | None, render_mode: str | None,
                   conventions: str | Conventions = DEFAULT_PRESET,
                   n_params: int = N_PARAMETERS, rows: int = 6) -> None:
        """Check and store the settings both environments share (one-line errors)."""
        limit_blas_threads()
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"unknown reward_mode {reward_mode!r}; use one of "
                             f"{list(REWARD_MODES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; use "
                             f"{self.metadata['render_modes']} or None")
        least = -(-n_params // rows)
        if k < least:
            raise ValueError(f"k={k} must be at least {least} to reach full rank ({n_params} "
                             f"parameters, {rows} rows per pose)")
        self.k = int(k)
        self.scenario = get_scenario(scenario)
        self.criterion = check_criterion(criterion)
        if spectrum is not None:
            check_spectrum(spectrum)
        self.conventions = get_conventions(conventions, spectrum=spectrum)
        self.spectrum = self.conventions.spectrum
        self.reward_mode = reward_mode
        self.invalid_action_penalty = float(invalid_action_penalty)
        self.failure_penalty = float(failure_penalty)
        self.max_steps = int(max_steps or 3 * k)
        self.render_mode = render_mode

    def _start_episode(self, n_params: int = N_PARAMETERS) -> None:
        """Nothing measured, no steps taken (``n_params`` columns of information)."""
        self.state = self.state_class(self.criterion, self.spectrum, n_params)
        self.steps = 0
        self._done = False

    def _add_information(self, info: np.ndarray) -> tuple[float, float]:
        """Measure one pose (its information ``(p, p)``): the v1 envs' reward parts.

        Returns the log-criterion gain ``log c(M + R) - log c(M_prev + R)`` and the
        full-rank bonus (``full_rank_bonus`` the first time every parameter is identified,
        else 0). Needs ``_refresh()`` (the features; returns the new ``log c(M + R)``),
        ``_log_value``, ``rank`` and ``full_rank_bonus`` on the env.
        """
        self.state.add(info)
        log_value = self._refresh()
        gain = log_value - self._log_value
        self._log_value = log_value
        rank = self.state.rank
        bonus = self.full_rank_bonus if rank >= self.state.n_params > self.rank else 0.0
        self.rank = rank
        return gain, bonus

    def _refresh(self) -> float:
        raise NotImplementedError

    def _check_can_step(self, ready: bool) -> None:
        if not ready:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated); call reset() "
                               "before step()")

    def _end_of_step(self, measured: int, reward: float, info: dict[str, Any]
                     ) -> tuple[float, bool, bool]:
        """Termination, truncation and, at the end in accuracy mode, the final reward."""
        terminated = measured >= self.k
        truncated = not terminated and self.steps >= self.max_steps
        self._done = terminated or truncated
        if terminated and self.reward_mode == "accuracy":
            outcome = self._calibrate()
            info.update(outcome)
            reward = -outcome["true_translation_mm"]
        return float(reward), terminated, truncated

    def _calibrate(self) -> dict[str, Any]:
        raise NotImplementedError

    def _frame_content(self) -> dict[str, Any]:
        """The last measured pose and every pose measured (``theta``: the poses so far)."""
        from study.env.drawing import overlay_lines

        pose = self.theta[-1] if len(self.theta) else self._rest_pose()
        return {"pose": pose, "text": overlay_lines(self._status()),
                "measured": np.array(self.theta)}


class PoolEnv(CalibrationEnv):
    """Base of the discrete envs: a pool of candidates, a mask, calibration at the end."""

    pool_size: int
    verification: int
    visible: np.ndarray
    chosen_mask: np.ndarray
    order: list[int]
    theta: np.ndarray
    readings: np.ndarray
    tracked_poses: np.ndarray
    #: Built on first use from ``_pool_blocks`` (the episode's candidate blocks).
    _problem: Problem | None
    _pool_blocks: np.ndarray | None

    def pool_problem(self) -> Problem:
        """The episode's pool as a selection :class:`~study.selection.core.Problem`."""
        if self._problem is None:
            if self._pool_blocks is None:
                raise RuntimeError("call reset() first")
            self._problem = Problem(self._pool_blocks, self.criterion, self.spectrum)
        return self._problem

    def action_masks(self) -> np.ndarray:
        """Candidates that may be chosen (bool, shape ``(pool_size,)``)."""
        return self.visible & ~self.chosen_mask

    def _count_step(self, action: int) -> bool:
        """Count one step; whether ``action`` is a candidate that may be chosen."""
        self.steps += 1
        return 0 <= action < self.pool_size and bool(self.action_masks()[action])

    def _calibrate(self) -> dict[str, Any]:
        """Calibrate on the measured poses; true accuracy and verification RMS."""
        ids = np.array(sorted(self.order))
        return rigid_verification(self.readings[ids], self.tracked_poses[ids], self.truth,
                                  self.failure_penalty, self.verification, self.scenario,
                                  self.np_random)

    def _frame_content(self) -> dict[str, Any]:
        from study.env.drawing import overlay_lines

        latest = self.order[-1] if self.order else None
        pose = self.theta[latest] if latest is not None else self._rest_pose()
        return {"pose": pose, "text": overlay_lines(self._status(), latest), "pool": self.theta,
                "open_candidates": self.action_masks(), "chosen": list(self.order)}


def failed_outcome(failure_penalty: float, verification: bool = True) -> dict[str, Any]:
    """The scored outcome of poses that cannot be calibrated (``verification``: its key)."""
    out = {"calibrated": False, "true_translation_mm": float(failure_penalty),
           "true_rotation_deg": 0.0}
    return {**out, "verification_translation_mm": 0.0} if verification else out


def episode_scores(readings: np.ndarray, poses: np.ndarray, model: Any,
                   grid_of: Callable[[], Any], failure_penalty: float,
                   verify: Callable[[int], tuple[np.ndarray, np.ndarray]] | None = None,
                   verification: int = 0, tol: float = SCORING_TOLERANCE) -> dict[str, Any]:
    """Calibrate an episode's poses and score them against its true robot (every robot).

    Parameters
    ----------
    readings : ndarray, shape (n, J)
        Joint readings (the platform's encoder angles, rad).
    poses : ndarray, shape (n, 4, 4)
        Tracker poses (the robot's length unit).
    model : str or SerialModel
        What is calibrated (:func:`study.calibration.fit.calibrate`).
    grid_of : callable
        ``() -> AccuracyGrid | SerialAccuracy``: the true robot's accuracy grid, built once
        the poses calibrate (a serial robot's draws its poses from the episode's stream).
    failure_penalty : float
        Reported as the true translation error (mm) when the poses cannot be calibrated.
    verify : callable, optional
        ``m -> (readings (m', J), poses (m', 4, 4))``: ``m`` fresh verification poses
        measured as the episode's were (``m' <= m`` seen); none: no verification score.
    verification : int
        Verification poses to ask ``verify`` for (0: none drawn, the score is 0).
    tol : float
        The calibration's solver tolerance.

    Returns
    -------
    dict
        ``calibrated``, ``true_translation_mm``, ``true_rotation_deg`` and, with
        ``verify``, ``verification_translation_mm`` (0 when no pose was measured).
    """
    from study.calibration import accuracy_only, calibrate, rms_of
    from study.calibration.outcome import prediction_errors

    try:
        with accuracy_only():            # the episode scores accuracy only
            result = calibrate(readings, poses, model, tol=tol)
    except RankDeficientError:                  # these poses cannot be calibrated
        return failed_outcome(failure_penalty, verify is not None)
    acc = grid_of().score(result)
    out = {"calibrated": True, "true_translation_mm": acc.translation_mm,
           "true_rotation_deg": acc.rotation_deg}
    if verify is not None:
        out["verification_translation_mm"] = 0.0
        if verification:
            q, measured = verify(verification)
            if len(q):
                out["verification_translation_mm"] = rms_of(
                    prediction_errors(result, q, measured)[:, :3],
                    result.mm_per_length).translation_mm
    return out


def rigid_verification(readings: np.ndarray, poses: np.ndarray, truth: TrueRobot,
                       failure_penalty: float, verification: int, scenario: Scenario,
                       rng: np.random.Generator) -> dict[str, Any]:
    """Score poses measured on the rigid fast path: calibration, true accuracy, verification.

    :func:`episode_scores` of ``paper18`` on the truth's grid without its bearing
    clearance (the rigid path does not simulate it); ``verification`` fresh spread poses
    (drawn with their noise from ``rng``) measured on the same path (0: none, score 0).
    """
    from study.calibration import AccuracyGrid

    def verify(n: int) -> tuple[np.ndarray, np.ndarray]:
        ver_readings, tracked, keep = measure_rigid(spread_joint_angles(n, rng), truth,
                                                    scenario, rng)
        return ver_readings[keep], tracked.poses[keep]

    return episode_scores(readings, poses, DEFAULT_MODEL,
                          lambda: AccuracyGrid(truth, 4, clearance=False), failure_penalty,
                          verify, verification)


def check_k_reaches_full_rank(k: int, blocks: np.ndarray) -> None:
    """Refuse ``k`` poses when ``k`` generic poses cannot identify every parameter.

    Parameters
    ----------
    k : int
        Poses per episode.
    blocks : ndarray, shape (n, rows, p)
        Identification blocks of generic (spread) poses, in any order.
    """
    n, rows, p = blocks.shape
    stacked = blocks.reshape(-1, p)
    least = None
    for m in range(-(-p // rows), n + 1):
        sv = np.linalg.svd(stacked[: m * rows], compute_uv=False)
        if int(np.sum(sv > SVD_RANK_RTOL * sv[0])) >= p:
            least = m
            break
    if least is None:
        raise ValueError(f"{n} generic poses do not identify all {p} parameters; the model "
                         "is not identifiable from these poses")
    if k < least:
        raise ValueError(f"k={k} must be at least {least}: fewer generic poses do not "
                         f"identify all {p} parameters")


def normalise_angles(theta: np.ndarray) -> np.ndarray:
    """Joint angles (rad) mapped to [-1, 1] over the joint ranges (float32)."""
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    return (2.0 * (theta - lo) / (hi - lo) - 1.0).astype(np.float32)
