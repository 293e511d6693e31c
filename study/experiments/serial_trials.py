"""One Monte-Carlo trial on a serial robot from URDF or MJCF: the paper's question, anywhere.

As :mod:`study.experiments.trials` for the platform, and with the same rows (so the same
tables and statistics): a fresh true robot (:class:`sim.serial.measure.ErrorBudget`),
a pool of poses the tracker sees, verification poses, selections by random choice and by
every criterion x search on the pool's blocks (at the nominal model, at the encoder
readings), each calibrated (:func:`study.calibration.serial_fit.calibrate_serial`) and
scored: fit and verification RMS, true accuracy over ``accuracy_poses`` random poses, and
the recovery of the true base parameters (those of the base set that reproduce the true
robot exactly, found by a noise-free fit). Lengths in the rows are mm, angles deg.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from sim.errors import RankDeficientError
from sim.serial.measure import ErrorBudget
from study.calibration.serial_fit import SERIAL_ACCURACY_POSES
from study.choices import OBJECTIVES
from study.experiments.trials import SWEEP_KS, selection_rows, sweep_rows, trial_sequence
from study.identification.conventions import Conventions, get_conventions
from study.identification.serial_model import measured_setup
from study.selection import check_search

MM = 1000.0


@dataclass(frozen=True)
class SerialStudy:
    """What every serial-robot study shares: the robot, how it is measured, the scoring.

    Attributes
    ----------
    robot, base, tool : str
        The URDF or MJCF file and the frames of the chain.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    measure : {"pose", "position"}
    scenario : str
        Tracker and encoder models (``clean``: Gaussian tracker noise, no outliers).
    pool, verification : int
        Measured poses to choose from; independent verification poses.
    criteria, conventions
        As :class:`study.experiments.trials.TrialSpec`.
    accuracy_poses : int
        Random poses of the true-accuracy score.
    budget : ErrorBudget
        The true robots' frame errors.
    self_collision : bool
        Leave out poses whose collision geometry touches (MuJoCo contacts; robot files
        without collision geometry are not checked).
    objective : {"weighted", "unweighted"}
        The calibration objective (:func:`study.calibration.serial_fit.calibrate_serial`).
    """

    robot: str
    base: str
    tool: str
    tool_offset: tuple[float, float, float] | None = None
    measure: str = "pose"
    scenario: str = "clean"
    pool: int = 100
    verification: int = 50
    criteria: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
    conventions: tuple[Conventions, ...] = field(default_factory=lambda: (get_conventions(),))
    accuracy_poses: int = SERIAL_ACCURACY_POSES
    budget: ErrorBudget = field(default_factory=ErrorBudget)
    self_collision: bool = True
    objective: str = "weighted"

    def rank(self) -> int:
        """The number of base parameters (the robot is loaded once per process)."""
        _, model, _ = measured_setup(self.robot, self.base, self.tool, self.tool_offset,
                                     self.measure)
        return int(model.rank)

    def minimum_k(self) -> int:
        """The fewest poses whose rows can identify the base set: ``ceil(rank / rows)``."""
        rows = 6 if self.measure == "pose" else 3
        return -(-self.rank() // rows)


def default_sweep_ks(pool: int, minimum: int) -> tuple[int, ...]:
    """The k values of a sweep when the user gives none.

    The platform's list (4, 5, 6, 8, 10, 15, 20, 30, 50, 75, 100) cut to
    ``minimum <= k <= pool``, with ``minimum`` itself first and ``pool`` last when the
    list holds neither, so a robot of any rank gets a sweep that starts where calibration
    becomes possible.
    """
    if not 1 <= minimum <= pool:
        raise ValueError(f"a k-sweep needs a pool of at least {minimum} poses (the fewest "
                         f"that identify the base set), got --sweep-pool {pool}")
    ks = [k for k in SWEEP_KS if minimum <= k <= pool]
    if not ks or ks[0] != minimum:
        ks.insert(0, minimum)
    if ks[-1] != pool and pool < SWEEP_KS[-1]:
        ks.append(pool)
    return tuple(ks)



@dataclass(frozen=True)
class SerialTrialSpec(SerialStudy):
    """What one serial-robot trial does (everything but its seed).

    Besides :class:`SerialStudy`'s settings: choose ``k`` of ``pool`` poses with every
    criterion x search (``searches``, ``random_iterations`` as
    :class:`study.experiments.trials.TrialSpec`).
    """

    k: int = 20
    searches: tuple[str, ...] = ("elimination", "random")
    random_iterations: int = 100

    def check(self) -> None:
        """Raise a one-line error for impossible settings (and load the robot once)."""
        from sim.scenarios import get_scenario
        from study.identification.indices import check_criterion

        get_scenario(self.scenario)
        if self.objective not in OBJECTIVES:
            raise ValueError(f"unknown objective {self.objective!r}; choose one of "
                             f"{list(OBJECTIVES)}")
        for c in self.criteria:
            check_criterion(c)
        for search in self.searches:
            check_search(search)
        if "exhaustive" in self.searches and self.pool > 30:
            raise ValueError(f"exhaustive search is not feasible for a pool of {self.pool}; "
                             "drop it from the searches")
        if not 1 <= self.k <= self.pool:
            raise ValueError(f"k={self.k} must be between 1 and the pool size {self.pool}")
        minimum = self.minimum_k()
        if self.k < minimum:
            rows = 6 if self.measure == "pose" else 3
            raise ValueError(f"k={self.k} poses x {rows} rows cannot identify the "
                             f"{self.rank()} base parameters; use k >= {minimum}")

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows of one trial (see :func:`run_serial_trial`)."""
        return run_serial_trial(trial, seed, self)


