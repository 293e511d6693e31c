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

from sim.dataset import encoder_angles, load_dataset, measured_poses
from sim.parameters import Parameters
from sim.units import MM_PER_M
from study.calibration.accuracy import grid_for_record, truth_from_record
from study.calibration.outcome import calibration_outcome, prediction_errors
from study.calibration.residuals import Rms
from study.identification.dataset_blocks import select_rows


def calibration_report(directory: Path | str, ids: list[int] | None = None,
                       model: str | None = None, objective: str = "weighted",
                       reject_outliers: bool = False, compliance: bool = False,
                       ) -> dict[str, Any]:
    """Calibrate on any data set folder and collect everything the CLI shows (JSON-ready).

    Parameters
    ----------
    directory : path
        A platform data set, or a serial robot's (``robot.json``).
    ids : list of int, optional
        Pose ids of ``poses.csv`` to calibrate on (default: all).
    model : str, optional
        The platform's calibration model (default ``paper18``); a serial robot is
        calibrated on its base set, and naming a model for it is an error.
    objective : {"weighted", "unweighted"}
        The calibration objective.
    reject_outliers : bool
        Drop and report outlier poses first (:mod:`study.calibration.outliers`; serial
        robots' data sets).
    compliance : bool
        Identify the joints' compliance too (serial robots' data sets;
        :func:`study.identification.serial_model.with_compliance`).

    Raises
    ------
    ValueError
        ``model`` given for a serial data set; bad ids.
    DataSetError
        A malformed file.
    """
    from sim.serial.dataset import is_serial_dataset

    if is_serial_dataset(directory):
        if model is not None:
            raise ValueError(f"model {model!r} is a model of the platform; {directory} is a "
                             "serial robot's data set, calibrated on its base set")
        return serial_calibration_report(directory, ids, objective, reject_outliers,
                                         compliance)
    if compliance:
        raise ValueError("joint compliance is built for serial robots' data sets; the "
                         "platform's joints are read by encoders on the joint side")
    if reject_outliers:
        raise ValueError("outlier rejection is built for serial robots' data sets; the "
                         "platform's calibrate has the lack-of-fit test")
    model = model or "paper18"
    t0 = time.perf_counter()
    data = load_dataset(directory)
    pool = data.poses if ids is None else select_rows(data.poses, ids,
                                                      f"{directory}/poses.csv")
    truth = data.truth
    verification = (None if data.verification is None else
                    (encoder_angles(data.verification), measured_poses(data.verification)))
    grid = grid_for_record(truth) if truth is not None else None
    q, measured = encoder_angles(pool), measured_poses(pool)
    outcome = calibration_outcome(
        q, measured, model, objective, verification,
        truth_from_record(truth) if truth is not None else None, grid)
    result, recovery = outcome.result, outcome.recovery
    nominal = Parameters.nominal()
    specs = result.model.specs
    out = _fit_report(directory, "platform", result.model.name, result, outcome.verification,
                      [spec.name for spec in specs], [spec.unit for spec in specs],
                      np.array([spec.display_factor for spec in specs]),
                      np.array([nominal[spec.name] for spec in specs]),
                      None if recovery is None else recovery["true"])
    out["lack_of_fit"] = _lack_of_fit(result, q, measured, pool)
    if truth is not None:
        out["true_accuracy"] = outcome.accuracy().to_dict()
        assert grid is not None
        out["accuracy_over"] = (f"the workspace grid ({grid.readings.shape[0]} poses over "
                                "the joint ranges)")
        out["recovery_mean_z2"] = float(np.mean(recovery["z"] ** 2)) if recovery else None
        out["model_error"] = outcome.model_error.to_dict() if outcome.model_error else None
        out["recovery_reference"] = "projected"
        out["scenario"] = truth.scenario
    out["seconds"] = time.perf_counter() - t0
    return out


