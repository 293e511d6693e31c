"""The study's tables as DataFrames, numbered and titled like the paper's, then the new ones.

Every table is built from a :class:`~study.experiments.protocol.StudyResult` only, so tests
can rebuild any entry from the underlying results and compare.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from study.experiments import paper_values
from study.experiments.paper_comparison import (
    STAT_ROWS,
    baseline_calibration,
    calibration_frame,
    paper_comparison,
)
from study.experiments.protocol import CaseResult, StudyResult
from study.identification.indices import CRITERIA
from study.selection import BOUNDED_CRITERIA


@dataclass
class Table:
    """A numbered, titled table with what it needs to be read."""

    number: int
    title: str
    frame: pd.DataFrame
    kind: str            # "index", "poses", "calibration", "extra"
    note: str = ""

    @property
    def slug(self) -> str:
        """File name stem, e.g. ``table08``."""
        return f"table{self.number:02d}"


def _stats(values: np.ndarray) -> list[float]:
    return [float(np.mean(values)), float(np.std(values, ddof=1)) if values.size > 1 else
            float("nan"), float(np.max(values)), float(np.min(values))]


def _pose_case_label(case: CaseResult) -> str:
    return f"{case.spec.k} out of {case.spec.pool} Poses"


#: Coefficient of variation over random subsets below which a criterion is uninformative.
UNINFORMATIVE_CV = 0.01


def criterion_variation(case: CaseResult) -> dict[str, float]:
    """Coefficient of variation (SD / mean) of each criterion over the random subsets."""
    out = {}
    for i, c in enumerate(CRITERIA):
        v = case.baseline_values[:, i]
        v = v[np.isfinite(v)]
        out[c] = float(np.std(v, ddof=1) / abs(np.mean(v))) if v.size > 1 else float("nan")
    return out


def uninformative_criteria(case: CaseResult) -> list[str]:
    """Criteria that barely vary over random subsets (CV below :data:`UNINFORMATIVE_CV`)."""
    return [c for c, cv in criterion_variation(case).items() if cv < UNINFORMATIVE_CV]


def with_paper_values(frame: pd.DataFrame, table: int) -> pd.DataFrame:
    """Add the paper's value and harness / paper beside every value column of an index table.

    ``table`` is the paper's table number (1-5, 10-13); columns are matched by position to
    the paper's printed columns (:data:`study.experiments.paper_values.INDEX_TABLES`).
    """
    paper = paper_values.INDEX_TABLES.get(table)
    if paper is None:
        return frame
    keys = list(next(iter(paper.values())))
    out = frame.copy()
    value_columns = [c for c in frame.columns if c != "Criterion" and "Time" not in c]
    for column, key in zip(value_columns, keys, strict=False):
        p = out["Criterion"].map(lambda c, key=key: paper[c][key])
        position = list(out.columns).index(column) + 1
        out.insert(position, f"{column}: paper", p)
        out.insert(position + 1, f"{column}: harness / paper", out[column] / p)
    return out


def baseline_criteria(case: CaseResult) -> pd.DataFrame:
    """Criteria of the full pool and of the random subsets (average, SD, max, min)."""
    rows = []
    for c, crit in enumerate(CRITERIA):
        rows.append([crit, case.full_values[crit], *_stats(case.baseline_values[:, c])])
    return pd.DataFrame(rows, columns=["Criterion", f"Full set of {case.spec.pool}",
                                       *STAT_ROWS])


def elimination_criteria(case: CaseResult) -> pd.DataFrame:
    """Initial and final criterion value of the elimination search, and its time."""
    return pd.DataFrame([[c, case.elimination[c].trace[0], case.elimination[c].value,
                          case.elimination[c].seconds] for c in CRITERIA],
                        columns=["Criterion", "Initial value", "Final value", "Time (s)"])


def random_search_criteria(case: CaseResult, iterations: int) -> pd.DataFrame:
    """Best criterion value of the random-search trials (average, SD, max, min)."""
    best = case.random[iterations]
    return pd.DataFrame([[c, *_stats(best[:, i])] for i, c in enumerate(CRITERIA)],
                        columns=["Criterion", *STAT_ROWS])


def exhaustive_criteria(case: CaseResult) -> pd.DataFrame:
    """Exhaustive search: value of the first k poses, optimum, time of the one pass."""
    ex = case.exhaustive_results()
    return pd.DataFrame([[c, ex[c].info["initial_value"], ex[c].value, ex[c].seconds]
                         for c in CRITERIA],
                        columns=["Criterion", f"Initial value (poses 1-{case.spec.k})",
                                 "Final value", "Time (s, all five in one pass)"])


def poses_not_selected(case: CaseResult, search: str) -> pd.DataFrame:
    """Poses not selected, numbered 1..n (elimination: in removal order)."""
    results = case.elimination if search == "elimination" else case.exhaustive_results()
    width = case.spec.pool - case.spec.k
    rows = [[c, *[i + 1 for i in results[c].removed]] for c in CRITERIA]
    return pd.DataFrame(rows, columns=["Criterion", *[str(j + 1) for j in range(width)]])




def criteria_calibration(case: CaseResult, methods: tuple[str, ...]) -> pd.DataFrame:
    """Each criterion's selection by the given methods (identical sets are merged)."""
    labels: list[str] = []
    rows: list[dict[str, Any]] = []
    for c in CRITERIA:
        seen: dict[tuple[int, ...], int] = {}
        for method in methods:
            match = [r for r in case.calibrations if r.method == method and r.criterion == c]
            if not match:
                continue
            row = match[0]
            key = tuple(row.ids)
            if key in seen:
                labels[seen[key]] += f" = {method}"
                continue
            seen[key] = len(labels)
            labels.append(f"{c} {method}")
            rows.append(row.flat())
    return calibration_frame(labels, rows)


