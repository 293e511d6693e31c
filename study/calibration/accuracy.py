"""What the paper could not measure: accuracy against the true robot.

- :class:`AccuracyGrid`: RMS pose error of an identified model
  against the true mechanism over a dense grid of the joint ranges, noise-free: the joints
  stand at each grid pose, ideal encoders (on the joints) read those angles minus the true
  offsets, and the true marker-body pose (every geometric error source of the truth: axis
  tilts, bar mismatch, marker-definition errors) is compared with what the identified model
  predicts from those readings. A deflection of the actuation that moves a joint is seen by
  its encoder, so it moves the grid point, not the error: the grid needs no compliant
  placement. The bearing clearance is a deterministic function of the pose (its side set
  by the static load, :mod:`sim.clearance`), so the grid's true poses include it like any
  other systematic error. The grid is cell-centred (6 points per joint, 1,296 poses), so it
  weighs the workspace uniformly.
- :meth:`AccuracyGrid.projection`: the truth projected onto a calibration model, the
  model's parameters that best reproduce the true robot over the grid (a noise-free fit
  with the calibration's own row weights, so that it is what that calibration estimates).
  When the model contains
  every error of the truth (the ``clean`` scenario) the projection is the truth; otherwise
  it is what a calibration can at best recover, and the reference for estimation error.
  Its own accuracy over the grid is the *model error*, what no choice of poses removes.
- :class:`SerialAccuracy`: a serial robot's true accuracy, the same score over
  :data:`SERIAL_ACCURACY_POSES` random joint values inside its limits (a serial robot has
  no four-joint grid), with its projection onto a base set.
- :func:`parameter_recovery`: identified minus the reference (the projection), and
  z-scores against the reported standard deviations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sim.kinematics import JOINT_RANGES, forward_kinematics
from sim.parameters import CalibrationModel, Parameters, get_model
from sim.transforms import pose_error
from sim.truth import TrueRobot, closed_loop_angles, true_tool_poses
from sim.truth_record import TruthRecord
from sim.units import MM_PER_M
from study.calibration.residuals import Rms, rms_of

if TYPE_CHECKING:
    from sim.dataset import DataSet
    from sim.placement import Mechanism
    from study.calibration.result import CalibrationResult
    from study.identification.serial_model import SerialModel

#: Grid points per joint of the accuracy grid (6^4 = 1,296 poses).
GRID_POINTS = 6


def workspace_grid(points: int = GRID_POINTS) -> np.ndarray:
    """Joint angles at the cell centres of a regular grid, ``(points^4, 4)`` rad."""
    axes = []
    for lo, hi in JOINT_RANGES:
        edges = np.linspace(lo, hi, points + 1)
        axes.append(0.5 * (edges[:-1] + edges[1:]))
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)


def accuracy_region(seen: Any = None) -> tuple[np.ndarray, str]:
    """The true-accuracy poses at nominal: joint readings ``(m, J)`` and a sentence naming them.

    One rule for every command: the platform's :func:`workspace_grid` (``seen`` None;
    :data:`GRID_POINTS` per joint), a serial robot's :data:`SERIAL_ACCURACY_POSES` uniform
    random joint values inside the limits of its measured chain ``seen``, drawn from seed 0
    (``calibrate``'s :class:`SerialAccuracy`, IA's default region, the envs' IA; a
    Monte-Carlo trial draws its own from its stream).
    """
    if seen is None:
        grid = workspace_grid(GRID_POINTS)
        return grid, f"the workspace grid ({grid.shape[0]} poses over the joint ranges, nominal)"
    q = seen.sample_joints(SERIAL_ACCURACY_POSES, np.random.default_rng(0))
    return q, (f"{SERIAL_ACCURACY_POSES} random joint values inside the limits (seed 0, as "
               "calibrate's true accuracy)")


class AccuracyGrid:
    """True marker-body poses over the workspace grid, computed once per true robot.

    Parameters
    ----------
    truth : TrueRobot
        The mechanism.
    points : int
        Grid points per joint.
    clearance : bool
        Include the robot's bearing clearance (its statics need MuJoCo: about 0.2 ms a pose).
    mechanism : Mechanism, optional
        The truth's compiled mechanism, reused when given.
    """

    def __init__(self, truth: TrueRobot, points: int = GRID_POINTS,
                 clearance: bool = True, mechanism: Mechanism | None = None) -> None:
        physical = workspace_grid(points)
        self.truth = truth
        self.readings = physical - truth.offsets
        self.true_poses = true_tool_poses(physical, truth)
        if clearance and truth.clearance > 0:
            from sim.clearance import tilt_poses
            from sim.placement import Mechanism as Compiled

            if mechanism is None or mechanism.truth is not truth:
                mechanism = Compiled(truth)
            anchors, tilts = mechanism.clearance_tilts(closed_loop_angles(physical, truth))
            self.true_poses = tilt_poses(self.true_poses, anchors, tilts)
        self._projections: dict[tuple[str, bytes], tuple[np.ndarray, Rms]] = {}

    @property
    def description(self) -> str:
        """What the true accuracy is computed over (for reports)."""
        return (f"the workspace grid ({self.readings.shape[0]} poses over the joint "
                "ranges)")

    def projection(self, model: str | CalibrationModel,
                   sigma: np.ndarray | None = None) -> np.ndarray:
        """The truth projected onto ``model``: its best parameters over the grid, ``(p,)``.

        A noise-free fit of the model to the grid's true poses with the row weights
        ``1 / sigma``: the calibration's own weights, so that the projection is what that
        calibration estimates (with misspecification the best fit depends on how
        translation and rotation rows are weighed; against a projection in another metric
        the estimate looks biased by several standard deviations at 100 poses). Lengths in
        mm, angles in rad.

        Parameters
        ----------
        model : str or CalibrationModel
            The calibration model.
        sigma : ndarray, shape (6,), optional
            Row sigmas (mm x3, rad x3), e.g. ``CalibrationResult.sigma``; default the
            tracker noise of the weighted objective's first pass (0.2 mm, 0.3 deg).
        """
        return self._projected(model, sigma)[0]

    def model_error(self, model: str | CalibrationModel,
                    sigma: np.ndarray | None = None) -> Rms:
        """RMS error of the projected model against the truth over the grid (mm, deg)."""
        return self._projected(model, sigma)[1]

    def _projected(self, model: str | CalibrationModel,
                   sigma: np.ndarray | None) -> tuple[np.ndarray, Rms]:
        from study.calibration.fit import DEFAULT_SIGMA, accuracy_only, calibrate

        m = get_model(model)
        rows = (np.array([DEFAULT_SIGMA[0]] * 3 + [np.radians(DEFAULT_SIGMA[1])] * 3)
                if sigma is None else np.asarray(sigma, dtype=float))
        key = (m.name, np.round(rows, 12).tobytes())
        hit = self._projections.get(key)
        if hit is None:
            # start from a projection of the same model in another metric (a few
            # iterations instead of a dozen)
            near = next((v for k, v in self._projections.items() if k[0] == m.name), None)
            start = (Parameters.from_vector(near[0], m) if near is not None else None)
            weights = np.concatenate([rows[:3], np.degrees(rows[3:])])
            # tol 1e-12: half the evaluations, within 1e-7 of a standard deviation of 1e-15's
            with accuracy_only():
                fit = calibrate(self.readings, self.true_poses, m, start=start,
                                weights=weights, objective="weighted", tol=1e-12)
            hit = (fit.x.copy(), self.evaluate(fit.parameters))
            self._projections[key] = hit
        return hit

    def evaluate(self, identified: Parameters) -> Rms:
        """RMS error of the identified model over the grid (mm, deg)."""
        predicted = forward_kinematics(self.readings, identified)
        return rms_of(pose_error(predicted, self.true_poses))      # model - truth

    def score(self, result: CalibrationResult[Parameters]) -> Rms:
        """The true accuracy of a calibration (mm, deg): :meth:`evaluate` of its parameters."""
        return self.evaluate(result.parameters)


#: Joint values, uniform inside the limits, over which a serial robot's true accuracy is
#: scored, in every command (``calibrate``, Monte-Carlo trials, the envs). The platform's is
#: a grid over its joint ranges (:class:`study.calibration.accuracy.AccuracyGrid`).
SERIAL_ACCURACY_POSES = 256


class SerialAccuracy:
    """A serial robot's true-accuracy score: the true poses at random joint values.

    Parameters
    ----------
    seen : SerialRobot
        The measured chain.
    truth : ndarray, shape (6 (J + 1),)
        The true frame errors (m, rad).
    rng : numpy.random.Generator
        Draws the :data:`SERIAL_ACCURACY_POSES` joint values (once, at construction).
    compliance : ndarray, shape (J,), optional
        The true joints' compliance (rad/(N m)): the true poses at the link side.
    """

    def __init__(self, seen: Any, truth: np.ndarray, rng: np.random.Generator,
                 poses: int = SERIAL_ACCURACY_POSES,
                 compliance: np.ndarray | None = None) -> None:
        from sim.serial.compliance import gravity_torque, link_side

        self._projections: dict[tuple[Any, ...], CalibrationResult[np.ndarray]] = {}
        self.seen = seen
        self.readings = seen.sample_joints(poses, rng)
        self.torque = None
        if compliance is not None and np.any(compliance):
            self.torque = gravity_torque(seen.chain).of(self.readings)
        self.true_poses = seen.forward(link_side(self.readings, compliance, self.torque), truth)

    @property
    def description(self) -> str:
        """What the true accuracy is computed over (for reports)."""
        return f"{self.readings.shape[0]} random joint values inside the limits"

    def evaluate(self, errors: np.ndarray, compliance: np.ndarray | None = None) -> Rms:
        """RMS error (mm, deg) of a model with frame ``errors`` against the true poses.

        ``compliance`` ``(J,)``: the model's joint compliances (rad/(N m)), if it has any.
        """
        from sim.serial.compliance import gravity_torque, link_side

        link = self.readings
        if compliance is not None and np.any(compliance):
            if self.torque is None:
                self.torque = gravity_torque(self.seen.chain).of(self.readings)
            link = link_side(self.readings, compliance, self.torque)
        return rms_of(pose_error(self.seen.forward(link, errors), self.true_poses), MM_PER_M)

    def score(self, result: CalibrationResult[np.ndarray]) -> Rms:
        """The true accuracy of a calibration (mm, deg; its compliances included)."""
        return self.evaluate(result.parameters, result.compliance)

    def projection(self, model: SerialModel, sigma: np.ndarray | None = None) -> np.ndarray:
        """The truth projected onto ``model``: its base parameters ``(rank,)`` (m, rad).

        A noise-free fit over these poses: the base-set values that reproduce the true
        robot, the reference of parameter recovery (:meth:`AccuracyGrid.projection`'s
        counterpart). ``sigma`` is not used: the base set reproduces a rigid truth exactly,
        so the fit's row weights do not move it.
        """
        return self._projected(model).x

    def model_error(self, model: SerialModel, sigma: np.ndarray | None = None) -> Rms:
        """RMS error of the projected model against the truth over these poses (mm, deg).

        Zero to rounding unless the base set cannot reproduce the truth (a measured point
        on the last joint's axis, or compliance the model leaves out).
        """
        return self.score(self._projected(model))

    def _projected(self, model: SerialModel) -> CalibrationResult[np.ndarray]:
        from study.calibration.fit import calibrate

        key = (tuple(model.kept.tolist()), tuple(model.compliant.tolist()), model.measure)
        if key not in self._projections:
            self._projections[key] = calibrate(self.readings, self.true_poses, model)
        return self._projections[key]


def exact_base_fit(model: SerialModel, truth: np.ndarray,
                   rng: np.random.Generator) -> CalibrationResult[np.ndarray]:
    """The truth's base values: the base set's noise-free fit to a rigid true robot.

    Over ``4 rank`` joint values drawn from ``rng`` (the draw ``simulate`` and the z-score
    check make after the measured poses); ``x`` is the base values (m, rad) and the fit's
    residuals what the base set cannot reproduce (about 1e-13 m when it is exact).
    """
    from study.calibration.fit import calibrate

    robot = model.robot
    grid = robot.sample_joints(4 * model.kept.size, rng)
    return calibrate(grid, robot.forward(grid, truth), model)


def grid_for_record(record: TruthRecord | dict[str, Any],
                    points: int = GRID_POINTS) -> AccuracyGrid:
    """The accuracy grid of a truth record (or its ``truth.json`` dict)."""
    return AccuracyGrid(truth_from_record(record), points)


def truth_reference(data: DataSet,
                    ) -> tuple[TrueRobot | np.ndarray, AccuracyGrid | SerialAccuracy]:
    """A simulated data set's truth and the grid that scores against it, for any robot.

    The platform's :class:`TrueRobot` and its :class:`AccuracyGrid`; a serial robot's true
    frame errors ``(6 (J + 1),)`` (m, rad) and its :class:`SerialAccuracy` (seed 0, the true
    compliance included). The arguments :func:`study.calibration.outcome.score_calibration`
    takes.

    Raises
    ------
    DataSetError
        The data set has no ``truth.json``.
    """
    truth = data.require_truth()
    if isinstance(truth, TruthRecord):
        return truth_from_record(truth), grid_for_record(truth)
    from sim.serial.dataset import serial_robot_of

    seen = serial_robot_of(data)
    return truth.errors, SerialAccuracy(seen, truth.errors, np.random.default_rng(0),
                                        compliance=truth.joint_compliance(seen))


def truth_from_record(record: TruthRecord | dict[str, Any]) -> TrueRobot:
    """The :class:`TrueRobot` of a truth record (or its ``truth.json`` dict)."""
    if isinstance(record, dict):
        record = TruthRecord.from_dict(record)
    return record.robot()


def parameter_recovery(identified: np.ndarray, std: np.ndarray, reference: np.ndarray,
                       ) -> dict[str, np.ndarray]:
    """Identified minus the reference (mm, rad) and z-scores, each of shape ``(p,)``.

    Parameters
    ----------
    identified, std : ndarray, shape (p,)
        Identified parameters and their standard deviations (mm, rad).
    reference : ndarray, shape (p,)
        What the estimate is compared with: the truth projected onto the model
        (:meth:`AccuracyGrid.projection`), which is the truth itself when the model holds
        every error of the robot.

    Returns
    -------
    dict
        ``{"true": reference, "error", "z"}``.
    """
    reference = np.asarray(reference, dtype=float)
    error = np.asarray(identified) - reference
    with np.errstate(divide="ignore", invalid="ignore"):
        z = error / np.asarray(std)
    return {"true": reference, "error": error, "z": z}


def recovery_rms(error: np.ndarray, model: CalibrationModel | SerialModel,
                 ) -> dict[str, float]:
    """RMS parameter error split by kind: lengths (mm) and angles (deg).

    ``error`` ``(p,)`` is in the model's units: the platform's mm and rad, a serial base
    set's m and rad (its compliances count as neither).
    """
    if isinstance(model, CalibrationModel):
        lengths = np.array([s.kind == "length" for s in model.specs])
        angles, mm_per_length = ~lengths, 1.0
    else:
        lengths, mm_per_length = model.is_length, MM_PER_M
        angles = ~lengths & ~model.is_compliance
    out = {"lengths_mm": float(np.sqrt(np.mean(error[lengths] ** 2))) * mm_per_length
           if lengths.any() else float("nan"),
           "angles_deg": float(np.degrees(np.sqrt(np.mean(error[angles] ** 2))))
           if angles.any() else float("nan")}
    return out
