"""One Monte-Carlo trial: a fresh true robot, pool and noise; every selection calibrated.

Each trial draws its own true robot, pool, verification poses, noise and random baselines
from ``SeedSequence(seed).spawn(trials)[i]`` (child ``i`` does not depend on how many trials
are run, so a study can be extended), selects poses with every requested criterion and
search, calibrates each selection, and returns one row per method x criterion with the
trial's seed and every error measure. Rows are pure functions of the trial seed, so local
processes, one process or a Dask cluster give the same bytes.

:class:`TrialSpec` is the paper's question (criteria against random choice at one ``k``),
:class:`SweepSpec` the k-sweep (accuracy against the number of poses).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from sim.errors import RankDeficientError
from study.calibration import DEFAULT_OBJECTIVE
from study.choices import CASES as CASES
from study.identification.conventions import Conventions, get_conventions
from study.selection import check_search

#: A selection rule: ``rule(blocks (n, 6, p), k, rng) -> k pose positions``.
SelectionRule = Callable[[np.ndarray, int, np.random.Generator], Iterable[int]]



@dataclass(frozen=True)
class TrialSpec:
    """What one trial does (everything but its seed).

    Attributes
    ----------
    scenario : str
        Error budget of the simulated robots.
    pool, k : int
        Choose ``k`` of a pool of ``pool`` poses.
    verification : int
        Independent verification poses per trial.
    criteria : tuple of str
        Indices used by the searches.
    searches : tuple of str
        ``elimination``, ``random`` (best of ``random_iterations`` subsets), ``exhaustive``,
        ``greedy``, ``exchange`` (from the elimination result).
    random_iterations : int
        Subsets drawn by the random search.
    model : str
        Calibration model.
    conventions : tuple of Conventions
        Index conventions; every selection is made under each, on the same robot, pool,
        noise and random baseline (rows carry a ``conventions`` column).
    objective : str
        Calibration objective: ``weighted`` (default: on the clean scenario the paper's
        ``unweighted`` sum of squares in metres and radians is dominated by the rotation rows
        and makes the true accuracy about 7 times worse; on the paper scenario both give the
        same numbers) or ``unweighted``.
    grid_points : int
        Accuracy grid points per joint (``grid_points**4`` poses).
    rules : tuple of str
        Names of extra selection rules registered with :func:`register_rule`.
    """

    scenario: str = "paper"
    pool: int = 20
    k: int = 15
    verification: int = 110
    criteria: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
    searches: tuple[str, ...] = ("elimination", "random", "exhaustive")
    random_iterations: int = 100
    model: str = "paper18"
    conventions: tuple[Conventions, ...] = field(default_factory=lambda: (get_conventions(),))
    objective: str = DEFAULT_OBJECTIVE
    grid_points: int = 4
    rules: tuple[str, ...] = ()

    def check(self) -> None:
        """Raise a one-line error for impossible settings."""
        from sim.scenarios import get_scenario
        from study.calibration import OBJECTIVES
        from study.identification.indices import check_criterion

        get_scenario(self.scenario)
        _check_conventions(self.conventions)
        if self.objective not in OBJECTIVES:
            raise ValueError(f"unknown objective {self.objective!r}; choose one of "
                             f"{list(OBJECTIVES)}")
        for c in self.criteria:
            check_criterion(c)
        for search in self.searches:
            check_search(search)
        if not 1 <= self.k <= self.pool:
            raise ValueError(f"k={self.k} must be between 1 and the pool size {self.pool}")
        missing = [r for r in self.rules if r not in RULES]
        if missing:
            raise ValueError(f"selection rule(s) {missing} not registered; call "
                             "study.experiments.trials.register_rule(name, function) first")

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows of one trial (see :func:`run_trial`)."""
        return run_trial(trial, seed, self)


#: Extra selection rules by name (see :func:`register_rule`).
RULES: dict[str, SelectionRule] = {}


def register_rule(name: str, rule: SelectionRule) -> None:
    """Make a selection rule available to trials under ``name``.

    The rule is called as ``rule(blocks, k, rng)`` with the pool's blocks
    ``(pool, 6, n_params)`` at nominal parameters, the subset size and the trial's own
    Generator, and returns ``k`` distinct pose positions. For process pools the rule must be
    importable (defined at module level); register it at import time of that module.
    """
    RULES[name] = rule


def _check_conventions(conventions: object) -> None:
    if not isinstance(conventions, tuple) or not conventions or not all(
            isinstance(c, Conventions) for c in conventions):
        raise ValueError("conventions must be a non-empty tuple of Conventions (study."
                         "identification.conventions), e.g. (get_conventions('paper'),)")
    labels = [c.label for c in conventions]
    if len(set(labels)) != len(labels):
        raise ValueError(f"conventions repeat: {labels}; give each once")


def trial_sequence(seed: int, trial: int) -> np.random.SeedSequence:
    """Trial ``trial``'s seed sequence under root seed ``seed``.

    Child ``trial`` of ``SeedSequence(seed)``, i.e. ``SeedSequence(seed).spawn(n)[trial]``
    for any ``n > trial``: a trial's draws depend on the root seed and its index only, so
    trials can run in any order, on any worker, and be resumed.
    """
    return np.random.SeedSequence(seed, spawn_key=(trial,))


