"""The ``calibrate`` command's report.

One calibration with verification and, when the truth is known, parameter recovery and true
accuracy.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.dataset import encoder_angles, load_dataset, measured_poses
from sim.parameters import Parameters
from study.calibration.accuracy import grid_for_record, truth_from_record
from study.calibration.outcome import calibration_outcome
from study.identification.dataset_blocks import select_rows


def calibration_report(directory: Path | str, ids: list[int] | None = None,
                       model: str = "paper18", objective: str = "weighted") -> dict[str, Any]:
    """Calibrate on a data set folder and collect everything the CLI shows (JSON-ready)."""
    t0 = time.perf_counter()
    data = load_dataset(directory)
    pool = data.poses if ids is None else select_rows(data.poses, ids,
                                                      f"{directory}/poses.csv")
    truth = data.truth
    verification = (None if data.verification is None else
                    (encoder_angles(data.verification), measured_poses(data.verification)))
    outcome = calibration_outcome(
        encoder_angles(pool), measured_poses(pool), model, objective, verification,
        truth_from_record(truth) if truth is not None else None,
        grid_for_record(truth) if truth is not None else None)
    result, recovery = outcome.result, outcome.recovery
    rms = {"initial": result.initial.to_dict(), "final": result.final.to_dict()}
    if outcome.verification is not None:
        rms["verification"] = outcome.verification.to_dict()
    nominal = Parameters.nominal()
    parameters = []
    interval = result.interval(0.95)
    for i, spec in enumerate(result.model.specs):
        f = spec.display_factor
        row = {"name": spec.name, "unit": spec.unit, "nominal": nominal[spec.name] * f,
               "identified": float(result.x[i] * f), "std": float(result.std[i] * f),
               "ci95_low": float(interval[i, 0] * f), "ci95_high": float(interval[i, 1] * f),
               "dof": float(result.dof[i])}
        if recovery is not None:
            row.update({"true": float(recovery["true"][i] * f),
                        "error": float(recovery["error"][i] * f),
                        "z": float(recovery["z"][i])})
        parameters.append(row)
    out: dict[str, Any] = {
        "dataset": str(directory), "model": result.model.name, "n_poses": len(pool),
        "objective": result.objective,
        "converged": result.converged, "stop_reason": result.reason.name,
        "message": result.message, "iterations": result.iterations,
        "condition_number": result.condition_number,
        "ill_conditioned": result.ill_conditioned,
        "row_sigma": {"translation_mm": result.sigma[:3].tolist(),
                      "rotation_deg": np.degrees(result.sigma[3:]).tolist()},
        "noise_estimate": {"translation_mm": result.noise[:3].tolist(),
                           "rotation_deg": np.degrees(result.noise[3:]).tolist()},
        "rms": rms, "parameters": parameters,
    }
    out["lack_of_fit"] = _lack_of_fit(result, pool, model)
    if truth is not None:
        out["true_accuracy"] = outcome.accuracy().to_dict()
        out["model_error"] = outcome.model_error.to_dict() if outcome.model_error else None
        out["recovery_reference"] = "projected"
        out["scenario"] = truth.scenario
    out["seconds"] = time.perf_counter() - t0
    return out


def _lack_of_fit(result: Any, pool: pd.DataFrame, model: str) -> dict[str, Any] | None:
    """The lack-of-fit test on the noise-weighted fit (refitted if the objective was not)."""
    from study.calibration import calibrate
    from study.calibration.lack_of_fit import lack_of_fit

    fit_error = pool["error_mm"].to_numpy(float) if "error_mm" in pool else None
    if fit_error is None or not np.any(fit_error > 0):
        return None
    measured = measured_poses(pool)
    weighted = result if result.objective == "weighted" else calibrate(
        encoder_angles(pool), measured, model, objective="weighted")
    return lack_of_fit(weighted.residuals, weighted.scipy_result.jac, weighted.sigma,
                       measured, fit_error).to_dict()


def format_report(report: dict[str, Any]) -> str:
    """Readable text of :func:`calibration_report`."""
    lines = [f"calibration of {report['dataset']}: model {report['model']}, "
             f"{report['n_poses']} poses, objective {report['objective']}; converged: "
             f"{report['converged']} "
             f"({report['stop_reason']}, {report['iterations']} iterations)"]
    if report["ill_conditioned"]:
        lines.append(f"WARNING: ill-conditioned start (condition {report['condition_number']:.3g})")
    rows = []
    for name in ("initial", "final", "verification"):
        if name in report["rms"]:
            r = report["rms"][name]
            rows.append({"": name, "RMS translation (mm)": r["translation_mm"],
                         "RMS rotation (deg)": r["rotation_deg"]})
    lines.append(pd.DataFrame(rows).to_markdown(index=False, floatfmt=".4f"))
    if "verification" not in report["rms"]:
        lines.append("(no verification.csv in the data set: verification skipped)")
    lof = report.get("lack_of_fit")
    if lof is None:
        lines.append("lack of fit: not tested (the data set has no tracker fit errors)")
    elif lof["adequate"]:
        lines.append(f"lack of fit: none found (F = {lof['statistic']:.2f}, p = "
                     f"{lof['p_value']:.3g} >= {lof['alpha']:g}): the residuals are the size "
                     "the tracker's noise explains")
    else:
        lines.append(f"LACK OF FIT: the model does not explain the data (F = "
                     f"{lof['statistic']:.2f}, p = {lof['p_value']:.2g} < {lof['alpha']:g}): "
                     f"the residuals are {np.sqrt(lof['statistic']):.1f} x what the tracker's "
                     "noise explains; the std and 95 % intervals below treat what is left as "
                     "independent noise and cover the noise part only")
    if "true_accuracy" in report:
        acc = report["true_accuracy"]
        lines.append(f"true accuracy over the workspace grid: {acc['translation_mm']:.4f} mm, "
                     f"{acc['rotation_deg']:.4f} deg")
        if report.get("model_error"):
            me = report["model_error"]
            lines.append(f"model error (the model's best fit to the true robot, over the "
                         f"grid): {me['translation_mm']:.4f} mm, {me['rotation_deg']:.4f} deg;"
                         " true/error/z columns are against that projection")
    lines.append("")
    lines.append(pd.DataFrame(report["parameters"]).to_markdown(index=False, floatfmt=".5g"))
    return "\n".join(lines)
