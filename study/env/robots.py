"""The robot behind a v1 env: the 4-DOF platform or a URDF/MJCF serial robot, one interface.

The envs (``PoseSelection-v1``, ``ActivePose-v1``) see a robot only through
:class:`EnvRobot`: its joints and limits, the identification blocks of commanded poses under
the env's conventions, a stream of episode pools (a true robot, its candidates as measured,
their blocks), one commanded pose measured at a time, and the calibration of the measured
poses scored against the episode's truth. Both adapters draw and measure their true robots
through the simulation's robot interface (:class:`sim.robots.SimulatedRobot`; the shared
part is :class:`SimulatedEnvRobot`): :class:`PlatformRobot` the platform's from the scenario
(pools on the rigid fast path, or one pose at a time on the MuJoCo mechanism with its
bearing clearance); :class:`SerialRobotSource` a serial robot's from its error budget
(:class:`sim.serial.measure.ErrorBudget`), with self-collision and tracker visibility, and
scores true accuracy as every command does
(:class:`study.calibration.accuracy.SerialAccuracy`).

Units: joint values rad (m for prismatic joints), tracker poses in the robot's native unit
(platform mm, serial m), accuracy in mm and deg.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from sim.scenarios import Scenario
from study.env.base import failed_outcome as failed_outcome
from study.env.platform_pools import EpisodePool
from study.identification.conventions import Conventions

#: What a scored episode reports when its poses cannot be calibrated.
FAILED_KEYS = ("calibrated", "true_translation_mm", "true_rotation_deg",
               "verification_translation_mm")


class PoolSource(Protocol):
    """Successive episodes' pools."""

    def restart(self) -> None:
        """Forget drawn pools (after a seeded reset)."""

    def next(self, rng: np.random.Generator) -> EpisodePool:
        """The next episode's pool."""


class EnvRobot(Protocol):
    """What a v1 env needs of a robot (see the module docstring)."""

    name: str
    given_pools: bool
    rows: int
    n_params: int
    n_joints: int
    lower: np.ndarray
    upper: np.ndarray

    def scene_view(self, width: int, height: int) -> Any:
        """The robot's :class:`sim.render.SceneView` (``rgb_array`` frames)."""

    def rest_pose(self) -> np.ndarray:
        """Joint values ``(J,)`` drawn before anything is measured."""

    def check_joints(self, q: Any) -> np.ndarray:
        """Validated joint values ``(n, J)``."""

    def spread(self, n: int, seed: int, scenario: Scenario) -> np.ndarray:
        """``n`` generic joint values ``(n, J)`` worth commanding, from ``seed``."""

    def blocks(self, q: np.ndarray, conventions: Conventions) -> np.ndarray:
        """Identification blocks ``(n, rows, p)`` at joint readings ``(n, J)``."""

    def normalise(self, q: np.ndarray) -> np.ndarray:
        """Joint values over the limits in [-1, 1] (float32)."""

    def accuracy_region(self) -> np.ndarray:
        """Joint readings ``(w, J)`` over which the robot's accuracy is predicted (IA)."""

    def pool_source(self, pool_size: int, least_visible: int, scenario: Scenario,
                    conventions: Conventions,
                    pool_theta: Callable[[], np.ndarray] | None) -> PoolSource:
        """Episodes' pools of ``pool_size`` candidates (``pool_theta``: their joints)."""

    def new_robot(self, scenario: Scenario, rng: np.random.Generator) -> Any:
        """Draw an episode's true robot for one-pose-at-a-time measurement; return it."""

    def measure_one(self, truth: Any, theta: np.ndarray, scenario: Scenario,
                    conventions: Conventions, rng: np.random.Generator
                    ) -> tuple[str, Any, Any, Any]:
        """``(rejection reason or "", reading, tracker pose, block)`` of one pose ``(J,)``."""

    def score(self, truth: Any, readings: np.ndarray, poses: np.ndarray, verification: int,
              failure_penalty: float, scenario: Scenario, rng: np.random.Generator
              ) -> dict[str, Any]:
        """Calibrate on measured poses; true accuracy and verification RMS (mm, deg)."""


def resolve_env_robot(robot: str | None, base: str | None, tool: str | None,
                      measure: str = "pose", tool_offset: Any = None,
                      mechanism: bool = False) -> EnvRobot:
    """The env's robot: the platform (``robot=None``) or a serial robot file or example name.

    Parameters
    ----------
    robot, base, tool : str or None
        A URDF/MJCF file and its frames, or an example name (``ur10``, ``panda``, ...)
        whose frames default to the example's; None for the platform.
    measure : {"pose", "position"}
        What the tracker measures of a serial robot's tool (the platform: its pose).
    tool_offset : sequence of 3 float, optional
        The measured point in a serial robot's tool frame (m).
    mechanism : bool
        Platform only: measure one pose at a time on the MuJoCo mechanism (with its bearing
        clearance, ``ActivePose``) instead of pools on the rigid fast path.
    """
    if robot is None:
        return PlatformRobot(mechanism)
    from sim.serial.examples import resolve_robot

    robot, base, tool = resolve_robot(robot, base, tool)       # an example name, or a file
    assert base is not None and tool is not None
    return SerialRobotSource(robot, base, tool, measure, tool_offset)


