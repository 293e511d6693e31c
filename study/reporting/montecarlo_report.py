"""Monte-Carlo outputs: box plots, the k-sweep plot, and ``summary.md`` with its tables."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.outputs import replaced_atomically
from study.experiments.statistics import (
    BASELINE,
    METRICS,
    answer_table,
    describe,
    robustness_table,
    versus_table,
    with_conventions,
)


def box_plots(table: pd.DataFrame, path: Path, metric: str = "true_translation_mm") -> Path:
    """Box plots of a metric per method and criterion, one panel per index convention.

    Every panel starts with the random-selection baseline (the same trials in each panel).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = with_conventions(table)
    base = table[table["method"] == BASELINE][metric].dropna().to_numpy()
    others = table[table["method"] != BASELINE]
    panels = list(dict.fromkeys(others["conventions"])) or ["-"]
    width = max(len(g) for g in (others[others["conventions"] == p].groupby(
        ["method", "criterion"], sort=False).groups for p in panels)) + 1 if len(others) else 1
    fig, axes = plt.subplots(len(panels), 1, figsize=(max(6, 0.7 * width), 3.4 * len(panels)),
                             sharey=True, squeeze=False)
    for ax, panel in zip(axes[:, 0], panels, strict=True):
        groups = list(others[others["conventions"] == panel].groupby(["method", "criterion"],
                                                                      sort=False))
        labels = [BASELINE, *[f"{c}\n{m}" for (m, c), _ in groups]]
        data = [base, *[g[metric].dropna().to_numpy() for _, g in groups]]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_ylabel(METRICS.get(metric, metric), fontsize=8)
        ax.set_title(f"conventions: {panel}", fontsize=9)
        ax.axhline(np.median(base), color="k", lw=0.8, ls="--", label=f"median {BASELINE}")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with replaced_atomically(path) as staging:
        fig.savefig(staging, dpi=110)
    plt.close(fig)
    return path