class SerialWorld:
    """One trial's true robot, pool, verification poses and accuracy grid; scores subsets.

    Parameters
    ----------
    spec : SerialStudy
        Robot, measurement, scenario, pool and verification sizes, budget.
    rng : numpy.random.Generator
        Draws the robot, the poses and the noise (in that order).
    """

    def __init__(self, spec: SerialStudy, rng: np.random.Generator) -> None:
        from sim.scenarios import get_scenario
        from sim.serial.measure import collect_serial
        from study.calibration.serial_fit import SerialAccuracy, calibrate_serial

        self.seen, self.model, checker = measured_setup(spec.robot, spec.base, spec.tool,
                                                        spec.tool_offset, spec.measure)
        collision = checker if spec.self_collision else None
        scenario = get_scenario(spec.scenario)
        self.truth = spec.budget.sample(self.seen, rng)
        self.pool = collect_serial(self.seen, self.truth, spec.pool, scenario, spec.measure,
                                   rng, collision=collision)
        self.verification = collect_serial(self.seen, self.truth, spec.verification, scenario,
                                           spec.measure, rng, collision=collision)
        self.accuracy = SerialAccuracy(self.seen, self.truth, rng, spec.accuracy_poses)
        self.true_base = calibrate_serial(self.model, self.accuracy.joints,
                                          self.accuracy.true_poses).x          # exact
        self.length = self.seen.is_length[self.model.kept]
        self.rows = 6 if spec.measure == "pose" else 3
        self.expected = spec.budget.std_of(self.length)
        self.objective = spec.objective
        self._cache: dict[tuple[int, ...], dict[str, Any]] = {}

    def blocks(self, conventions: Conventions) -> np.ndarray:
        """The pool's blocks ``(pool, rows, rank)`` under index conventions."""
        return self.model.convention_blocks(self.pool.readings, conventions, self.expected)

    def evaluate(self, ids: Iterable[int]) -> dict[str, Any]:
        """Calibrate on pool positions ``ids`` and score it (cached per subset)."""
        from sim.transforms import pose_error
        from study.calibration.serial_fit import calibrate_serial, pose_rms

        key = tuple(sorted(int(i) for i in ids))
        if key in self._cache:
            return self._cache[key]
        idx, seen = list(key), self.seen
        try:
            fit = calibrate_serial(self.model, self.pool.readings[idx], self.pool.measured[idx],
                                   objective=self.objective)
        except RankDeficientError:
            self._cache[key] = {"identifiable": False, "converged": False,
                                **dict.fromkeys(SCORES, float("nan"))}
            return self._cache[key]
        final = pose_error(seen.forward(self.pool.readings[idx], fit.errors),
                           self.pool.measured[idx])
        ver = pose_error(seen.forward(self.verification.readings, fit.errors),
                         self.verification.measured)
        recovery = fit.x - self.true_base
        f_t, f_r = pose_rms(final[:, :self.rows])
        v_t, v_r = pose_rms(ver[:, :self.rows])
        t_t, t_r = self.accuracy.of(fit.errors)
        angles = ~self.length
        self._cache[key] = {
            "identifiable": True, "converged": fit.converged, "final_translation_mm": f_t,
            "final_rotation_deg": f_r, "verification_translation_mm": v_t,
            "verification_rotation_deg": v_r, "true_translation_mm": t_t,
            "true_rotation_deg": t_r,
            "recovery_lengths_mm": float(np.sqrt(np.mean(recovery[self.length] ** 2))) * MM,
            "recovery_angles_deg": float(np.degrees(np.sqrt(np.mean(recovery[angles] ** 2))))
            if angles.any() else float("nan")}
        return self._cache[key]

    def score_sweep(self, ids: Iterable[int]) -> dict[str, Any]:
        """A k-sweep row's scores: every score of :meth:`evaluate`."""
        return self.evaluate(ids)


