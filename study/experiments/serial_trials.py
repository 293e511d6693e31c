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

import functools
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.errors import RankDeficientError
from sim.serial.measure import ErrorBudget
from study.identification.conventions import Conventions, get_conventions
from study.selection import check_search

MM = 1000.0


@functools.lru_cache(maxsize=8)
def measured_setup(robot: str, base: str, tool: str, tool_offset: tuple[float, float, float] | None,
           measure: str) -> Any:
    """The measured chain, its base set and its self-collision checker (once per process).

    Parameters
    ----------
    robot, base, tool : str
        Robot file (an absolute path makes the cache key unique) and frames.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    measure : {"pose", "position"}
        What the tracker measures.

    Returns
    -------
    seen : SerialRobot
        The chain from the tracker frame to the marker body or point
        (:func:`sim.serial.measure.measured_chain`).
    model : SerialModel
        Its base parameters for ``measure``.
    collision : SelfCollision or None
        Self-collision checker (None without collision geometry).
    """
    from sim.serial import load_robot
    from sim.serial.collision import self_collision
    from sim.serial.measure import measured_chain
    from study.identification.serial_model import base_parameters

    loaded = load_robot(robot, base, tool,
                        None if tool_offset is None else np.array(tool_offset))
    seen = measured_chain(loaded, measure)
    return seen, base_parameters(seen, measure), self_collision(robot, loaded.chain)


