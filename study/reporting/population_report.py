"""The report's population part: tables and headline lines from one row per robot."""

from __future__ import annotations

from typing import Any

import pandas as pd

from study.experiments.population import FINDINGS, TABLE8, findings_of
from study.identification.indices import CRITERIA
from study.reporting.tables import Table

_LABELS = {"translation_initial_mm": "Transl. initial (mm)",
           "translation_final_mm": "Transl. final (mm)",
           "translation_verification_mm": "Transl. verification (mm)",
           "rotation_initial_deg": "Rot. initial (deg)", "rotation_final_deg": "Rot. final (deg)",
           "rotation_verification_deg": "Rot. verification (deg)"}


def population_tables(rows: list[dict[str, Any]], summary: dict[str, Any],
                      first: int) -> list[Table]:
    """Three tables: Table 8 over the robots, the findings' shares, one row per robot.

    Parameters
    ----------
    rows : list of dict
        One row per robot (:func:`study.experiments.population.robot_row`).
    summary : dict
        :func:`study.experiments.population.summarise` of ``rows``.
    first : int
        Number of the first table.
    """
    n = summary["n_robots"]
    table8 = pd.DataFrame([[_LABELS[k], v["median"], v["p05"], v["p95"], v["paper"],
                            v["paper_percentile"]] for k, v in summary["table8"].items()],
                          columns=["Quantity (full set of 20)", "median", "5th percentile",
                                   "95th percentile", "paper", "paper's percentile (%)"])
    findings = pd.DataFrame([[text, 100 * summary["qualitative"][key], "yes"]
                             for key, text in FINDINGS.items()],
                            columns=["Finding", "robots where it holds (%)", "paper"])
    robots = pd.DataFrame([{"seed": r["seed"], **{_LABELS[k]: r[k] for k, _, _ in TABLE8},
                            "108-number median ratio": r["stat108_median_ratio"],
                            "108 within 25 %": r["stat108_within_25_percent"],
                            **{k: int(v) for k, v in findings_of(r).items()}} for r in rows])
    seeds = f"seeds {summary['seeds'][0]}-{summary['seeds'][1]}"
    return [
        Table(first, f"Table 8 over a Population ({n} simulated robots, {seeds})", table8,
              "extra", "each robot is a draw from the same error budget, run through the "
                       "paper's protocol; the paper's percentile is the share of robots "
                       "below the paper's value"),
        Table(first + 1, f"The Paper's Qualitative Findings over {n} Robots", findings,
              "extra", "a criterion is significantly better than random when its "
                       "verification translation lies below the random subsets' mean by more "
                       "than the one-sided 5 % prediction bound t(0.95, 9) sd sqrt(1.1)"),
        Table(first + 2, f"Population, One Row per Robot ({n} robots)", robots, "extra",
              "findings as 1 (holds) or 0"),
    ]


def headline_lines(summary: dict[str, Any], first: int) -> list[str]:
    """The headline's population bullets (``first``: number of the first population table)."""
    n, t8 = summary["n_robots"], summary["table8"]
    st, q = summary["stat108"], summary["qualitative"]
    low = summary["lowest_verification"]
    return [
        f"- Over {n} simulated robots (seeds {summary['seeds'][0]}-{summary['seeds'][1]}, "
        f"Table {first}), Table 8's full set of 20, median [5th-95th percentile]: " + "; ".join(
            f"{_LABELS[k]} {v['median']:.2f} [{v['p05']:.2f}-{v['p95']:.2f}], paper "
            f"{v['paper']:g} at the {v['paper_percentile']:.0f}th percentile"
            for k, v in t8.items()) + ".",
        f"- The 108 calibration numbers, harness / paper per robot: median of the robots' "
        f"medians {st['median_of_medians']:.2f} (range {st['min']:.2f}-{st['max']:.2f}); "
        f"share within +-25 %: median {100 * st['within_25_percent_median']:.0f} % (range "
        f"{100 * st['within_25_percent_min']:.0f}-{100 * st['within_25_percent_max']:.0f} %).",
        f"- The paper's qualitative findings (Table {first + 1}): " + "; ".join(
            f"{FINDINGS[k]}: {100 * v:.0f} % of robots" for k, v in q.items()) + ".",
        "- Lowest verification error among the criteria: " + "; ".join(
            f"case {case}: " + ", ".join(f"{c} {100 * low[case][c]:.0f} %" for c in CRITERIA)
            for case in ("A", "B")) + " of robots.",
    ]
