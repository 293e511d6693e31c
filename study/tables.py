"""The study's tables as DataFrames, numbered and titled like the paper's, then the new ones.

Every table is built from a :class:`~study.protocol.StudyResult` only, so tests can rebuild
any entry from the underlying results and compare.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from study import paper_values
from study.indices import CRITERIA
from study.protocol import CalibrationRow, CaseResult, StudyResult
from study.selection import BOUNDED_CRITERIA

STAT_ROWS = ("Average", "SD", "Max", "Min")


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
    ex = case.exhaustive
    return pd.DataFrame([[c, ex[c].info["initial_value"], ex[c].value, ex[c].seconds]
                         for c in CRITERIA],
                        columns=["Criterion", f"Initial value (poses 1-{case.spec.k})",
                                 "Final value", "Time (s, all five in one pass)"])


def poses_not_selected(case: CaseResult, search: str) -> pd.DataFrame:
    """Poses not selected, numbered 1..n (elimination: in removal order)."""
    results = case.elimination if search == "elimination" else case.exhaustive
    width = case.spec.pool - case.spec.k
    rows = [[c, *[i + 1 for i in results[c].removed]] for c in CRITERIA]
    return pd.DataFrame(rows, columns=["Criterion", *[str(j + 1) for j in range(width)]])


CAL_COLUMNS = {
    "translation_initial_mm": "Transl. initial (mm)",
    "translation_final_mm": "Transl. final (mm)",
    "translation_verification_mm": "Transl. verification (mm)",
    "rotation_initial_deg": "Rot. initial (deg)",
    "rotation_final_deg": "Rot. final (deg)",
    "rotation_verification_deg": "Rot. verification (deg)",
    "recovery_lengths_mm": "Recovery RMS lengths (mm)",
    "recovery_angles_deg": "Recovery RMS angles (deg)",
    "true_translation_mm": "True accuracy transl. (mm)",
    "true_rotation_deg": "True accuracy rot. (deg)",
}


def _cal_frame(labels: list[str], rows: list[dict]) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=list(CAL_COLUMNS)).rename(columns=CAL_COLUMNS)
    frame.insert(0, "", labels)
    return frame


def rows_of(case: CaseResult, method: str) -> list[CalibrationRow]:
    """Calibration rows of one method (``full``, ``random``, ``elimination`` ...)."""
    return [r for r in case.calibrations if r.method == method]


def baseline_calibration(case: CaseResult) -> pd.DataFrame:
    """Full pool and random subsets: RMS initial/final/verification, recovery, accuracy."""
    full = rows_of(case, "full")[0].flat()
    random = pd.DataFrame([r.flat() for r in rows_of(case, "random")])
    stats = [dict(zip(random.columns, v, strict=True)) for v in (
        random.mean().to_numpy(), random.std(ddof=1).to_numpy(), random.max().to_numpy(),
        random.min().to_numpy())]
    return _cal_frame([f"Full set (of {case.spec.pool})", *STAT_ROWS], [full, *stats])


def criteria_calibration(case: CaseResult, methods: tuple[str, ...]) -> pd.DataFrame:
    """Each criterion's selection by the given methods (identical sets are merged)."""
    labels, rows = [], []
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
    return _cal_frame(labels, rows)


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
        rows.append(row)
    return pd.DataFrame(rows)


def paper_comparison(study: StudyResult) -> pd.DataFrame:
    """Paper value vs harness value for every calibration entry with a counterpart."""
    rows = []
    names = ("initial", "final", "verification")
    for case in study.cases:
        if case.spec.name not in paper_values.CALIBRATION:
            continue
        paper = paper_values.CALIBRATION[case.spec.name]
        base = baseline_calibration(case)
        crit = {r.criterion: r.flat() for r in rows_of(case, "elimination")}
        sources = {"Full set": base.iloc[0], "Average": base.iloc[1]}
        for label, (trans, rot) in paper.items():
            if label in sources:
                row = sources[label]
                got_t = [row[CAL_COLUMNS[f"translation_{n}_mm"]] for n in names]
                got_r = [row[CAL_COLUMNS[f"rotation_{n}_deg"]] for n in names]
            else:
                got_t = [crit[label][f"translation_{n}_mm"] for n in names]
                got_r = [crit[label][f"rotation_{n}_deg"] for n in names]
            for n, p_t, h_t, p_r, h_r in zip(names, trans, got_t, rot, got_r, strict=True):
                what = label if label in sources else f"{label} elimination"
                rows.append([case.spec.name, what, f"RMS translation {n} (mm)", p_t, h_t,
                             h_t / p_t])
                rows.append([case.spec.name, what, f"RMS rotation {n} (deg)", p_r, h_r,
                             h_r / p_r])
        for c in CRITERIA:
            rows.append([case.spec.name, f"{c} elimination", "time (s)",
                         paper_values.ELIMINATION_SECONDS[case.spec.name][c],
                         case.elimination[c].seconds,
                         case.elimination[c].seconds
                         / paper_values.ELIMINATION_SECONDS[case.spec.name][c]])
        if case.exhaustive is not None:
            for c in CRITERIA:
                rows.append([case.spec.name, f"{c} exhaustive", "time (s)",
                             paper_values.EXHAUSTIVE_SECONDS[c], case.exhaustive[c].seconds,
                             case.exhaustive[c].seconds / paper_values.EXHAUSTIVE_SECONDS[c]])
    return pd.DataFrame(rows, columns=["Case", "Row", "Quantity", "Paper", "Harness",
                                       "Harness / paper"])


def elimination_equals_exhaustive(case: CaseResult) -> dict[str, bool]:
    """Whether elimination found the exhaustive optimum, per criterion (same subset)."""
    return {c: bool(np.array_equal(case.elimination[c].selected, case.exhaustive[c].selected))
            for c in CRITERIA}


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
        tables.append(Table(n[0], f"Baseline Criterion Results ({label})",
                            baseline_criteria(case), "index",
                            f"random: {len(case.baseline_subsets)} random subsets"))
        tables.append(Table(n[1], f"Criterion Results Using an Elimination Search ({label})",
                            elimination_criteria(case), "index"))
        for number, iterations in zip(n[2:4], study.config.random_iterations, strict=False):
            tables.append(Table(number, f"Criterion Results Using a Random Search with "
                                        f"{iterations} Iterations ({label})",
                                random_search_criteria(case, iterations), "index",
                                f"best value of each of {study.config.random_trials} trials"))
        if case.exhaustive is not None and n[4] is not None:
            tables.append(Table(n[4], f"Criterion Results Using an Exhaustive Search ({label})",
                                exhaustive_criteria(case), "index"))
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
                            "gap = (bound - value) / bound"))
        number += 1
        tables.append(Table(number, f"Calibration with the Stronger Searches "
                                    f"({_pose_case_label(case)})",
                            criteria_calibration(case, ("greedy", "exchange")), "calibration"))
        number += 1
    tables.append(Table(number, "Paper Value vs Harness Value", paper_comparison(study),
                        "extra", "calibration rows with a counterpart in the paper, and "
                                 "search times"))
    return tables
