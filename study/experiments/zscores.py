"""Are the reported standard deviations honest? z-scores of identified parameters vs truth.

On the ``clean`` scenario the calibration model is exact, so ``z = (identified - true) / std``
should have mean ``E[z^2] = 1``, and the 95 % intervals of
:meth:`study.calibration.fit.CalibrationResult.interval` should cover the truth 95 % of the time.
Each seed is another robot and another pose set; z-scores are pooled over seeds and
parameters (parameters of one seed are correlated, so the KS p-value is a screen, not an
exact test). One pooling (:func:`pooled_zscores`) for every robot: the platform's models
(:func:`zscore_check`) and a serial robot's base set (:func:`serial_zscore_check`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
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


def zscore_check(n_poses: int, model: str, seeds: range, scenario: str = "clean",
                 progress: bool = False) -> ZScoreCheck:
    """Calibrate ``n_poses`` poses of each seed's platform; pool the z-scores.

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
    def fits() -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        for seed in tqdm(seeds, desc=f"z-scores {model}, {n_poses} poses",
                         disable=not progress, leave=False):
            data = simulate(scenario, n_poses, 0, seed=seed)
            result = calibrate(encoder_angles(data.poses), measured_poses(data.poses), model)
            true = truth_from_record(data.require_truth()).params.to_vector(model)
            yield result.x, result.std, result.interval(0.95), true

    return pooled_zscores(n_poses, model, fits())


def serial_zscore_check(robot: str, base: str, tool: str, n_poses: int, seeds: range,
                        measure: str = "pose", scenario: str = "clean",
                        tool_offset: tuple[float, float, float] | None = None,
                        progress: bool = False, compliance: float | None = None,
                        ) -> ZScoreCheck:
    """Calibrate ``n_poses`` measured poses of each seed's serial robot; pool the z-scores.

    Each seed is a true robot (:class:`sim.serial.measure.ErrorBudget`) measured at poses
    the tracker sees; its true base parameters come from a noise-free fit (exact: the base
    set reproduces the true robot). On ``clean`` the model is exact, so ``E[z^2] = 1``
    when the std is honest.

    Parameters
    ----------
    robot, base, tool : str
        URDF or MJCF file and the chain's frames.
    n_poses : int
        Calibration poses per robot.
    seeds : range
        Robot seeds.
    measure : {"pose", "position"}
        What the tracker measures.
    scenario : str
        Tracker and encoder models.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    progress : bool
        Show a progress bar.
    compliance : float, optional
        Every revolute joint's true compliance (rad/(N m)); the model then identifies the
        compliances it can (:func:`~study.identification.serial_model.with_compliance`)
        and their z-scores are pooled too.
    """
    import dataclasses

    from sim.scenarios import get_scenario
    from sim.serial.compliance import revolute_compliance
    from study.calibration.accuracy import exact_base_fit
    from study.calibration.fit import calibrate
    from study.identification.serial_model import measured_setup, with_compliance

    arm, geometric = measured_setup(robot, base, tool, tool_offset, measure)
    arm = dataclasses.replace(arm, collision=None)      # as measured: no collision check
    seen, sc = arm.seen, get_scenario(scenario)
    model = geometric if compliance is None else with_compliance(geometric)
    true_compliance = (None if compliance is None
                       else revolute_compliance(seen.chain, compliance))

    def fits() -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        for seed in tqdm(seeds, desc=f"z-scores {seen.chain.name}, {n_poses} poses",
                         disable=not progress, leave=False):
            rng = np.random.default_rng(seed)
            truth = arm.sample_truth(rng)
            data = arm.collect(truth, n_poses, sc, rng, compliance=true_compliance)
            fit = calibrate(data.readings, data.measured, model)
            # the frame errors' base values: exact on the rigid truth (the compliances are
            # separate columns, so they leave these values as they are)
            true = exact_base_fit(geometric, truth, rng).x
            if true_compliance is not None:
                true = np.concatenate([true, true_compliance[model.compliant]])
            yield fit.x, fit.std, fit.interval(0.95), true

    return pooled_zscores(n_poses, f"{seen.chain.name} base set ({model.rank})", fits())
