"""The study: identification, calibration, pose selection, experiments, reports and envs.

Layers, bottom up: :mod:`study.identification` (what poses can tell) ->
:mod:`study.calibration` (fit, uncertainty, true accuracy) -> :mod:`study.selection` (which
poses) -> :mod:`study.experiments` (the paper's protocol, Monte-Carlo) ->
:mod:`study.reporting` (tables, figures, reports); :mod:`study.env` (gymnasium) and
:mod:`study.cli` sit on top. The names below are the public API (imported on first use).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim.lazy_exports import lazy_exports

_EXPORTS = {
    "CRITERIA": "study.identification.indices", "all_criteria": "study.identification.indices",
    "criterion_value": "study.identification.indices",
    "Conventions": "study.identification.conventions",
    "get_conventions": "study.identification.conventions",
    "IdentificationJacobian": "study.identification.jacobian",
    "identification_jacobian": "study.identification.jacobian",
    "analyse": "study.identification.identifiability",
    "CalibrationResult": "study.calibration", "calibrate": "study.calibration",
    "CalibrationOutcome": "study.calibration", "calibration_outcome": "study.calibration",
    "AccuracyGrid": "study.calibration", "Rms": "study.calibration",
    "model_errors": "study.calibration", "rms_of": "study.calibration",
    "SerialAccuracy": "study.calibration", "prediction_errors": "study.calibration",
    "base_parameters": "study.identification.serial_model",
    "SEARCHES": "study.selection", "Problem": "study.selection",
    "SelectionResult": "study.selection", "select": "study.selection",
    "ProtocolConfig": "study.experiments.protocol", "StudyResult": "study.experiments.protocol",
    "run_protocol": "study.experiments.protocol",
    "TrialSpec": "study.experiments.trials", "SweepSpec": "study.experiments.trials",
    "register_rule": "study.experiments.trials", "RobotSpec": "study.experiments.worlds",
    "run_study": "study.experiments.montecarlo", "RunReport": "study.experiments.montecarlo",
    "answer_table": "study.experiments.statistics",
    "write_report": "study.reporting.report",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from study.calibration import (
        AccuracyGrid,
        CalibrationOutcome,
        CalibrationResult,
        Rms,
        SerialAccuracy,
        calibrate,
        calibration_outcome,
        model_errors,
        prediction_errors,
        rms_of,
    )
    from study.experiments.montecarlo import RunReport, run_study
    from study.experiments.protocol import ProtocolConfig, StudyResult, run_protocol
    from study.experiments.statistics import answer_table
    from study.experiments.trials import SweepSpec, TrialSpec, register_rule
    from study.experiments.worlds import RobotSpec
    from study.identification.conventions import Conventions, get_conventions
    from study.identification.identifiability import analyse
    from study.identification.indices import CRITERIA, all_criteria, criterion_value
    from study.identification.jacobian import IdentificationJacobian, identification_jacobian
    from study.identification.serial_model import base_parameters
    from study.reporting.report import write_report
    from study.selection import SEARCHES, Problem, SelectionResult, select
