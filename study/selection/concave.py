"""The concave surrogates of O1, O3 and O5 and their gradients in the pose weights.

Relax "choose k poses" to weights ``w`` in ``[0, 1]`` and ``M(w) = A + sum_i w_i M_i`` (``A``
the information of poses already fixed in). Each criterion is a monotone function of a
concave ``phi(M)``:

- O1: ``phi = log det M``;
- O3: ``phi = softmin_beta(lambda(M)) = -log(sum exp(-beta lambda_j)) / beta``, concave, with
  ``lambda_min <= phi + log(p) / beta``;
- O5: ``phi = -tr(M^(-1/2))`` (singular spectrum) or ``-tr(M^(-1))`` (gram).

For concave ``phi`` and any ``w_t``, every feasible ``w`` has ``phi(w) <= phi(w_t) + g_t^T
(w - w_t)``; the right side is largest on the capped simplex at the ``r`` largest ``g_t``.
That is the certificate both :mod:`~study.selection.relaxation` and the branch and bound of
:mod:`~study.selection.exact` report: valid at any ``w_t``, tight at the optimum.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: The criteria with a concave surrogate (O2 and O4 are ratios: not concave).
BOUNDED_CRITERIA: tuple[str, ...] = ("O1", "O3", "O5")


def phi_and_gradient(criterion: str, spectrum: str, base: np.ndarray, info: np.ndarray,
                     w: np.ndarray, beta: float = 1.0) -> tuple[float, np.ndarray]:
    """``phi(M(w))`` and its gradient in ``w``.

    Parameters
    ----------
    criterion : {"O1", "O3", "O5"}
        Which surrogate.
    spectrum : {"singular", "gram"}
        Spectrum convention of the indices.
    base : ndarray, shape (p, p)
        Information of the poses fixed in (zeros for none).
    info : ndarray, shape (n, p, p)
        Information matrices of the free poses.
    w : ndarray, shape (n,)
        Their weights.
    beta : float
        Sharpness of O3's softmin.

    Returns
    -------
    phi : float
        ``-inf`` (and a zero gradient) where ``M(w)`` is singular.
    gradient : ndarray, shape (n,)
    """
    p = base.shape[0]
    M = base + np.tensordot(w, info, axes=1)
    lam, V = np.linalg.eigh(M)
    if lam[0] <= 0:
        return -np.inf, np.zeros_like(w)
    if criterion == "O1":
        phi = float(np.sum(np.log(lam)))
        G = (V / lam) @ V.T
    elif criterion == "O3":
        weights = np.exp(-beta * (lam - lam[0]))
        total = weights.sum()
        phi = float(lam[0] - np.log(total) / beta)
        G = (V * (weights / total)) @ V.T
    else:
        power = 0.5 if spectrum == "singular" else 1.0
        phi = float(-np.sum(lam**-power))
        G = (V * (power * lam ** (-power - 1.0))) @ V.T
    return phi, info.reshape(info.shape[0], p * p) @ G.reshape(p * p)


def certificate(phi: float, gradient: np.ndarray, w: np.ndarray, r: int) -> float:
    """Upper bound on ``phi`` over ``{0 <= w <= 1, sum(w) = r}`` from the linearisation at w."""
    top = np.sort(gradient)[-r:].sum() if r else 0.0
    return float(phi + top - gradient @ w)


def value_of_phi(criterion: str, spectrum: str, p: int, phi: float, beta: float = 1.0) -> float:
    """The criterion's value where its surrogate is ``phi`` (an upper bound for O3).

    Monotone in ``phi``, so an upper bound on ``phi`` gives one on the criterion.
    """
    singular = spectrum == "singular"
    if criterion == "O1":
        return float(np.exp(phi / (2 * p if singular else p)) / np.sqrt(p))
    if criterion == "O3":
        lam_min = max(phi + np.log(p) / beta, 0.0)
        return float(np.sqrt(lam_min) if singular else lam_min)
    return float(1.0 / -phi) if phi < 0 else float("inf")


def project_capped_simplex(v: np.ndarray, k: float) -> np.ndarray:
    """Euclidean projection of ``v`` (n,) onto ``{0 <= w <= 1, sum(w) = k}``, exactly.

    The projection is ``clip(v - tau, 0, 1)`` with ``f(tau) = sum clip(v - tau, 0, 1) = k``;
    ``f`` is piecewise linear and decreasing with breakpoints at ``v`` and ``v - 1``, so it is
    evaluated at all of them at once (sorted values and prefix sums) and solved on the
    segment that brackets ``k``: O(n log n), no iteration.
    """
    n = v.size
    s = np.sort(v)
    prefix = np.concatenate([[0.0], np.cumsum(s)])
    taus = np.sort(np.concatenate([s - 1.0, s]))
    low = np.searchsorted(s, taus, side="right")           # v <= tau: contribute 0
    high = np.searchsorted(s, taus + 1.0, side="right")    # v > tau + 1: contribute 1
    f = (prefix[high] - prefix[low]) - taus * (high - low) + (n - high)
    j = int(np.flatnonzero(f >= k)[-1])
    if j == taus.size - 1 or f[j] == k:
        tau = taus[j]
    else:
        tau = taus[j] + (f[j] - k) * (taus[j + 1] - taus[j]) / (f[j] - f[j + 1])
    return np.clip(v - tau, 0.0, 1.0)


def ascent_step(evaluate: Callable[[np.ndarray], tuple[float, np.ndarray]], w: np.ndarray,
                phi: float, gradient: np.ndarray, step: float, r: float,
                ) -> tuple[np.ndarray, float, np.ndarray, float]:
    """One projected-gradient ascent step on the capped simplex, with Armijo backtracking.

    Returns the new weights, ``phi`` and gradient there (``evaluate(w)`` gives both), and the
    step length used.
    """
    while True:
        w_new = project_capped_simplex(w + step * gradient, r)
        phi_new, gradient_new = evaluate(w_new)
        if phi_new >= phi + 1e-4 * gradient @ (w_new - w) or step < 1e-30:
            return w_new, phi_new, gradient_new, step
        step *= 0.5
