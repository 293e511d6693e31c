"""The paper's study over a population of simulated robots, not one.

One robot is one draw from the error budget; the paper's prototype was one draw whose errors
nobody knows. So the headline numbers are distributions: :class:`PopulationSpec` runs the
paper's own protocol (``ProtocolConfig(paper_only=True)``: criteria, elimination, random
and exhaustive search, the full set, random subsets and elimination selections calibrated
and verified) on robots ``seed + 1 .. seed + N`` (robot ``S`` is ``reproduce --seed S``),
one robot per trial, in processes or on Dask like a Monte-Carlo. :func:`summarise` gives
each Table 8 number's distribution with the paper's percentile in it, the 108-number
statistic per robot, and how often each of the paper's qualitative findings holds
(:data:`FINDINGS`).

"Significantly better than random" (one robot, one case): a criterion's selection has a
verification translation RMS below the 10 random subsets' mean by more than the one-sided
5 % prediction bound, ``mean - t(0.95, 9) * sd * sqrt(1 + 1/10)``: the criterion's one
subset is compared with the distribution of random subsets, as the paper compared its
selections with its random baseline.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from study.calibration import PAPER_OBJECTIVE
from study.identification.conventions import Conventions, get_conventions
from study.identification.indices import CRITERIA

#: Default population size of ``reproduce``.
DEFAULT_ROBOTS = 100
#: Table 8's six full-set numbers: (key, case-A table column, paper value).
TABLE8 = (("translation_initial_mm", 0, 0), ("translation_final_mm", 0, 1),
          ("translation_verification_mm", 0, 2), ("rotation_initial_deg", 1, 0),
          ("rotation_final_deg", 1, 1), ("rotation_verification_deg", 1, 2))
#: The paper's qualitative findings, and whether each held for the paper's prototype.
FINDINGS: dict[str, str] = {
    "A_elimination_equals_exhaustive": "case A: elimination finds the exhaustive optimum "
                                       "for all five criteria",
    "A_no_criterion_better_than_random": "case A: no criterion's selection significantly "
                                         "better than random (verification translation)",
    "B_no_criterion_better_than_random": "case B: no criterion's selection significantly "
                                         "better than random (verification translation)",
    "A_criteria_below_random_average": "case A: every criterion's verification translation "
                                       "below the random average",
    "B_criteria_not_below_random_average": "case B: every criterion's verification "
                                           "translation at or above the random average",
    "B_full_set_above_random_average": "case B: the full set of 100 verifies worse "
                                       "(translation) than the random average of 50",
    "A_O5_lowest_verification": "case A: O5's selection has the lowest verification "
                                "translation of the criteria",
    "B_O3_lowest_verification": "case B: O3's selection has the lowest verification "
                                "translation of the criteria",
    "A_verification_above_final_translation": "case A, full set: verification translation "
                                              "above final",
    "A_verification_above_final_rotation": "case A, full set: verification rotation above "
                                           "final",
}


@dataclass(frozen=True)
class PopulationSpec:
    """The paper's protocol on one robot per trial (a ``StudySpec`` of the runners).

    Attributes
    ----------
    scenario : str
        Error budget the robots are drawn from.
    conventions : Conventions
        Index conventions of the selection.
    model : str
        Calibration model.
    objective : str
        Calibration objective.
    grid_points : int
        Accuracy grid points per joint (4: 256 poses, as the Monte-Carlo).
    """

    scenario: str = "paper"
    conventions: Conventions = field(default_factory=get_conventions)
    model: str = "paper18"
    objective: str = PAPER_OBJECTIVE
    grid_points: int = 4

    def check(self) -> None:
        """Refuse unknown scenarios and models in one line."""
        from sim.parameters import get_model
        from sim.scenarios import get_scenario

        get_scenario(self.scenario)
        get_model(self.model)

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """One robot (seed ``seed + 1 + trial``): its numbers as one flat row."""
        from study.experiments.protocol import ProtocolConfig, run_protocol
        from study.selection.subsets import threads_limited_to

        robot = seed + 1 + trial
        with threads_limited_to(1):               # one robot per core: no nested threads
            study = run_protocol(ProtocolConfig(
                scenario=self.scenario, seed=robot, conventions=self.conventions,
                model=self.model, objective=self.objective, exact_time_limit=0.0,
                paper_only=True, grid_points=self.grid_points))
        return [robot_row(study)]


def robot_row(study: Any) -> dict[str, Any]:
    """The numbers of one robot's paper-only study (see :class:`PopulationSpec`)."""
    from study.experiments.paper_comparison import (
        baseline_calibration,
        calibration_vs_paper,
        elimination_equals_exhaustive,
        rows_of,
    )

    row: dict[str, Any] = {"seed": int(study.config.seed)}
    for case in study.cases:
        name = case.spec.name
        full = rows_of(case, "full")[0]
        if name == "A":
            base = baseline_calibration(case).iloc[0]
            for key, _, _ in TABLE8:
                part, stage = key.split("_")[:2]
                unit = "mm" if part == "translation" else "deg"
                label = f"{'Transl.' if part == 'translation' else 'Rot.'} {stage} ({unit})"
                row[key] = float(base[label])
            row["A_true_translation_mm"] = full.true_accuracy["translation_mm"]
            row["A_true_rotation_deg"] = full.true_accuracy["rotation_deg"]
            same = elimination_equals_exhaustive(case)
            for c in CRITERIA:
                row[f"A_{c}_elimination_equals_exhaustive"] = bool(same[c])
        row[f"{name}_full_verification_mm"] = full.verification["translation_mm"]
        random = np.array([r.verification["translation_mm"] for r in rows_of(case, "random")])
        row[f"{name}_random_mean_mm"] = float(random.mean())
        row[f"{name}_random_sd_mm"] = float(random.std(ddof=1))
        for r in rows_of(case, "elimination"):
            row[f"{name}_{r.criterion}_verification_mm"] = r.verification["translation_mm"]
    stat = calibration_vs_paper(study)
    row["stat108_median_ratio"] = stat["median_ratio"]
    row["stat108_within_25_percent"] = stat["within_25_percent"]
    row["stat108_within_30_percent"] = stat["within_30_percent"]
    return row


