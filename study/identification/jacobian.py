"""Identification Jacobian blocks: analytic and numerical, with explicit row and column options.

A block is the Jacobian of one pose's 6-D error with respect to the identified parameters.
Blocks have shape ``(n_poses, 6, n_params)``; rows are ``[dx, dy, dz]`` (mm, tracker frame)
then ``[wx, wy, wz]`` (rad, small rotation vector in the tracker frame); columns are the
model's parameters in model order, per mm for lengths and per rad for angles.

Every observability index depends on these units and on the three options below, so they are
explicit and travel with the blocks (:class:`IdentificationJacobian`);
:mod:`study.identification.conventions` bundles them with the spectrum into one named setting:

- ``length_unit``: ``"mm"`` (the internal unit) or ``"m"``: translation rows in metres and
  length columns per metre. With noise row weighting and non-trivial column scaling the unit
  cancels; without them it decides which directions dominate the spectrum;

- ``row_weighting``: ``"none"`` or ``"noise"`` (divide translation rows by the tracker's
  translation noise std in mm, rotation rows by its rotation noise std in rad, so rows are
  dimensionless and equally trusted);
- ``column_scaling``: ``"none"``, ``"unit"`` (each column of the stacked blocks divided by
  its norm over the given poses) or ``"expected"`` (each column multiplied by the parameter's
  expected deviation, so a column is the pose change caused by a typical error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.kinematics import check_joint_angles, forward_kinematics, pose_and_jacobian
from sim.parameters import (
    DEG,
    CalibrationModel,
    Parameters,
    expected_deviations,
    get_model,
)
from sim.transforms import rotation_log
from study.choices import COLUMN_SCALINGS as COLUMN_SCALINGS
from study.choices import LENGTH_UNITS as LENGTH_UNITS
from study.choices import ROW_WEIGHTINGS as ROW_WEIGHTINGS

#: Millimetres per length unit.
MM_PER_UNIT = {"mm": 1.0, "m": 1000.0}

#: Default tracker noise for row weighting: std of the fitted marker-body pose of a
#: Polaris-like camera with three markers (translation mm, rotation deg).
DEFAULT_NOISE_STD = (0.20, 0.30)


@dataclass(frozen=True)
class IdentificationJacobian:
    """Blocks plus the conventions they were computed with.

    Attributes
    ----------
    blocks : ndarray, shape (n_poses, 6, n_params)
        Weighted and scaled identification Jacobian blocks.
    model : CalibrationModel
        Which parameters the columns are.
    row_weights : ndarray, shape (6,)
        Factors the rows were multiplied by.
    column_scale : ndarray, shape (n_params,)
        Factors the columns were multiplied by; a step ``u`` in scaled coordinates is the
        parameter step ``u * column_scale`` (mm, rad).
    row_weighting, column_scaling : str
        The options used.
    length_unit : str
        ``"mm"`` or ``"m"``: unit of the translation rows (unless noise-weighted) and of the
        length columns (unless scaled).

    """

    blocks: np.ndarray
    model: CalibrationModel
    row_weights: np.ndarray
    column_scale: np.ndarray
    row_weighting: str
    column_scaling: str
    length_unit: str = "mm"

    @property
    def stacked(self) -> np.ndarray:
        """All blocks stacked row-wise, shape ``(6 * n_poses, n_params)``."""
        return self.blocks.reshape(-1, self.blocks.shape[-1])

    def describe(self) -> str:
        """One line naming the conventions, to print next to every index table."""
        return (f"model={self.model.name} (p={self.model.n_parameters}), rows="
                f"{self.length_unit}|rad, row weighting={self.row_weighting}, column scaling="
                f"{self.column_scaling}")


def _check_option(value: str, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {what} {value!r}; choose one of {list(allowed)}")


def row_weights(row_weighting: str, noise_std: tuple[float, float] = DEFAULT_NOISE_STD,
                ) -> np.ndarray:
    """Row factors, shape ``(6,)``, for ``"none"`` or ``"noise"`` (noise std in mm, deg)."""
    _check_option(row_weighting, ROW_WEIGHTINGS, "row weighting")
    if row_weighting == "none":
        return np.ones(6)
    sigma_t, sigma_r_deg = noise_std
    if not (sigma_t > 0 and sigma_r_deg > 0):
        raise ValueError(f"noise std must be positive, got {noise_std} (mm, deg)")
    return np.array([1 / sigma_t] * 3 + [1 / (sigma_r_deg * DEG)] * 3)


def scale_blocks(raw: np.ndarray, is_length: np.ndarray, names: list[str],
                 row_weighting: str = "none", column_scaling: str = "none",
                 length_unit: str = "mm", raw_unit: str = "mm",
                 expected: np.ndarray | None = None,
                 noise_std: tuple[float, float] = DEFAULT_NOISE_STD,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one application of index conventions, for every robot's raw blocks.

    Parameters
    ----------
    raw : ndarray, shape (n, rows, p)
        Raw blocks: ``rows`` is 6 (translation then rotation rows) or 3 (translation only);
        translation rows in ``raw_unit``, rotation rows in rad, length columns per
        ``raw_unit`` and angle columns per rad.
    is_length : ndarray of bool, shape (p,)
        Which columns are lengths.
    names : list of str
        The columns' parameter names (for the error of a column that cannot be scaled).
    row_weighting, column_scaling, length_unit : str
        The conventions (see the module docstring).
    raw_unit : {"mm", "m"}
        Length unit of ``raw`` (the platform's internal mm, a serial robot's SI m).
    expected : ndarray, shape (p,), optional
        Expected deviation of each parameter (``raw_unit`` or rad); needed by
        ``column_scaling="expected"``.
    noise_std : (float, float)
        Tracker noise for ``row_weighting="noise"`` (mm, deg).

    Returns
    -------
    blocks : ndarray, shape (n, rows, p)
        The blocks under the conventions.
    row_factors : ndarray, shape (rows,)
        What each row was multiplied by.
    column_scale : ndarray, shape (p,)
        What each column was multiplied by.
    """
    _check_option(column_scaling, COLUMN_SCALINGS, "column scaling")
    _check_option(length_unit, LENGTH_UNITS, "length unit")
    _check_option(raw_unit, LENGTH_UNITS, "raw length unit")
    rows = raw.shape[1]
    weights = row_weights(row_weighting, noise_std)
    # target units per raw unit (1000 from mm to m for the platform, 1e-3 m to mm for arms)
    per_unit = MM_PER_UNIT[length_unit] / MM_PER_UNIT[raw_unit]
    if row_weighting == "none":
        weights[:3] /= per_unit
    else:
        weights[:3] *= MM_PER_UNIT[raw_unit]        # the noise std is in mm
    weights = weights[:rows]
    blocks = raw * weights[None, :, None]
    if column_scaling == "none":
        scale = np.where(np.asarray(is_length, dtype=bool), per_unit, 1.0)
    elif column_scaling == "expected":
        if expected is None:
            raise ValueError("column scaling 'expected' needs each parameter's expected "
                             "deviation; pass expected= (the error budget's std)")
        scale = np.asarray(expected, dtype=float)
    else:
        norms = np.linalg.norm(blocks.reshape(-1, blocks.shape[-1]), axis=0)
        zero = [names[i] for i in np.flatnonzero(norms == 0)]
        if zero:
            raise ValueError(f"cannot scale to unit norm: parameter(s) {zero} have an all-zero "
                             "column at these poses (not observable); drop them from the model")
        scale = 1.0 / norms
    return blocks * scale[None, None, :], weights, scale