#: The scores of one calibrated subset (besides ``identifiable`` and ``converged``).
SCORES: tuple[str, ...] = (
    "final_translation_mm", "final_rotation_deg", "verification_translation_mm",
    "verification_rotation_deg", "true_translation_mm", "true_rotation_deg",
    "recovery_lengths_mm", "recovery_angles_deg")


def run_serial_trial(trial: int, entropy: int, spec: SerialTrialSpec) -> list[dict[str, Any]]:
    """One trial: the random baseline and every convention x criterion x search.

    The draws are the platform's (:func:`study.experiments.trials.run_trial`): child
    ``trial`` of the root seed, spawned into the world's, the baseline's and the searches'
    streams; the rows come from the same :func:`~study.experiments.trials.selection_rows`.
    """
    from study.selection.subsets import threads_limited_to

    data_seq, baseline_seq, search_seq = trial_sequence(entropy, trial).spawn(3)
    data_seed = int(data_seq.generate_state(1)[0])
    with threads_limited_to(1):            # one trial per core: no nested threads
        world = SerialWorld(spec, np.random.default_rng(data_seq))
        return selection_rows(world, trial, data_seed, (baseline_seq, search_seq), spec.pool,
                              spec.k, spec.conventions, spec.criteria, spec.searches,
                              spec.random_iterations)


@dataclass(frozen=True)
class SerialSweepSpec(SerialStudy):
    """A k-sweep trial on a serial robot: true accuracy against the number of poses.

    As :class:`study.experiments.trials.SweepSpec`: from one pool, nested subsets for every
    ``k`` in ``ks``, a random order and each criterion's elimination order; each subset
    calibrated and scored. The other settings are :class:`SerialStudy`'s.
    """

    pool: int = 200
    ks: tuple[int, ...] = (6, 8, 10, 15, 20, 30, 50, 75, 100)

    def check(self) -> None:
        """Raise a one-line error for impossible settings."""
        if not self.ks or min(self.ks) < 1 or max(self.ks) > self.pool:
            raise ValueError(f"every k must be between 1 and the pool size {self.pool}, got "
                             f"{list(self.ks)}")
        shared = {f.name: getattr(self, f.name) for f in fields(SerialStudy)}
        SerialTrialSpec(**shared, k=min(self.ks), searches=("elimination",)).check()

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows (trial, k, method, criterion, errors) of one sweep trial."""
        from study.selection.subsets import threads_limited_to

        data_seq, order_seq = trial_sequence(seed, trial).spawn(2)
        data_seed = int(data_seq.generate_state(1)[0])
        with threads_limited_to(1):            # one trial per core: no nested threads
            world = SerialWorld(self, np.random.default_rng(data_seq))
            return sweep_rows(world, trial, data_seed, order_seq, self.pool, self.ks,
                              self.conventions, self.criteria)