def _row(trial: int, seed: int, conventions: str, method: str, criterion: str, value: float,
         calibration: dict[str, float]) -> dict[str, Any]:
    return {"trial": trial, "trial_seed": seed, "conventions": conventions, "method": method,
            "criterion": criterion, "criterion_value": value, **calibration}


def run_trial(trial: int, entropy: int, spec: TrialSpec) -> list[dict[str, Any]]:
    """One trial: rows for the random baseline and every method x criterion.

    Parameters
    ----------
    trial : int
        Trial index (child ``trial`` of the study's SeedSequence).
    entropy : int
        The study's root seed.
    spec : TrialSpec
        What the trial does.

    Returns
    -------
    list of dict
        One row per (method, criterion); ``method="random selection"`` with
        ``criterion="-"`` is the baseline every other row is paired with.
    """
    from study.selection.subsets import threads_limited_to

    with threads_limited_to(1):            # one trial per core: no nested threads
        return _trial_rows(trial, entropy, spec)


def _trial_rows(trial: int, entropy: int, spec: TrialSpec) -> list[dict[str, Any]]:
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import simulate_pools
    from study.calibration.accuracy import grid_for_record, truth_from_record
    from study.calibration.outcome import calibration_outcome
    from study.selection import Problem, SelectionResult, exhaustive_all, run_search

    sequence = trial_sequence(entropy, trial)
    data_seq, baseline_seq, search_seq, rule_seq = sequence.spawn(4)
    data_seed = int(data_seq.generate_state(1)[0])
    (pool, verification), record = simulate_pools(spec.scenario,
                                                  [spec.pool, spec.verification], data_seed)
    grid = grid_for_record(record, spec.grid_points)
    truth = truth_from_record(record)
    q_ver, T_ver = encoder_angles(verification), measured_poses(verification)
    q_pool = encoder_angles(pool)
    cache: dict[tuple[int, ...], dict[str, float]] = {}

    def evaluate(ids: Iterable[int]) -> dict[str, float]:
        key = tuple(sorted(int(i) for i in ids))
        if key not in cache:
            chosen = pool.iloc[list(key)]
            out = calibration_outcome(encoder_angles(chosen), measured_poses(chosen),
                                      spec.model, spec.objective, (q_ver, T_ver), truth, grid)
            result, ver, acc, rec = out.result, out.verified(), out.accuracy(), \
                out.recovered()
            cache[key] = {"converged": bool(result.converged),
                          "final_translation_mm": result.final.translation_mm,
                          "final_rotation_deg": result.final.rotation_deg,
                          "verification_translation_mm": ver.translation_mm,
                          "verification_rotation_deg": ver.rotation_deg,
                          "true_translation_mm": acc.translation_mm,
                          "true_rotation_deg": acc.rotation_deg,
                          "recovery_lengths_mm": rec["lengths_mm"],
                          "recovery_angles_deg": rec["angles_deg"],
                          "model_error_translation_mm": out.model_error.translation_mm
                          if out.model_error is not None else float("nan")}
        return cache[key]

    rows = []
    baseline = np.sort(np.random.default_rng(baseline_seq).choice(spec.pool, spec.k,
                                                                   replace=False))
    rows.append(_row(trial, data_seed, "-", "random selection", "-", float("nan"),
                     evaluate(baseline)))
    first_blocks = None
    for conv in spec.conventions:
        problem = Problem(conv.blocks(q_pool, spec.model).blocks, "O1", conv.spectrum)
        first_blocks = problem.blocks if first_blocks is None else first_blocks
        # the same random draws under every convention: a fresh Generator of one stream
        search_rng = np.random.default_rng(search_seq)
        exhaustive = (exhaustive_all(problem, spec.k, tuple(spec.criteria))
                      if "exhaustive" in spec.searches else None)
        for criterion in spec.criteria:
            pc = problem.with_criterion(criterion)
            results: dict[str, SelectionResult] = {}
            for search in spec.searches:
                if search == "exhaustive":          # one pass served every criterion
                    assert exhaustive is not None
                    results[search] = exhaustive[criterion.upper()]
                    continue
                options: dict[str, Any] = {}
                if search == "exchange":            # from elimination's subset
                    options["start"] = (results["elimination"] if "elimination" in results
                                        else run_search(pc, spec.k, "elimination")).selected
                results[search] = run_search(pc, spec.k, search, rng=search_rng,
                                             iterations=spec.random_iterations, **options)
            for search, result in results.items():
                rows.append(_row(trial, data_seed, conv.label, search, criterion.upper(),
                                 float(result.value), evaluate(result.selected)))
    rule_rng = np.random.default_rng(rule_seq)
    first, blocks = spec.conventions[0], first_blocks     # rules see the first convention
    assert blocks is not None
    for name in spec.rules:
        ids = np.array([int(i) for i in RULES[name](blocks, spec.k, rule_rng)], dtype=np.int64)
        if ids.size != spec.k or np.unique(ids).size != spec.k or ids.min() < 0 or \
                ids.max() >= spec.pool:
            raise ValueError(f"selection rule {name!r} must return {spec.k} distinct positions "
                             f"in [0, {spec.pool}), got {ids.tolist()}")
        value = Problem(blocks, "O1", first.spectrum).value_of(ids)[0]
        rows.append(_row(trial, data_seed, first.label, name, "O1", float(value),
                         evaluate(ids)))
    return rows


