"""What :func:`study.calibration.fit.calibrate` needs of a robot: one :class:`FitSetup`.

A robot's calibration differs from another's only in its residuals, its parameters and its
units. Each robot kind builds a :class:`FitSetup` from its model and data (the platform's
in :mod:`study.calibration.fit`, a serial robot's in
:mod:`study.calibration.serial_residuals`); the solve, the noise estimate, the checks of
the design, the uncertainty and the result are then the same code for every robot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic

import numpy as np

from study.calibration.result import P
from study.calibration.two_stage import Problem, TwoStageFit


@dataclass(frozen=True)
class FitSetup(Generic[P]):
    """One robot's calibration problem on one data set (units: the robot's own).

    Attributes
    ----------
    model : object
        What is identified (reported as :attr:`CalibrationResult.model`).
    n_poses : int
    sigma : ndarray, shape (rows,)
        Prior row sigmas (the robot's length unit and rad).
    groups : tuple of int, length rows
        Noise group of each row.
    names : list of str
        Parameter names, for the uncertainty's warning.
    x_scale : ndarray, shape (p,)
        Typical size of each parameter.
    floor : ndarray, shape (rows,)
        Noise estimates at or below this keep the prior (noise-free data).
    reestimate : bool
        Estimate the noise and solve again (the weighted objective with estimated weights).
    design : ndarray, shape (rows x n, p)
        The weighted Jacobian at the start, for the rank and condition checks.
    what, advice : str
        The parameters and the remedy, for the rank-deficiency message.
    problem : Problem
        The weighted residuals (:data:`study.calibration.two_stage.Problem`).
    identified : callable
        ``x -> P``: the model at the solution vector.
    residuals : callable
        ``(fit, P) -> (n, rows)``: ``model - measured`` at the solution, from the two-stage
        fit and the identified model, in the robot's units.
    start_residuals : callable
        ``() -> (n, rows)``: ``model - measured`` of the start given, else the nominal model.
    compliance : callable
        ``x -> (J,)``: the joint compliances at ``x`` (empty for the platform).
    mm_per_length : float
        Millimetres per unit of the robot's length (platform 1, serial robots 1000).
    """

    model: Any
    n_poses: int
    sigma: np.ndarray
    groups: tuple[int, ...]
    names: list[str]
    x_scale: np.ndarray
    floor: np.ndarray
    reestimate: bool
    design: np.ndarray
    what: str
    advice: str
    problem: Problem
    identified: Callable[[np.ndarray], P]
    residuals: Callable[[TwoStageFit, P], np.ndarray]
    start_residuals: Callable[[], np.ndarray]
    compliance: Callable[[np.ndarray], np.ndarray]
    mm_per_length: float


def checked_measurements(q: np.ndarray, measured: Any) -> np.ndarray:
    """``measured`` as float ``(n, 4, 4)``; one-line errors naming the bad poses.

    Parameters
    ----------
    q : ndarray, shape (n, J)
        The checked joint readings (for the count).
    measured : array_like, shape (n, 4, 4)
        Measured tool poses (the robot's length unit).
    """
    measured = np.asarray(measured, dtype=float)
    if measured.shape != (q.shape[0], 4, 4):
        raise ValueError(f"measured poses must have shape ({q.shape[0]}, 4, 4), got "
                         f"{measured.shape}")
    bad = ~np.all(np.isfinite(measured), axis=(1, 2))
    if bad.any():
        raise ValueError(f"measured poses contain NaN or inf at pose(s) "
                         f"{np.flatnonzero(bad)[:10].tolist()} (0-based); drop them")
    return measured
