"""What the paper could not measure: accuracy against the true robot.

- :func:`true_accuracy`: RMS pose error of an identified model against the true mechanism
  over a dense grid of the joint ranges, noise-free. The true mechanism is the exact
  (analytic, equal to MuJoCo's exact placement) geometry with every error source of the
  truth (axis tilts, bar mismatch); servo sag under load is excluded, so this is the
  geometric accuracy of the calibrated model.
- :func:`parameter_recovery`: identified minus true, and z-scores against the reported
  standard deviations.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.kinematics import JOINT_RANGES, forward_kinematics
from sim.parameters import CalibrationModel, Parameters
from sim.transforms import pose_error
from sim.truth import TrueRobot, true_tool_poses
from study.calibration import Rms, rms_of

#: Grid points per joint of the accuracy grid (5^4 = 625 poses).
GRID_POINTS = 5


def workspace_grid(points: int = GRID_POINTS) -> np.ndarray:
    """Physical joint angles on a regular grid over the joint ranges, ``(points^4, 4)`` rad."""
    axes = [np.linspace(lo, hi, points) for lo, hi in JOINT_RANGES]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)


def truth_from_record(record: dict[str, Any]) -> TrueRobot:
    """The :class:`TrueRobot` of a ``truth.json`` record."""
    return TrueRobot.from_dict({"parameters": record["true"], **record.get("extra_errors", {})})


def true_accuracy(identified: Parameters, truth: TrueRobot, points: int = GRID_POINTS) -> Rms:
    """RMS error of the identified model against the true mechanism over the grid.

    At each grid pose the true mechanism sits at physical angles ``theta``; ideal encoders
    read ``theta - true offsets``; the model predicts the pose from those readings.
    """
    theta = workspace_grid(points)
    true_poses = true_tool_poses(theta, truth)
    predicted = forward_kinematics(theta - truth.offsets, identified)
    return rms_of(pose_error(true_poses, predicted))


def parameter_recovery(identified: np.ndarray, std: np.ndarray, truth: Parameters,
                       model: CalibrationModel) -> dict[str, np.ndarray]:
    """Identified minus true (mm, rad) and z-scores, each of shape ``(p,)``."""
    true = truth.to_vector(model)
    error = np.asarray(identified) - true
    with np.errstate(divide="ignore", invalid="ignore"):
        z = error / np.asarray(std)
    return {"true": true, "error": error, "z": z}


def recovery_rms(error: np.ndarray, model: CalibrationModel) -> dict[str, float]:
    """RMS parameter error split by kind: lengths (mm) and angles (deg)."""
    lengths = np.array([s.kind == "length" for s in model.specs])
    out = {"lengths_mm": float(np.sqrt(np.mean(error[lengths] ** 2))) if lengths.any()
           else float("nan"),
           "angles_deg": float(np.degrees(np.sqrt(np.mean(error[~lengths] ** 2))))
           if (~lengths).any() else float("nan")}
    return out