SWEEP_KS = (4, 5, 6, 8, 10, 15, 20, 30, 50, 75, 100)
"""The k values of a sweep when none are given (robots cut it to their own minimum)."""


@dataclass(frozen=True)
class SweepSpec:
    """A k-sweep trial: true accuracy against the number of poses.

    From one pool of ``pool`` poses, nested subsets for every ``k`` in ``ks``: a random
    order (random selection) and each criterion's elimination order (one elimination run
    gives every k). Each subset is calibrated and scored.
    """

    scenario: str = "paper"
    pool: int = 200
    ks: tuple[int, ...] = SWEEP_KS
    verification: int = 110
    criteria: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
    model: str = "paper18"
    conventions: tuple[Conventions, ...] = field(default_factory=lambda: (get_conventions(),))
    objective: str = DEFAULT_OBJECTIVE
    grid_points: int = 4

    def check(self) -> None:
        """Raise a one-line error for impossible settings."""
        TrialSpec(self.scenario, self.pool, max(self.ks), self.verification, self.criteria,
                  ("elimination",), model=self.model, conventions=self.conventions,
                  objective=self.objective).check()
        from sim.parameters import get_model

        p = get_model(self.model).n_parameters
        if min(self.ks) * 6 < p:
            raise ValueError(f"smallest k {min(self.ks)} cannot identify {p} parameters; "
                             f"start the sweep at k >= {-(-p // 6)}")

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows (trial, k, method, criterion, errors) of one sweep trial."""
        from sim.dataset import encoder_angles, measured_poses
        from sim.simulate import simulate_pools
        from study.calibration.accuracy import grid_for_record
        from study.selection import Problem, elimination

        sequence = trial_sequence(seed, trial)
        data_seq, order_seq = sequence.spawn(2)
        data_seed = int(data_seq.generate_state(1)[0])
        (pool, verification), record = simulate_pools(self.scenario,
                                                      [self.pool, self.verification],
                                                      data_seed)
        grid = grid_for_record(record, self.grid_points)
        q_ver, T_ver = encoder_angles(verification), measured_poses(verification)
        q_pool = encoder_angles(pool)
        orders = {("-", "random selection", "-"): np.random.default_rng(order_seq).permutation(
            self.pool)}
        kmin = min(self.ks)
        for conv in self.conventions:
            problem = Problem(conv.blocks(q_pool, self.model).blocks, "O1", conv.spectrum)
            for criterion in self.criteria:
                result = elimination(problem.with_criterion(criterion), kmin)
                # keep-order: the last removed is the most valuable among the removed
                orders[(conv.label, "elimination", criterion)] = np.concatenate(
                    [result.selected, np.array(result.order[::-1], dtype=int)])
        rows = []
        cache: dict[tuple[int, ...], dict[str, Any]] = {}
        for (conv_label, method, criterion), order in orders.items():
            for k in self.ks:
                ids = np.sort(order[:k])
                score = self._score(tuple(int(i) for i in ids), pool, q_ver, T_ver, grid,
                                    cache)
                rows.append({"trial": trial, "trial_seed": data_seed, "k": int(k),
                             "conventions": conv_label, "method": method,
                             "criterion": criterion, **score})
        return rows

    def _score(self, ids: tuple[int, ...], pool: pd.DataFrame, q_ver: np.ndarray,
               T_ver: np.ndarray, grid: Any, cache: dict) -> dict[str, Any]:
        """Calibrate one subset and score it (cached: conventions often pick the same)."""
        from sim.dataset import encoder_angles, measured_poses
        from study.calibration import accuracy_only
        from study.calibration.outcome import calibration_outcome

        if ids in cache:
            return cache[ids]
        chosen = pool.iloc[list(ids)]
        row = {"identifiable": True, "converged": False,
               "verification_translation_mm": float("nan"),
               "verification_rotation_deg": float("nan"),
               "true_translation_mm": float("nan"), "true_rotation_deg": float("nan")}
        try:
            with accuracy_only():      # the sweep scores accuracy only
                out = calibration_outcome(encoder_angles(chosen), measured_poses(chosen),
                                          self.model, self.objective, (q_ver, T_ver),
                                          grid=grid)
        except RankDeficientError:     # recorded, not hidden
            row["identifiable"] = False
            cache[ids] = row
            return row
        row.update({"converged": bool(out.result.converged),
                    "verification_translation_mm": out.verified().translation_mm,
                    "verification_rotation_deg": out.verified().rotation_deg,
                    "true_translation_mm": out.accuracy().translation_mm,
                    "true_rotation_deg": out.accuracy().rotation_deg})
        cache[ids] = row
        return row
