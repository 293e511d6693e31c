"""A serial robot's calibration problem: its residuals, noise scale and registered start.

Levenberg-Marquardt (:func:`study.calibration.fit.calibrate`, the procedure every robot
shares) on the base parameters of a
:class:`~study.identification.serial_model.SerialModel` (the dropped error parameters stay
at the start's values, zero by default), with the analytic Jacobian of the compiled chain
and the SO(3) factor of the rotation residual. Residual rows per pose: ``dx, dy, dz`` (m)
and, for pose measurements, the rotation vector of ``R R_measured^T`` (rad), each divided
by its noise. The chain's first frame is the measuring frame (the tracker's), so its z axis
is the depth axis of the noise groups. This module builds the
:class:`~study.calibration.setup.FitSetup`; the solve is the platform's.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from sim.serial.compliance import gravity_torque, link_side
from sim.tracker import rigid_fit
from sim.transforms import nearest_rotation, pose_error, rotation_log
from sim.units import MM_PER_M
from study.calibration.residuals import inverse_left_jacobian
from study.calibration.setup import FitSetup, checked_measurements
from study.calibration.two_stage import TwoStageFit
from study.calibration.uncertainty import NOISE_GROUPS, POSITION_NOISE_GROUPS
from study.identification.serial_model import SerialModel

log = logging.getLogger(__name__)

#: Prior row sigmas of a serial robot's weighted objective: 0.1 mm and 0.1 mrad (m, rad).
SERIAL_SIGMA = (1e-4, 1e-4)


def chain_residuals(model: SerialModel, q: np.ndarray, measured: np.ndarray,
                    errors: np.ndarray, weights: np.ndarray,
                    compliance: np.ndarray | None = None, torque: np.ndarray | None = None,
                    ) -> tuple[np.ndarray, np.ndarray]:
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


def serial_setup(model: SerialModel, q: Any, measured: Any, start: np.ndarray | None,
                 fixed_sigma: np.ndarray | None, objective: str) -> FitSetup[np.ndarray]:
    """The :class:`~study.calibration.setup.FitSetup` of a serial robot's data set.

    Parameters
    ----------
    model : SerialModel
        The robot and its base parameter set (pose or position measurements).
    q : array_like, shape (n, J)
        Joint readings (rad, m).
    measured : array_like, shape (n, 4, 4)
        Measured tool poses in the measuring frame (m); with position measurements only the
        translations are used.
    start : ndarray, shape (6 (J + 1),), optional
        Start of every error parameter (default zero, or a registration when the nominal
        model is far from the data: :func:`registration_start`).
    fixed_sigma : ndarray, shape (6,), optional
        Fixed row sigmas (m x3, rad x3) of the weighted objective; None: estimated.
    objective : {"weighted", "unweighted"}
        Under "unweighted" the rows are in m and rad, unscaled (the paper's eq. 7).
    """
    q = model.robot.check_joints(q)
    measured = checked_measurements(q, measured)
    rows = 6 if model.measure == "pose" else 3
    weighted = objective == "weighted"
    if not weighted:
        sigma_rows = np.ones(rows)
    else:
        sigma_rows = (np.array([SERIAL_SIGMA[0]] * 3 + [SERIAL_SIGMA[1]] * 3)
                      if fixed_sigma is None else fixed_sigma)[:rows]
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
    scale = distance_scale(measured, model.measure) if weighted else np.ones(q.shape[0])
    x_start = np.concatenate([base[model.kept], np.zeros(model.compliant.size)])
    _, design = chain_residuals(model, q, measured, base, 1.0 / sigma_rows,
                                *split(x_start)[1:], torque)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def problem(row_sigma: np.ndarray, x: np.ndarray | None) -> tuple[Any, Any, np.ndarray]:
        cache.clear()
        weights = 1.0 / (scale[:, None] * row_sigma[None])

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                errors, compliance = split(x)
                cache[key] = chain_residuals(model, q, measured, errors, weights, compliance,
                                             torque)
            return cache[key]

        return (lambda x: evaluate(x)[0], lambda x: evaluate(x)[1],
                x_start if x is None else x)

    def residuals(fit: TwoStageFit, _: np.ndarray) -> np.ndarray:
        return fit.result.fun.reshape(-1, rows) * fit.sigma * scale[:, None]

    def start_residuals() -> np.ndarray:       # the start given, else the nominal chain
        errors = np.zeros(model.robot.n_errors) if start is None else base
        return pose_error(model.robot.forward(q, errors), measured)[:, :rows]

    return FitSetup(
        model=model, n_poses=q.shape[0], sigma=sigma_rows,
        groups=NOISE_GROUPS if rows == 6 else POSITION_NOISE_GROUPS, names=model.names,
        # typical errors: a millimetre, a milliradian; compliances a few micro-radians/(N m)
        x_scale=np.where(model.is_compliance, TYPICAL_COMPLIANCE, 1e-3),
        floor=1e-12 * sigma_rows, reestimate=weighted and fixed_sigma is None,
        design=design, what="base parameters", advice="", problem=problem,
        identified=lambda x: split(x)[0], residuals=residuals,
        start_residuals=start_residuals, compliance=model.compliance_of,
        mm_per_length=MM_PER_M)
