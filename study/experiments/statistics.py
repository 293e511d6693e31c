"""Statistics of a Monte-Carlo table: bootstrap confidence intervals and paired tests.

- Per method and criterion: mean and median of each metric with percentile-bootstrap 95 %
  confidence intervals (seeded Generator, 2,000 resamples of trials).
- Paired against random selection on the same pools (the ``random selection`` row of each
  trial): the per-trial difference ``method - random`` (negative = better), its mean and
  median with bootstrap CIs, and the **Wilcoxon signed-rank test** (two-sided; paired and
  free of a normality assumption, which error metrics do not meet). A criterion "beats
  random" when the median paired difference is negative and p < 0.05 after Holm's
  correction over the study's family: one member per distinct selection outcome of every
  conventions x method x criterion row; rows whose paired differences are identical in
  every trial (elimination and exhaustive choosing the same subsets, criteria that pick the
  same poses) are one member, tested once and given the same adjusted p.
- Per verdict: the effect (median and mean paired difference with bootstrap CIs) and the
  smallest mean difference the run could detect, ``(z(1 - alpha / 2m) + z(0.8)) sd / sqrt(n)``
  (80 % power at the family's Bonferroni level, normal approximation; ``m`` members).
- Replication (:func:`replication_table`): the verdicts of two independent runs (other root
  seeds, so other robots, pools and noise) side by side; only a verdict both give is
  "replicated".
- Robustness: each criterion's verdict under every index convention the study ran, and
  whether it is the same under all (only such a verdict is an answer, not an artefact of the
  unit of length or the spectrum).
- k-sweep: at every k, the same paired test of each criterion's elimination order against
  the random order, Holm-corrected over all (k, conventions, criterion) rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

METRICS = {"verification_translation_mm": "verification RMS translation (mm)",
           "true_translation_mm": "true accuracy, translation (mm)",
           "true_rotation_deg": "true accuracy, rotation (deg)",
           "recovery_lengths_mm": "parameter recovery, lengths (mm)"}
BASELINE = "random selection"
ALPHA = 0.05


def bootstrap_ci(values: np.ndarray, statistic: Callable[..., Any], rng: np.random.Generator,
                 resamples: int = 2000) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of ``statistic`` over the first axis."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size < 2:
        return float("nan"), float("nan")
    idx = rng.integers(0, values.size, size=(resamples, values.size))
    boot = statistic(values[idx], axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(lo), float(hi)


def with_conventions(table: pd.DataFrame) -> pd.DataFrame:
    """The table with a ``conventions`` column (``"-"`` for tables from before it existed)."""
    return table if "conventions" in table.columns else table.assign(conventions="-")


def describe(table: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Mean and median with bootstrap CIs, per conventions, method, criterion and metric."""
    rng = np.random.default_rng(seed)
    rows = []
    table = with_conventions(table)
    metrics = [m for m in METRICS if m in table.columns]
    for (conv, method, criterion), group in table.groupby(["conventions", "method",
                                                           "criterion"], sort=False):
        for metric in metrics:
            v = group[metric].to_numpy(float)
            mean_ci = bootstrap_ci(v, np.mean, rng)
            median_ci = bootstrap_ci(v, np.median, rng)
            rows.append({"conventions": conv, "method": method, "criterion": criterion,
                         "metric": metric,
                         "n": int(np.isfinite(v).sum()), "mean": float(np.nanmean(v)),
                         "mean_ci_low": mean_ci[0], "mean_ci_high": mean_ci[1],
                         "median": float(np.nanmedian(v)), "median_ci_low": median_ci[0],
                         "median_ci_high": median_ci[1]})
    return pd.DataFrame(rows)


