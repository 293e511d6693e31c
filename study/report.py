"""Write a study's outputs: report.md, one CSV per table, summary.json and the figures."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.dataset import encoder_angles, measured_poses
from sim.simulate import simulate
from study import paper_values
from study.calibration import calibrate
from study.indices import CRITERIA
from study.protocol import StudyResult
from study.tables import Table, baseline_calibration, build_tables, elimination_equals_exhaustive

log = logging.getLogger(__name__)

TOLERANCE = 0.25     # "lands near the paper": within +-25 % of Table 8's full-set row


def seed_spread(scenario: str, seeds: range, pool: int = 20, verification: int = 110,
                ) -> pd.DataFrame:
    """Full-set case-A calibration (RMS initial/final/verification) over several robots."""
    from study.calibration import model_errors, rms_of

    rows = []
    for seed in seeds:
        data = simulate(scenario, pool, verification, seed=seed)
        result = calibrate(encoder_angles(data.poses), measured_poses(data.poses))
        ver = rms_of(model_errors(encoder_angles(data.verification),
                                  measured_poses(data.verification), result.parameters))
        rows.append([seed, result.initial.translation_mm, result.final.translation_mm,
                     ver.translation_mm, result.initial.rotation_deg, result.final.rotation_deg,
                     ver.rotation_deg])
    return pd.DataFrame(rows, columns=["seed", "Transl. initial (mm)", "Transl. final (mm)",
                                       "Transl. verification (mm)", "Rot. initial (deg)",
                                       "Rot. final (deg)", "Rot. verification (deg)"])


def _conventions(study: StudyResult) -> str:
    c = study.config
    return (f"Index conventions: blocks at nominal parameters, model {c.model}, rows "
            f"[dx dy dz] mm and [wx wy wz] rad in the tracker frame, row weighting "
            f"{c.row_weighting}, column scaling {c.column_scaling}, spectrum {c.spectrum} "
            f"({'singular values of J' if c.spectrum == 'singular' else 'eigenvalues of JᵀJ'}).")


def _format(frame: pd.DataFrame) -> str:
    def fmt(v: Any) -> Any:
        if isinstance(v, float | np.floating):
            if not np.isfinite(v):
                return "-"
            return f"{v:.4g}" if (abs(v) >= 1e-3 or v == 0) else f"{v:.4e}"
        return v
    return frame.map(fmt).to_markdown(index=False)


def summary(study: StudyResult, spread: pd.DataFrame | None) -> dict[str, Any]:
    """Headline numbers (JSON-ready)."""
    out: dict[str, Any] = {"scenario": study.config.scenario, "seed": study.config.seed,
                           "seconds": study.seconds}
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
    if spread is not None:
        mean = spread.drop(columns="seed").mean()
        out["seed_spread_mean_case_a_full_set"] = {k: float(v) for k, v in mean.items()}
    return out


def write_report(study: StudyResult, out: Path | str, command: str,
                 spread_seeds: int = 10, figures: bool = True, render: bool = True,
                 ) -> dict[str, Any]:
    """Write everything into ``out``; return the summary."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables = build_tables(study)
    spread = seed_spread(study.config.scenario, range(spread_seeds)) if spread_seeds else None
    if spread is not None:
        extra = spread.drop(columns="seed")
        stats = pd.DataFrame([["mean", *extra.mean()], ["SD", *extra.std(ddof=1)],
                              ["paper (full set of 20)",
                               *paper_values.CALIBRATION["A"]["Full set"][0],
                               *paper_values.CALIBRATION["A"]["Full set"][1]]],
                             columns=spread.columns)
        tables.append(Table(tables[-1].number + 1, "Seed Sensitivity of the Full-Set "
                            "Calibration (15 out of 20 case pool, 10 simulated robots)",
                            pd.concat([spread, stats], ignore_index=True), "extra",
                            "each seed is another true robot drawn from the same error budget "
                            "(python -m study simulate --seed S, then calibrate)"))
    for table in tables:
        table.frame.to_csv(out / f"{table.slug}.csv", index=False, float_format="%.10g")
    info = summary(study, spread)
    (out / "summary.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    figure_files: list[str] = []
    if figures:
        from study import figures as figs

        figure_files.append(figs.pools_3d(study, out / "pools_3d.png").name)
        figure_files.append(figs.elimination_traces(study, out / "elimination_traces.png").name)
        figure_files.append(figs.error_distributions(study, out / "error_distributions.png")
                            .name)
    if render:
        try:
            from study.render import render_png

            render_png(out / "mechanism.png", np.array([20.0, 15.0, -25.0, 10.0]))
            figure_files.append("mechanism.png")
        except Exception as exc:
            log.warning("could not render the mechanism (%s); set MUJOCO_GL=egl", exc)
    (out / "report.md").write_text(_markdown(study, tables, info, command, figure_files))
    study.seconds["report"] = time.perf_counter() - t0
    return info


def _markdown(study: StudyResult, tables: list[Table], info: dict, command: str,
              figure_files: list[str]) -> str:
    c = study.config
    lines = [f"# Pose selection study on the simulated robot ({c.scenario} scenario, seed "
             f"{c.seed})", "",
             f"Command: `{command}`", "",
             "Tables 1-15 follow the paper's numbering and layout; calibration tables add "
             "parameter recovery (RMS of identified - true over the model's parameters) and "
             "true accuracy (RMS error against the true mechanism over a 1,296-pose grid of "
             "the workspace, noise-free). Tables 16 onward are new.", "",
             _conventions(study), ""]
    a = info.get("calibration_full_pool_case_a")
    if a is not None:
        verdict = "within" if info["within_25_percent_of_paper"] else "NOT within"
        lines += ["## Headline", "",
                  f"- Full set of 20 (Table 8): translation {a['translation_mm']['initial']:.2f}"
                  f" / {a['translation_mm']['final']:.2f} / "
                  f"{a['translation_mm']['verification']:.2f} mm, rotation "
                  f"{a['rotation_deg']['initial']:.2f} / {a['rotation_deg']['final']:.2f} / "
                  f"{a['rotation_deg']['verification']:.2f} deg (initial / final / "
                  f"verification); paper 25.36 / 6.24 / 7.08 mm, 2.77 / 1.18 / 1.45 deg: "
                  f"{verdict} +-25 % for every value.",
                  f"- True accuracy of that calibration: "
                  f"{a['true_accuracy']['translation_mm']:.2f} mm, "
                  f"{a['true_accuracy']['rotation_deg']:.2f} deg."]
        if "elimination_equals_exhaustive" in info:
            same = [k for k, v in info["elimination_equals_exhaustive"].items() if v]
            lines.append(f"- Case A: elimination found the exhaustive optimum for "
                         f"{', '.join(same) if same else 'no criterion'}"
                         f"{'' if len(same) == len(CRITERIA) else ' only'} (the paper: all "
                         f"five).")
        if "seed_spread_mean_case_a_full_set" in info:
            m = info["seed_spread_mean_case_a_full_set"]
            lines.append("- Over 10 simulated robots (Table "
                         f"{tables[-1].number}) the full-set values average "
                         f"{m['Transl. initial (mm)']:.2f} / {m['Transl. final (mm)']:.2f} / "
                         f"{m['Transl. verification (mm)']:.2f} mm and "
                         f"{m['Rot. initial (deg)']:.2f} / {m['Rot. final (deg)']:.2f} / "
                         f"{m['Rot. verification (deg)']:.2f} deg; one robot's values scatter "
                         "by 20-40 % around these, as one prototype's may around the "
                         "population's.")
        lines.append("")
    lines += ["## Time per part (s)", "",
              pd.DataFrame([study.seconds]).map(lambda v: f"{v:.2f}").to_markdown(index=False),
              ""]
    for table in tables:
        lines += [f"## Table {table.number}: {table.title}", ""]
        if table.kind == "index":
            lines += [_conventions(study), ""]
        if table.note:
            lines += [f"Note: {table.note}.", ""]
        made_by = (f"`{command}`" if table.number != tables[-1].number or "Seed" not in
                   table.title else "`python -m study simulate --scenario "
                   f"{c.scenario} --poses 20 --verification 110 --seed S` then `python -m "
                   "study calibrate`, S = 0..9")
        lines += [_format(table.frame), "", f"Data: `{table.slug}.csv`. Made by: {made_by}.",
                  ""]
    if figure_files:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({name})" for name in figure_files]
        lines.append("")
    return "\n".join(lines)
