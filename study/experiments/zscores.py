"""Are the reported standard deviations honest? z-scores of identified parameters vs truth.

On the ``clean`` scenario the calibration model is exact, so ``z = (identified - true) / std``
should have mean ``E[z^2] = 1``, and the 95 % intervals of
:meth:`study.calibration.fit.CalibrationResult.interval` should cover the truth 95 % of the time.
Each seed is another robot and another pose set; z-scores are pooled over seeds and
parameters (parameters of one seed are correlated, so the KS p-value is a screen, not an
exact test). One check for every robot (:func:`zscore_check`: the platform's models, a
serial robot's base set), one pooling (:func:`pooled_zscores`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats
from tqdm.auto import tqdm

from study.calibration import calibrate

if TYPE_CHECKING:
    from study.experiments.worlds import StudyRobot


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


def pooled_zscores(n_poses: int, label: str,
                   fits: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                   ) -> ZScoreCheck:
    """Pool the z-scores of calibrations of many robots (any robot kind).

    Parameters
    ----------
    n_poses : int
        Calibration poses per robot.
    label : str
        What was identified (a model name, a base set).
    fits : iterable of (estimate, std, interval, true)
        Per robot: the identified parameters ``(p,)``, their standard deviations ``(p,)``,
        their 95 % intervals ``(p, 2)`` and the true values ``(p,)`` (the same units).
    """
    z, inside = [], []
    for estimate, std, interval, true in fits:
        z.append((estimate - true) / std)
        lo, hi = interval.T
        inside.append((lo <= true) & (true <= hi))
    zz = np.array(z)
    return ZScoreCheck(n_poses, label, len(z), float(np.mean(zz**2)),
                       float(stats.kstest(zz.ravel(), "norm").pvalue),
                       float(np.mean(inside)), zz)


def zscore_check(n_poses: int, seeds: range, model: str = "paper18", scenario: str = "clean",
                 progress: bool = False, robot: StudyRobot | None = None,
                 compliance: float | None = None) -> ZScoreCheck:
    """Calibrate ``n_poses`` poses of each seed's robot; pool the z-scores (any robot).

    Each seed is a true robot drawn and measured through the simulation's robot interface
    (:meth:`sim.robots.SimulatedRobot.draw`, each robot's own draw order). The true values
    are the platform's true parameters of ``model``, or a serial robot's true base
    parameters from a noise-free fit (exact: the base set reproduces the true robot;
    :meth:`~study.experiments.worlds.RobotSpec.true_values`). On ``clean`` the model is
    exact, so ``E[z^2] = 1`` when the std is honest.

    Parameters
    ----------
    n_poses : int
        Calibration poses per robot.
    seeds : range
        Robot seeds.
    model : str
        The platform's ``paper18`` or ``full`` (the clean truth perturbs only paper18's
        parameters; the full model's extra parameters are then truly nominal); a serial
        robot's base set is its spec's (``model`` is not read).
    scenario : str
        Error budget, tracker and encoders; must make the model exact for the check to mean
        anything.
    progress : bool
        Show a progress bar.
    robot : RobotSpec, optional
        A serial robot (None: the platform); as measured, so give it
        ``self_collision=False`` unless colliding poses are meant to be left out.
    compliance : float, optional
        A serial robot's true compliance of every revolute joint (rad/(N m)); the model then
        identifies the compliances it can
        (:func:`~study.identification.serial_model.with_compliance`) and their z-scores are
        pooled too.
    """
    from study.experiments.worlds import PlatformSpec

    spec: Any = robot if robot is not None else PlatformSpec(model)
    simulated, fitted, _ = spec.parts()
    extra: dict[str, Any] = {}
    if compliance is not None:
        from sim.serial.compliance import revolute_compliance
        from study.identification.serial_model import with_compliance

        fitted = with_compliance(fitted)
        extra["compliance"] = revolute_compliance(spec.arm()[0].seen.chain, compliance)
    label = fitted if isinstance(fitted, str) else f"{fitted.name} ({fitted.rank})"

    def fits() -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        for seed in tqdm(seeds, desc=f"z-scores {simulated.name}, {n_poses} poses",
                         disable=not progress, leave=False):
            drawn = simulated.draw(scenario, [n_poses], seed, **extra)
            data = drawn.sets[0]
            result = calibrate(data.readings, data.measured, fitted)
            true = spec.true_values(drawn, fitted, extra.get("compliance"))
            yield result.x, result.std, result.interval(0.95), true

    return pooled_zscores(n_poses, label, fits())
