"""Honest standard deviations on a serial robot: z-scores of the base parameters vs truth.

As :mod:`study.experiments.zscores` for the platform: each seed is a true robot
(:class:`sim.serial.measure.ErrorBudget`) measured at ``n_poses`` poses the tracker sees;
the base parameters are calibrated, and ``z = (identified - true) / std`` is pooled over
seeds and parameters, with the true base parameters from a noise-free fit (exact: the
base set reproduces the true robot). On the ``clean`` scenario (Gaussian tracker noise,
encoder quantisation) the model is exact, so ``E[z^2] = 1`` when the std is honest.
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from tqdm.auto import tqdm

from study.experiments.zscores import ZScoreCheck


def serial_zscore_check(robot: str, base: str, tool: str, n_poses: int, seeds: range,
                        measure: str = "pose", scenario: str = "clean",
                        tool_offset: tuple[float, float, float] | None = None,
                        progress: bool = False) -> ZScoreCheck:
    """Calibrate ``n_poses`` measured poses of each seed's robot; pool the z-scores.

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
    """
    from sim.scenarios import get_scenario
    from sim.serial.measure import ErrorBudget, collect_serial
    from study.calibration.serial_fit import calibrate_serial
    from study.identification.serial_model import measured_setup

    seen, model, _ = measured_setup(robot, base, tool, tool_offset, measure)
    sc = get_scenario(scenario)
    z, inside = [], []
    for seed in tqdm(seeds, desc=f"z-scores {seen.chain.name}, {n_poses} poses",
                     disable=not progress, leave=False):
        rng = np.random.default_rng(seed)
        truth = ErrorBudget().sample(seen, rng)
        data = collect_serial(seen, truth, n_poses, sc, measure, rng)
        fit = calibrate_serial(model, data.readings, data.measured)
        grid = seen.sample_joints(4 * model.rank, rng)
        true = calibrate_serial(model, grid, seen.forward(grid, truth)).x
        z.append((fit.x - true) / fit.std)
        lo, hi = fit.interval(0.95).T
        inside.append((lo <= true) & (true <= hi))
    zz = np.array(z)
    return ZScoreCheck(n_poses, f"{seen.chain.name} base set ({model.rank})", len(seeds),
                       float(np.mean(zz**2)), float(stats.kstest(zz.ravel(), "norm").pvalue),
                       float(np.mean(inside)), zz)
