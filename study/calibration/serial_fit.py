"""Calibration of a serial robot's base error parameters from measured tool poses or points.

Levenberg-Marquardt (scipy) on the base parameters of a
:class:`~study.identification.serial_model.SerialModel` (the dropped error parameters stay
at the start's values, zero by default), with the analytic Jacobian of the compiled chain
and the SO(3) factor of the rotation residual. Residual rows per pose: ``dx, dy, dz`` (m)
and, for pose measurements, the rotation vector of ``R R_measured^T`` (rad), each divided
by its noise. The procedure is the platform's, in one place
(:mod:`study.calibration.two_stage`): a first solve with the prior ``sigma``, the noise of
each group of rows (lateral and depth axes of the measuring frame) estimated at its
solution, a second solve with those weights, and a group-wise sandwich covariance with
Satterthwaite degrees of freedom. The chain's first frame is the measuring frame (the
tracker's), so its z axis is the depth axis.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.serial.compliance import gravity_torque, link_side
from sim.tracker import rigid_fit
from sim.transforms import nearest_rotation, rotation_log
from sim.units import MM_PER_M
from study.calibration.fit import TOLERANCE, StopReason, check_design
from study.calibration.residuals import inverse_left_jacobian
from study.calibration.result import FitResult
from study.calibration.two_stage import fit_two_stage, uncertainty_of
from study.calibration.uncertainty import NOISE_GROUPS, POSITION_NOISE_GROUPS
from study.choices import DEFAULT_OBJECTIVE, OBJECTIVES
from study.identification.serial_model import SerialModel

log = logging.getLogger(__name__)


def pose_rms(errors: np.ndarray) -> tuple[float, float]:
    """RMS translation (mm) and rotation (deg) of 6-D errors ``(n, 6)`` (m, rad).

    With 3-column errors (positions) the rotation is NaN.
    """
    t = float(np.sqrt(np.mean(np.sum(errors[:, :3] ** 2, axis=1)))) * 1000.0
    r = (float(np.degrees(np.sqrt(np.mean(np.sum(errors[:, 3:] ** 2, axis=1)))))
         if errors.shape[1] == 6 else float("nan"))
    return t, r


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
        self.seen = seen
        self.joints = seen.sample_joints(poses, rng)
        self.torque = None
        if compliance is not None and np.any(compliance):
            self.torque = gravity_torque(seen.chain).of(self.joints)
        self.true_poses = seen.forward(link_side(self.joints, compliance, self.torque), truth)

    def of(self, errors: np.ndarray, compliance: np.ndarray | None = None,
           ) -> tuple[float, float]:
        """RMS translation (mm) and rotation (deg) of a model with frame ``errors``.

        ``compliance`` ``(J,)``: the model's joint compliances (rad/(N m)), if it has any.
        """
        from sim.transforms import pose_error

        link = self.joints
        if compliance is not None and np.any(compliance):
            if self.torque is None:
                self.torque = gravity_torque(self.seen.chain).of(self.joints)
            link = link_side(self.joints, compliance, self.torque)
        return pose_rms(pose_error(self.seen.forward(link, errors), self.true_poses))


@dataclass
class SerialCalibration(FitResult):
    """What :func:`calibrate_serial` found: every robot's fields, and the serial robot's own.

    The :class:`~study.calibration.result.FitResult` fields are in m and rad, over the base
    set (``x``, ``std``, ...) and the measured rows (``sigma``, ``noise``: 6 rows for pose
    measurements, 3 for positions; ``residuals`` ``(n, rows)``); ``std`` is the platform's
    group-wise sandwich with the Student-t factor (``E[z^2] = 1``).

    Attributes
    ----------
    errors : ndarray, shape (6 (J + 1),)
        Every frame error at the solution (m, rad; those outside the base set at the start).
    residual_rms : float
        RMS of the residual at the end: about 1 under the weighted objective (the weights
        are estimated), in m and rad under the unweighted one.
    jacobian : ndarray, shape (n rows, rank)
        The Jacobian of the weighted residuals at the solution (rows divided by
        :attr:`sigma`).
    compliance : ndarray, shape (J,)
        Every actuated joint's compliance at the solution (rad/(N m)); zero where the model
        has none (:attr:`SerialModel.compliant <study.identification.serial_model.SerialModel>`).
    """

    errors: np.ndarray = field(kw_only=True)
    residual_rms: float = field(kw_only=True)
    jacobian: np.ndarray = field(kw_only=True)
    compliance: np.ndarray = field(kw_only=True)

    @property
    def nfev(self) -> int:
        """Residual evaluations of every solve (:attr:`function_evaluations`)."""
        return self.function_evaluations


def _residuals(model: SerialModel, q: np.ndarray, measured: np.ndarray, errors: np.ndarray,
               weights: np.ndarray, compliance: np.ndarray | None = None,
               torque: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted residuals ``(n rows,)`` and Jacobian; ``weights`` ``(rows,)`` or ``(n, rows)``.

    With the model's compliances, the pose is at the link side ``q + c tau`` (``compliance``
    ``(J,)``, ``torque`` ``(n, J)`` at the readings) and the compliances' columns follow the
    frame errors'.
    """
    link = q if compliance is None else link_side(q, compliance, torque)
    poses, jac = model.robot.pose_and_jacobian(link, errors)
    J = jac[:, :, model.kept]
    if model.compliant.size:
        J = np.concatenate([J, model.compliance_columns(q, jac, torque)], axis=2)
    w = np.broadcast_to(weights, (q.shape[0], weights.shape[-1]))
    dt = poses[:, :3, 3] - measured[:, :3, 3]
    if model.measure == "position":
        return (dt * w).ravel(), (J[:, :3] * w[:, :, None]).reshape(-1, model.rank)
    phi = rotation_log(poses[:, :3, :3] @ np.swapaxes(measured[:, :3, :3], 1, 2))
    rows = np.concatenate([J[:, :3], inverse_left_jacobian(phi) @ J[:, 3:]], axis=1)
    return ((np.concatenate([dt, phi], axis=1) * w).ravel(),
            (rows * w[:, :, None]).reshape(-1, model.rank))