def _holm(p: np.ndarray) -> np.ndarray:
    order = np.argsort(p)
    adjusted = np.empty_like(p)
    running = 0.0
    m = p.size
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def paired_vs_random(table: pd.DataFrame, metric: str = "true_translation_mm",
                     seed: int = 0) -> pd.DataFrame:
    """Per-trial differences against random selection on the same pools, with tests."""
    rng = np.random.default_rng(seed)
    table = with_conventions(table)
    base = table[table["method"] == BASELINE].set_index("trial")[metric]
    rows = []
    for (conv, method, criterion), group in table[table["method"] != BASELINE].groupby(
            ["conventions", "method", "criterion"], sort=False):
        g = group.set_index("trial")[metric]
        d = (g - base.reindex(g.index)).to_numpy(float)
        d = d[np.isfinite(d)]
        if d.size and np.any(d != 0):
            p = float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
        else:
            p = 1.0
        ref = float(np.nanmedian(base.reindex(g.index)))
        rows.append({"conventions": conv, "method": method, "criterion": criterion,
                     "metric": metric, "n": int(d.size),
                     "mean_difference": float(np.mean(d)) if d.size else float("nan"),
                     "mean_ci": bootstrap_ci(d, np.mean, rng),
                     "median_difference": float(np.median(d)) if d.size else float("nan"),
                     "median_ci": bootstrap_ci(d, np.median, rng),
                     "relative_median_percent": 100 * float(np.median(d)) / ref if d.size
                     else float("nan"),
                     "wins_percent": 100 * float(np.mean(d < 0)) if d.size else float("nan"),
                     "p_wilcoxon": p})
        rows[-1]["_key"] = np.round(d, 12).tobytes()
        rows[-1]["sd_difference"] = float(np.std(d, ddof=1)) if d.size > 1 else float("nan")
    out = pd.DataFrame(rows)
    if not out.empty:
        members = pd.factorize(out.pop("_key"))[0]
        family = int(members.max()) + 1
        first = pd.Series(range(len(out))).groupby(members).first().to_numpy()
        adjusted = _holm(out["p_wilcoxon"].to_numpy()[first])
        out["family_member"] = members
        out["family_size"] = family
        out["p_holm"] = adjusted[members]
        power = stats.norm.ppf(1 - ALPHA / (2 * family)) + stats.norm.ppf(0.8)
        out["detectable_difference"] = power * out["sd_difference"] / np.sqrt(out["n"])
        out["verdict"] = np.where(out["p_holm"] >= ALPHA, "no significant difference",
                                  np.where(out["median_difference"] < 0, "better than random",
                                           "worse than random"))
    return out


def answer_table(table: pd.DataFrame, scenario: str, seed: int = 0,
                 metric: str = "true_translation_mm") -> pd.DataFrame:
    """"Does criterion X beat random, in which scenario, by how much" (true accuracy).

    ``metric``: the trials' column compared (mm): the true RMS translation error, or
    ``true_worst_mm``, the true worst pose error (GA's target).
    """
    paired = paired_vs_random(table, metric, seed)
    if paired.empty:
        return paired
    return pd.DataFrame({
        "scenario": scenario, "conventions": paired["conventions"], "method": paired["method"],
        "criterion": paired["criterion"],
        "trials": paired["n"],
        "median difference (mm)": paired["median_difference"],
        "95% CI (mm)": [f"[{lo:.3g}, {hi:.3g}]" for lo, hi in paired["median_ci"]],
        "relative (%)": paired["relative_median_percent"],
        "trials better (%)": paired["wins_percent"],
        "p (Wilcoxon, Holm)": paired["p_holm"],
        "detectable (mm)": paired["detectable_difference"],
        "family": [f"{m + 1} of {f}" for m, f in zip(paired["family_member"],
                                                      paired["family_size"], strict=True)],
        "verdict": paired["verdict"]})


def replication_table(first: pd.DataFrame, second: pd.DataFrame) -> pd.DataFrame:
    """The verdicts of two independent runs side by side (:func:`answer_table` outputs).

    Returns
    -------
    DataFrame
        One row per conventions x method x criterion: each run's median difference (mm) and
        verdict, and ``replicated``: ``"yes"`` when both runs give the same significant
        verdict (better or worse than random), ``"null in both"`` when neither finds a
        difference, else ``"no"``.
    """
    keys = ["conventions", "method", "criterion"]
    cols = [*keys, "trials", "median difference (mm)", "verdict"]
    merged = first[cols].merge(second[cols], on=keys, how="outer", suffixes=(" (run 1)",
                                                                             " (run 2)"))
    same = merged["verdict (run 1)"] == merged["verdict (run 2)"]
    null = merged["verdict (run 1)"] == "no significant difference"
    merged["replicated"] = np.where(same & ~null, "yes", np.where(same, "null in both", "no"))
    return merged


def robustness_table(answer: pd.DataFrame) -> pd.DataFrame:
    """Each method x criterion's verdict under every convention, and whether it holds under all.

    Parameters
    ----------
    answer : DataFrame
        :func:`answer_table` output (one row per conventions x method x criterion).

    Returns
    -------
    DataFrame
        Columns ``method``, ``criterion``, one per convention (its verdict), ``holds under
        all`` (the verdict if every convention agrees, else ``"depends on the
        conventions"``).
    """
    if answer.empty:
        return answer
    wide = answer.pivot_table(index=["method", "criterion"], columns="conventions",
                              values="verdict", aggfunc="first", sort=False)
    order = list(dict.fromkeys(answer["conventions"]))
    wide = wide[order]
    agree = wide.nunique(axis=1) == 1
    wide["holds under all"] = np.where(agree, wide[order[0]], "depends on the conventions")
    return wide.reset_index()