def _fit_report(directory: Path | str, robot: str, model_name: str, result: Any,
                verification: Rms | None, names: list[str], units: list[str],
                factors: np.ndarray, nominal: np.ndarray, true: np.ndarray | None,
                measure: str | None = None) -> dict[str, Any]:
    """The report's keys every robot shares: the fit, its RMS and the parameter table.

    ``factors`` ``(p,)`` turn the model's units into the shown ``units``; ``nominal`` and
    ``true`` ``(p,)`` are in the model's units (``true``: the recovery's reference, None
    without a truth). ``measure``: a serial robot's measurement kind (rotations are None
    for position measurements).
    """
    mm_per_length = result.mm_per_length
    rotation = measure != "position"

    def shown(sigma: np.ndarray) -> dict[str, list[float]]:
        return {"translation_mm": (sigma[:3] * mm_per_length).tolist(),
                "rotation_deg": np.degrees(sigma[3:]).tolist()}

    def rms(value: Rms) -> dict[str, Any]:
        return {"translation_mm": float(value.translation_mm),
                "rotation_deg": float(value.rotation_deg) if rotation else None}

    report_rms = {"initial": rms(result.initial), "final": rms(result.final)}
    if verification is not None:
        report_rms["verification"] = rms(verification)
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
    head: dict[str, Any] = {"dataset": str(directory), "robot": robot}
    if measure is not None:
        head["measure"] = measure
    return {**head, "model": model_name, "n_parameters": len(names),
            "n_poses": int(result.residuals.shape[0]), "objective": result.objective,
            "converged": result.converged, "stop_reason": result.reason.name,
            "message": result.message, "iterations": result.iterations,
            "condition_number": result.condition_number,
            "ill_conditioned": result.ill_conditioned, "row_sigma": shown(result.sigma),
            "noise_estimate": shown(result.noise), "rms": report_rms,
            "parameters": parameters}


def serial_fit(directory: Path | str, ids: list[int] | None = None,
               objective: str = "weighted", reject_outliers: bool = False,
               compliance: bool = False) -> tuple[Any, ...]:
    """A serial data set's calibration, as ``calibrate`` (and ``export``) run it.

    Returns ``(data, seen, model, table, q, measured, fit)``: the data set, the measured
    robot, its base-parameter model, the poses table used, its readings ``(n, J)`` and
    measured poses ``(n, 4, 4)`` (m), and the
    :class:`~study.calibration.result.CalibrationResult`. With
    ``reject_outliers`` the poses :mod:`study.calibration.outliers` drops are left out of
    ``table``, ``q`` and ``measured``, and listed in ``table.attrs["outliers"]`` as
    ``(id, statistic)``. With ``compliance`` the model identifies the joints' compliance
    too.
    """
    from sim.serial.dataset import pose_arrays
    from study.calibration.fit import calibrate
    from study.calibration.outliers import reject_outliers as reject
    from study.identification.dataset_blocks import open_serial_dataset
    from study.identification.serial_model import with_compliance

    data, seen, model = open_serial_dataset(directory)
    if compliance:
        model = with_compliance(model)
    table = data.poses if ids is None else select_rows(data.poses, ids,
                                                       f"{directory}/poses.csv")
    q, measured = pose_arrays(seen, table)
    if not reject_outliers:
        return data, seen, model, table, q, measured, calibrate(q, measured, model,
                                                                objective=objective)
    outcome = reject(lambda kept: calibrate(q[kept], measured[kept], model,
                                            objective=objective),
                     np.linalg.norm(measured[:, :3, 3], axis=1))
    ids_all = table["id"].to_numpy()
    kept_table = table.iloc[outcome.kept].copy()
    kept_table.attrs["outliers"] = [(int(ids_all[i]), d) for i, d in outcome.dropped]
    return (data, seen, model, kept_table, q[outcome.kept], measured[outcome.kept],
            outcome.fit)


#: A base set whose noise-free fit to the truth leaves more than this (mm RMS) is not exact.
EXACT_BASE_MM = 1e-6
#: A left-out joint deflection below this (rad: 10 um at a metre, a fifth of the tracker's
#: lateral noise) does not count as a model error of a serial robot's report.
NEGLIGIBLE_SAG_RAD = 1e-5


