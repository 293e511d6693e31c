"""Calibration: fit the chain to measured poses, its uncertainty, and how good the result is.

- :mod:`~study.calibration.residuals`: pose residuals ``model - measured`` and their RMS;
- :mod:`~study.calibration.fit`: :func:`calibrate` (Levenberg-Marquardt, two objectives) for
  the platform or a serial robot's base set;
- :mod:`~study.calibration.uncertainty`: noise groups, sandwich covariance, t degrees of freedom;
- :mod:`~study.calibration.accuracy`: true accuracy on a workspace grid and parameter recovery;
- :mod:`~study.calibration.outcome`: calibrate, verify, recover and score in one call.
"""

from study.calibration.accuracy import (
    AccuracyGrid,
    SerialAccuracy,
    grid_for_record,
    parameter_recovery,
    recovery_rms,
    truth_from_record,
    workspace_grid,
)
from study.calibration.fit import (
    DEFAULT_OBJECTIVE,
    DEFAULT_SIGMA,
    OBJECTIVES,
    PAPER_OBJECTIVE,
    CalibrationResult,
    StopReason,
    accuracy_only,
    calibrate,
)
from study.calibration.outcome import CalibrationOutcome, calibration_outcome, prediction_errors
from study.calibration.residuals import Rms, model_errors, residual_functions, rms_of
from study.calibration.uncertainty import NOISE_GROUPS, component_noise, sandwich_covariance

__all__ = [
    "DEFAULT_OBJECTIVE", "DEFAULT_SIGMA", "NOISE_GROUPS", "OBJECTIVES", "PAPER_OBJECTIVE",
    "AccuracyGrid", "CalibrationOutcome", "CalibrationResult", "Rms", "SerialAccuracy",
    "StopReason", "accuracy_only", "calibrate",
    "calibration_outcome", "component_noise", "grid_for_record", "model_errors",
    "parameter_recovery", "prediction_errors", "recovery_rms", "residual_functions", "rms_of",
    "sandwich_covariance", "truth_from_record", "workspace_grid",
]
