"""Nonlinear least-squares calibration of the chain from measured poses.

Residuals (per pose, rows as in :mod:`study.identification.jacobian`): ``model(x) - measured`` in
translation (mm) and ``log(R_model R_meas^T)`` in rotation (rad), multiplied by row weights
``1 / sigma`` (one sigma per row component). The Jacobian is analytic: the chain's screw
Jacobian times the inverse left Jacobian of SO(3) for the rotation rows, so it is exact
even where the rotation residual is not small.

Solver: MINPACK Levenberg-Marquardt, as scipy's ``least_squares(method="lm")`` runs it
(:func:`study.calibration.lm.lm_solve`: the same routine and arguments, less wrapping). The
problem is small, dense, unconstrained and smooth, which is what LM is for; it converges in a
handful of iterations from nominal and needs no bounds (a bound would bias the estimate and
its covariance). ``x_scale`` is the parameters' expected deviations, so millimetres and
radians are balanced.

Objective: ``objective="weighted"`` (default) minimises the noise-weighted sum of squares:
``weights="estimated"`` solves once with the default tracker noise (0.2 mm, 0.3 deg),
estimates the noise of each residual group (see below) from those residuals, and solves
again with them, so translation and rotation rows, and the tracker's depth axis, are
weighted by their own noise. A tuple ``(sigma_mm, sigma_deg)`` or an array of
six sigmas fixes them. ``objective="unweighted"`` is the paper's eq. (7): the plain sum of
squared pose errors, translation in metres and rotation in radians (the units its index
tables are in), with no weighting.

Every robot: :func:`calibrate` takes the platform's calibration model or a serial robot's
base set (:class:`~study.identification.serial_model.SerialModel`); each supplies its
residuals as a :class:`~study.calibration.setup.FitSetup` (the platform's here, a serial
robot's in :mod:`study.calibration.serial_residuals`), and the rest is one procedure: the
checks of the design, the two solves and the noise estimate between them
(:mod:`study.calibration.two_stage`), the uncertainty
(:mod:`study.calibration.uncertainty`) and one :class:`CalibrationResult`.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from sim.errors import RankDeficientError
from sim.kinematics import JOINT_RANGES, check_joint_angles, pose_and_jacobian
from sim.parameters import DEG, CalibrationModel, Parameters, expected_deviations, get_model
from sim.threads import limit_blas_threads
from sim.units import MM_PER_M
from study.calibration.residuals import Rms, model_errors, residual_functions, rms_of
from study.calibration.result import CalibrationResult as CalibrationResult
from study.calibration.result import StopReason as StopReason
from study.calibration.setup import FitSetup, checked_measurements
from study.calibration.two_stage import fit_two_stage, uncertainty_of
from study.calibration.uncertainty import (
    NOISE_GROUPS,
    uncertainty_wanted,
)
from study.calibration.uncertainty import accuracy_only as accuracy_only
from study.choices import DEFAULT_OBJECTIVE as DEFAULT_OBJECTIVE
from study.choices import OBJECTIVES as OBJECTIVES
from study.choices import PAPER_OBJECTIVE as PAPER_OBJECTIVE
from study.identification.identifiability import numerical_rank

if TYPE_CHECKING:
    from study.identification.serial_model import SerialModel

log = logging.getLogger(__name__)

#: The solver's default ftol = xtol = gtol: converged to machine precision.
TOLERANCE = 1e-15
#: Default tracker noise for the first weighting pass: translation mm, rotation deg.
DEFAULT_SIGMA = (0.2, 0.3)
#: Row sigmas of the unweighted objective: 1 m for translation, 1 rad for rotation (mm, deg),
#: i.e. the plain sum of squares in metres and radians.
UNWEIGHTED_SIGMA = (1000.0, float(np.degrees(1.0)))
# OBJECTIVES, DEFAULT_OBJECTIVE (statistically efficient; its standard deviations are the
# ones ``bench zscores`` checks) and PAPER_OBJECTIVE (the paper's eq. 7): study.choices
#: Condition number (unit-norm columns) above which the start is reported ill-conditioned.
ILL_CONDITIONED = 1e8


def _check_inputs(q: Any, measured: Any, model: CalibrationModel) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    q = check_joint_angles(q)
    measured = checked_measurements(q, measured)
    R = measured[:, :3, :3]
    off = (np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2)) > 1e-6) | (
        np.linalg.det(R) < 0) | (np.abs(measured[:, 3] - [0, 0, 0, 1]).max(axis=1) > 1e-12)
    if off.any():
        raise ValueError(f"measured poses {np.flatnonzero(off)[:10].tolist()} (0-based) are not "
                         "rigid transforms (rotation not orthonormal with det +1, or last row "
                         "not 0 0 0 1)")
    outside = np.any((q < JOINT_RANGES[:, 0] - 0.5) | (q > JOINT_RANGES[:, 1] + 0.5), axis=1)
    if outside.any():
        log.warning("%d encoder reading(s) lie more than 0.5 rad outside the joint ranges "
                    "(first: pose %d, %s rad): degrees instead of radians?", outside.sum(),
                    int(np.flatnonzero(outside)[0]), np.round(q[outside][0], 3).tolist())
    if 6 * q.shape[0] < model.n_parameters:
        need = -(-model.n_parameters // 6)
        raise ValueError(f"too few poses for model {model.name!r}: {q.shape[0]} poses x 6 rows "
                         f"< {model.n_parameters} parameters; use at least {need} poses")
    return q, measured


def _sigma_rows(weights: Any) -> np.ndarray:
    arr = np.asarray(weights, dtype=float).ravel()
    if arr.size == 2:
        arr = np.array([arr[0]] * 3 + [arr[1] * DEG] * 3)
    elif arr.size == 6:
        arr = np.concatenate([arr[:3], arr[3:] * DEG])
    else:
        raise ValueError(f"weights must be 'estimated', (sigma_mm, sigma_deg) or six sigmas, "
                         f"got {weights!r}")
    if not np.all(arr > 0):
        raise ValueError(f"row sigmas must be positive, got {weights!r}")
    return arr




def check_design(stacked: np.ndarray, n_parameters: int, n_poses: int, what: str,
                 advice: str, tol: float) -> float:
    """Refuse a rank-deficient design or a bad tolerance; warn when ill-conditioned.

    The start's checks of every robot's calibration.

    Parameters
    ----------
    stacked : ndarray, shape (rows, n_parameters)
        The weighted Jacobian at the start.
    n_parameters : int
        Parameters the design must identify.
    n_poses : int
        Poses stacked (for the message).
    what : str
        The parameters, for the messages (``"parameters of 'paper18'"``, ``"base
        parameters"``).
    advice : str
        Appended to the rank-deficiency message after "add poses that move every joint".
    tol : float
        The solver's tolerance (between the machine epsilon and 1).

    Returns
    -------
    float
        The condition number of ``stacked`` with unit-norm columns.

    Raises
    ------
    RankDeficientError, ValueError
    """
    rank, sv = numerical_rank(stacked)
    if rank < n_parameters:
        raise RankDeficientError(f"rank-deficient design: these {n_poses} poses identify "
                                 f"only {rank} of the {n_parameters} {what}; add poses that "
                                 f"move every joint{advice}")
    condition = float(sv[0] / sv[-1])
    if condition > ILL_CONDITIONED:
        log.warning("identification Jacobian is ill-conditioned at the start (condition "
                    "number %.3g > %.0e): some %s are barely identifiable from these poses",
                    condition, ILL_CONDITIONED, what)
    if not 2.2e-16 < tol < 1.0:
        raise ValueError(f"tol must lie between the machine epsilon and 1, got {tol!r}")
    return condition


def platform_setup(q: Any, measured: Any, model: str | CalibrationModel,
                   start: Parameters | None, fixed_sigma: np.ndarray | None, objective: str,
                   ) -> FitSetup[Parameters]:
    """The platform's :class:`~study.calibration.setup.FitSetup` (mm, rad).

    ``fixed_sigma`` ``(6,)``: fixed row sigmas (mm x3, rad x3) of the weighted objective;
    None: the default tracker noise, then estimated.
    """
    m = get_model(model)
    q, measured = _check_inputs(q, measured, m)
    begin = start or Parameters.nominal()
    if objective == "unweighted":
        sigma = _sigma_rows(UNWEIGHTED_SIGMA)
    else:
        sigma = _sigma_rows(DEFAULT_SIGMA) if fixed_sigma is None else fixed_sigma
    _, jac0 = pose_and_jacobian(q, begin)
    design = (jac0[:, :, m.indices] / sigma[None, :, None]).reshape(-1, m.n_parameters)

    def problem(row_sigma: np.ndarray, x: np.ndarray | None) -> tuple[Any, Any, np.ndarray]:
        at = begin if x is None else Parameters.from_vector(x, m, base=begin)
        return residual_functions(q, measured, m, at, row_sigma)

    return FitSetup(
        model=m, n_poses=q.shape[0], sigma=sigma, groups=NOISE_GROUPS,
        names=list(m.parameter_names), x_scale=expected_deviations(m),
        floor=1e-12 * np.maximum(sigma, 1.0),
        reestimate=objective == "weighted" and fixed_sigma is None, design=design,
        what=f"parameters of {m.name!r}", advice=", or use a smaller model", problem=problem,
        identified=lambda x: Parameters.from_vector(x, m, base=begin),
        residuals=lambda _, identified: model_errors(q, measured, identified),
        start_residuals=lambda: model_errors(q, measured, begin),
        compliance=lambda _: np.zeros(0), mm_per_length=1.0)


@overload
def calibrate(q: np.ndarray, measured: np.ndarray, model: SerialModel,
              start: np.ndarray | None = None, weights: Any = "estimated",
              max_nfev: int = 200, objective: str = DEFAULT_OBJECTIVE,
              tol: float = TOLERANCE) -> CalibrationResult[np.ndarray]: ...


@overload
def calibrate(q: np.ndarray, measured: np.ndarray, model: str | CalibrationModel = "paper18",
              start: Parameters | None = None, weights: Any = "estimated",
              max_nfev: int = 200, objective: str = DEFAULT_OBJECTIVE,
              tol: float = TOLERANCE) -> CalibrationResult[Parameters]: ...


def calibrate(q: np.ndarray, measured: np.ndarray, model: Any = "paper18",
              start: Any = None, weights: Any = "estimated", max_nfev: int = 200,
              objective: str = DEFAULT_OBJECTIVE, tol: float = TOLERANCE,
              ) -> CalibrationResult[Any]:
    """Identify a robot's model from joint readings and measured tool poses.

    Parameters
    ----------
    q : array_like, shape (n, J)
        Joint readings: the platform's four encoder angles (rad), a serial robot's joint
        values (rad, m).
    measured : array_like, shape (n, 4, 4)
        Measured tool poses in the tracker frame (the platform's marker body in mm, a serial
        robot's tool in m; with position measurements only the translations are used).
    model : str, CalibrationModel or SerialModel
        The platform's ``paper18`` (default) or ``full``, or a serial robot's base set
        (:func:`~study.identification.serial_model.base_parameters`).
    start : Parameters or ndarray of shape (6 (J + 1),), optional
        Start (default nominal: the platform's nominal chain, a serial robot's zero frame
        errors or a registration when the nominal model misses the data by more than 20 mm
        or 10 deg); parameters outside the model keep these values.
    weights : "estimated", (sigma_mm, sigma_deg) or array of six sigmas (mm x3, deg x3)
        Row weighting of the weighted objective (see the module docstring).
    max_nfev : int
        Function-evaluation cap per solve.
    objective : {"weighted", "unweighted"}
        Noise-weighted least squares, or the paper's plain sum of squared pose errors in
        metres and radians (then ``weights`` must stay ``"estimated"``).
    tol : float
        The solver's ``ftol``, ``xtol`` and ``gtol`` (default :data:`TOLERANCE`: run to
        machine precision). 1e-12 halves the evaluations; the estimate then moves by less
        than 2e-4 of an expected deviation (worst of 40 robots, paper scenario, 6 poses;
        1e-5 with 15 poses).

    Returns
    -------
    CalibrationResult
        ``parameters``: the platform's :class:`~sim.parameters.Parameters` or a serial
        robot's frame errors.

    Raises
    ------
    ValueError
        Bad shapes, NaN, too few poses, an unknown objective or weights, or a rank-deficient
        design (:class:`~sim.errors.RankDeficientError`: the message says how many
        parameters the poses identify and what to do).
    """
    t0 = time.perf_counter()
    limit_blas_threads()
    if isinstance(max_nfev, bool) or not isinstance(max_nfev, int | np.integer) or max_nfev < 1:
        raise TypeError(f"max_nfev must be a positive integer, got {max_nfev!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {list(OBJECTIVES)}")
    if isinstance(weights, str) and weights != "estimated":
        raise ValueError(f"unknown weights {weights!r}; use 'estimated', (sigma_mm, sigma_deg) "
                         "or six sigmas")
    if objective == "unweighted" and not isinstance(weights, str):
        raise ValueError("the unweighted objective takes no weights; drop weights= or use "
                         "objective='weighted'")
    fixed = None if isinstance(weights, str) else _sigma_rows(weights)
    setup: FitSetup[Any]
    if isinstance(model, str | CalibrationModel):
        setup = platform_setup(q, measured, model, start, fixed, objective)
    else:
        from study.calibration.serial_residuals import serial_setup

        if fixed is not None:
            fixed = np.concatenate([fixed[:3] / MM_PER_M, fixed[3:]])
        setup = serial_setup(model, q, measured, start, fixed, objective)
    condition = check_design(setup.design, setup.design.shape[1], setup.n_poses, setup.what,
                             setup.advice, tol)
    fit = fit_two_stage(setup.problem, setup.sigma, setup.x_scale, setup.groups,
                        setup.reestimate, setup.floor, tol, max_nfev)
    result = fit.result
    dof_total = result.jac.shape[0] - result.jac.shape[1]
    s2 = float(result.fun @ result.fun / dof_total) if dof_total > 0 else float("nan")
    cov, std, dof, noise = uncertainty_of(fit, setup.groups, setup.names)
    reason = StopReason(int(result.status))
    if not reason.converged:
        log.warning("calibration did not converge: %s (%s)", reason.name, result.message)
    identified: Any = setup.identified(result.x)
    if uncertainty_wanted():
        residuals = setup.residuals(fit, identified)
        initial = rms_of(setup.start_residuals(), setup.mm_per_length)
        final = rms_of(residuals, setup.mm_per_length)
    else:                                       # accuracy_only(): not needed either
        residuals = np.full((setup.n_poses, len(setup.groups)), np.nan)
        initial = final = Rms(float("nan"), float("nan"))
    return CalibrationResult(
        result.x.copy(), std, cov, dof, reason.converged, reason, str(result.message),
        int(result.njev or 0), fit.nfev, fit.sigma, noise, objective, condition,
        residuals, model=setup.model, parameters=identified,
        compliance=setup.compliance(result.x), residual_variance=s2,
        ill_conditioned=condition > ILL_CONDITIONED, initial=initial, final=final,
        seconds=time.perf_counter() - t0, scipy_result=result,
        mm_per_length=setup.mm_per_length)