def sweep_summary(table: pd.DataFrame, seed: int = 0,
                  metric: str = "true_translation_mm") -> pd.DataFrame:
    """Per k and method: mean true accuracy with a bootstrap CI, share identifiable."""
    rng = np.random.default_rng(seed)
    table = with_conventions(table)
    rows = []
    for (k, conv, method, criterion), group in table.groupby(
            ["k", "conventions", "method", "criterion"], sort=True):
        v = group[metric].to_numpy(float)
        lo, hi = bootstrap_ci(v, np.mean, rng)
        row = {"k": int(group["k"].iloc[0]), "conventions": conv, "method": method,
               "criterion": criterion,
               "identifiable (%)": 100 * float(group["identifiable"].mean()),
               "mean": float(np.nanmean(v)) if np.isfinite(v).any() else float("nan"),
               "ci_low": lo, "ci_high": hi, "median_difference": float("nan"),
               "p_wilcoxon": float("nan")}
        if method != BASELINE:
            at_k = table[(table["k"] == k) & (table["method"] == BASELINE)]
            base = at_k.set_index("trial")[metric]
            g = group.set_index("trial")[metric]
            d = (g - base.reindex(g.index)).to_numpy(float)
            d = d[np.isfinite(d)]
            if d.size:
                row["median_difference"] = float(np.median(d))
                row["p_wilcoxon"] = (float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
                                     if np.any(d != 0) else 1.0)
        rows.append(row)
    out = pd.DataFrame(rows)
    tested = out["p_wilcoxon"].notna()
    out["p_holm"] = np.nan
    if tested.any():
        out.loc[tested, "p_holm"] = _holm(out.loc[tested, "p_wilcoxon"].to_numpy())
    out["verdict"] = np.where(~tested, "-", np.where(
        out["p_holm"] >= ALPHA, "no significant difference",
        np.where(out["median_difference"] < 0, "better than random", "worse than random")))
    return out


def versus_table(table: pd.DataFrame, reference: str = "IA",
                 metric: str = "true_translation_mm") -> pd.DataFrame:
    """``reference``'s selections against every other criterion's, paired per trial.

    Per conventions x method, each other criterion's selection on the same trial (same
    robot, pool, noise and search): difference ``reference - other`` (negative: the
    reference is better), Wilcoxon signed-rank (two-sided, ties dropped), Holm-corrected
    over every row of the table. Empty when no row has the reference criterion.

    Returns
    -------
    DataFrame
        ``conventions``, ``method``, ``criterion`` (the other), ``trials``, ``median
        difference (mm)``, ``mean difference (mm)``, ``reference better (%)``, ``ties (%)``,
        ``p (Wilcoxon, Holm)``, ``verdict`` (``"<reference> better"``, ``"<reference>
        worse"`` or ``"no significant difference"``; the sign is the mean difference's, as
        the median is 0 where most trials tie).
    """
    table = with_conventions(table)
    chosen = table[table["method"] != BASELINE]
    if reference not in set(chosen["criterion"]):
        return pd.DataFrame()
    rows = []
    for (conv, method), group in chosen.groupby(["conventions", "method"], sort=False):
        ref = group[group["criterion"] == reference].set_index("trial")[metric]
        if ref.empty:
            continue
        for criterion in dict.fromkeys(group["criterion"]):
            if criterion == reference:
                continue
            other = group[group["criterion"] == criterion].set_index("trial")[metric]
            d = (ref - other.reindex(ref.index)).to_numpy(float)
            d = d[np.isfinite(d)]
            p = (float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
                 if d.size and np.any(d != 0) else 1.0)
            rows.append({"conventions": conv, "method": method, "criterion": criterion,
                         "trials": int(d.size),
                         "median difference (mm)": float(np.median(d)) if d.size
                         else float("nan"),
                         "mean difference (mm)": float(np.mean(d)) if d.size
                         else float("nan"),
                         f"{reference} better (%)": 100 * float(np.mean(d < 0)) if d.size
                         else float("nan"),
                         "ties (%)": 100 * float(np.mean(d == 0)) if d.size else float("nan"),
                         "p": p})
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["p (Wilcoxon, Holm)"] = _holm(out.pop("p").to_numpy())
    better = out["mean difference (mm)"] < 0
    out["verdict"] = np.where(out["p (Wilcoxon, Holm)"] >= ALPHA, "no significant difference",
                              np.where(better, f"{reference} better", f"{reference} worse"))
    return out