def apply_conventions(raw: np.ndarray, model: CalibrationModel, row_weighting: str = "none",
                      column_scaling: str = "none",
                      noise_std: tuple[float, float] = DEFAULT_NOISE_STD,
                      length_unit: str = "mm") -> IdentificationJacobian:
    """Convert units, weight rows and scale columns of the platform's raw blocks ``(n, 6, p)``.

    ``raw`` is in the internal units (rows mm|rad, columns per mm|rad). With
    ``length_unit="m"`` the translation rows are divided by 1000 (unless noise weighting
    makes them dimensionless) and the length columns multiplied by 1000 (unless a column
    scaling makes them dimensionless). The arithmetic is :func:`scale_blocks`'s.
    """
    is_length = np.array([spec.kind == "length" for spec in model.specs])
    expected = expected_deviations(model) if column_scaling == "expected" else None
    blocks, weights, scale = scale_blocks(raw, is_length, list(model.parameter_names),
                                          row_weighting, column_scaling, length_unit, "mm",
                                          expected, noise_std)
    return IdentificationJacobian(blocks, model, weights, scale, row_weighting,
                                  column_scaling, length_unit)


def identification_jacobian(q: np.ndarray, params: Parameters | None = None,
                            model: str | CalibrationModel = "paper18",
                            row_weighting: str = "none", column_scaling: str = "none",
                            noise_std: tuple[float, float] = DEFAULT_NOISE_STD,
                            length_unit: str = "mm") -> IdentificationJacobian:
    """Analytic identification Jacobian blocks.

    Parameters
    ----------
    q : array_like, shape (n_poses, 4)
        Encoder angles (rad).
    params : Parameters, optional
        Where to linearise (default nominal: the experimenter does not know the truth).
    model : str or CalibrationModel
        Which parameters are columns (``paper18`` default, ``full``).
    row_weighting, column_scaling : str
        See the module docstring.
    noise_std : (float, float)
        Tracker translation (mm) and rotation (deg) noise std for ``row_weighting="noise"``.
    length_unit : {"mm", "m"}
        Unit of lengths in rows and columns (see :func:`apply_conventions`).

    Returns
    -------
    IdentificationJacobian
        ``blocks`` of shape ``(n_poses, 6, n_params)``.

    """
    m = get_model(model)
    _, jac = pose_and_jacobian(q, params)
    return apply_conventions(jac[:, :, m.indices], m, row_weighting, column_scaling, noise_std,
                             length_unit)


def numerical_identification_jacobian(q: np.ndarray, params: Parameters | None = None,
                                      model: str | CalibrationModel = "paper18",
                                      step: float = 1e-6) -> np.ndarray:
    """Raw blocks ``(n_poses, 6, n_params)`` by central differences (vectorised over poses).

    ``step`` is in internal units (mm for lengths, rad for angles). No weighting or scaling.
    """
    q = check_joint_angles(q)
    m = get_model(model)
    base = (params or Parameters.nominal()).vector
    out = np.zeros((q.shape[0], 6, m.n_parameters))
    for col, i in enumerate(m.indices):
        up, down = base.copy(), base.copy()
        up[i] += step
        down[i] -= step
        t_up, t_down = forward_kinematics(q, up), forward_kinematics(q, down)
        out[:, :3, col] = (t_up[:, :3, 3] - t_down[:, :3, 3]) / (2 * step)
        out[:, 3:, col] = rotation_log(
            t_up[:, :3, :3] @ np.swapaxes(t_down[:, :3, :3], -1, -2)) / (2 * step)
    return out
