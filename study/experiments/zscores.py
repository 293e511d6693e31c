"""Are the reported standard deviations honest? z-scores of identified parameters vs truth.

On the ``clean`` scenario the calibration model is exact, so ``z = (identified - true) / std``
should have mean ``E[z^2] = 1``, and the 95 % intervals of
:meth:`study.calibration.fit.CalibrationResult.interval` should cover the truth 95 % of the time.
Each seed is another robot and another pose set; z-scores are pooled over seeds and
parameters (parameters of one seed are correlated, so the KS p-value is a screen, not an
exact test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from tqdm.auto import tqdm

from sim.dataset import encoder_angles, measured_poses
from sim.simulate import simulate
from study.calibration import calibrate
from study.calibration.accuracy import truth_from_record


@dataclass(frozen=True)
class ZScoreCheck:
    """Pooled z-score statistics of one setting.

    Attributes
    ----------
    n_poses, model, seeds : int, str, int
    mean_z2 : float
        Mean of ``z^2`` (1 when the std is honest).
    ks_p : float
        Kolmogorov-Smirnov p-value of the pooled z against N(0, 1).
    coverage_95 : float
        Share of t-based 95 % intervals that contain the true value.
    z : ndarray, shape (seeds, n_params)
    """

    n_poses: int
    model: str
    seeds: int
    mean_z2: float
    ks_p: float
    coverage_95: float
    z: np.ndarray

    def passes(self) -> bool:
        """The targets: mean z^2 in [0.9, 1.1], KS p > 0.01, coverage in [0.93, 0.97]."""
        return (0.9 <= self.mean_z2 <= 1.1 and self.ks_p > 0.01
                and 0.93 <= self.coverage_95 <= 0.97)


def zscore_check(n_poses: int, model: str, seeds: range, scenario: str = "clean",
                 progress: bool = False) -> ZScoreCheck:
    """Calibrate ``n_poses`` poses of each seed's robot; pool the z-scores.

    Parameters
    ----------
    n_poses : int
        Calibration poses per robot.
    model : str
        ``paper18`` or ``full`` (the clean truth perturbs only paper18's parameters; the
        full model's extra parameters are then truly nominal).
    seeds : range
        Robot seeds.
    scenario : str
        Error budget; must make the model exact for the check to mean anything.
    progress : bool
        Show a progress bar.
    """
    z, inside = [], []
    for seed in tqdm(seeds, desc=f"z-scores {model}, {n_poses} poses", disable=not progress,
                     leave=False):
        data = simulate(scenario, n_poses, 0, seed=seed)
        result = calibrate(encoder_angles(data.poses), measured_poses(data.poses), model)
        true = truth_from_record(data.require_truth()).params.to_vector(model)
        z.append((result.x - true) / result.std)
        lo, hi = result.interval(0.95).T
        inside.append((lo <= true) & (true <= hi))
    zz = np.array(z)
    return ZScoreCheck(n_poses, model, len(seeds), float(np.mean(zz**2)),
                       float(stats.kstest(zz.ravel(), "norm").pvalue),
                       float(np.mean(inside)), zz)
