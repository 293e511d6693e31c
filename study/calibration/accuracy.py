"""What the paper could not measure: accuracy against the true robot.

- :class:`AccuracyGrid`: RMS pose error of an identified model
  against the true mechanism over a dense grid of the joint ranges, noise-free: the joints
  stand at each grid pose, ideal encoders (on the joints) read those angles minus the true
  offsets, and the true marker-body pose (every geometric error source of the truth: axis
  tilts, bar mismatch, marker-definition errors) is compared with what the identified model
  predicts from those readings. A deflection of the actuation that moves a joint is seen by
  its encoder, so it moves the grid point, not the error: the grid needs no compliant
  placement. The grid is cell-centred (6 points per joint, 1,296 poses), so it weighs the
  workspace uniformly.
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
from sim.truth_record import TruthRecord
from study.calibration.residuals import Rms, rms_of

#: Grid points per joint of the accuracy grid (6^4 = 1,296 poses).
GRID_POINTS = 6


def workspace_grid(points: int = GRID_POINTS) -> np.ndarray:
    """Joint angles at the cell centres of a regular grid, ``(points^4, 4)`` rad."""
    axes = []
    for lo, hi in JOINT_RANGES:
        edges = np.linspace(lo, hi, points + 1)
        axes.append(0.5 * (edges[:-1] + edges[1:]))
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)


class AccuracyGrid:
    """True marker-body poses over the workspace grid, computed once per true robot.

    Parameters
    ----------
    truth : TrueRobot
        The mechanism.
    points : int
        Grid points per joint.
    """

    def __init__(self, truth: TrueRobot, points: int = GRID_POINTS) -> None:
        physical = workspace_grid(points)
        self.readings = physical - truth.offsets
        self.true_poses = true_tool_poses(physical, truth)

    def evaluate(self, identified: Parameters) -> Rms:
        """RMS error of the identified model over the grid (mm, deg)."""
        predicted = forward_kinematics(self.readings, identified)
        return rms_of(pose_error(predicted, self.true_poses))      # model - truth


def grid_for_record(record: TruthRecord | dict[str, Any],
                    points: int = GRID_POINTS) -> AccuracyGrid:
    """The accuracy grid of a truth record (or its ``truth.json`` dict)."""
    return AccuracyGrid(truth_from_record(record), points)


def truth_from_record(record: TruthRecord | dict[str, Any]) -> TrueRobot:
    """The :class:`TrueRobot` of a truth record (or its ``truth.json`` dict)."""
    if isinstance(record, dict):
        record = TruthRecord.from_dict(record)
    return record.robot()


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
