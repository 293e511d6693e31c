"""The harness against the paper: the numbers one protocol run is compared on.

Below the reporting layer because the population (:mod:`study.experiments.population`)
reduces each robot's study to these numbers inside its worker.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from study.experiments import paper_values
from study.experiments.protocol import CalibrationRow, CaseResult, StudyResult
from study.identification.indices import CRITERIA

STAT_ROWS = ("Average", "SD", "Max", "Min")

#: Calibration columns of the tables, by :meth:`CalibrationRow.flat` key.
CAL_COLUMNS = {
    "translation_initial_mm": "Transl. initial (mm)",
    "translation_final_mm": "Transl. final (mm)",
    "translation_verification_mm": "Transl. verification (mm)",
    "rotation_initial_deg": "Rot. initial (deg)",
    "rotation_final_deg": "Rot. final (deg)",
    "rotation_verification_deg": "Rot. verification (deg)",
    "recovery_lengths_mm": "Recovery RMS lengths vs projection (mm)",
    "recovery_angles_deg": "Recovery RMS angles vs projection (deg)",
    "true_translation_mm": "True accuracy transl. (mm)",
    "true_rotation_deg": "True accuracy rot. (deg)",
}


def calibration_frame(labels: list[str], rows: list[dict]) -> pd.DataFrame:
    """Calibration rows (dicts of :data:`CAL_COLUMNS` keys) as a table with a label column."""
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
    return calibration_frame([f"Full set (of {case.spec.pool})", *STAT_ROWS], [full, *stats])


def paper_comparison(study: StudyResult) -> pd.DataFrame:
    """Paper value vs harness value for every calibration entry with a counterpart.

    Column ``Counted`` marks the RMS values (full set, average, max, min and each criterion's
    selection, Tables 8, 9, 14, 15) that :func:`calibration_vs_paper` summarises; the SD rows
    (a spread over 10 subsets, not a calibration result) and the search times are shown but
    not counted.
    """
    rows = []
    names = ("initial", "final", "verification")
    stat_rows = {"Full set": 0, "Average": 1, "SD": 2, "Max": 3, "Min": 4}
    for case in study.cases:
        if case.spec.name not in paper_values.CALIBRATION:
            continue
        paper = {**paper_values.CALIBRATION[case.spec.name],
                 **paper_values.CALIBRATION_SPREAD[case.spec.name]}
        base = baseline_calibration(case)
        crit = {r.criterion: r.flat() for r in rows_of(case, "elimination")}
        for label, (trans, rot) in paper.items():
            if label in stat_rows:
                row = base.iloc[stat_rows[label]]
                got_t = [row[CAL_COLUMNS[f"translation_{n}_mm"]] for n in names]
                got_r = [row[CAL_COLUMNS[f"rotation_{n}_deg"]] for n in names]
                what = label
            else:
                got_t = [crit[label][f"translation_{n}_mm"] for n in names]
                got_r = [crit[label][f"rotation_{n}_deg"] for n in names]
                what = f"{label} elimination"
            counted = label != "SD"
            for n, p_t, h_t, p_r, h_r in zip(names, trans, got_t, rot, got_r, strict=True):
                rows.append([case.spec.name, what, f"RMS translation {n} (mm)", p_t, h_t,
                             h_t / p_t, counted])
                rows.append([case.spec.name, what, f"RMS rotation {n} (deg)", p_r, h_r,
                             h_r / p_r, counted])
        for c in CRITERIA:
            rows.append([case.spec.name, f"{c} elimination", "time (s)",
                         paper_values.ELIMINATION_SECONDS[case.spec.name][c],
                         case.elimination[c].seconds,
                         case.elimination[c].seconds
                         / paper_values.ELIMINATION_SECONDS[case.spec.name][c], False])
        if case.exhaustive is not None:
            for c in CRITERIA:
                rows.append([case.spec.name, f"{c} exhaustive", "time (s)",
                             paper_values.EXHAUSTIVE_SECONDS[c], case.exhaustive[c].seconds,
                             case.exhaustive[c].seconds / paper_values.EXHAUSTIVE_SECONDS[c],
                             False])
    return pd.DataFrame(rows, columns=["Case", "Row", "Quantity", "Paper", "Harness",
                                       "Harness / paper", "Counted"])


def calibration_vs_paper(study: StudyResult) -> dict[str, float]:
    """Every counted calibration number against the paper's (see :func:`paper_comparison`).

    Returns ``{"n", "median_ratio", "within_25_percent", "within_30_percent"}``; the last two
    are fractions in [0, 1] of ratios within 25 % and 30 % of 1.
    """
    frame = paper_comparison(study)
    ratio = frame.loc[frame["Counted"], "Harness / paper"].to_numpy(float)
    if ratio.size == 0:
        return {"n": 0, "median_ratio": float("nan"), "within_25_percent": float("nan"),
                "within_30_percent": float("nan")}
    return {"n": int(ratio.size), "median_ratio": float(np.median(ratio)),
            "within_25_percent": float(np.mean(np.abs(ratio - 1) <= 0.25)),
            "within_30_percent": float(np.mean(np.abs(ratio - 1) <= 0.30))}


def elimination_equals_exhaustive(case: CaseResult) -> dict[str, bool]:
    """Whether elimination found the exhaustive optimum, per criterion (same subset)."""
    exhaustive = case.exhaustive_results()
    return {c: bool(np.array_equal(case.elimination[c].selected, exhaustive[c].selected))
            for c in CRITERIA}
