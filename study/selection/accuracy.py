"""Choosing poses for the accuracy a user needs: the predicted pose error over a region (IA).

O1..O5 are proxies. What a calibration promises is the pose error it leaves over the
workspace (or over a task region), and under the noise model that error is predicted by
the design: with the pool's information ``M = sum_i B_i^T B_i`` of the chosen poses (rows
divided by the tracker's noise std, so ``M^-1`` is the parameters' covariance) and the
region's pose-error blocks ``A_w`` (rows in mm and deg), the mean squared pose error over
the region is ``trace(W M^-1)`` with ``W = mean_w A_w^T R A_w`` (the I-optimal criterion).
``R`` weighs a rotation of 1 deg as :data:`ROTATION_WEIGHT` mm (``--rotation-weight``; 0
for translation only).

With ``W = L L^T`` (Cholesky), ``trace(W M^-1) = trace((L^-1 M L^-T)^-1)``: the criterion
is O5 on the eigenvalues of ``J^T J`` (``1 / trace(M^-1)``, the A-optimal index) of the
transformed blocks ``B_i L^-T``. So every search, the exact branch-and-bound included,
works on it unchanged, and O5's value converts back to the predicted RMS error
``sqrt(1 / value)`` (mm). Both ``trace`` forms are invariant to how the parameters are
scaled, so the index conventions do not change IA, as long as the pool's and the region's
blocks share their columns. Directions of the parameters the region never sees (a
singular ``W``) get a ridge of ``1e-12 trace(W) / p``: they are nearly free.

The predicted maximum over the region (G-optimal) is reported for a chosen set
(:meth:`AccuracyDesign.predicted`); it is not a spectral index, and GA
(:mod:`study.selection.worst_case`) searches for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from study.identification.conventions import Conventions

#: mm of translation error that weigh as 1 deg of rotation error in IA's mean.
ROTATION_WEIGHT = 1.0
#: Ridge added to the region's weight matrix, relative to its mean eigenvalue.
REGION_RIDGE = 1e-12


@dataclass(frozen=True)
class AccuracyDesign:
    """The pool's blocks transformed so that O5 (gram) is 1 / predicted mean squared error.

    Attributes
    ----------
    blocks : ndarray, shape (n, rows, p)
        ``B_i L^-T``: select on these with criterion O5, spectrum ``"gram"``.
    information : ndarray, shape (n, p, p)
        Each pose's ``B_i^T B_i`` (untransformed).
    region : ndarray, shape (w, rows, p)
        The region's blocks, rows weighted by ``R`` (mm; mm per deg for rotation rows).
    rotation_weight : float
        ``R``'s mm per deg.
    factor : ndarray, shape (p, p)
        ``L``, the Cholesky factor of the region's weight matrix ``W = L L^T``.
    """

    blocks: np.ndarray
    information: np.ndarray
    region: np.ndarray
    rotation_weight: float
    factor: np.ndarray

    @staticmethod
    def rms_of(value: float) -> float:
        """Predicted RMS pose error (mm) from the O5 (gram) value of the transformed blocks."""
        return float(np.sqrt(1.0 / value)) if value > 0 else float("inf")

    def predicted(self, subset: np.ndarray) -> tuple[float, float]:
        """Predicted RMS and maximum (over the region) pose error (mm) of a subset."""
        info = self.information[np.asarray(subset, dtype=np.intp)].sum(axis=0)
        try:
            covariance = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            return float("inf"), float("inf")
        per_pose = np.einsum("wrp,pq,wrq->w", self.region, covariance, self.region)
        return float(np.sqrt(np.mean(per_pose))), float(np.sqrt(np.max(per_pose)))


def region_weights(region: np.ndarray, length_unit: str = "mm",
                   rotation_weight: float = ROTATION_WEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """The region's weighted blocks ``(w, rows, p)`` and ``L`` ``(p, p)`` with ``W = L L^T``.

    Parameters
    ----------
    region : ndarray, shape (w, rows, p)
        Blocks at the region's joint values, rows unweighted: translation in
        ``length_unit``, rotation in rad.
    length_unit : {"mm", "m"}
        Unit of the translation rows (converted to mm).
    rotation_weight : float
        mm that weigh as 1 deg (>= 0).

    Raises
    ------
    ValueError
        NaN, a negative weight, rows that are not 3 or 6, or a region with no weight.
    """
    region = np.asarray(region, dtype=float)
    if region.ndim != 3 or region.shape[1] not in (3, 6):
        raise ValueError(f"the region's blocks have shape {region.shape}; IA needs pose (6) "
                         "or position (3) rows per pose")
    if not np.all(np.isfinite(region)):
        raise ValueError("the region's blocks contain NaN or inf")
    if not (np.isfinite(rotation_weight) and rotation_weight >= 0):
        raise ValueError(f"--rotation-weight must be >= 0 (mm per deg), got {rotation_weight}")
    to_mm = {"mm": 1.0, "m": 1000.0}[length_unit]
    rows = np.array([to_mm] * 3 + [np.degrees(1.0) * rotation_weight] * 3)[:region.shape[1]]
    weighted = region * rows[None, :, None]
    w = np.einsum("wrp,wrq->pq", weighted, weighted) / region.shape[0]
    scale = float(np.trace(w)) / w.shape[0]
    if not scale > 0:
        raise ValueError("the region's blocks are all zero: no pose error to predict")
    return weighted, np.linalg.cholesky(w + REGION_RIDGE * scale * np.eye(w.shape[0]))


def transformed_blocks(pool: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """``B_i L^-T`` ``(n, rows, p)`` of blocks ``(n, rows, p)``: O5 (gram) of them is IA's."""
    out = np.linalg.solve(factor, np.asarray(pool, dtype=float).transpose(0, 2, 1))
    return np.ascontiguousarray(out.transpose(0, 2, 1))


