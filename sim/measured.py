"""What a simulated robot's measurement gives: kept poses, and one drawn robot's sets.

The types of the simulation's robot interface (:mod:`sim.robots`), below both adapters.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from sim.scenarios import Scenario, get_scenario

M = TypeVar("M")

#: What a tracker can measure of the tool: its pose or its position.
MEASURE_KINDS = ("pose", "position")


class Measured(Protocol):
    """The kept poses of one measurement: ``(n, J)`` readings and ``(n, 4, 4)`` poses.

    ``q`` are the joint values the robot reached (rad; m for prismatic joints), ``readings``
    what the encoders read of them, ``measured`` the tracker's poses in the robot's length
    unit, ``fit_error_mm`` the tracker's fit error per pose (NaN without one) and
    ``rejected`` the count of poses left out, by reason.
    """

    q: np.ndarray
    readings: np.ndarray
    measured: np.ndarray
    fit_error_mm: np.ndarray
    rejected: dict[str, int]


@dataclass
class Drawn:
    """One true robot and its independent measured sets (:meth:`SimulatedRobot.draw`).

    Attributes
    ----------
    truth : Any
        The true robot (the platform's :class:`~sim.truth.TrueRobot`, a serial robot's
        frame errors ``(6 (J + 1),)`` in m and rad).
    sets : list of Measured
        One per requested size (empty where the size is 0).
    record : Any
        The ``truth.json`` record of the draw (the platform's
        :class:`~sim.truth_record.TruthRecord`; None for a serial robot, whose record needs
        its base set).
    rng : numpy.random.Generator
        The draw's stream, continued: what is drawn for the same robot next (a serial
        robot's accuracy poses) comes from it.
    """

    truth: Any
    sets: list[Any]
    record: Any
    rng: np.random.Generator


def scenario_of(scenario: Scenario | str) -> Scenario:
    """A scenario or its name (:func:`sim.scenarios.get_scenario`)."""
    return scenario if isinstance(scenario, Scenario) else get_scenario(scenario)


def collect_rounds(measure_batch: Callable[[int], M], count: int,
                   batch_size: Callable[[int], int], max_rounds: int = 50) -> M:
    """Measure batches until ``count`` poses are kept; the first ``count``, in draw order.

    Parameters
    ----------
    measure_batch : callable
        ``measure_batch(n)`` commands ``n`` new poses and returns what it kept (a dataclass
        with per-pose arrays and a ``rejected`` count by reason, :class:`Measured`).
    count : int
        Poses wanted.
    batch_size : callable
        The size of the next batch from the number kept so far.
    max_rounds : int
        Batches before giving up.

    Raises
    ------
    RuntimeError
        Fewer than ``count`` poses kept after ``max_rounds`` batches (the message gives the
        counts and the reasons).
    """
    parts: list[Any] = []
    kept = drawn = 0
    for _ in range(max_rounds):
        size = batch_size(kept)
        part: Any = measure_batch(size)
        parts.append(part)
        kept += part.readings.shape[0]
        drawn += size
        if kept >= count:
            break
    rejected: dict[str, int] = {}
    for part in parts:
        for reason, n in part.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + n
    if kept < count:
        raise RuntimeError(f"only {kept} of {drawn} poses commanded in {len(parts)} rounds "
                           f"were kept (needed {count}); rejected: {rejected}")
    arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])[:count]
              for f in dataclasses.fields(parts[0])
              if isinstance(getattr(parts[0], f.name), np.ndarray)}
    out: M = dataclasses.replace(parts[0], **arrays, rejected=rejected)
    return out
