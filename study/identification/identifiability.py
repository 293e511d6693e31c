"""Which parameters can be identified: SVD rank and one preference-order base-set selection.

Both work on the stacked Jacobian with unit-norm columns (so mm and rad columns compare) over
many random poses. The rank is the number of singular values above ``SVD_RANK_RTOL`` times the
largest. The base set is chosen by :func:`preference_base_set` for every robot: columns are
offered in a fixed preference order (the platform's ``sim.parameters.PREFERENCE_ORDER``, a
serial robot's joints in order) and kept while the kept set stays well conditioned; each
dropped column is reported with the kept columns that reproduce it
(:func:`explain_columns`). Because the order is fixed, the choice does not depend on rounding
or on the platform (the gap between kept and dropped Gram-Schmidt residuals is many orders of
magnitude, see ``IdentifiabilityReport.residual_gap``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from sim.kinematics import pose_and_jacobian, sample_joint_angles
from sim.parameters import (
    CHAIN_NAMES,
    PREFERENCE_ORDER,
    CalibrationModel,
    Parameters,
    get_model,
)

log = logging.getLogger(__name__)

#: Relative tolerance on singular values (of the unit-column stacked Jacobian) for the rank.
SVD_RANK_RTOL = 1e-8


def normalise_columns(stacked: np.ndarray) -> np.ndarray:
    """Divide each column of ``stacked`` (N, p) by its norm; all-zero columns stay zero."""
    norms = np.linalg.norm(stacked, axis=0)
    return stacked / np.where(norms > 0, norms, 1.0)


def numerical_rank(stacked: np.ndarray, rtol: float = SVD_RANK_RTOL) -> tuple[int, np.ndarray]:
    """Rank of a stacked Jacobian ``(N, p)`` after column normalisation.

    Returns
    -------
    rank : int
        Number of singular values above ``rtol * sigma_max``.
    singular_values : ndarray, shape (p,)
        Singular values of the column-normalised matrix, descending.

    """
    s = np.linalg.svd(normalise_columns(stacked), compute_uv=False)
    if s.size == 0 or s[0] == 0:
        return 0, s
    return int(np.sum(s > rtol * s[0])), s


@dataclass(frozen=True)
class Dependency:
    """A dropped parameter and the kept ones whose columns reproduce its column.

    ``combination`` maps kept names to coefficients on the raw columns (so a coefficient
    has the unit of the dropped parameter per unit of the kept one, e.g. mm/rad); terms
    below :data:`MIN_COEFFICIENT` in magnitude are left out. ``residual`` is the norm of the
    dropped unit column's part the kept columns offered before it do not explain (0 for a
    column that moves nothing measured, whose ``combination`` is empty).
    """

    name: str
    residual: float
    combination: dict[str, float]


#: Coefficients of a dependency smaller than this are not reported.
MIN_COEFFICIENT = 1e-6


def _greedy_keep(R: np.ndarray, threshold: float) -> list[int]:
    """Columns kept in order while the kept set's smallest singular value > threshold."""
    kept: list[int] = []
    for i in range(R.shape[1]):
        if np.linalg.svd(R[:, [*kept, i]], compute_uv=False)[-1] > threshold:
            kept.append(i)
    return kept


def preference_base_set(unit: np.ndarray, rank: int, rtol: float = SVD_RANK_RTOL) -> list[int]:
    """``rank`` well-conditioned columns of ``unit`` ``(N, p)``, preferring earlier ones.

    One selection for every robot (the platform's chain in its preference order, a serial
    robot's frame errors joint by joint). A column is kept when the kept set with it has its
    smallest singular value above ``rtol`` times the largest of all columns. A residual test
    one column at a time is not enough: columns that differ by a few micro-radians of a
    file's rounding pass it one by one while together their smallest singular value is far
    below the tolerance. The test is not a matroid, so the greedy pass can stop short of the
    rank (a set kept early leaves no room): then it is repeated with a tolerance ten times
    smaller, and as a last resort QR with column pivoting picks the set. The singular values
    of a column subset are those of the same columns of ``R`` in ``unit = Q R``, so every
    test is on a small matrix.

    Parameters
    ----------
    unit : ndarray, shape (N, p)
        Stacked Jacobian with unit-norm columns, in preference order.
    rank : int
        Columns to keep (the SVD rank).
    rtol : float
        Relative tolerance on the smallest singular value of the kept set.

    Returns
    -------
    list of int
        Kept column positions, ascending.
    """
    from scipy.linalg import qr

    _, R = np.linalg.qr(unit)
    largest = np.linalg.svd(R, compute_uv=False)[0]
    tolerance = rtol
    while tolerance >= 1e-13:
        kept = _greedy_keep(R, tolerance * largest)
        if len(kept) == rank:
            return kept
        tolerance /= 10.0
    _, _, pivots = qr(unit, mode="economic", pivoting=True)
    return sorted(int(i) for i in pivots[:rank])


