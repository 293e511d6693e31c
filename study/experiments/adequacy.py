"""Is the lack-of-fit test calibrated? Its verdicts on robots whose model is exact.

On the ``clean`` scenario the calibration model explains the data (the platform's
``paper18``, a serial robot's base set), so the lack-of-fit test
(:mod:`study.calibration.lack_of_fit`) should call about ``1 - ALPHA`` of the calibrations
adequate and its statistic ``F`` should average about 1. One check for every robot: the
platform's data from :func:`sim.simulate.simulate`, a serial robot's from
:meth:`sim.serial.measure.TrackedArm.collect` (pose measurements), each robot one seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from study.experiments.worlds import PlatformSpec, RobotSpec


@dataclass(frozen=True)
class AdequacyCheck:
    """The lack-of-fit test's verdicts over robots of one setting.

    Attributes
    ----------
    label : str
    n_poses, robots : int
    adequate : float
        Share of calibrations the test calls adequate.
    mean_f, median_f : float
        Of the statistic ``F`` (1 when the residuals are the tracker's noise).
    statistics : ndarray, shape (robots,)
    """

    label: str
    n_poses: int
    robots: int
    adequate: float
    mean_f: float
    median_f: float
    statistics: np.ndarray


def adequacy_check(n_poses: int, seeds: range, robot: RobotSpec | None = None,
                   scenario: str = "clean", cutoff_mm: float | None = None,
                   progress: bool = False) -> AdequacyCheck:
    """Calibrate ``n_poses`` poses of each seed's robot and test its lack of fit.

    Parameters
    ----------
    n_poses : int
        Calibration poses per robot.
    seeds : range
        Robot seeds.
    robot : RobotSpec, optional
        A serial robot (pose measurements); None: the platform.
    scenario : str
        Tracker and encoders (``clean``: the model is exact).
    cutoff_mm : float, optional
        Replace the tracker's fit-error cut-off (mm) of the scenario (serial robots).
    progress : bool
        Show a progress bar.
    """
    from sim.scenarios import get_scenario
    from study.calibration import calibrate
    from study.calibration.lack_of_fit import calibration_lack_of_fit

    sc = get_scenario(scenario)
    if cutoff_mm is not None:
        sc = dataclasses.replace(sc, tracker=dataclasses.replace(sc.tracker,
                                                                 cutoff_mm=cutoff_mm))
    statistics, adequate = [], []
    label = "platform" if robot is None else robot.robot.rsplit("/", 1)[-1]
    spec: Any = PlatformSpec() if robot is None else dataclasses.replace(robot, measure="pose")
    simulated, model, _ = spec.parts()
    for seed in tqdm(seeds, desc=f"lack of fit {label}", disable=not progress, leave=False):
        got = simulated.draw(sc, [n_poses], seed).sets[0]
        poses, fit_error = got.measured, got.fit_error_mm
        result = calibrate(got.readings, poses, model)
        test = calibration_lack_of_fit(result, poses, fit_error)
        statistics.append(test.statistic)
        adequate.append(test.adequate)
    f = np.array(statistics)
    return AdequacyCheck(label, n_poses, len(f), float(np.mean(adequate)), float(np.mean(f)),
                         float(np.median(f)), f)
