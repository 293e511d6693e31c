"""Simulate a serial robot's data set: a true robot drawn and measured by the tracker.

The serial counterpart of :func:`sim.simulate.simulate` (the platform's): one true robot
from the arm's error budget, a calibration pool and verification poses the tracker sees
(free of self-collision), as a :class:`~sim.dataset.DataSet` that
:func:`~sim.dataset.write_dataset` writes and :func:`~sim.dataset.load_dataset` reads back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.dataset import DataSet
from sim.scenarios import Scenario
from sim.serial.dataset import RobotSettings, SerialDataRobot, SerialTruth
from sim.serial.measure import TrackedArm

#: How ``robot.json`` describes the tables' units.
TABLE_UNITS = "readings in deg (revolute) or mm (prismatic); tracker in mm"


def simulate_serial(arm: TrackedArm, settings: RobotSettings, scenario: Scenario,
                    n_poses: int, n_verification: int, rng: np.random.Generator,
                    noise_scale: float = 1.0,
                    compliance: np.ndarray | None = None) -> DataSet:
    """Draw a true robot and measure a pool and verification poses of it.

    Parameters
    ----------
    arm : TrackedArm
        The robot as the tracker sees it, its self-collision checker and error budget.
    settings : RobotSettings
        What ``robot.json`` says (robot file, frames, tool offset, measurement kind and the
        run's fields: scenario, seed, noise scale).
    scenario : Scenario
        Tracker and encoder models.
    n_poses, n_verification : int
        Calibration and verification poses (``n_verification`` may be 0).
    rng : numpy.random.Generator
        Draws the robot, then the pool, then the verification poses.
    noise_scale : float
        Scales every random measurement error; 0 is noise-free.
    compliance : ndarray, shape (J,), optional
        The true joints' compliance (rad/(N m)); the link sides deflect by each pose's
        gravity torque.

    Returns
    -------
    DataSet
        Tables in mm and deg, the :class:`~sim.serial.dataset.SerialTruth` (frame errors in
        m and rad; no base values: those belong to a base set) and the robot.

    Raises
    ------
    ValueError
        Pose counts that are not integers (``n_poses`` >= 1, ``n_verification`` >= 0), a
        negative or non-finite noise scale, no Generator, or fewer visible, collision-free
        poses than asked for.
    """
    for name, count, least in (("n_poses", n_poses, 1), ("n_verification", n_verification, 0)):
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {count!r}")
    if not np.isfinite(noise_scale) or noise_scale < 0:
        raise ValueError(f"noise_scale must be finite and >= 0, got {noise_scale!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator (np.random.default_rng(seed))")
    robot = SerialDataRobot(arm.seen, settings)
    drawn = arm.draw(scenario, [n_poses, n_verification], rng, noise_scale, compliance)
    truth, (pool, held) = drawn.truth, drawn.sets
    verification = (robot.table(held.readings, held.measured, held.fit_error_mm)
                    if n_verification else None)
    record = SerialTruth(arm.seen.error_names, truth, dict(vars(arm.budget)), compliance)
    return DataSet(robot.table(pool.readings, pool.measured, pool.fit_error_mm), verification,
                   record, robot)


def run_settings(robot: str, base: str, tool: str,
                 tool_offset: tuple[float, float, float] | None, measure: str,
                 scenario: str, seed: int, noise_scale: float,
                 **extra: Any) -> RobotSettings:
    """The ``robot.json`` of a simulated data set (validated as a loaded one is)."""
    doc = {"robot": robot, "base": base, "tool": tool,
           "tool_offset_m": list(tool_offset) if tool_offset else None, "measure": measure,
           "scenario": scenario, "seed": seed, "noise_scale": noise_scale,
           "units": TABLE_UNITS, **extra}
    return RobotSettings.from_dict(doc, "robot.json")