def searches_and_bounds(case: CaseResult) -> pd.DataFrame:
    """Every search's value, the certified bound and each search's gap to it."""
    rows = []
    for c in CRITERIA:
        values = {"elimination": case.elimination[c].value, "greedy": case.greedy[c].value,
                  "exchange": case.exchange[c].value,
                  "random 100 (best trial)": float(np.max(case.random[max(case.random)][
                      :, CRITERIA.index(c)]))}
        if case.exhaustive is not None:
            values["exhaustive"] = case.exhaustive[c].value
        bound = case.bounds.get(c)
        row = {"Criterion": c, **values, "bound": bound if bound is not None else np.nan}
        for name, v in values.items():
            row[f"gap {name} (%)"] = 100 * (bound - v) / bound if bound else np.nan
        if case.exact:
            found = case.exact.get(c)
            optimum = found.value if found is not None else np.nan
            row["exact optimum"] = optimum
            row["proved optimal"] = ("yes" if found.info["exact"] else "no") if found else "-"
            for name in ("elimination", "greedy", "exchange"):
                row[f"{name} below optimum (%)"] = (100 * (optimum - values[name]) / optimum
                                                   if found is not None else np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def index_comparison(study: StudyResult) -> dict[str, dict[str, dict[str, float]]]:
    """Full-pool values and elimination final/initial ratios, harness and paper, per case.

    Keys ``indices_full_pool``, ``paper_indices_full_pool``, ``elimination_ratio``,
    ``paper_elimination_ratio``, ``uninformative_criteria``; each maps ``case_a``/``case_b``
    to ``{"O1": v, ..., "O5": v}`` (the last to a list of criteria).
    """
    out: dict[str, dict] = {k: {} for k in (
        "indices_full_pool", "paper_indices_full_pool", "elimination_ratio",
        "paper_elimination_ratio", "uninformative_criteria")}
    for case in study.cases:
        key = f"case_{case.spec.name.lower()}"
        out["indices_full_pool"][key] = dict(case.full_values)
        out["elimination_ratio"][key] = {c: case.elimination[c].value
                                         / case.elimination[c].trace[0] for c in CRITERIA}
        out["uninformative_criteria"][key] = uninformative_criteria(case)
        tables = paper_values.INDEX_TABLES_OF_CASE.get(case.spec.name)
        if tables is not None:
            base, elim = (paper_values.INDEX_TABLES[t] for t in tables)
            out["paper_indices_full_pool"][key] = {c: base[c]["full"] for c in CRITERIA}
            out["paper_elimination_ratio"][key] = {c: elim[c]["final"] / elim[c]["initial"]
                                                   for c in CRITERIA}
    return out


def build_tables(study: StudyResult) -> list[Table]:
    """All tables of the report, in order."""
    tables: list[Table] = []
    numbers = {"A": (1, 2, 3, 4, 5, 6, 7, 8, 9), "B": (10, 11, 12, 13, None, None, None, 14,
                                                       15)}
    for case in study.cases:
        label = _pose_case_label(case)
        n = numbers.get(case.spec.name)
        if n is None:
            continue
        flagged = uninformative_criteria(case)
        cv = criterion_variation(case)
        tables.append(Table(n[0], f"Baseline Criterion Results ({label})",
                            with_paper_values(baseline_criteria(case), n[0]), "index",
                            f"random: {len(case.baseline_subsets)} random subsets; coefficient "
                            "of variation over them: " + ", ".join(
                                f"{c} {100 * v:.2g} %" for c, v in cv.items())
                            + ("; UNINFORMATIVE under these conventions (CV < "
                               f"{100 * UNINFORMATIVE_CV:g} %): {', '.join(flagged)}"
                               if flagged else "")))
        tables.append(Table(n[1], f"Criterion Results Using an Elimination Search ({label})",
                            with_paper_values(elimination_criteria(case), n[1]), "index",
                            "the paper prints O5's initial value as 4.008E-04; its Table 10 "
                            "gives 4.008E-02 for the same full pool, used here"
                            if n[1] == 11 else ""))
        for number, iterations in zip(n[2:4], study.config.random_iterations, strict=False):
            tables.append(Table(number, f"Criterion Results Using a Random Search with "
                                        f"{iterations} Iterations ({label})",
                                with_paper_values(random_search_criteria(case, iterations),
                                                  number), "index",
                                f"best value of each of {study.config.random_trials} trials"))
        if case.exhaustive is not None and n[4] is not None and n[5] and n[6]:
            tables.append(Table(n[4], f"Criterion Results Using an Exhaustive Search ({label})",
                                with_paper_values(exhaustive_criteria(case), n[4]), "index"))
            tables.append(Table(n[5], f"Elimination Search, Poses Not Selected ({label})",
                                poses_not_selected(case, "elimination"), "poses",
                                "in the order removed; poses numbered 1..n"))
            tables.append(Table(n[6], f"Exhaustive Search, Poses Not Selected ({label})",
                                poses_not_selected(case, "exhaustive"), "poses",
                                "ascending; poses numbered 1..n"))
        tables.append(Table(n[7], f"Baseline Calibration Results ({label})",
                            baseline_calibration(case), "calibration",
                            f"random: {len(case.baseline_subsets)} random subsets of "
                            f"{case.spec.k}; verification on {len(study.verification)} poses"))
        methods = ("elimination", "exhaustive") if case.exhaustive is not None else (
            "elimination",)
        title = ("Elimination and Exhaustive Search" if case.exhaustive is not None
                 else "Elimination Search")
        tables.append(Table(n[8], f"{title} Calibration Results ({label})",
                            criteria_calibration(case, methods), "calibration"))
    number = 16
    for case in study.cases:
        tables.append(Table(number, f"Stronger Searches and Certified Bounds "
                                    f"({_pose_case_label(case)})",
                            searches_and_bounds(case), "index",
                            f"bound: convex relaxation, {', '.join(BOUNDED_CRITERIA)} only; "
                            "gap = (bound - value) / bound"
                            + ("; exact optimum: branch and bound (--search exact), proved "
                               "optimal to 1e-9 unless marked; 'below optimum' is how far "
                               "each search is from it, which the paper could not know"
                               if case.exact else "")))
        number += 1
        tables.append(Table(number, f"Calibration with the Stronger Searches "
                                    f"({_pose_case_label(case)})",
                            criteria_calibration(case, ("greedy", "exchange")), "calibration"))
        number += 1
    tables.append(Table(number, "Paper Value vs Harness Value", paper_comparison(study),
                        "extra", "calibration rows with a counterpart in the paper, and "
                                 "search times"))
    return tables
