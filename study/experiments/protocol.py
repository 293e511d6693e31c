"""The paper's study protocol on a simulated robot, plus what the paper could not measure.

For each case (A: 15 of a pool of 20, B: 50 of 100) on one true robot:

1. blocks of the pool at nominal parameters (the experimenter does not know the truth);
2. the criteria of the full pool and of 10 random k-subsets;
3. elimination for each criterion; random search with 10 and 100 iterations, 10 trials
   each (one spectrum per drawn subset gives all five criteria, so a trial serves every
   criterion); exhaustive search (case A only); beyond the paper: greedy, exchange and the
   certified relaxation bound (O1, O3, O5);
4. calibration of the full pool, of the 10 random subsets and of every criterion's
   selection, with verification on independent poses, parameter recovery against the truth
   and true accuracy over the workspace.

Randomness: ``SeedSequence(seed).spawn`` gives independent streams for the data, the random
baselines and the random searches, so the same seed gives the same tables.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from sim.dataset import encoder_angles, measured_poses
from sim.simulate import simulate_pools
from sim.truth import TrueRobot
from sim.truth_record import TruthRecord
from study.calibration import PAPER_OBJECTIVE
from study.calibration.accuracy import (
    GRID_POINTS,
    AccuracyGrid,
    grid_for_record,
    truth_from_record,
)
from study.calibration.outcome import calibration_outcome
from study.identification.conventions import Conventions, get_conventions
from study.identification.indices import CRITERIA
from study.identification.jacobian import IdentificationJacobian
from study.selection import (
    BOUNDED_CRITERIA,
    Problem,
    SelectionResult,
    exhaustive_all,
    random_subsets,
    relaxation_bound,
    run_search,
)
from study.selection.subsets import evaluate_subsets

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CaseSpec:
    """One selection case: choose ``k`` of a pool of ``pool`` poses."""

    name: str
    pool: int
    k: int
    exhaustive: bool = False


@dataclass(frozen=True)
class ProtocolConfig:
    """Settings of a study run (defaults: the paper's protocol).

    Attributes
    ----------
    scenario : str
        Error budget of the simulated robot.
    seed : int
        Root seed.
    cases : tuple of CaseSpec
        The paper's case A (15 of 20, with exhaustive search) and case B (50 of 100).
    verification : int
        Independent verification poses (110 in the paper).
    random_subsets : int
        Random k-subsets of the baselines (10).
    random_trials : int
        Trials of each random search (10).
    random_iterations : tuple of int
        Subsets drawn per random-search trial (10 and 100).
    model : str
        Calibration model and columns of the blocks.
    conventions : Conventions
        Index conventions (printed with every index table); default the ``paper`` preset
        (metres, eigenvalues of JᵀJ), the one whose values match the paper's tables.
    noise_scale : float
        Scales every random measurement error.
    objective : {"unweighted", "weighted"}
        Calibration objective (see :func:`study.calibration.fit.calibrate`); default the
        paper's unweighted sum of squares.
    exact_time_limit : float
        Seconds each exact (branch-and-bound) search of O1, O3, O5 may take; 0 skips them.
    paper_only : bool
        Only what the paper did (criteria, elimination, random and exhaustive search; the
        full set, random subsets and elimination selections calibrated): no greedy,
        exchange, bounds or exact search. The population of :mod:`study.experiments.
        population` runs this.
    grid_points : int
        Accuracy grid points per joint (``grid_points**4`` poses).
    """

    scenario: str = "paper"
    seed: int = 0
    cases: tuple[CaseSpec, ...] = (CaseSpec("A", 20, 15, True), CaseSpec("B", 100, 50))
    verification: int = 110
    random_subsets: int = 10
    random_trials: int = 10
    random_iterations: tuple[int, ...] = (10, 100)
    model: str = "paper18"
    conventions: Conventions = field(default_factory=get_conventions)
    noise_scale: float = 1.0
    objective: str = PAPER_OBJECTIVE
    exact_time_limit: float = 30.0
    paper_only: bool = False
    grid_points: int = GRID_POINTS


@dataclass
class CalibrationRow:
    """One calibration of the study: which poses, and every error measure."""

    label: str
    method: str
    criterion: str
    ids: list[int]
    converged: bool
    initial: dict[str, float]
    final: dict[str, float]
    verification: dict[str, float]
    recovery: dict[str, float]
    true_accuracy: dict[str, float]

    def flat(self) -> dict[str, Any]:
        """One table row: RMS (mm, deg) initial/final/verification, recovery, accuracy."""
        return {
            "translation_initial_mm": self.initial["translation_mm"],
            "translation_final_mm": self.final["translation_mm"],
            "translation_verification_mm": self.verification["translation_mm"],
            "rotation_initial_deg": self.initial["rotation_deg"],
            "rotation_final_deg": self.final["rotation_deg"],
            "rotation_verification_deg": self.verification["rotation_deg"],
            "recovery_lengths_mm": self.recovery["lengths_mm"],
            "recovery_angles_deg": self.recovery["angles_deg"],
            "true_translation_mm": self.true_accuracy["translation_mm"],
            "true_rotation_deg": self.true_accuracy["rotation_deg"],
        }


@dataclass
class CaseResult:
    """Everything computed for one case."""

    spec: CaseSpec
    blocks: IdentificationJacobian
    pool: pd.DataFrame
    full_values: dict[str, float]
    baseline_subsets: np.ndarray
    baseline_values: np.ndarray
    elimination: dict[str, SelectionResult]
    random: dict[int, np.ndarray]
    random_subsets_best: dict[int, list[dict[str, list[int]]]]
    exhaustive: dict[str, SelectionResult] | None
    greedy: dict[str, SelectionResult]
    exchange: dict[str, SelectionResult]
    bounds: dict[str, float]
    calibrations: list[CalibrationRow] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    exact: dict[str, SelectionResult] = field(default_factory=dict)

    def exhaustive_results(self) -> dict[str, SelectionResult]:
        """:attr:`exhaustive`, or a one-line error for a case run without it."""
        if self.exhaustive is None:
            raise ValueError(f"case {self.spec.name} ran without exhaustive search")
        return self.exhaustive


@dataclass
class StudyResult:
    """A whole run: configuration, truth, verification set, cases and timings."""

    config: ProtocolConfig
    truth: TruthRecord
    verification: pd.DataFrame
    cases: list[CaseResult]
    seconds: dict[str, float]


def _calibration_row(label: str, method: str, criterion: str, ids: np.ndarray,
                     pool: pd.DataFrame, verification: tuple[np.ndarray, np.ndarray],
                     truth: TrueRobot, model: str, grid: AccuracyGrid,
                     objective: str) -> CalibrationRow:
    chosen = pool.iloc[np.sort(ids)]
    out = calibration_outcome(encoder_angles(chosen), measured_poses(chosen), model, objective,
                              verification, truth, grid)
    result = out.result
    return CalibrationRow(label, method, criterion, [int(i) for i in np.sort(ids)],
                          result.converged, result.initial.to_dict(), result.final.to_dict(),
                          out.verified().to_dict(), out.recovered(),
                          out.accuracy().to_dict())


def _random_search_trials(problem: Problem, k: int, iterations: int, trials: int,
                          rng: np.random.Generator) -> tuple[np.ndarray, list]:
    """Best value per criterion of ``trials`` random searches: ``(trials, 5)`` and subsets."""
    best = np.zeros((trials, len(CRITERIA)))
    chosen = []
    for t in range(trials):
        subsets = random_subsets(problem.n_poses, k, iterations, rng)
        values = evaluate_subsets(problem, subsets)
        keys = np.where(np.isnan(values), -np.inf, values)
        arg = np.argmax(keys, axis=0)
        best[t] = values[arg, np.arange(len(CRITERIA))]
        chosen.append({c: subsets[a].tolist() for c, a in zip(CRITERIA, arg, strict=True)})
    return best, chosen


def run_case(spec: CaseSpec, pool: pd.DataFrame, verification: pd.DataFrame,
             truth_record: TruthRecord, config: ProtocolConfig, rng_baseline: np.random.Generator,
             rng_search: np.random.Generator, grid: AccuracyGrid,
             progress: bool = False) -> CaseResult:
    """Selection and calibration of one case (see the module docstring)."""
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    blocks = config.conventions.blocks(encoder_angles(pool), config.model)
    problem = Problem(blocks.blocks, "O1", config.conventions.spectrum)
    problem.check_k(spec.k)
    full = evaluate_subsets(problem, np.arange(spec.pool)[None])[0]
    baseline = random_subsets(spec.pool, spec.k, config.random_subsets, rng_baseline)
    baseline_values = evaluate_subsets(problem, baseline)
    seconds["criteria"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    elim = {c: run_search(problem.with_criterion(c), spec.k, "elimination")
            for c in CRITERIA}
    seconds["elimination"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    random_best, random_sets = {}, {}
    for iterations in config.random_iterations:
        random_best[iterations], random_sets[iterations] = _random_search_trials(
            problem, spec.k, iterations, config.random_trials, rng_search)
    seconds["random search"] = time.perf_counter() - t0
    exhaustive = None
    if spec.exhaustive:
        t0 = time.perf_counter()
        exhaustive = exhaustive_all(problem, spec.k, progress=progress)
        seconds["exhaustive"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    greedy_results, exchange_results, bounds, exact = {}, {}, {}, {}
    if not config.paper_only:
        greedy_results = {c: run_search(problem.with_criterion(c), spec.k, "greedy")
                          for c in CRITERIA}
        exchange_results = {c: run_search(problem.with_criterion(c), spec.k, "exchange",
                                          start=elim[c].selected) for c in CRITERIA}
        bounds = {c: relaxation_bound(problem.with_criterion(c), spec.k)[0]
                  for c in BOUNDED_CRITERIA}
        seconds["greedy, exchange, bounds"] = time.perf_counter() - t0
    if config.exact_time_limit > 0 and not config.paper_only:
        t0 = time.perf_counter()
        exact = {c: run_search(problem.with_criterion(c), spec.k, "exact",
                               time_limit=config.exact_time_limit) for c in BOUNDED_CRITERIA}
        seconds["exact"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    jobs: list[tuple[str, str, str, np.ndarray]] = [("Full set", "full", "-",
                                                     np.arange(spec.pool))]
    jobs += [(f"Random {i + 1}", "random", "-", s) for i, s in enumerate(baseline)]
    for c in CRITERIA:
        jobs.append((f"{c} elimination", "elimination", c, elim[c].selected))
        if config.paper_only:
            continue
        if exhaustive is not None:
            jobs.append((f"{c} exhaustive", "exhaustive", c, exhaustive[c].selected))
        jobs.append((f"{c} greedy", "greedy", c, greedy_results[c].selected))
        jobs.append((f"{c} exchange", "exchange", c, exchange_results[c].selected))
    truth = truth_from_record(truth_record)
    verification_set = (encoder_angles(verification), measured_poses(verification))
    rows = []
    for label, method, crit, ids in tqdm(jobs, desc=f"case {spec.name}: calibrations",
                                         disable=not progress, leave=False):
        rows.append(_calibration_row(label, method, crit, ids, pool, verification_set,
                                     truth, config.model, grid, config.objective))
    seconds["calibration"] = time.perf_counter() - t0
    return CaseResult(spec, blocks, pool, dict(zip(CRITERIA, map(float, full), strict=True)),
                      baseline, baseline_values, elim, random_best, random_sets, exhaustive,
                      greedy_results, exchange_results, bounds, rows, seconds, exact)


def run_protocol(config: ProtocolConfig | None = None, progress: bool = False) -> StudyResult:
    """Run the whole study (both cases on one true robot)."""
    config = config or ProtocolConfig()
    seconds: dict[str, float] = {}
    # the robot and its data use the root seed itself, so that seed S is the same robot (and
    # the same first pool) as `python -m study simulate --seed S`
    _, baseline_seq, search_seq = np.random.SeedSequence(config.seed).spawn(3)
    t0 = time.perf_counter()
    sizes = [c.pool for c in config.cases] + [config.verification]
    tables, truth = simulate_pools(config.scenario, sizes, config.seed, config.noise_scale)
    truth = truth.with_extra(study_seed=config.seed)
    seconds["simulate"] = time.perf_counter() - t0
    verification = tables[-1]
    t0 = time.perf_counter()
    grid = grid_for_record(truth, config.grid_points)
    seconds["accuracy grid"] = time.perf_counter() - t0
    rng_baseline = np.random.default_rng(baseline_seq)
    rng_search = np.random.default_rng(search_seq)
    cases = []
    for spec, pool in zip(config.cases, tables[:-1], strict=True):
        t0 = time.perf_counter()
        cases.append(run_case(spec, pool, verification, truth, config, rng_baseline,
                              rng_search, grid, progress))
        seconds[f"case {spec.name}"] = time.perf_counter() - t0
    return StudyResult(config, truth, verification, cases, seconds)
