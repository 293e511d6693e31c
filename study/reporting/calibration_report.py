"""The ``calibrate`` command's report, one schema for every robot.

One calibration with verification and, when the truth is known, parameter recovery and true
accuracy: of the platform (its calibration model) or of a serial robot's data set
(``robot.json``; its base set). Lengths in mm, angles in deg.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.parameters import ShownParameters
from study.calibration.accuracy import truth_reference
from study.calibration.dataset_fit import dataset_fit
from study.calibration.outcome import score_calibration
from study.calibration.residuals import Rms


def calibration_report(directory: Path | str, ids: list[int] | None = None,
                       model: str | None = None, objective: str = "weighted",
                       reject_outliers: bool = False, compliance: bool = False,
                       ) -> dict[str, Any]:
    """Calibrate on any data set folder and collect everything the CLI shows (JSON-ready).

    One path for every robot (:func:`study.calibration.dataset_fit.dataset_fit`, then
    :func:`study.calibration.outcome.score_calibration`): the fit, its RMS, the
    verification poses' RMS, the lack-of-fit test and, when the truth is known, parameter
    recovery against the truth projected onto the model and the true accuracy over the
    robot's grid (:func:`study.calibration.accuracy.truth_reference`). Rotations are None
    for position measurements.

    Parameters
    ----------
    directory, ids, model, objective, reject_outliers, compliance
        As :func:`~study.calibration.dataset_fit.dataset_fit` takes them (the data set
        folder, pose ids, the platform's model, the objective, outlier rejection, joint
        compliance); outliers dropped are listed in the report.

    Raises
    ------
    ValueError
        ``model`` given for a serial data set, ``compliance`` for the platform's; bad ids.
    DataSetError
        A malformed file.
    """
    t0 = time.perf_counter()
    fit = dataset_fit(directory, ids, model, objective, reject_outliers, compliance)
    data, result = fit.data, fit.result
    settings = data.robot.settings
    truth, grid = truth_reference(data) if data.truth is not None else (None, None)
    outcome = score_calibration(result, data.verification_arrays(), truth, grid)
    recovery = outcome.recovery
    measure = data.robot.measure
    out = _fit_report(directory, data.robot.name, result.model.name, result,
                      outcome.verification, result.model.shown(),
                      None if recovery is None else recovery["true"], measure)
    out["lack_of_fit"] = _lack_of_fit(result, fit.q, fit.measured, fit.table)
    if reject_outliers:
        out["outliers"] = [{"id": i, "statistic": d} for i, d in fit.outliers]
    if grid is not None and recovery is not None:
        rotation = measure != "position"           # positions have no rotation to score
        out["true_accuracy"] = _shown_rms(outcome.accuracy(), rotation)
        out["accuracy_over"] = grid.description
        out["recovery_mean_z2"] = float(np.mean(recovery["z"] ** 2))
        out["model_error"] = (_shown_rms(outcome.model_error, rotation)
                              if outcome.model_error else None)
        out["recovery_reference"] = "projected"
        out["scenario"] = (data.truth.scenario if settings is None
                           else settings.extra.get("scenario"))
    out["seconds"] = time.perf_counter() - t0
    return out


def _shown_rms(value: Rms, rotation: bool) -> dict[str, Any]:
    """An RMS as the report shows it (mm, deg; rotation None for position measurements)."""
    return {"translation_mm": float(value.translation_mm),
            "rotation_deg": float(value.rotation_deg) if rotation else None}


def _fit_report(directory: Path | str, robot: str, model_name: str, result: Any,
                verification: Rms | None, columns: ShownParameters, true: np.ndarray | None,
                measure: str) -> dict[str, Any]:
    """The report's keys: the fit, its RMS and the parameter table.

    ``columns``: the parameters' names, units, display factors and nominal values; ``true``
    ``(p,)`` in the model's units (the recovery's reference, None without a truth).
    ``measure``: what the tracker measured, ``"pose"`` or ``"position"`` (rotations are
    None for position measurements).
    """
    names, units, factors, nominal = (columns.names, columns.units, columns.factors,
                                      columns.nominal)
    mm_per_length = result.mm_per_length
    rotation = measure != "position"

    def shown(sigma: np.ndarray) -> dict[str, list[float]]:
        return {"translation_mm": (sigma[:3] * mm_per_length).tolist(),
                "rotation_deg": np.degrees(sigma[3:]).tolist()}

    report_rms = {"initial": _shown_rms(result.initial, rotation),
                  "final": _shown_rms(result.final, rotation)}
    if verification is not None:
        report_rms["verification"] = _shown_rms(verification, rotation)
    interval = result.interval(0.95)
    parameters = []
    for i, name in enumerate(names):
        f = factors[i]
        row = {"name": name, "unit": units[i], "nominal": float(nominal[i] * f),
               "identified": float(result.x[i] * f), "std": float(result.std[i] * f),
               "ci95_low": float(interval[i, 0] * f), "ci95_high": float(interval[i, 1] * f),
               "dof": float(result.dof[i])}
        if true is not None:
            error = result.x[i] - true[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                z = error / result.std[i]
            row.update({"true": float(true[i] * f), "error": float(error * f),
                        "z": float(z)})
        parameters.append(row)
    return {"dataset": str(directory), "robot": robot, "measure": measure,
            "model": model_name, "n_parameters": len(names),
            "n_poses": int(result.residuals.shape[0]), "objective": result.objective,
            "converged": result.converged, "stop_reason": result.reason.name,
            "message": result.message, "iterations": result.iterations,
            "condition_number": result.condition_number,
            "ill_conditioned": result.ill_conditioned, "row_sigma": shown(result.sigma),
            "noise_estimate": shown(result.noise), "rms": report_rms,
            "parameters": parameters}


def _lack_of_fit(result: Any, q: np.ndarray, measured: np.ndarray, table: pd.DataFrame,
                 ) -> dict[str, Any] | None:
    """The lack-of-fit test on the noise-weighted fit (refitted if the objective was not).

    None without tracker fit errors in ``table`` or with position measurements.
    """
    from study.calibration import calibrate
    from study.calibration.lack_of_fit import calibration_lack_of_fit

    fit_error = table["error_mm"].to_numpy(float) if "error_mm" in table else None
    if fit_error is None or not np.any(fit_error > 0) or result.residuals.shape[1] != 6:
        return None
    weighted = result if result.objective == "weighted" else calibrate(
        q, measured, result.model, objective="weighted")
    return calibration_lack_of_fit(weighted, measured, fit_error).to_dict()


def format_report(report: dict[str, Any]) -> str:
    """Readable text of :func:`calibration_report`."""
    lines = [f"calibration of {report['dataset']}: model {report['model']} "
             f"({report['n_parameters']} parameters), "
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
        lines.append("(no verification poses in the data set: verification skipped)")
    if "outliers" in report:
        dropped = report["outliers"]
        lines.append("outliers: " + (", ".join(f"id {o['id']} (d = {o['statistic']:.3g})"
                                               for o in dropped) if dropped else
                                     "none dropped"))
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
        rotation = ("" if acc["rotation_deg"] is None
                    else f", {acc['rotation_deg']:.4f} deg")
        lines.append(f"true accuracy over {report['accuracy_over']}: "
                     f"{acc['translation_mm']:.4f} mm{rotation}")
        if report.get("model_error"):
            me = report["model_error"]
            rotation = ("" if me.get("rotation_deg") is None
                        else f", {me['rotation_deg']:.4f} deg")
            lines.append(f"model error (the model's best fit to the true robot, over the "
                         f"grid): {me['translation_mm']:.4f} mm{rotation};"
                         " true/error/z columns are against that projection")
    lines.append("")
    lines.append(pd.DataFrame(report["parameters"]).to_markdown(index=False, floatfmt=".5g"))
    return "\n".join(lines)
