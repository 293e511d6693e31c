"""The simulation's robot interface: every robot the harness simulates, behind one seam.

A :class:`SimulatedRobot` draws true robots from a scenario's error budget and measures
them: commanded joint values in, encoder readings and tracker poses out (only the poses the
tracker saw are kept). Everything above ``sim`` that draws or measures a robot (the
Monte-Carlo worlds, the z-score check, the envs) sees a robot only through it. Two
adapters:

- :class:`PlatformArm`: the 4-DOF platform (MuJoCo placement of its parallelogram and
  wires, bearing clearance, encoders on the joints, the tracker's three-marker body; lengths
  mm);
- :class:`sim.serial.measure.TrackedArm`: a URDF/MJCF robot with its frame-error budget,
  self-collision and the tracker's marker body or reflector (lengths m).

:func:`simulated_robot` resolves a robot argument in the library: ``None`` or
``"platform"``, an example name (``ur10``, ``panda``, ...; :mod:`sim.serial.examples`) or a
robot file with its frames. Each adapter keeps its own random-draw order
(:meth:`SimulatedRobot.draw`), so a seed gives the bytes it always gave.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sim.measured import Drawn, Measured
from sim.scenarios import Scenario


class SimulatedRobot(Protocol):
    """What the study needs of a simulated robot (see the module docstring)."""

    @property
    def name(self) -> str:
        """``"platform"`` or the serial robot's name."""
        ...

    @property
    def measure_kind(self) -> str:
        """What the tracker measures of the tool: ``"pose"`` or ``"position"``."""
        ...

    @property
    def mm_per_length(self) -> float:
        """Millimetres per unit of its tracker poses (platform 1: mm; serial 1000: m)."""
        ...

    @property
    def limits(self) -> np.ndarray:
        """Joint limits ``(J, 2)`` (rad; m for prismatic joints), reading order."""
        ...

    def check_joints(self, q: Any) -> np.ndarray:
        """Joint values ``(n, J)`` validated (finite, inside the limits; one-line error)."""
        ...

    def spread(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` commanded joint values ``(n, J)`` over the workspace."""
        ...

    def sample_truth(self, scenario: Scenario, rng: np.random.Generator) -> Any:
        """A true robot drawn from the scenario's (or the robot's) error budget."""
        ...

    def colliding(self, q: np.ndarray) -> np.ndarray:
        """Which joint values ``(n, J)`` collide with the robot itself (bool ``(n,)``)."""
        ...

    def measure(self, truth: Any, q: np.ndarray, scenario: Scenario,
                rng: np.random.Generator, noise_scale: float = 1.0) -> Measured:
        """Measure the true robot at commanded joint values ``(n, J)``; keep what was seen."""
        ...

    def collect(self, truth: Any, count: int, scenario: Scenario, rng: np.random.Generator,
                noise_scale: float = 1.0) -> Measured:
        """``count`` measured poses of the true robot, drawn in rounds until enough are kept."""
        ...

    def draw(self, scenario: Scenario | str, sizes: list[int],
             seed: int | np.random.SeedSequence, noise_scale: float = 1.0) -> Drawn:
        """A true robot and one independent measured set per size, from one seed."""
        ...


@dataclass
class PlatformArm:
    """The 4-DOF platform as the harness simulates it (:class:`SimulatedRobot`).

    Poses are placed on the true robot's MuJoCo mechanism (:class:`sim.placement.Mechanism`,
    compiled once per true robot and kept for the last one measured), wires checked,
    bearing clearance applied, then read by the encoders and tracked
    (:func:`sim.simulate.measure_poses`).
    """

    name: str = "platform"
    measure_kind: str = "pose"
    mm_per_length: float = 1.0
    _kept: tuple[Any, Any, Any] | None = field(default=None, repr=False, compare=False)

    @property
    def limits(self) -> np.ndarray:
        """The joint ranges ``(4, 2)`` of J1, J2, J4, J5 (rad)."""
        from sim.kinematics import JOINT_RANGES

        return JOINT_RANGES.copy()

    def check_joints(self, q: Any) -> np.ndarray:
        """Joint angles ``(n, 4)`` (rad), validated."""
        from sim.kinematics import check_joint_angles

        return check_joint_angles(q)

    def spread(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Latin-hypercube joint angles ``(n, 4)`` (:func:`sim.simulate.spread_joint_angles`)."""
        from sim.simulate import spread_joint_angles

        return spread_joint_angles(n, rng)

    def sample_truth(self, scenario: Scenario, rng: np.random.Generator) -> Any:
        """A true robot from the scenario's error budget (:class:`~sim.truth.TrueRobot`)."""
        return scenario.sample_truth(rng)

    def colliding(self, q: np.ndarray) -> np.ndarray:
        """Never (the joint ranges keep the platform clear of itself)."""
        return np.zeros(np.shape(q)[0], dtype=bool)

    def mechanism(self, truth: Any, scenario: Scenario) -> Any:
        """The compiled mechanism of ``truth`` under the scenario's options (the last kept)."""
        from sim.placement import Mechanism

        options = scenario.model_options
        if self._kept is None or self._kept[0] is not truth or self._kept[1] != options:
            self._kept = (truth, options, Mechanism(truth, options))
        return self._kept[2]

    def measure(self, truth: Any, q: np.ndarray, scenario: Scenario,
                rng: np.random.Generator, noise_scale: float = 1.0) -> Any:
        """Place, check, read and track commanded angles ``(n, 4)`` (tracker mm)."""
        from sim.simulate import measure_poses

        return measure_poses(self.mechanism(truth, scenario), scenario, q, rng, noise_scale)

    def collect(self, truth: Any, count: int, scenario: Scenario, rng: np.random.Generator,
                noise_scale: float = 1.0) -> Any:
        """``count`` kept poses, commanded and measured from one stream."""
        from sim.simulate import collect

        return collect(self.mechanism(truth, scenario), scenario, count, rng, rng, noise_scale)

    def draw(self, scenario: Scenario | str, sizes: list[int],
             seed: int | np.random.SeedSequence, noise_scale: float = 1.0) -> Drawn:
        """:func:`sim.simulate.simulate_pools` (its three streams of one root seed).

        A SeedSequence seed is turned into the root seed its first word gives (as the
        Monte-Carlo trials always have). The sets' readings are those of the written
        tables (deg there, rad here).
        """
        from sim.simulate import simulate_pools

        root = (int(seed.generate_state(1)[0]) if isinstance(seed, np.random.SeedSequence)
                else int(seed))
        tables, record = simulate_pools(scenario, sizes, root, noise_scale)
        counts = iter(record.rejected.values())          # the record's, one per drawn set
        sets = [_read_back(t, next(counts) if t is not None else {}) for t in tables]
        after = np.random.SeedSequence(root).spawn(4)[3]      # beside the draw's three streams
        return Drawn(record.robot(), sets, record, np.random.default_rng(after))


def _read_back(table: Any, rejected: dict[str, int]) -> Any:
    """A written pose table (or None: no poses) as :class:`sim.simulate.Measurements`.

    The true joint angles and the raw markers are not read back (NaN).
    """
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import Measurements

    if table is None:
        readings, poses, fit_error = np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0)
    else:
        readings, poses = encoder_angles(table), measured_poses(table)
        fit_error = table["error_mm"].to_numpy(dtype=float)
    n = readings.shape[0]
    return Measurements(readings, poses, fit_error, np.full((n, 3, 3), np.nan),
                        np.full_like(readings, np.nan), dict(rejected))


def simulated_robot(robot: str | None = None, base: str | None = None,
                    tool: str | None = None, measure: str = "pose",
                    tool_offset: tuple[float, float, float] | None = None,
                    self_collision: bool = True) -> SimulatedRobot:
    """The simulated robot a robot argument names.

    Parameters
    ----------
    robot : str or None
        None or ``"platform"``; an example name (``ur10``, ``panda``, ...), which wins over a
        folder of that name; or a URDF/MJCF file.
    base, tool : str, optional
        A robot file's frames (an example's default to its own).
    measure : {"pose", "position"}
        What the tracker measures of a serial robot's tool (the platform: its pose).
    tool_offset : tuple of float, optional
        The measured point in a serial robot's tool frame (m).
    self_collision : bool
        Leave out a serial robot's self-colliding poses.

    Raises
    ------
    ValueError
        A position-measured platform, or a robot file without frames (one line each).
    """
    if robot is None or robot == "platform":
        if measure != "pose":
            raise ValueError(f"the platform's tracker measures its marker body's pose; "
                             f"measure={measure!r} is for serial robots (pose or position)")
        return PlatformArm()
    from sim.serial.examples import resolve_robot
    from sim.serial.measure import TrackedArm

    path, base, tool = resolve_robot(robot, base, tool)
    return TrackedArm.load(path, base, tool, tool_offset, measure,
                           self_collision=self_collision)
