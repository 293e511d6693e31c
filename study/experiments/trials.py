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

from study.calibration import DEFAULT_OBJECTIVE
from study.choices import ACCURACY_CRITERIA, WORST_CASE_CRITERIA
from study.choices import CASES as CASES
from study.experiments.searched import searched, task_searched
from study.experiments.worlds import (
    PlatformSpec,
    RobotSpec,
    SimulatedWorld,
    TrialWorld,
)
from study.identification.conventions import Conventions, get_conventions
from study.selection import check_search

#: The task-space criteria a trial selects by besides the indices (mean and worst error).
TASK_CRITERIA: tuple[str, ...] = (*ACCURACY_CRITERIA, *WORST_CASE_CRITERIA)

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
        Accuracy grid points per joint (``grid_points**4`` poses; the platform's).
    rules : tuple of str
        Names of extra selection rules registered with :func:`register_rule`.
    robot : RobotSpec, optional
        A URDF/MJCF serial robot instead of the platform (its calibration is on its base
        set, so ``model`` and ``grid_points`` do not apply; defaults a serial study usually
        takes are :data:`~study.experiments.worlds.ROBOT_DEFAULTS`).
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
    robot: RobotSpec | None = None

    def check(self) -> None:
        """Raise a one-line error for impossible settings (and load a robot file once)."""
        from sim.scenarios import get_scenario
        from study.calibration import OBJECTIVES
        from study.identification.indices import check_criterion

        get_scenario(self.scenario)
        _check_conventions(self.conventions)
        if self.objective not in OBJECTIVES:
            raise ValueError(f"unknown objective {self.objective!r}; choose one of "
                             f"{list(OBJECTIVES)}")
        for c in self.criteria:
            if c.upper() not in TASK_CRITERIA:
                check_criterion(c)
        for search in self.searches:
            check_search(search)
        if "GA" in {c.upper() for c in self.criteria}:
            from study.selection.worst_case import check_trial_searches

            check_trial_searches(self.searches)
        if "exhaustive" in self.searches and self.pool > 30:
            raise ValueError(f"exhaustive search is not feasible for a pool of {self.pool}; "
                             "drop it from the searches")
        if not 1 <= self.k <= self.pool:
            raise ValueError(f"k={self.k} must be between 1 and the pool size {self.pool}")
        if self.robot is not None:
            self.robot.check_k(self.k)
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


def make_world(spec: TrialSpec | SweepSpec, data_seq: np.random.SeedSequence) -> TrialWorld:
    """The trial's world from its data stream: the platform's or ``spec.robot``'s."""
    robot = spec.robot or PlatformSpec(spec.model, spec.grid_points)
    return SimulatedWorld(robot, spec.scenario, spec.pool, spec.verification, spec.objective,
                          data_seq)


def _trial_rows(trial: int, entropy: int, spec: TrialSpec) -> list[dict[str, Any]]:
    sequence = trial_sequence(entropy, trial)
    data_seq, baseline_seq, search_seq, rule_seq = sequence.spawn(4)
    data_seed = int(data_seq.generate_state(1)[0])
    world = make_world(spec, data_seq)
    return selection_rows(world, trial, data_seed, (baseline_seq, search_seq, rule_seq),
                          spec.pool, spec.k, spec.conventions, spec.criteria, spec.searches,
                          spec.random_iterations, spec.rules)


def selection_rows(world: TrialWorld, trial: int, data_seed: int,
                   streams: tuple[np.random.SeedSequence, ...], pool: int, k: int,
                   conventions: tuple[Conventions, ...], criteria: tuple[str, ...],
                   searches: tuple[str, ...], random_iterations: int,
                   rules: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """The rows of one selection trial on any robot's world.

    Parameters
    ----------
    world : TrialWorld
        The trial's robot, pool and scoring.
    trial, data_seed : int
        The trial's index and the seed of its world (both in every row).
    streams : tuple of SeedSequence
        The random baseline's, the searches' and (with ``rules``) the rules' streams.
    pool, k : int
        Choose ``k`` of ``pool`` positions.
    conventions, criteria, searches, random_iterations, rules
        As :class:`TrialSpec`.

    Returns
    -------
    list of dict
        The random baseline first (``method="random selection"``, ``criterion="-"``),
        then every convention x criterion x search, then the rules.
    """
    from study.selection import Problem, exhaustive_all

    index_criteria = tuple(c for c in criteria if c.upper() not in TASK_CRITERIA)
    task = {c.upper() for c in criteria} - {c.upper() for c in index_criteria}
    baseline_seq, search_seq = streams[0], streams[1]
    rows = []
    baseline = np.sort(np.random.default_rng(baseline_seq).choice(pool, k, replace=False))
    rows.append(_row(trial, data_seed, "-", "random selection", "-", float("nan"),
                     world.evaluate(baseline)))
    first_blocks = None
    for conv in conventions:
        problem = Problem(world.blocks(conv), "O1", conv.spectrum)
        first_blocks = problem.blocks if first_blocks is None else first_blocks
        # the same random draws under every convention: a fresh Generator of one stream
        search_rng = np.random.default_rng(search_seq)
        exhaustive = (exhaustive_all(problem, k, index_criteria)
                      if "exhaustive" in searches and index_criteria else None)
        for criterion in index_criteria:
            pc = problem.with_criterion(criterion)
            results = searched(pc, k, searches, search_rng, random_iterations,
                                None if exhaustive is None else exhaustive[criterion.upper()])
            for search, result in results.items():
                rows.append(_row(trial, data_seed, conv.label, search, criterion.upper(),
                                 float(result.value), world.evaluate(result.selected)))
    design = world.accuracy_design() if task else None
    for name in (c for c in TASK_CRITERIA if c in task):
        assert design is not None
        found = task_searched(name, design, k, searches, search_seq, random_iterations)
        for conv in conventions:          # IA and GA do not depend on the conventions
            for search, result in found.items():
                rows.append(_row(trial, data_seed, conv.label, search, name,
                                 design.rms_of(result.value), world.evaluate(result.selected)))
    if not rules:
        return rows
    rule_rng = np.random.default_rng(streams[2])
    first, blocks = conventions[0], first_blocks     # rules see the first convention
    assert blocks is not None
    for name in rules:
        ids = np.array([int(i) for i in RULES[name](blocks, k, rule_rng)], dtype=np.int64)
        if ids.size != k or np.unique(ids).size != k or ids.min() < 0 or ids.max() >= pool:
            raise ValueError(f"selection rule {name!r} must return {k} distinct positions "
                             f"in [0, {pool}), got {ids.tolist()}")
        value = Problem(blocks, "O1", first.spectrum).value_of(ids)[0]
        rows.append(_row(trial, data_seed, first.label, name, "O1", float(value),
                         world.evaluate(ids)))
    return rows


def sweep_rows(world: TrialWorld, trial: int, data_seed: int,
               order_seq: np.random.SeedSequence, pool: int, ks: tuple[int, ...],
               conventions: tuple[Conventions, ...], criteria: tuple[str, ...],
               ) -> list[dict[str, Any]]:
    """The rows of one k-sweep trial on any robot's world.

    From the pool, nested subsets for every ``k`` in ``ks``: a random order (random
    selection, from ``order_seq``) and each convention x criterion's elimination order (one
    elimination run gives every k); each subset scored by ``world.score_sweep``.
    """
    from study.selection import Problem, elimination

    orders = {("-", "random selection", "-"): np.random.default_rng(order_seq).permutation(
        pool)}
    kmin = min(ks)
    for conv in conventions:
        problem = Problem(world.blocks(conv), "O1", conv.spectrum)
        for criterion in criteria:
            result = elimination(problem.with_criterion(criterion), kmin)
            # keep-order: the last removed is the most valuable among the removed
            orders[(conv.label, "elimination", criterion)] = np.concatenate(
                [result.selected, np.array(result.order[::-1], dtype=int)])
    rows = []
    for (conv_label, method, criterion), order in orders.items():
        for k in ks:
            rows.append({"trial": trial, "trial_seed": data_seed, "k": int(k),
                         "conventions": conv_label, "method": method,
                         "criterion": criterion, **world.score_sweep(np.sort(order[:k]))})
    return rows


SWEEP_KS = (4, 5, 6, 8, 10, 15, 20, 30, 50, 75, 100)
"""The k values of a sweep when none are given (robots cut it to their own minimum)."""


def default_sweep_ks(pool: int, minimum: int) -> tuple[int, ...]:
    """The k values of a sweep when the user gives none.

    :data:`SWEEP_KS` cut to ``minimum <= k <= pool``, with ``minimum`` itself first and
    ``pool`` last when the list holds neither, so a robot of any rank gets a sweep that
    starts where calibration becomes possible.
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
class SweepSpec:
    """A k-sweep trial: true accuracy against the number of poses.

    From one pool of ``pool`` poses, nested subsets for every ``k`` in ``ks``: a random
    order (random selection) and each criterion's elimination order (one elimination run
    gives every k). Each subset is calibrated and scored. ``robot``: a serial robot instead
    of the platform, as :class:`TrialSpec`.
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
    robot: RobotSpec | None = None

    def check(self) -> None:
        """Raise a one-line error for impossible settings."""
        if not self.ks or min(self.ks) < 1 or max(self.ks) > self.pool:
            raise ValueError(f"every k must be between 1 and the pool size {self.pool}, got "
                             f"{list(self.ks)}")
        TrialSpec(self.scenario, self.pool, min(self.ks), self.verification, self.criteria,
                  ("elimination",), model=self.model, conventions=self.conventions,
                  objective=self.objective, robot=self.robot).check()
        if self.robot is None:
            from sim.parameters import get_model

            p = get_model(self.model).n_parameters
            if min(self.ks) * 6 < p:
                raise ValueError(f"smallest k {min(self.ks)} cannot identify {p} parameters; "
                                 f"start the sweep at k >= {-(-p // 6)}")

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows (trial, k, method, criterion, errors) of one sweep trial."""
        from study.selection.subsets import threads_limited_to

        data_seq, order_seq = trial_sequence(seed, trial).spawn(2)
        data_seed = int(data_seq.generate_state(1)[0])
        with threads_limited_to(1):            # one trial per core: no nested threads
            world = make_world(self, data_seq)
            return sweep_rows(world, trial, data_seed, order_seq, self.pool, self.ks,
                              self.conventions, self.criteria)
