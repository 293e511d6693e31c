"""Write a study's outputs: report.md, one CSV per table, summary.json and the figures."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from study.experiments import paper_values
from study.experiments.paper_comparison import (
    baseline_calibration,
    calibration_vs_paper,
    elimination_equals_exhaustive,
)
from study.experiments.protocol import StudyResult
from study.identification.indices import CRITERIA
from study.reporting.tables import UNINFORMATIVE_CV, Table, build_tables, index_comparison

log = logging.getLogger(__name__)

TOLERANCE = 0.25     # "lands near the paper": within +-25 % of Table 8's full-set row


def _format(frame: pd.DataFrame) -> str:
    def fmt(v: Any) -> Any:
        if isinstance(v, float | np.floating):
            if not np.isfinite(v):
                return "-"
            x = float(v)
            return f"{x:.4g}" if (abs(x) >= 1e-3 or x == 0) else f"{x:.4e}"
        return v
    return frame.map(fmt).to_markdown(index=False)


def summary(study: StudyResult, population: dict[str, Any] | None = None) -> dict[str, Any]:
    """Headline numbers (JSON-ready)."""
    config = study.config
    scenario = config.scenario if isinstance(config.scenario, str) else config.scenario.name
    out: dict[str, Any] = {"scenario": scenario, "seed": config.seed,
                           "seconds": study.seconds,
                           "conventions": config.conventions.to_dict(),
                           "objective": config.objective, "model": config.model}
    out.update(index_comparison(study))
    out["calibration_vs_paper"] = calibration_vs_paper(study)
    for case in study.cases:
        base = baseline_calibration(case).iloc[0]
        entry = {
            "translation_mm": {n: float(base[f"Transl. {n} (mm)"])
                               for n in ("initial", "final", "verification")},
            "rotation_deg": {n: float(base[f"Rot. {n} (deg)"])
                             for n in ("initial", "final", "verification")},
            "true_accuracy": {"translation_mm": float(base["True accuracy transl. (mm)"]),
                              "rotation_deg": float(base["True accuracy rot. (deg)"])},
        }
        out[f"calibration_full_pool_case_{case.spec.name.lower()}"] = entry
        if case.exhaustive is not None:
            out["elimination_equals_exhaustive"] = elimination_equals_exhaustive(case)
        if case.exact:
            out.setdefault("exact_optimum", {})[case.spec.name] = {
                c: {"value": r.value, "proved_optimal": bool(r.info["exact"]),
                    "gap": r.info["gap"], "nodes": r.info["nodes"], "seconds": r.seconds,
                    **{f"{name}_below_optimum": (r.value - getattr(case, name)[c].value)
                       / r.value for name in ("elimination", "greedy", "exchange")}}
                for c, r in case.exact.items()}
    paper = paper_values.CALIBRATION["A"]["Full set"]
    got = out.get("calibration_full_pool_case_a")
    if got is not None:
        ratios = {}
        for part, values in (("translation_mm", paper[0]), ("rotation_deg", paper[1])):
            for name, p in zip(("initial", "final", "verification"), values, strict=True):
                ratios[f"{part}.{name}"] = got[part][name] / p
        out["paper_ratio_case_a_full_set"] = ratios
        out["within_25_percent_of_paper"] = all(abs(r - 1) <= TOLERANCE
                                                for r in ratios.values())
    if population is not None:
        out["population"] = population
    return out


def write_report(study: StudyResult, out: Path | str, command: str,
                 population: list[dict[str, Any]] | None = None, figures: bool = True,
                 render: bool = True) -> dict[str, Any]:
    """Write everything into ``out``; return the summary.

    ``population``: one row per robot from :func:`study.experiments.population.
    run_population` (the caller runs it); its tables follow the paper's and its summary
    leads the headline.
    """
    from study.experiments.population import summarise
    from study.reporting.population_report import population_tables

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables = build_tables(study)
    pop = summarise(population) if population else None
    if pop is not None:
        assert population is not None
        tables += population_tables(population, pop, tables[-1].number + 1)
    for table in tables:
        table.frame.to_csv(out / f"{table.slug}.csv", index=False, float_format="%.10g")
    info = summary(study, pop)
    (out / "summary.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    figure_files: list[str] = []
    if figures:
        from study.reporting import figures as figs

        figure_files.append(figs.pools_3d(study, out / "pools_3d.png").name)
        figure_files.append(figs.elimination_traces(study, out / "elimination_traces.png").name)
        figure_files.append(figs.error_distributions(study, out / "error_distributions.png")
                            .name)
    if render:
        try:
            from sim.render import render_png

            render_png(out / "mechanism.png", np.array([20.0, 15.0, -25.0, 10.0]))
            figure_files.append("mechanism.png")
        except Exception as exc:
            log.warning("could not render the mechanism (%s); set MUJOCO_GL=egl", exc)
    (out / "report.md").write_text(_markdown(study, tables, info, command, figure_files))
    study.seconds["report"] = time.perf_counter() - t0
    return info


def _conventions(study: StudyResult) -> str:
    c = study.config
    return (f"Index conventions: {c.conventions.describe()}; blocks at nominal parameters, "
            f"model {c.model}, rows [dx dy dz] and [wx wy wz] in the tracker frame.")


def _ratio_text(values: dict[str, float], paper: dict[str, float]) -> str:
    return ", ".join(f"{k} {values[k] / paper[k]:.2f}" for k in CRITERIA)


def _why_section(study: StudyResult, info: dict) -> list[str]:
    """Which conventions and objective, why, with the evidence; deviations from the paper."""
    c = study.config
    lines = ["## Conventions, objective and deviations from the paper", ""]
    full, paper_full = info["indices_full_pool"], info["paper_indices_full_pool"]
    ratio, paper_ratio = info["elimination_ratio"], info["paper_elimination_ratio"]
    for key in full:
        if key not in paper_full:
            continue
        up = [k for k in CRITERIA if (ratio[key][k] > 1) == (paper_ratio[key][k] > 1)]
        lines.append(f"- {key.replace('_', ' ')}: full-pool index / paper's: "
                     f"{_ratio_text(full[key], paper_full[key])}; elimination final / "
                     "initial, harness (paper): " + ", ".join(
                         f"{k} {ratio[key][k]:.2f} ({paper_ratio[key][k]:.2f})"
                         for k in CRITERIA)
                     + f"; same direction as the paper for {len(up)} of 5.")
    lines += [
        f"- These tables use the `{c.conventions.name}` conventions "
        f"({c.conventions.describe()}). The paper's index tables match metres and eigenvalues "
        "of JᵀJ: its O1, O3, O5 fall by about 25 % from 20 to 15 poses and 50 % from 100 to 50 "
        "(eigenvalues scale with the number of poses, singular values with its square root), "
        "and its magnitudes fit metres. Under millimetres (`--conventions raw`) the smallest "
        "singular direction is a constant rotation of the marker body, the same in every "
        "pose, so O2, O3 and O4 hardly vary between subsets and stop measuring anything; "
        f"a criterion whose coefficient of variation over the random subsets is below "
        f"{100 * UNINFORMATIVE_CV:g} % is flagged UNINFORMATIVE in its table (here: "
        + "; ".join(f"{k.replace('_', ' ')}: {', '.join(v) or 'none'}"
                    for k, v in info["uninformative_criteria"].items()) + ").",
        f"- Calibration objective: `{c.objective}`. "
        + ("The paper minimises the plain sum of squared pose errors (its eq. 7); here "
           "translation in metres and rotation in radians, the units of its index tables. "
           if c.objective == "unweighted" else
           "Noise-weighted least squares (each residual group divided by its estimated "
           "noise), not the paper's plain sum of squares (`--objective unweighted`). ")
        + "`python -m study reproduce --objective weighted|unweighted` compares them on any "
        "robot.",
        "- The simulated robot is not the prototype: its geometry follows the paper's "
        "structure with our own sizes, and its error budget (sim/scenarios.py, "
        "models/README.md) takes every magnitude from a physical reason, none from the "
        "paper's tables; the paper's values are compared with the population, not targeted. "
        "The encoders sit on the joints, so the actuation's compliance is not an error "
        "source.",
        ""]
    for case_name, found in info.get("exact_optimum", {}).items():
        case = next(cs for cs in study.cases if cs.spec.name == case_name)
        proved = [c for c, r in found.items() if r["proved_optimal"]]
        lines.insert(-1, (
            f"- Exact optimum, case {case_name} ({case.spec.k} of {case.spec.pool}), "
            f"branch and bound: {', '.join(proved) or 'none'} proved optimal. Below the "
            "optimum: " + "; ".join(
                f"{c} elimination {100 * r['elimination_below_optimum']:.3g} %, greedy "
                f"{100 * r['greedy_below_optimum']:.3g} %, exchange "
                f"{100 * r['exchange_below_optimum']:.3g} %" for c, r in found.items())
            + ". The paper could not know how far its searches were from the best subset."))
    return lines


def _markdown(study: StudyResult, tables: list[Table], info: dict, command: str,
              figure_files: list[str]) -> str:
    c = study.config
    lines = [f"# Pose selection study on the simulated robot ({info['scenario']} scenario, "
             f"seed {c.seed})", "",
             f"Command: `{command}`", "",
             "Tables 1-15 follow the paper's numbering and layout; calibration tables add "
             "parameter recovery (RMS of identified - projected over the model's parameters: the "
             "projection is the model's best fit to the true robot over the grid) and "
             "true accuracy (RMS error against the true mechanism over a 1,296-pose grid of "
             "the workspace, noise-free). Tables 16 onward are new.", "",
             _conventions(study), ""]
    a = info.get("calibration_full_pool_case_a")
    pop = info.get("population")
    if pop is not None:
        from study.reporting.population_report import headline_lines

        first = next(t.number for t in tables if t.title.startswith("Table 8 over"))
        lines += ["## Headline: the population", "", *headline_lines(pop, first), "",
                  f"## One robot: seed {c.seed} (the paper's tables below)", ""]
    if a is not None:
        verdict = "within" if info["within_25_percent_of_paper"] else "NOT within"
        if pop is None:
            lines += ["## Headline", ""]
        lines += [f"- Full set of 20 (Table 8): translation {a['translation_mm']['initial']:.2f}"
                  f" / {a['translation_mm']['final']:.2f} / "
                  f"{a['translation_mm']['verification']:.2f} mm, rotation "
                  f"{a['rotation_deg']['initial']:.2f} / {a['rotation_deg']['final']:.2f} / "
                  f"{a['rotation_deg']['verification']:.2f} deg (initial / final / "
                  f"verification); paper {paper_values.full_set_text()}: "
                  f"{verdict} +-25 % for every value.",
                  f"- True accuracy of that calibration: "
                  f"{a['true_accuracy']['translation_mm']:.2f} mm, "
                  f"{a['true_accuracy']['rotation_deg']:.2f} deg."]
        v = info["calibration_vs_paper"]
        lines.append(f"- Every RMS calibration number the paper reports (Tables 8, 9, 14, 15; "
                     f"n = {v['n']}): median harness / paper {v['median_ratio']:.2f}, "
                     f"{100 * v['within_25_percent']:.0f} % within +-25 %, "
                     f"{100 * v['within_30_percent']:.0f} % within +-30 % (Table "
                     f"{next(t.number for t in tables if t.title.startswith('Paper Value'))}"
                     ").")
        rise = a["rotation_deg"]["verification"] / a["rotation_deg"]["final"]
        lines.append(f"- Rotation, full set of 20: verification / final {rise:.2f} (the "
                     "paper: 1.45 / 1.18 = 1.23).")
        if "elimination_equals_exhaustive" in info:
            same = [k for k, v in info["elimination_equals_exhaustive"].items() if v]
            lines.append(f"- Case A: elimination found the exhaustive optimum for "
                         f"{', '.join(same) if same else 'no criterion'}"
                         f"{'' if len(same) == len(CRITERIA) else ' only'} (the paper: all "
                         f"five).")
        lines.append("")
    lines += _why_section(study, info)
    lines += ["## Time per part (s)", "",
              pd.DataFrame([study.seconds]).map(lambda v: f"{v:.2f}").to_markdown(index=False),
              ""]
    for table in tables:
        lines += [f"## Table {table.number}: {table.title}", ""]
        if table.kind == "index":
            lines += [_conventions(study), ""]
        if table.note:
            lines += [f"Note: {table.note}.", ""]
        made_by = (f"`{command}`" if "Population" not in table.title else
                   f"`{command}` (robot S alone: `python -m study reproduce --seed S`)")
        lines += [_format(table.frame), "", f"Data: `{table.slug}.csv`. Made by: {made_by}.",
                  ""]
    if figure_files:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({name})" for name in figure_files]
        lines.append("")
    return "\n".join(lines)