def _better_than_random(row: dict[str, Any], case: str, subsets: int = 10) -> list[bool]:
    bound = (row[f"{case}_random_mean_mm"] - stats.t.ppf(0.95, subsets - 1)
             * row[f"{case}_random_sd_mm"] * np.sqrt(1 + 1 / subsets))
    return [row[f"{case}_{c}_verification_mm"] < bound for c in CRITERIA]


def _lowest(row: dict[str, Any], case: str) -> str:
    return min(CRITERIA, key=lambda c: row[f"{case}_{c}_verification_mm"])


def findings_of(row: dict[str, Any]) -> dict[str, bool]:
    """Whether each of :data:`FINDINGS` holds for one robot's row."""
    crit_a = [row[f"A_{c}_verification_mm"] for c in CRITERIA]
    crit_b = [row[f"B_{c}_verification_mm"] for c in CRITERIA]
    return {
        "A_elimination_equals_exhaustive": all(row[f"A_{c}_elimination_equals_exhaustive"]
                                               for c in CRITERIA),
        "A_no_criterion_better_than_random": not any(_better_than_random(row, "A")),
        "B_no_criterion_better_than_random": not any(_better_than_random(row, "B")),
        "A_criteria_below_random_average": all(v < row["A_random_mean_mm"] for v in crit_a),
        "B_criteria_not_below_random_average": all(v >= row["B_random_mean_mm"]
                                                   for v in crit_b),
        "B_full_set_above_random_average": row["B_full_verification_mm"]
        > row["B_random_mean_mm"],
        "A_O5_lowest_verification": _lowest(row, "A") == "O5",
        "B_O3_lowest_verification": _lowest(row, "B") == "O3",
        "A_verification_above_final_translation": row["translation_verification_mm"]
        > row["translation_final_mm"],
        "A_verification_above_final_rotation": row["rotation_verification_deg"]
        > row["rotation_final_deg"],
    }


