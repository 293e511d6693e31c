"""Certified upper bounds on the best achievable O1, O3 and O5 from a convex relaxation.

Relax "choose k poses" to weights ``w`` in ``[0, 1]^n`` with ``sum(w) = k`` and
``M(w) = sum_i w_i M_i``. Each of these criteria is a monotone function of a concave
function ``phi`` of ``M``:

- O1: ``phi = log det M``;
- O3: ``phi = softmin_beta(lambda(M)) = -log(sum exp(-beta lambda_j)) / beta``, which is
  concave and satisfies ``lambda_min <= phi + log(p) / beta`` (beta is raised in three
  warm-started stages, so this slack ends at 0.01 % of lambda_min);
- O5: ``phi = -tr(M^(-1/2))`` (singular spectrum) or ``-tr(M^(-1))`` (gram).

For concave ``phi`` and any weights ``w_t``, ``phi(w) <= phi(w_t) + g_t^T (w - w_t)`` with
``g_t`` its gradient; maximising the right side over the capped simplex (the k largest
``g_t``) gives a certified upper bound on the relaxation, hence on every k-subset. The
weights are improved by projected gradient ascent with backtracking; the bound reported is
the smallest over the iterations. Inexact optimisation can only make the bound looser,
never wrong.

Solver choice: a first-order method written here rather than cvxpy. The problem has one
p x p matrix and n box-constrained weights; O5 with the singular spectrum
(``tr(M^(-1/2))``) has no cvxpy atom, the bound is certified by the linearisation whatever
the solver's accuracy, and each iteration is one p x p eigendecomposition plus one
``n x p^2`` product, which scales to pools of 10,000 candidates.
"""

from __future__ import annotations

import time

import numpy as np

from study.selection.concave import (
    BOUNDED_CRITERIA,
    ascent_step,
    certificate,
    phi_and_gradient,
    project_capped_simplex,
    value_of_phi,
)
from study.selection.core import Problem
from study.selection.newton import barrier_newton

__all__ = ["BOUNDED_CRITERIA", "project_capped_simplex", "relaxation_bound"]


def _phi_and_gradient(problem: Problem, w: np.ndarray, beta: float,
                      ) -> tuple[float, np.ndarray]:
    p = problem.n_params
    return phi_and_gradient(problem.criterion, problem.spectrum, np.zeros((p, p)),
                            problem.info, w, beta)


def _to_index(problem: Problem, phi_bound: float, beta: float) -> float:
    return value_of_phi(problem.criterion, problem.spectrum, problem.n_params, phi_bound, beta)



def _ascend(problem: Problem, w: np.ndarray, k: int, beta: float, iterations: int,
            rtol: float) -> tuple[np.ndarray, float, float, int]:
    """Projected gradient ascent of phi from ``w``: (weights, phi, best certificate, steps)."""
    phi, grad = _phi_and_gradient(problem, w, beta)
    best_bound = np.inf
    step = 1.0 / max(np.abs(grad).max(), 1e-300)
    used = 0
    for used in range(1, iterations + 1):  # noqa: B007 (reported after the loop)
        best_bound = min(best_bound, certificate(phi, grad, w, k))
        if best_bound - phi <= rtol * max(abs(phi), 1e-300):
            break
        w_new, phi_new, grad_new, step = ascent_step(
            lambda x: _phi_and_gradient(problem, x, beta), w, phi, grad, step, k)
        if np.allclose(w_new, w, rtol=0, atol=1e-15):
            break
        w, phi, grad = w_new, phi_new, grad_new
        step *= 2.0
    return w, phi, best_bound, used


#: O1's relaxation is solved by Newton (an n x n system per step) up to this pool size.
NEWTON_MAX_POSES = 1500