def explain_columns(raw: np.ndarray, names: list[str] | tuple[str, ...], kept: list[int]
                    ) -> tuple[list[Dependency], np.ndarray]:
    """Each dropped column as a combination of the kept ones offered before it.

    Parameters
    ----------
    raw : ndarray, shape (N, p)
        Stacked Jacobian in the parameters' own units, columns in preference order (a
        column of zeros moves nothing measured).
    names : sequence of str
        The columns' names.
    kept : list of int
        Kept positions (:func:`preference_base_set`).

    Returns
    -------
    dropped : list of Dependency
        In preference order.
    residuals : ndarray, shape (p,)
        Each unit column's norm not explained by the kept columns offered before it
        (Gram-Schmidt with re-orthogonalisation).
    """
    unit = normalise_columns(raw)
    keep = set(kept)
    basis = np.zeros((unit.shape[0], 0))
    before: list[int] = []
    dropped: list[Dependency] = []
    residuals = np.zeros(unit.shape[1])
    for j in range(unit.shape[1]):
        c = unit[:, j]
        r = c - basis @ (basis.T @ c)
        r = r - basis @ (basis.T @ r)          # second pass: classical GS loses orthogonality
        residuals[j] = float(np.linalg.norm(r))
        if j in keep:
            before.append(j)
            basis = np.column_stack([basis, r / residuals[j]])
            continue
        if before and np.any(raw[:, j]):
            coef, *_ = np.linalg.lstsq(raw[:, before], raw[:, j], rcond=None)
        else:
            coef = np.zeros(len(before))
        order = np.argsort(-np.abs(coef), kind="stable")
        dropped.append(Dependency(names[j], residuals[j], {
            names[before[i]]: float(coef[i]) for i in order
            if abs(coef[i]) > MIN_COEFFICIENT}))
    return dropped, residuals


def select_identifiable(stacked: np.ndarray, names: tuple[str, ...] = CHAIN_NAMES,
                        preference: tuple[str, ...] = PREFERENCE_ORDER,
                        rtol: float = SVD_RANK_RTOL) -> tuple[tuple[str, ...], list[Dependency],
                                                              np.ndarray]:
    """The identifiable set in a fixed preference order (:func:`preference_base_set`).

    Parameters
    ----------
    stacked : ndarray, shape (N, p)
        Stacked Jacobian, columns named by ``names``.
    names : tuple of str
        Column names.
    preference : tuple of str
        The order in which columns are offered (a permutation of ``names``).
    rtol : float
        Relative tolerance of the rank and of the kept set's smallest singular value.

    Returns
    -------
    kept : tuple of str
        Kept names, in the order of ``names``.
    dropped : list of Dependency
        Dropped names with their explanation, in preference order.
    residuals : ndarray, shape (p,)
        Residual norm of each column when it was offered, in preference order.

    """
    if sorted(preference) != sorted(names):
        raise ValueError("preference order must be a permutation of the column names")
    col = {n: i for i, n in enumerate(names)}
    raw = np.asarray(stacked, dtype=float)[:, [col[n] for n in preference]]
    rank, _ = numerical_rank(raw, rtol)
    kept = preference_base_set(normalise_columns(raw), rank, rtol)
    dropped, residuals = explain_columns(raw, preference, kept)
    kept_set = {preference[i] for i in kept}
    return tuple(n for n in names if n in kept_set), dropped, residuals


@dataclass(frozen=True)
class IdentifiabilityReport:
    """Result of :func:`analyse`.

    Attributes
    ----------
    model : CalibrationModel
        The model whose rank was tested.
    n_poses : int
        Number of random poses stacked.
    rank : int
        Rank of the model's stacked Jacobian (full column rank when == n_parameters).
    full_chain_rank : int
        Rank of the over-parameterised chain (27 columns).
    identifiable_set : tuple of str
        What the preference-order QR keeps from the chain.
    dropped : list of Dependency
        What it drops, and why.
    model_singular_values : ndarray
        Singular values of the model's unit-column stacked Jacobian.
    chain_singular_values : ndarray
        Same for the chain.
    residual_gap : float
        Smallest kept residual / largest dropped residual of the QR pass.

    """

    model: CalibrationModel
    n_poses: int
    rank: int
    full_chain_rank: int
    identifiable_set: tuple[str, ...]
    dropped: list[Dependency] = field(default_factory=list)
    model_singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    chain_singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    residual_gap: float = float("inf")

    @property
    def full_column_rank(self) -> bool:
        """Whether every parameter of the model is identifiable."""
        return self.rank == self.model.n_parameters


def analyse(model: str | CalibrationModel = "paper18", n_poses: int = 200, seed: int = 0,
            params: Parameters | None = None) -> IdentifiabilityReport:
    """Rank of a model and of the chain over random poses in the joint ranges.

    Parameters
    ----------
    model : str or CalibrationModel
        Model to test.
    n_poses : int
        Number of uniformly random poses (seeded by ``seed``).
    seed : int
        Seed of the ``numpy.random.Generator`` that draws the poses.
    params : Parameters, optional
        Where to linearise (default nominal).

    """
    m = get_model(model)
    q = sample_joint_angles(n_poses, np.random.default_rng(seed))
    _, jac = pose_and_jacobian(q, params)
    chain = jac.reshape(-1, jac.shape[-1])
    chain_rank, chain_sv = numerical_rank(chain)
    model_rank, model_sv = numerical_rank(chain[:, m.indices])
    kept, dropped, residuals = select_identifiable(chain)
    is_kept = np.array([n in kept for n in PREFERENCE_ORDER])
    kept_res, dropped_res = residuals[is_kept], residuals[~is_kept]
    gap = float(kept_res.min() / dropped_res.max()) if dropped_res.size and dropped_res.max() > 0 \
        else float("inf")
    if len(kept) != chain_rank:
        log.warning("QR kept %d parameters but the SVD rank is %d; tolerances disagree",
                    len(kept), chain_rank)
    if model_rank < m.n_parameters:
        log.warning("model %s is rank deficient: rank %d < %d parameters", m.name, model_rank,
                    m.n_parameters)
    return IdentifiabilityReport(m, n_poses, model_rank, chain_rank, kept, dropped, model_sv,
                                 chain_sv, gap)