def percentile_of(values: np.ndarray, value: float) -> float:
    """Share of ``values`` below ``value`` (ties count half), in percent."""
    values = np.asarray(values, dtype=float)
    return float(100 * (np.mean(values < value) + 0.5 * np.mean(values == value)))


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The population block of ``summary.json`` from one row per robot.

    Returns
    -------
    dict
        ``{n_robots, seeds, table8 {quantity: {median, p05, p95, paper, paper_percentile}},
        stat108 {median_of_medians, min, max, within_25_percent_median},
        qualitative {finding: share}, lowest_verification {case: {criterion: share}},
        elimination_equals_exhaustive {criterion: share}, true_accuracy_full_set_a {...}}``;
        shares are fractions in [0, 1], percentiles in percent.
    """
    from study.experiments import paper_values

    if not rows:
        raise ValueError("a population needs at least one robot; use --robots N with N >= 1")
    rows = sorted(rows, key=lambda r: r["seed"])
    paper = paper_values.CALIBRATION["A"]["Full set"]
    table8 = {}
    for key, part, stage in TABLE8:
        values = np.array([r[key] for r in rows], dtype=float)
        table8[key] = {"median": float(np.median(values)),
                       "p05": float(np.percentile(values, 5)),
                       "p95": float(np.percentile(values, 95)),
                       "paper": float(paper[part][stage]),
                       "paper_percentile": percentile_of(values, paper[part][stage])}
    medians = np.array([r["stat108_median_ratio"] for r in rows], dtype=float)
    within = np.array([r["stat108_within_25_percent"] for r in rows], dtype=float)
    held = [findings_of(r) for r in rows]
    true_t = np.array([r["A_true_translation_mm"] for r in rows], dtype=float)
    true_r = np.array([r["A_true_rotation_deg"] for r in rows], dtype=float)
    return {
        "n_robots": len(rows), "seeds": [rows[0]["seed"], rows[-1]["seed"]],
        "table8": table8,
        "stat108": {"median_of_medians": float(np.median(medians)),
                    "min": float(medians.min()), "max": float(medians.max()),
                    "within_25_percent_median": float(np.median(within)),
                    "within_25_percent_min": float(within.min()),
                    "within_25_percent_max": float(within.max())},
        "qualitative": {k: float(np.mean([h[k] for h in held])) for k in FINDINGS},
        "lowest_verification": {case: {c: float(np.mean([_lowest(r, case) == c for r in rows]))
                                       for c in CRITERIA} for case in ("A", "B")},
        "elimination_equals_exhaustive": {
            c: float(np.mean([r[f"A_{c}_elimination_equals_exhaustive"] for r in rows]))
            for c in CRITERIA},
        "true_accuracy_full_set_a": {
            "translation_mm_median": float(np.median(true_t)),
            "rotation_deg_median": float(np.median(true_r))},
    }


def run_population(spec: PopulationSpec, robots: int, seed: int = 0, workers: int = 1,
                   dask: str | None = None, progress: bool = False) -> list[dict[str, Any]]:
    """One row per robot, robots ``seed + 1 .. seed + robots``, in any order of arrival.

    Parameters
    ----------
    spec : PopulationSpec
        What each robot runs.
    robots : int
        Population size (>= 1).
    seed : int
        The root: robot ``seed + 1 + i`` is trial ``i``.
    workers : int
        Local processes (1: this process).
    dask : str, optional
        A Dask scheduler address (then ``workers`` is ignored).
    progress : bool
        Show a tqdm bar.

    Returns
    -------
    list of dict
        Sorted by seed.
    """
    from tqdm.auto import tqdm

    from study.experiments.runner import run_in_processes, run_on_dask

    if isinstance(robots, bool) or not isinstance(robots, int) or robots < 1:
        raise ValueError(f"--robots must be an integer >= 1, got {robots!r}")
    spec.check()
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=robots, desc="population", unit="robot", disable=not progress)

    def finish(_: int, got: list[dict[str, Any]]) -> None:
        rows.extend(got)
        bar.update(1)

    try:
        if dask:
            run_on_dask(spec, list(range(robots)), seed, dask, finish)
        elif workers > 1 and robots > 1:
            run_in_processes(spec, list(range(robots)), seed, workers, finish)
        else:
            for trial in range(robots):
                finish(trial, spec.run(trial, seed))
    finally:
        bar.close()
    return sorted(rows, key=lambda r: r["seed"])