def sweep_plot(summary: pd.DataFrame, path: Path) -> Path:
    """True accuracy against the number of poses, one panel per convention, with CIs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = with_conventions(summary)
    base = summary[summary["method"] == BASELINE]
    others = summary[summary["method"] != BASELINE]
    panels = list(dict.fromkeys(others["conventions"])) or ["-"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), sharey=True,
                             squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        parts = [(BASELINE, base), *[(f"{c} {m}", g) for (m, c), g in others[
            others["conventions"] == panel].groupby(["method", "criterion"], sort=False)]]
        for label, group in parts:
            style = {"color": "k", "lw": 2} if label == BASELINE else {}
            ax.plot(group["k"], group["mean"], marker="o", ms=3, label=label, **style)
            ax.fill_between(group["k"], group["ci_low"], group["ci_high"], alpha=0.12,
                            color=style.get("color"))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"conventions: {panel}", fontsize=9)
        ax.set_xlabel("number of calibration poses k")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("true accuracy, translation (mm)")
    fig.tight_layout()
    with replaced_atomically(path) as staging:
        fig.savefig(staging, dpi=110)
    plt.close(fig)
    return path


#: The task-space criteria compared with every other criterion, each on its own true metric:
#: IA (predicted mean error) on the true RMS translation error, GA (predicted worst error)
#: on the true worst pose error over the same poses (``Rms.worst_mm``).
VERSUS: tuple[tuple[str, str], ...] = (("IA", "true_translation_mm"),
                                       ("GA", "true_worst_mm"))
VERSUS_TITLES = {
    "IA": "Does choosing by predicted accuracy (IA) beat each index? (true accuracy, "
          "translation)",
    "GA": "Does choosing by the predicted worst error (GA) beat each criterion? (true worst "
          "pose error over the accuracy poses, mm, 1 deg = 1 mm)"}


def worst_answer(table: pd.DataFrame, scenario: str, seed: int = 0) -> pd.DataFrame:
    """The answer table on ``true_worst_mm`` when GA is among the criteria (else empty)."""
    if "GA" not in set(table["criterion"]) or "true_worst_mm" not in table:
        return pd.DataFrame()
    return answer_table(table, scenario, seed, "true_worst_mm")


def write_summary(out: Path, table: pd.DataFrame, scenario: str, command: str,
                  seed: int = 0, conventions: Sequence[Any] = (),
                  objective: str | None = None) -> pd.DataFrame:
    """Write ``summary.md``, ``answer.csv``, ``describe.csv`` and box plots; return answer.

    ``conventions`` (:class:`study.identification.conventions.Conventions`) and
    ``objective`` are named in ``summary.md`` when given.
    """
    answer = answer_table(table, scenario, seed)
    described = describe(table, seed)
    robust = robustness_table(answer)
    versus = {reference: versus_table(table, reference, metric)
              for reference, metric in VERSUS}
    written = [("answer.csv", answer, "%.6g"), ("robustness.csv", robust, None),
               ("describe.csv", described, "%.6g")]
    written += [(f"versus_{reference}.csv", frame, "%.6g")
                for reference, frame in versus.items() if not frame.empty]
    worst = worst_answer(table, scenario, seed)
    if not worst.empty:
        written.append(("answer_worst.csv", worst, "%.6g"))
    for name, frame, fmt in written:
        with replaced_atomically(out / name) as path:
            frame.to_csv(path, index=False, float_format=fmt)
    plots = [box_plots(table, out / f"box_{m}.png", m).name
             for m in ("true_translation_mm", "verification_translation_mm")]
    trials = table["trial"].nunique()
    lines = [f"# Monte-Carlo study: {scenario} scenario, {trials} trials", "",
             f"Command: `{command}`", ""]
    if conventions:
        lines += ["Index conventions (the `conventions` column):", "",
                  *[f"- `{c.label}`: {c.describe()}" for c in conventions], ""]
    if objective:
        lines += [f"Calibration objective: {objective}.", ""]
    lines += [
             "Each trial is its own true robot, pool, noise and random baseline. Differences "
             "are paired per trial against random selection on the same pool (negative = "
             "better); test: Wilcoxon signed-rank, two-sided, Holm-corrected over the "
             "family: one member per distinct outcome of a conventions x method x criterion "
             "row (rows with identical paired differences in every trial, e.g. elimination "
             "and exhaustive choosing the same subsets, are one member; column `family`); "
             "`detectable (mm)`: the smallest mean difference this run detects with 80 % "
             "power at the family's Bonferroni level; intervals: percentile bootstrap, 95 %, "
             "2,000 resamples.", "",
             "## Robustness: the verdict under each index convention", "",
             "Every convention's selections are made on the same robots, pools, noise and "
             "random baseline. Only a verdict that holds under all conventions answers the "
             "question; one that depends on them is an artefact of the unit or spectrum.", "",
             robust.to_markdown(index=False), "",
             "## Does the criterion beat random selection? (true accuracy, translation)", "",
             answer.to_markdown(index=False, floatfmt=".4g"), ""]
    if not worst.empty:
        lines += ["## Does the criterion beat random on the true worst pose error? (mm, 1 deg = "
                  "1 mm; `answer_worst.csv`)", "",
                  worst.to_markdown(index=False, floatfmt=".4g"), ""]
    for reference, frame in versus.items():
        if frame.empty:
            continue
        lines += [f"## {VERSUS_TITLES[reference]}", "",
                  f"Per trial, {reference}'s selection against each other criterion's by the "
                  f"same search on the same pool (negative = {reference} better); Wilcoxon "
                  f"signed-rank, Holm-corrected over these rows (`versus_{reference}.csv`).",
                  "", frame.to_markdown(index=False, floatfmt=".4g"), ""]
    lines += ["## Means and medians with 95 % bootstrap intervals", ""]
    view = described[described["metric"].isin(["true_translation_mm",
                                                "verification_translation_mm"])]
    lines += [view.to_markdown(index=False, floatfmt=".4g"), ""]
    lines += [f"![{p}]({p})" for p in plots]
    with replaced_atomically(out / "summary.md") as path:
        path.write_text("\n".join(lines) + "\n")
    return answer


def write_sweep_summary(out: Path, summary: pd.DataFrame, scenario: str, trials: int,
                        command: str, conventions: Sequence[Any], objective: str) -> Path:
    """Write the k-sweep's ``summary.md`` (``summary`` from ``sweep_summary``); return it."""
    text = (f"# k-sweep: {scenario} scenario, {trials} trials\n\nCommand: "
            f"`{command}`\n\n" + "".join(f"- conventions `{c.label}`: {c.describe()}\n"
                                         for c in conventions)
            + f"- calibration objective: {objective}\n\nTrue accuracy (translation, "
            "mm) against the number of poses; mean with a 95 % bootstrap interval; each "
            "criterion's elimination order against the random order at the same k: "
            "median paired difference (negative = better), Wilcoxon signed-rank, "
            "Holm-corrected over all rows.\n\n"
            + summary.to_markdown(index=False, floatfmt=".4g") + "\n\n![sweep](sweep.png)\n")
    with replaced_atomically(out / "summary.md") as path:
        path.write_text(text)
    return out / "summary.md"