@dataclass(frozen=True)
class SerialTrialSpec:
    """What one serial-robot trial does (everything but its seed).

    Attributes
    ----------
    robot, base, tool : str
        The URDF or MJCF file and the frames of the chain.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    measure : {"pose", "position"}
    scenario : str
        Tracker and encoder models (``clean``: Gaussian tracker noise, no outliers).
    pool, k, verification : int
        Choose ``k`` of ``pool`` measured poses; independent verification poses.
    criteria, searches, random_iterations, conventions
        As :class:`study.experiments.trials.TrialSpec`.
    accuracy_poses : int
        Random poses of the true-accuracy score.
    budget : ErrorBudget
        The true robots' frame errors.
    self_collision : bool
        Leave out poses whose collision geometry touches (MuJoCo contacts; robot files
        without collision geometry are not checked).
    """

    robot: str
    base: str
    tool: str
    tool_offset: tuple[float, float, float] | None = None
    measure: str = "pose"
    scenario: str = "clean"
    pool: int = 100
    k: int = 20
    verification: int = 50
    criteria: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
    searches: tuple[str, ...] = ("elimination", "random")
    random_iterations: int = 100
    conventions: tuple[Conventions, ...] = field(default_factory=lambda: (get_conventions(),))
    accuracy_poses: int = 256
    budget: ErrorBudget = field(default_factory=ErrorBudget)
    self_collision: bool = True

    def check(self) -> None:
        """Raise a one-line error for impossible settings (and load the robot once)."""
        from sim.scenarios import get_scenario
        from study.identification.indices import check_criterion

        get_scenario(self.scenario)
        for c in self.criteria:
            check_criterion(c)
        for search in self.searches:
            check_search(search)
        if "exhaustive" in self.searches and self.pool > 30:
            raise ValueError(f"exhaustive search is not feasible for a pool of {self.pool}; "
                             "drop it from the searches")
        if not 1 <= self.k <= self.pool:
            raise ValueError(f"k={self.k} must be between 1 and the pool size {self.pool}")
        _, model, _ = measured_setup(self.robot, self.base, self.tool, self.tool_offset,
                                     self.measure)
        rows = 6 if self.measure == "pose" else 3
        if self.k * rows < model.rank:
            raise ValueError(f"k={self.k} poses x {rows} rows cannot identify the "
                             f"{model.rank} base parameters; use k >= "
                             f"{-(-model.rank // rows)}")

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows of one trial (see :func:`run_serial_trial`)."""
        return run_serial_trial(trial, seed, self)


def _rms(errors: np.ndarray) -> tuple[float, float]:
    """RMS translation (mm) and rotation (deg) of 6-D errors (m, rad)."""
    t = float(np.sqrt(np.mean(np.sum(errors[:, :3] ** 2, axis=1)))) * MM
    r = float(np.degrees(np.sqrt(np.mean(np.sum(errors[:, 3:] ** 2, axis=1))))) \
        if errors.shape[1] == 6 else float("nan")
    return t, r


def run_serial_trial(trial: int, entropy: int, spec: SerialTrialSpec) -> list[dict[str, Any]]:
    """One trial: the random baseline and every convention x criterion x search."""
    from sim.scenarios import get_scenario
    from sim.serial.measure import collect_serial
    from sim.transforms import pose_error
    from study.calibration.serial_fit import calibrate_serial
    from study.selection import Problem, SelectionResult, run_search

    seen, model, checker = measured_setup(spec.robot, spec.base, spec.tool, spec.tool_offset,
                                  spec.measure)
    collision = checker if spec.self_collision else None
    scenario = get_scenario(spec.scenario)
    sequence = np.random.SeedSequence(entropy, spawn_key=(trial,))
    data_seq, baseline_seq, search_seq = sequence.spawn(3)
    data_seed = int(data_seq.generate_state(1)[0])
    rng = np.random.default_rng(data_seq)
    truth = spec.budget.sample(seen, rng)
    pool = collect_serial(seen, truth, spec.pool, scenario, spec.measure, rng,
                          collision=collision)
    verification = collect_serial(seen, truth, spec.verification, scenario, spec.measure, rng,
                                  collision=collision)
    grid = seen.sample_joints(spec.accuracy_poses, rng)
    true_grid = seen.forward(grid, truth)
    true_base = calibrate_serial(model, grid, true_grid).x       # noise-free: exact
    length = seen.is_length[model.kept]
    rows = 6 if spec.measure == "pose" else 3
    cache: dict[tuple[int, ...], dict[str, Any]] = {}

    def evaluate(ids: Iterable[int]) -> dict[str, Any]:
        key = tuple(sorted(int(i) for i in ids))
        if key in cache:
            return cache[key]
        idx = list(key)
        try:
            fit = calibrate_serial(model, pool.readings[idx], pool.measured[idx])
        except RankDeficientError:
            nan = float("nan")
            cache[key] = {"converged": False, **dict.fromkeys(
                ("final_translation_mm", "final_rotation_deg", "verification_translation_mm",
                 "verification_rotation_deg", "true_translation_mm", "true_rotation_deg",
                 "recovery_lengths_mm", "recovery_angles_deg"), nan)}
            return cache[key]
        final = pose_error(seen.forward(pool.readings[idx], fit.errors), pool.measured[idx])
        ver = pose_error(seen.forward(verification.readings, fit.errors),
                         verification.measured)
        true = pose_error(seen.forward(grid, fit.errors), true_grid)
        recovery = fit.x - true_base
        f_t, f_r = _rms(final[:, :rows])
        v_t, v_r = _rms(ver[:, :rows])
        t_t, t_r = _rms(true)
        cache[key] = {"converged": fit.converged, "final_translation_mm": f_t,
                      "final_rotation_deg": f_r, "verification_translation_mm": v_t,
                      "verification_rotation_deg": v_r, "true_translation_mm": t_t,
                      "true_rotation_deg": t_r,
                      "recovery_lengths_mm": float(np.sqrt(np.mean(recovery[length] ** 2)))
                      * MM,
                      "recovery_angles_deg": float(np.degrees(np.sqrt(np.mean(
                          recovery[~length] ** 2)))) if (~length).any() else float("nan")}
        return cache[key]

    def row(conv: str, method: str, criterion: str, value: float,
            scores: dict[str, Any]) -> dict[str, Any]:
        return {"trial": trial, "trial_seed": data_seed, "conventions": conv,
                "method": method, "criterion": criterion, "criterion_value": value, **scores}

    baseline = np.sort(np.random.default_rng(baseline_seq).choice(spec.pool, spec.k,
                                                                   replace=False))
    out = [row("-", "random selection", "-", float("nan"), evaluate(baseline))]
    expected = np.where(length, spec.budget.length_mm / MM, np.radians(spec.budget.angle_deg))
    for conv in spec.conventions:
        blocks = model.convention_blocks(pool.readings, conv, expected)
        problem = Problem(blocks, "O1", conv.spectrum)
        search_rng = np.random.default_rng(search_seq)
        for criterion in spec.criteria:
            pc = problem.with_criterion(criterion)
            results: dict[str, SelectionResult] = {}
            for search in spec.searches:
                options: dict[str, Any] = {}
                if search == "exchange":
                    options["start"] = (results["elimination"] if "elimination" in results
                                        else run_search(pc, spec.k, "elimination")).selected
                results[search] = run_search(pc, spec.k, search, rng=search_rng,
                                             iterations=spec.random_iterations, **options)
            for search, result in results.items():
                out.append(row(conv.label, search, criterion.upper(), float(result.value),
                               evaluate(result.selected)))
    return out
