"""A certified bound on GA: IA's relaxation bound over a weighting of the region's poses.

For any weights ``lambda`` on the region's poses (a point of the simplex) and any k-subset,
``max_w e_w >= sum_w lambda_w e_w``, and ``sum_w lambda_w e_w = trace(W_lambda M^-1)`` with
``W_lambda = sum_w lambda_w A_w^T A_w`` is IA's criterion for a region weighted by
``lambda``. So IA's certified relaxation bound (:func:`study.selection.relaxation
.relaxation_bound`, O5 on the gram spectrum of the blocks transformed by ``W_lambda``)
bounds GA's value ``1 / max_w e_w`` for every ``lambda``; uniform weights give IA's own
bound. The tightest such bound is the minimax relaxation's, ``max_lambda min_weights``;
weights are moved towards it by multiplicative updates towards the region poses the
relaxed design predicts worst, and the smallest bound seen is kept. Every iterate is a
valid bound, so how well the updates converge only decides how tight it is.

It works in IA's transformed coordinates, where IA's uniform ``W`` (with its ridge,
:data:`study.selection.accuracy.REGION_RIDGE`) is the identity; each weighting is mixed with
:data:`UNIFORM_SHARE` of it, so ``W_lambda`` is positive definite. The bound is therefore
certified as IA's is: up to that ridge's share (1e-12 of the region's weight, in directions
the region does not see).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from study.selection.core import Problem
from study.selection.relaxation import relaxation_bound
from study.selection.worst_case import WorstCase

#: Share of the uniform weighting mixed into every weighting of the region's poses.
UNIFORM_SHARE = 1e-3
#: Step of the multiplicative updates: weights grow as ``exp(STEP e_w / max e)``.
STEP = 4.0
#: Weightings tried at most, and the relative improvement over :data:`PATIENCE` of them
#: below which the search stops.
MAX_WEIGHTINGS = 60
PATIENCE = 5
STALL_RTOL = 1e-4


def worst_case_bound(problem: WorstCase, k: int) -> tuple[float, dict[str, Any]]:
    """The smallest of IA's relaxation bounds over weightings of the region (>= GA's value).

    Parameters
    ----------
    problem : WorstCase
        The pool and region.
    k : int
        Subset size.

    Returns
    -------
    bound : float
        Certified upper bound on GA's value ``1 / max_w e_w`` (mm^-2) of every k-subset.
    info : dict
        ``weightings`` (how many were tried), ``uniform_bound`` (IA's own, the first),
        ``seconds`` and ``certificate``.
    """
    start = time.perf_counter()
    region = problem.region_rows.reshape(problem.n_region, problem.rows, problem.n_params)
    weights = np.full(problem.n_region, 1.0 / problem.n_region)
    identity = np.eye(problem.n_params)            # IA's uniform W, ridge included
    bounds: list[float] = []
    for _ in range(MAX_WEIGHTINGS):
        w = (1.0 - UNIFORM_SHARE) * np.einsum("w,wrp,wrq->pq", weights, region, region)
        factor = np.linalg.cholesky(w + UNIFORM_SHARE * identity)
        blocks = np.linalg.solve(factor, problem.blocks.transpose(0, 2, 1)).transpose(0, 2, 1)
        bound, relaxed, _ = relaxation_bound(Problem(np.ascontiguousarray(blocks), "O5",
                                                     "gram"), k)
        bounds.append(float(bound))
        if len(bounds) > PATIENCE and min(bounds[:-PATIENCE]) - min(bounds) <= \
                STALL_RTOL * min(bounds):
            break
        errors = problem.errors_of(np.einsum("n,npq->pq", relaxed, problem.info)[None])[0]
        if not np.all(np.isfinite(errors)):
            break
        weights = weights * np.exp(STEP * (errors / errors.max() - 1.0))
        weights /= weights.sum()
    return min(bounds), {"weightings": len(bounds), "uniform_bound": bounds[0],
                         "seconds": time.perf_counter() - start,
                         "certificate": "IA's relaxation bound over the best of "
                                        f"{len(bounds)} weightings of the region "
                                        "(1 / max <= 1 / weighted mean)"}