class SimulatedEnvRobot:
    """What both env robots share: a simulated robot, its model, its expected deviations.

    Truths are drawn and poses measured through :class:`sim.robots.SimulatedRobot`.

    Parameters
    ----------
    simulated : SimulatedRobot
        Draws and measures the true robots.
    model : str or SerialModel
        The calibrated model (the platform's name, a serial robot's base set).
    expected : ndarray, optional
        A serial robot's expected deviations (``column_scaling="expected"``).
    rows, n_params : int
        Rows per measured pose; identified parameters.
    """

    name: str
    given_pools: bool
    #: A serial robot's measured chain; None for the platform (its chain is sim.kinematics).
    seen: Any = None

    def __init__(self, simulated: Any, model: Any, expected: np.ndarray | None, rows: int,
                 n_params: int) -> None:
        self.simulated, self.model, self.expected = simulated, model, expected
        self.name = simulated.name
        self.rows, self.n_params = rows, n_params
        limits = simulated.limits
        self.n_joints = limits.shape[0]
        self.lower, self.upper = limits[:, 0].copy(), limits[:, 1].copy()

    def rest_pose(self) -> np.ndarray:
        """The middle of the joint limits."""
        return 0.5 * (self.lower + self.upper)

    def check_joints(self, q: Any) -> np.ndarray:
        """Joint values ``(n, J)`` inside the limits, validated."""
        return self.simulated.check_joints(q)

    def blocks(self, q: np.ndarray, conventions: Conventions) -> np.ndarray:
        """The model's blocks ``(n, rows, p)`` at readings ``(n, J)``."""
        return conventions.blocks_of(q, self.model, self.expected)

    def normalise(self, q: np.ndarray) -> np.ndarray:
        """Joint values mapped to [-1, 1] over the limits (float32)."""
        span = self.upper - self.lower
        return np.clip(2.0 * (q - self.lower) / span - 1.0, -1.0, 1.0).astype(np.float32)

    def accuracy_region(self) -> np.ndarray:
        """Where ``calibrate`` scores accuracy, readings ``(m, J)`` (``accuracy_region``)."""
        from study.calibration.accuracy import accuracy_region

        return accuracy_region(self.seen)[0]

    def new_robot(self, scenario: Scenario, rng: np.random.Generator) -> Any:
        """An episode's true robot (the platform's mechanism is compiled when first measured)."""
        return self.simulated.sample_truth(scenario, rng)

    def measure_one(self, truth: Any, theta: np.ndarray, scenario: Scenario,
                    conventions: Conventions, rng: np.random.Generator
                    ) -> tuple[str, Any, Any, Any]:
        """Refuse a self-colliding pose (no draw); else measure it, or say why it was not kept."""
        if self.simulated.colliding(theta[None])[0]:
            return "self-collision", None, None, None
        got = self.simulated.measure(truth, theta[None], scenario, rng)
        if got.readings.shape[0] == 0:
            return next(iter(got.rejected), "not visible to the tracker"), None, None, None
        return "", got.readings[0], got.measured[0], self.blocks(got.readings, conventions)[0]


class PlatformRobot(SimulatedEnvRobot):
    """The 4-DOF platform (see the module docstring)."""

    #: Pools of given joint angles (``candidates=``, ``fixed_pool``, ``pool_seed``) work.
    given_pools = True

    def __init__(self, mechanism: bool = False) -> None:
        from sim.robots import PlatformArm
        from study.env.base import N_PARAMETERS

        super().__init__(PlatformArm(), "paper18", None, 6, N_PARAMETERS)
        self.mechanism = bool(mechanism)

    def scene_view(self, width: int, height: int) -> Any:
        """The platform's scene (the nominal robot; wires, tracker, floor)."""
        from sim.render import platform_view

        return platform_view(None, width, height)

    def spread(self, n: int, seed: int, scenario: Scenario) -> np.ndarray:
        """``n`` spread joint angles ``(n, 4)`` (rad)."""
        return self.simulated.spread(n, np.random.default_rng(seed))

    def pool_source(self, pool_size: int, least_visible: int, scenario: Scenario,
                    conventions: Conventions,
                    pool_theta: Callable[[], np.ndarray] | None) -> PoolSource:
        """Pools drawn many episodes at a time (:class:`~study.env.platform_pools.PoolStream`)."""
        from study.env.platform_pools import PoolStream

        if pool_theta is None:
            raise ValueError("the platform's pools need their joint angles (pool_theta)")
        return PoolStream(scenario, conventions, pool_theta, least_visible)

    def score(self, truth: Any, readings: np.ndarray, poses: np.ndarray, verification: int,
              failure_penalty: float, scenario: Scenario, rng: np.random.Generator
              ) -> dict[str, Any]:
        """Calibrate (``paper18``); true accuracy on the grid; verification on fresh poses.

        On the mechanism the truth has its bearing clearance (as the measurements); on the
        rigid fast path it has none (as the pools).
        """
        from study.calibration import AccuracyGrid
        from study.env.base import episode_scores, rigid_verification

        if not self.mechanism:
            return rigid_verification(readings, poses, truth, failure_penalty, verification,
                                      scenario, rng)
        simulated = self.simulated

        def verify(n: int) -> tuple[np.ndarray, np.ndarray]:
            got = simulated.measure(truth, simulated.spread(n, rng), scenario, rng)
            return got.readings, got.measured

        mechanism = simulated.mechanism(truth, scenario)
        return episode_scores(readings, poses, self.model,
                              lambda: AccuracyGrid(truth, 4, mechanism=mechanism),
                              failure_penalty, verify, verification)