def relaxation_bound(problem: Problem, k: int, iterations: int = 300, rtol: float = 1e-4,
                     ) -> tuple[float, np.ndarray, dict]:
    """Certified upper bound on the best k-subset value of O1, O3 or O5.

    Parameters
    ----------
    problem : Problem
        Blocks and criterion (``O1``, ``O3`` or ``O5``).
    k : int
        Subset size.
    iterations : int
        Maximum projected-gradient iterations.
    rtol : float
        Stop when the certified bound is within this relative distance of the relaxed value.

    Returns
    -------
    bound : float
        Upper bound on the criterion of any k-subset.
    weights : ndarray, shape (n_poses,)
        Relaxed weights at the last iterate.
    info : dict
        ``iterations``, ``relaxed_value`` (index at the relaxed weights), ``seconds`` and
        ``certificate`` (how the bound was proved).

    Notes
    -----
    O1 on pools of up to :data:`NEWTON_MAX_POSES` poses is solved by the log-barrier Newton
    method of :mod:`study.selection.newton` to about 1e-12 in log det; O3, O5 and larger
    pools by projected gradient ascent, stopped at ``rtol`` (relative, in the surrogate).
    Either way the bound is the linearisation certificate at the final weights.
    """
    if problem.criterion not in BOUNDED_CRITERIA:
        raise ValueError(f"no relaxation bound for {problem.criterion}; bounds exist for "
                         f"{list(BOUNDED_CRITERIA)} (O2 and O4 are not concave)")
    start_time = time.perf_counter()
    k = problem.check_k(k)
    n = problem.n_poses
    if k == n:                          # the whole pool is the only subset: its value
        value = float(problem.value_of(np.arange(n))[0])
        return value, np.ones(n), {
            "iterations": 0, "relaxed_value": value,
            "seconds": time.perf_counter() - start_time,
            "certificate": "k equals the pool: the whole pool is the only subset"}
    # O5's root bound stays with gradient ascent: to its rtol it is as good a bound and, at
    # a few hundred poses, 25x faster than Newton's 1e-12
    if problem.criterion == "O1" and n <= NEWTON_MAX_POSES:
        p, crit, spectrum = problem.n_params, problem.criterion, problem.spectrum
        phi_all, _ = phi_and_gradient(crit, spectrum, problem.info.sum(axis=0),
                                      np.zeros((0, p, p)), np.zeros(0), 1.0)
        phi, g, w, steps = barrier_newton("log_det", np.zeros((p, p)), problem.info,
                                          problem.blocks, np.full(n, k / n), k)
        bound = min(value_of_phi(crit, spectrum, p, phi_all),
                    value_of_phi(crit, spectrum, p, certificate(phi, g, w, k)))
        return bound, w, {
            "iterations": steps,
            "relaxed_value": value_of_phi(crit, spectrum, p, phi),
            "seconds": time.perf_counter() - start_time,
            "certificate": "log-barrier Newton, linearisation at the final weights (the k "
                           "largest gradients)"}
    w = np.full(n, k / n)
    lam0 = np.linalg.eigvalsh(np.tensordot(w, problem.info, axes=1))
    # O3's softmin is loose by log(p)/beta: continuation from 1 % to 0.01 % of the uniform
    # design's lambda_min, each stage warm-started; every stage's certificate is valid
    gaps = (1e-2, 1e-3, 1e-4) if problem.criterion == "O3" else (1e-2,)
    best = np.inf
    used = 0
    phi = -np.inf
    beta = 1.0
    for stage, gap in enumerate(gaps):
        beta = np.log(problem.n_params) / (gap * max(lam0[0], 1e-300))
        budget = iterations if stage == len(gaps) - 1 else iterations // len(gaps)
        w, phi, stage_bound, steps = _ascend(problem, w, k, beta, budget, rtol)
        best = min(best, _to_index(problem, stage_bound, beta))
        used += steps
    bound = best
    relaxed = _to_index(problem, phi, beta) if problem.criterion != "O3" else float(
        np.sqrt(max(phi, 0)) if problem.spectrum == "singular" else phi)
    return bound, w, {"iterations": used, "relaxed_value": relaxed,
                      "seconds": time.perf_counter() - start_time,
                      "certificate": f"projected gradient ascent stopped at rtol {rtol:g}, "
                                     "linearisation at the best iterate (the k largest "
                                     "gradients)"
                                     + ("; O3 through softmin, its slack added"
                                        if problem.criterion == "O3" else "")}