def distance_scale(measured: np.ndarray, measure: str) -> np.ndarray:
    """Each pose's noise scale ``(n,)``: its distance from the tracker over the median's.

    An optical tracker's noise grows linearly with distance (:class:`sim.tracker.TrackerModel`
    and the vendors' volume specifications). A single reflector's position carries exactly
    that noise, so position rows are divided by it and the group sigmas are those at the
    median distance; this keeps the group-wise covariance honest when far poses also have
    the most leverage. A marker body's pose also depends on how its markers face the camera
    (no per-pose scale describes it), so pose measurements keep a scale of 1.
    """
    if measure != "position":
        return np.ones(measured.shape[0])
    distance = np.linalg.norm(measured[:, :3, 3], axis=1)
    median = float(np.median(distance))
    if not median > 0 or not np.all(distance > 0):
        return np.ones(measured.shape[0])
    return distance / median


#: The solver's scale of a joint compliance (rad/(N m)): a harmonic drive's torsional
#: stiffness is of the order of 1e4-1e5 N m/rad.
TYPICAL_COMPLIANCE = 1e-5
#: A nominal start further than this from the data (RMS, mm or deg) is registered first.
REGISTER_ABOVE_MM = 20.0
REGISTER_ABOVE_DEG = 10.0


def _xyz_angles(r: np.ndarray) -> np.ndarray:
    """``(a, b, c)`` with ``r = Rx(a) Ry(b) Rz(c)`` (rad): the error model's rotation order."""
    b = np.arcsin(np.clip(r[0, 2], -1.0, 1.0))
    return np.array([np.arctan2(-r[1, 2], r[2, 2]), b, np.arctan2(-r[0, 1], r[0, 0])])


def registration_start(robot: Any, q: np.ndarray, measured: np.ndarray, measure: str,
                       ) -> np.ndarray:
    """Start errors ``(6 (J + 1),)``: zero, or a rigid registration when nominal is far.

    Levenberg-Marquardt needs a start inside its basin. Simulated data start there (the
    nominal tracker placement is the truth's within millimetres), but a real tracker stands
    anywhere and a marker body sits at any angle: when the nominal model misses the data by
    more than :data:`REGISTER_ABOVE_MM` or :data:`REGISTER_ABOVE_DEG` (RMS), the first
    frame's errors are set by the least-squares rigid fit (Kabsch) of the nominal tool
    points onto the measured ones and, for pose data, the tool frame's rotation by the mean
    rotation left between them. Then the solve starts there.
    """
    errors = np.zeros(robot.n_errors)
    nominal = robot.forward(q)
    p, m = nominal[:, :3, 3], measured[:, :3, 3]
    far = np.sqrt(np.mean(np.sum((p - m) ** 2, axis=1))) * MM_PER_M > REGISTER_ABOVE_MM
    if measure == "pose":
        left = np.swapaxes(nominal[:, :3, :3], 1, 2) @ measured[:, :3, :3]
        angles = np.degrees(np.linalg.norm(rotation_log(left), axis=1))
        far = far or float(np.sqrt(np.mean(angles ** 2))) > REGISTER_ABOVE_DEG
    if not far or q.shape[0] < 3:
        return errors
    shift = rigid_fit(p, m[None])[0][0]                  # m ~ R p + t
    first = robot.chain.joints[0].origin
    e0 = np.linalg.inv(first) @ shift @ first
    errors[:3], errors[3:6] = e0[:3, 3], _xyz_angles(e0[:3, :3])
    if measure == "pose":
        registered = robot.forward(q, errors)
        left = np.swapaxes(registered[:, :3, :3], 1, 2) @ measured[:, :3, :3]
        errors[-3:] = _xyz_angles(nearest_rotation(left.sum(axis=0)))
    log.info("nominal model far from the data: start registered (Kabsch) before LM")
    return errors


