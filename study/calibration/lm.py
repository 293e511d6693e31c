"""Levenberg-Marquardt (MINPACK's ``lmder``) with an analytic Jacobian, lightly wrapped.

``scipy.optimize.least_squares(method="lm")`` runs MINPACK's ``lmder`` with ``diag =
1 / x_scale`` and ``factor = 100``, around residual and Jacobian wrappers that count, copy
and cache every evaluation. For the harness's problems (36-600 rows, 18-42 columns, about
ten evaluations a solve) those wrappers cost a third of a calibration. :func:`lm_solve`
calls the same routine with the same arguments through ``scipy.optimize.leastsq`` and
returns the fields of ``least_squares``' result the harness reads, so the iterates, the
stopping point and the result are those of ``least_squares`` (a test compares them).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import OptimizeResult, leastsq

#: ``least_squares``' status for each MINPACK ``info`` (6-8: the tolerance is below what
#: rounding allows, i.e. converged to machine precision on that test).
STATUS_OF_INFO = {0: -1, 1: 2, 2: 3, 3: 4, 4: 1, 5: 0, 6: 2, 7: 3, 8: 1}
#: ``least_squares``' message for each status.
MESSAGES = {
    -1: "Improper input parameters status returned from `leastsq`",
    0: "The maximum number of function evaluations is exceeded.",
    1: "`gtol` termination condition is satisfied.",
    2: "`ftol` termination condition is satisfied.",
    3: "`xtol` termination condition is satisfied.",
    4: "Both `ftol` and `xtol` termination conditions are satisfied.",
}


def lm_solve(fun: Callable[[np.ndarray], np.ndarray],
             jac: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
             x_scale: np.ndarray | float, tol: float, max_nfev: int) -> OptimizeResult:
    """Minimise ``||fun(x)||²`` from ``x0``, as ``least_squares(method="lm")`` does.

    Parameters
    ----------
    fun : callable
        Residuals ``(m,)`` at ``x`` ``(n,)``, ``m >= n``.
    jac : callable
        Their Jacobian ``(m, n)``.
    x0 : ndarray, shape (n,)
        Start.
    x_scale : ndarray of shape (n,) or float
        Characteristic scale of each variable (MINPACK's ``diag`` is its inverse).
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` (above the machine epsilon).
    max_nfev : int
        Most residual evaluations.

    Returns
    -------
    OptimizeResult
        ``x``, ``fun``, ``jac`` (at ``x``), ``cost``, ``status`` and ``message`` (as
        ``least_squares``), ``nfev``, ``njev``.
    """
    x0 = np.asarray(x0, dtype=float)
    diag = 1.0 / np.broadcast_to(np.asarray(x_scale, dtype=float), x0.shape)
    x, _, info, _, code = leastsq(fun, x0, Dfun=jac, full_output=True, col_deriv=False,
                                  ftol=tol, xtol=tol, gtol=tol, maxfev=max_nfev,
                                  factor=100.0, diag=diag)
    f = info["fvec"]
    status = STATUS_OF_INFO[int(code)]
    return OptimizeResult(x=x, fun=f, jac=np.atleast_2d(jac(x)), cost=0.5 * float(f @ f),
                          status=status, message=MESSAGES[status], nfev=int(info["nfev"]),
                          njev=int(info.get("njev", 0)), success=status > 0)
