"""Outlier poses: a documented residual test that drops them one at a time and reports them.

After a fit, each pose's translation residual (the three rows in m) is scaled by its expected
noise: an optical tracker's noise grows with distance, so row ``j`` of pose ``i`` is divided
by ``c_i s_j``, with ``c_i`` the pose's distance from the tracker over the median distance and
``s_j`` a robust noise estimate of the row (``1.4826`` times the median absolute deviation of
``r_ij / c_i`` over the poses, so outliers do not inflate it): ``d_i = sum_j (r_ij /
(c_i s_j))^2`` is about chi-square with 3 degrees of freedom for a good pose. The worst pose
is dropped when ``d_i`` exceeds the chi-square quantile at ``1 - alpha / n`` (Bonferroni over
the ``n`` poses kept), the model refitted, and the test repeated, dropping at most
``max_fraction`` of the poses. Every dropped pose is reported with its statistic; nothing is
dropped silently. Rotation rows are not tested: a marker body's rotation noise depends on how
its markers face the camera, not on distance alone, so no per-row scale describes it (an
error in rotation only is left to the lack-of-fit test).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from study.choices import OUTLIER_ALPHA

#: Family-wise false-rejection rate the test is set for (per calibration; the value lives in
#: :mod:`study.choices` so the CLI's help can quote it without importing this module).
ALPHA = OUTLIER_ALPHA
#: At most this share of the poses is dropped.
MAX_FRACTION = 0.2


@dataclass(frozen=True)
class Rejection:
    """The fit on the kept poses, and what was dropped (positions into the inputs)."""

    fit: Any
    kept: np.ndarray
    dropped: list[tuple[int, float]]


def pose_statistics(residuals: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """``d_i`` ``(n,)`` of translation residuals ``(n, 3)`` at tracker distances ``(n,)``."""
    relative = (distance / np.median(distance))[:, None]
    scaled = residuals / relative
    scale = 1.4826 * np.median(np.abs(scaled - np.median(scaled, axis=0)), axis=0)
    scale = np.where(scale > 0, scale, np.finfo(float).tiny)
    return np.sum((scaled / scale) ** 2, axis=1)


def reject_outliers(fit_on: Callable[[np.ndarray], Any], distance: np.ndarray,
                    alpha: float = ALPHA, max_fraction: float = MAX_FRACTION) -> Rejection:
    """Fit, drop the worst pose while the test rejects it, refit (module docstring).

    Parameters
    ----------
    fit_on : callable
        ``fit_on(kept)`` with ``kept`` the positions ``(m,)`` of the poses to use, returning
        a fit with ``residuals`` ``(m, rows)``.
    distance : ndarray, shape (n,)
        Each pose's distance from the tracker (any unit).
    alpha : float
        The test's family-wise false-rejection rate (Bonferroni over the poses kept).
    max_fraction : float
        Largest share of the poses dropped.
    """
    n = len(distance)
    kept = np.arange(n)
    dropped: list[tuple[int, float]] = []
    fit = fit_on(kept)
    while len(dropped) < int(max_fraction * n):
        d = pose_statistics(fit.residuals[:, :3], distance[kept])
        worst = int(np.argmax(d))
        if d[worst] <= stats.chi2.ppf(1.0 - alpha / len(kept), 3):
            break
        dropped.append((int(kept[worst]), float(d[worst])))
        kept = np.delete(kept, worst)
        fit = fit_on(kept)
    return Rejection(fit, kept, dropped)