def calibrate_serial(model: SerialModel, q: np.ndarray, measured: np.ndarray,
                     sigma: tuple[float, float] = (1e-4, 1e-4),
                     start: np.ndarray | None = None, max_nfev: int = 200,
                     objective: str = DEFAULT_OBJECTIVE, tol: float = TOLERANCE,
                     ) -> SerialCalibration:
    """Identify the base parameters from joint readings and measured tool poses.

    Parameters
    ----------
    model : SerialModel
        The robot and its base parameter set (pose or position measurements).
    q : ndarray, shape (n, J)
        Joint readings (rad, m).
    measured : ndarray, shape (n, 4, 4)
        Measured tool poses in the base frame (m); with position measurements only the
        translations are used.
    sigma : (float, float)
        Noise of the translation (m) and rotation (rad) rows.
    start : ndarray, shape (6 (J + 1),), optional
        Start of every error parameter (default zero).
    max_nfev : int
        Function-evaluation cap.
    tol : float
        The solver's ``ftol``, ``xtol`` and ``gtol`` (default: the platform's
        :data:`~study.calibration.fit.TOLERANCE`, machine precision).
    objective : {"weighted", "unweighted"}
        ``"weighted"``: rows divided by their noise, the noise of each group re-estimated at
        the first solution and solved again (as the platform's weighted objective);
        ``"unweighted"``: the plain sum of squared pose errors in m and rad (the paper's
        eq. 7), one solve. The standard deviations are the group-wise sandwich covariance
        under either (honest when the weights are not the noise's).

    Raises
    ------
    RankDeficientError
        The poses do not identify every base parameter (the message says how many).
    ValueError
        Bad shapes, NaN or an unknown objective.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {list(OBJECTIVES)}")
    q = model.robot.check_joints(q)
    measured = np.asarray(measured, dtype=float)
    if measured.shape != (q.shape[0], 4, 4):
        raise ValueError(f"measured poses must have shape ({q.shape[0]}, 4, 4), got "
                         f"{measured.shape}")
    if not np.all(np.isfinite(measured)):
        raise ValueError("measured poses contain NaN or inf")
    rows = 6 if model.measure == "pose" else 3
    sigma_rows = (np.array([sigma[0]] * 3 + [sigma[1]] * 3)[:rows] if objective == "weighted"
                  else np.ones(rows))
    base = (registration_start(model.robot, q, measured, model.measure) if start is None
            else np.array(start, dtype=float))
    geometric = model.kept.size
    torque = gravity_torque(model.robot.chain).of(q) if model.compliant.size else None

    def split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        errors = base.copy()
        errors[model.kept] = x[:geometric]
        return errors, (model.compliance_of(x) if torque is not None else None)

    # per-pose noise scale (position data, weighted objective only: the unweighted
    # objective is the plain sum of squared errors)
    scale = (distance_scale(measured, model.measure) if objective == "weighted"
             else np.ones(q.shape[0]))
    x_start = np.concatenate([base[model.kept], np.zeros(model.compliant.size)])
    _, jac0 = _residuals(model, q, measured, base, 1.0 / sigma_rows, *split(x_start)[1:],
                         torque)
    condition = check_design(jac0, model.rank, q.shape[0], "base parameters", "", tol)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def problem(row_sigma: np.ndarray, x: np.ndarray | None) -> tuple[Any, Any, np.ndarray]:
        cache.clear()
        weights = 1.0 / (scale[:, None] * row_sigma[None])

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                errors, compliance = split(x)
                cache[key] = _residuals(model, q, measured, errors, weights, compliance,
                                        torque)
            return cache[key]

        return (lambda x: evaluate(x)[0], lambda x: evaluate(x)[1],
                x_start if x is None else x)

    groups = NOISE_GROUPS if rows == 6 else POSITION_NOISE_GROUPS
    # typical errors: a millimetre, a milliradian; compliances a few micro-radians per N m
    x_scale = np.where(model.is_compliance, TYPICAL_COMPLIANCE, 1e-3)
    fit = fit_two_stage(problem, sigma_rows, x_scale, groups, objective == "weighted",
                        1e-12 * sigma_rows, tol, max_nfev)
    result = fit.result
    errors, _ = split(result.x)
    cov, std, dof, noise = uncertainty_of(fit, groups)
    reason = StopReason(int(result.status))
    if not reason.converged:
        log.warning("calibration did not converge: %s (%s)", reason.name, result.message)
    return SerialCalibration(
        result.x.copy(), std, cov, dof, reason.converged, reason, str(result.message),
        int(result.njev or 0), fit.nfev, fit.sigma, noise, objective, condition,
        result.fun.reshape(-1, rows) * fit.sigma * scale[:, None],
        errors=errors, residual_rms=float(np.sqrt(np.mean(result.fun**2))),
        jacobian=result.jac, compliance=model.compliance_of(result.x))