class SerialRobotSource(SimulatedEnvRobot):
    """A URDF/MJCF serial robot measured by the tracker (see the module docstring).

    Parameters
    ----------
    robot, base, tool : str
        The robot file and its frames.
    measure : {"pose", "position"}
    tool_offset : sequence of float, optional
        The measured point in the tool frame (m).
    """

    #: Pools are drawn from the collision-free, visible workspace, never given.
    given_pools = False

    def __init__(self, robot: str, base: str, tool: str, measure: str = "pose",
                 tool_offset: Any = None) -> None:
        from study.identification.serial_model import measured_setup

        offset = None if tool_offset is None else tuple(float(v) for v in tool_offset)
        self.file, self.base, self.tool, self.tool_offset = robot, base, tool, offset
        arm, model = measured_setup(robot, base, tool, offset, measure)
        super().__init__(arm, model, arm.budget.std_of(model.is_length),
                         6 if measure == "pose" else 3, model.rank)
        self.arm, self.seen, self.measure = arm, arm.seen, measure

    def scene_view(self, width: int, height: int) -> Any:
        """The robot drawn from its own file, framed over 64 poses the tracker sees."""
        from sim.scenarios import get_scenario
        from sim.serial.render import serial_view
        from sim.serial.robot import load_robot

        offset = None if self.tool_offset is None else np.array(self.tool_offset)
        robot = load_robot(self.file, self.base, self.tool, offset)
        workspace = self.spread(64, 0, get_scenario("clean"))
        return serial_view(robot, self.seen, width, height, workspace=workspace)

    def spread(self, n: int, seed: int, scenario: Scenario) -> np.ndarray:
        """``n`` random joint values free of self-collision and seen on the nominal robot."""
        return self.arm.collect(np.zeros(self.seen.n_errors), n, scenario,
                                np.random.default_rng(seed)).q

    def pool_source(self, pool_size: int, least_visible: int, scenario: Scenario,
                    conventions: Conventions,
                    pool_theta: Callable[[], np.ndarray] | None) -> PoolSource:
        """A true robot and a pool of collision-free, visible poses per episode."""
        return _SerialPools(self, pool_size, scenario, conventions)

    def score(self, truth: Any, readings: np.ndarray, poses: np.ndarray, verification: int,
              failure_penalty: float, scenario: Scenario, rng: np.random.Generator
              ) -> dict[str, Any]:
        """Calibrate the base set; true accuracy on random poses; verification RMS."""
        from study.calibration.accuracy import SerialAccuracy
        from study.calibration.fit import TOLERANCE
        from study.env.base import episode_scores

        def verify(n: int) -> tuple[np.ndarray, np.ndarray]:
            got = self.arm.collect(truth, n, scenario, rng)
            return got.readings, got.measured

        return episode_scores(readings, poses, self.model,
                              lambda: SerialAccuracy(self.seen, truth, rng), failure_penalty,
                              verify, verification, TOLERANCE)


class _SerialPools:
    """A serial robot's episode pools, one at a time (every candidate visible)."""

    def __init__(self, robot: SerialRobotSource, pool_size: int, scenario: Scenario,
                 conventions: Conventions) -> None:
        self.robot, self.pool_size = robot, int(pool_size)
        self.scenario, self.conventions = scenario, conventions

    def restart(self) -> None:
        """Nothing is drawn ahead."""

    def next(self, rng: np.random.Generator) -> EpisodePool:
        """A new true robot and its pool."""
        robot = self.robot
        truth = robot.new_robot(self.scenario, rng)
        got = robot.arm.collect(truth, self.pool_size, self.scenario, rng)
        n = got.q.shape[0]
        return EpisodePool(truth, got.q, got.readings, got.measured, np.ones(n, dtype=bool),
                           robot.blocks(got.readings, self.conventions), None,
                           robot.normalise(got.q))