def accuracy_design(pool: np.ndarray, region: np.ndarray, length_unit: str = "mm",
                    rotation_weight: float = ROTATION_WEIGHT) -> AccuracyDesign:
    """IA's design from the pool's noise-weighted blocks and the region's pose-error blocks.

    Parameters
    ----------
    pool : ndarray, shape (n, rows, p)
        The candidate poses' blocks, rows divided by the noise std (information units).
    region : ndarray, shape (w, rows, p)
        As :func:`region_weights` takes it; the same columns as ``pool``.
    length_unit, rotation_weight
        As :func:`region_weights`.

    Raises
    ------
    ValueError
        Shapes that do not match, NaN, a negative weight, or a region with no weight.
    """
    pool = np.asarray(pool, dtype=float)
    region = np.asarray(region, dtype=float)
    if pool.ndim != 3 or region.ndim != 3 or pool.shape[1:] != region.shape[1:]:
        raise ValueError(f"the pool's blocks {pool.shape} and the region's {region.shape} "
                         "must share rows and parameters")
    if not np.all(np.isfinite(pool)):
        raise ValueError("the pool's blocks contain NaN or inf")
    weighted, factor = region_weights(region, length_unit, rotation_weight)
    information = np.einsum("nrp,nrq->npq", pool, pool)
    blocks = transformed_blocks(pool, factor)
    _check_region_covers(information, blocks, weighted)
    return AccuracyDesign(blocks, information, weighted, float(rotation_weight), factor)


def _check_region_covers(information: np.ndarray, blocks: np.ndarray,
                         region: np.ndarray) -> None:
    """A one-line error when the region, not the pool, makes the design rank deficient.

    Directions the region never sees get only :data:`REGION_RIDGE` of weight, so the
    transformed blocks are scaled up by about ``REGION_RIDGE ** -0.5`` there; with a pool
    that is itself ill-conditioned, the indices' rank test then reads the transformed pool
    as rank deficient although the pool is not.
    """
    from study.identification.indices import ranks

    p = information.shape[-1]
    full = int(ranks(np.linalg.eigvalsh(information.sum(axis=0))))
    seen = int(ranks(np.linalg.eigvalsh(np.einsum("wrp,wrq->pq", blocks, blocks))))
    if full == p and seen < p:
        covered = int(ranks(np.linalg.eigvalsh(np.einsum("wrp,wrq->pq", region, region))))
        raise ValueError(f"the region's {region.shape[0]} poses see only {covered} of the "
                         f"{p} parameter directions, and the pool weighted by it reads as "
                         f"rank {seen}: give a region that covers the workspace (more or "
                         "more varied poses)")


#: The noise-weighted and the plain conventions IA's blocks are computed in (mm; the
#: column scaling does not change IA).
POOL_CONVENTIONS = Conventions("mm", "gram", "noise", "none")
REGION_CONVENTIONS = Conventions("mm", "gram", "none", "none")


def dataset_design(directory: str, model: str | None = None, region_file: str | None = None,
                   rotation_weight: float = ROTATION_WEIGHT) -> tuple[AccuracyDesign, str]:
    """IA's design for a data set's pool, and a sentence naming the region.

    The region is, by default, where ``calibrate`` scores true accuracy
    (:func:`study.calibration.accuracy.accuracy_region`: the platform's workspace grid, a
    serial robot's random joint values); ``region_file`` gives the user's own joint values,
    one row per pose, one column per joint with its unit (the platform's ``j1_deg`` ...
    ``j5_deg``; a serial robot's ``<joint>_deg``/``_rad``/``_mm``/``_m``: a ``plan.csv``
    qualifies; :func:`sim.pose_table.read_candidates`).

    Raises
    ------
    ValueError
        A malformed data set or region file (one line naming the row and column).
    """
    from sim.pose_table import read_candidates
    from study.calibration.accuracy import accuracy_region
    from study.identification.dataset_blocks import open_pool

    pool = open_pool(directory, model)
    robot = pool.data.robot
    if region_file is not None:
        region_q = read_candidates(region_file, robot.joints, robot.limits)
        where = f"the {region_q.shape[0]} joint values of {region_file}"
    else:
        region_q, where = accuracy_region(robot.seen)
    design = accuracy_design(pool.blocks(pool.readings, POOL_CONVENTIONS),
                             pool.blocks(region_q, REGION_CONVENTIONS), "mm", rotation_weight)
    return design, where