def serial_calibration_report(directory: Path | str, ids: list[int] | None = None,
                              objective: str = "weighted", reject_outliers: bool = False,
                              compliance: bool = False) -> dict[str, Any]:
    """:func:`calibration_report` of a serial robot's data set (the same keys).

    The columns are the base set's; ``nominal`` is 0 (they are errors of the nominal
    chain); ``true`` is the truth's base values (exact: the base set reproduces the true
    robot, so there is no model error); true accuracy over
    :data:`~study.calibration.accuracy.SERIAL_ACCURACY_POSES` random joint values inside
    the limits (seed 0). Rotations are None for position measurements. A compliance is in
    urad/(N m); a truth with compliance scores the model at its link side.
    """
    from sim.serial.dataset import pose_arrays
    from study.calibration.accuracy import SERIAL_ACCURACY_POSES, SerialAccuracy
    from study.calibration.residuals import rms_of

    t0 = time.perf_counter()
    data, seen, model, table, q, measured, fit = serial_fit(directory, ids, objective,
                                                            reject_outliers, compliance)
    rows = 6 if model.measure == "pose" else 3
    verification = None
    if data.verification is not None and len(data.verification):
        verification = rms_of(prediction_errors(fit, *pose_arrays(seen, data.verification)),
                              MM_PER_M)
    truth = data.truth
    geometric = model.kept.size
    if truth is not None and truth.base_parameters != model.names[:geometric]:
        raise ValueError(f"{directory}/truth.json: its base parameters are not the robot's "
                         "base set; the truth belongs to another model")
    true_values = None if truth is None else np.concatenate(
        [truth.base_values, truth.joint_compliance(seen)[model.compliant]])
    factors = np.where(model.is_length, MM_PER_M,
                       np.where(model.is_compliance, 1e6, float(np.degrees(1.0))))
    units = ["mm" if length else "urad/Nm" if c else "deg"
             for length, c in zip(model.is_length, model.is_compliance, strict=True)]
    out = _fit_report(directory, seen.chain.name, f"{seen.chain.name} base set", fit,
                      verification, model.names, units, factors, np.zeros(model.rank),
                      true_values, model.measure)
    out["lack_of_fit"] = _lack_of_fit(fit, q, measured, table)
    if reject_outliers:
        out["outliers"] = [{"id": i, "statistic": d} for i, d in table.attrs["outliers"]]
    if truth is not None and true_values is not None:
        true_compliance = truth.joint_compliance(seen)
        scored = SerialAccuracy(seen, truth.errors, np.random.default_rng(0),
                                compliance=true_compliance)
        got = scored.score(fit)
        out["true_accuracy"] = {"translation_mm": got.translation_mm,
                                "rotation_deg": got.rotation_deg if rows == 6 else None}
        out["accuracy_over"] = (f"{SERIAL_ACCURACY_POSES} random joint values inside the "
                                "limits")
        out["model_error"] = None
        omitted = true_compliance.copy()
        omitted[model.compliant] = 0.0
        # the largest link deflection the model leaves out (rad), over the scored poses
        # (their torques exist whenever the truth is compliant)
        sag = (float(np.max(np.abs(scored.torque * omitted)))
               if np.any(omitted) and scored.torque is not None else 0.0)
        left = truth.base_fit_residual
        inexact = left is not None and left["translation_mm"] > EXACT_BASE_MM
        out["recovery_reference"] = (
            f"the base set's best fit to the truth: it leaves "
            f"{left['translation_mm']:.3g} mm RMS on the truth's grid (a model error; a "
            f"measured point off the last joint's axis, --tool-offset, removes it)"
            if inexact and left is not None else
            "exact" if sag < NEGLIGIBLE_SAG_RAD else
            f"the truth's frame errors; the model leaves out joint compliance that deflects "
            f"a link by up to {sag:.3g} rad (a model error)")
        if inexact and left is not None:
            out["model_error"] = dict(left)
        z = (fit.x - true_values) / fit.std
        out["recovery_mean_z2"] = float(np.mean(z**2))
        out["scenario"] = data.settings.extra.get("scenario")
    out["seconds"] = time.perf_counter() - t0
    return out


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
        lines.append("(no verification.csv in the data set: verification skipped)")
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
