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
    if truth is not None:
        out["true_accuracy"] = outcome.accuracy().to_dict()
        out["scenario"] = truth.scenario
    out["seconds"] = time.perf_counter() - t0
    return out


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
    if "true_accuracy" in report:
        acc = report["true_accuracy"]
        lines.append(f"true accuracy over the workspace grid: {acc['translation_mm']:.4f} mm, "
                     f"{acc['rotation_deg']:.4f} deg")
    lines.append("")
    lines.append(pd.DataFrame(report["parameters"]).to_markdown(index=False, floatfmt=".5g"))
    return "\n".join(lines)
