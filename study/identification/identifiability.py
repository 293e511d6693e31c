"""Which parameters can be identified: SVD rank and a pivoted QR with a fixed preference order.

Both work on the stacked Jacobian with unit-norm columns (so mm and rad columns compare) over
many random poses. The rank is the number of singular values above ``SVD_RANK_RTOL`` times the
largest. The preference-order QR is a Gram-Schmidt pass over the columns in
``sim.parameters.PREFERENCE_ORDER``: a column is kept when the part of it that the kept
columns do not explain has norm above ``KEEP_TOL``; otherwise it is dropped, and the kept
columns it is a combination of are reported. Because the order is fixed, the choice does not
depend on rounding or on the platform (the gap between kept and dropped residuals is many
orders of magnitude, see ``IdentifiabilityReport.residual_gap``).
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
#: Residual norm (of a unit column) below which the QR pass treats a column as dependent.
KEEP_TOL = 1e-8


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
    below 1e-6 in magnitude are left out.
    """

    name: str
    residual: float
    combination: dict[str, float]


def select_identifiable(stacked: np.ndarray, names: tuple[str, ...] = CHAIN_NAMES,
                        preference: tuple[str, ...] = PREFERENCE_ORDER,
                        tol: float = KEEP_TOL) -> tuple[tuple[str, ...], list[Dependency],
                                                        np.ndarray]:
    """Pivoted QR in a fixed preference order.

    Parameters
    ----------
    stacked : ndarray, shape (N, p)
        Stacked Jacobian, columns named by ``names``.
    names : tuple of str
        Column names.
    preference : tuple of str
        The order in which columns are offered (a permutation of ``names``).
    tol : float
        A unit column whose residual norm is below ``tol`` is dropped.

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
    raw = np.asarray(stacked, dtype=float)
    A = normalise_columns(raw)
    col = {n: i for i, n in enumerate(names)}
    basis = np.zeros((A.shape[0], 0))
    kept: list[str] = []
    dropped: list[Dependency] = []
    residuals = []
    for name in preference:
        c = A[:, col[name]]
        r = c - basis @ (basis.T @ c)
        r = r - basis @ (basis.T @ r)          # second pass: classical GS loses orthogonality
        res = float(np.linalg.norm(r))
        residuals.append(res)
        if res > tol:
            kept.append(name)
            basis = np.column_stack([basis, r / res])
        else:
            if kept:
                coef, *_ = np.linalg.lstsq(raw[:, [col[k] for k in kept]], raw[:, col[name]],
                                           rcond=None)
            else:
                coef = np.zeros(0)
            combo = {k: float(v) for k, v in zip(kept, coef, strict=True) if abs(v) > 1e-6}
            dropped.append(Dependency(name, res, combo))
    kept_set = set(kept)
    return tuple(n for n in names if n in kept_set), dropped, np.array(residuals)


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
    kept_res = residuals[residuals > KEEP_TOL]
    dropped_res = residuals[residuals <= KEEP_TOL]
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

