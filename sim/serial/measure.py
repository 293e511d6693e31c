"""A true serial robot measured by the tracker and read by the encoders.

The measured chain runs from the tracker (camera) frame to what the tracker sees: the
tracker stands ``standoff`` beyond the robot's reach along the base's x axis, at the
height of the workspace centre, looking back at the base; for pose measurements the tool
carries the platform's three-marker body (:data:`sim.truth.TOOL_DEFINITION`), whose
markers face its ``-y`` axis (mounted on the tool face, ``+-x``, ``+-y`` or ``+-z``,
that faces the tracker most often over random poses), and the
rigid fit gives its pose; for position measurements a single reflector sits at the tool
point and the tracker reports its position. The true robot is the nominal measured chain
with every frame error drawn from :class:`ErrorBudget` (the tracker placement and the
marker body included: calibration absorbs them). Encoders on the revolute joints use the
scenario's encoder model (resolution, backlash, eccentricity); prismatic joints read
exactly. Lengths: the chain in m, the tracker in mm (as the platform's).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from sim.measured import MEASURE_KINDS, Drawn, collect_rounds
from sim.scenarios import Scenario
from sim.serial.collision import SelfCollision
from sim.serial.robot import SerialRobot
from sim.serial.spec import REVOLUTE, transform
from sim.tracker import in_volume, measure
from sim.truth import TOOL_DEFINITION
from sim.units import MM_PER_M


@dataclass(frozen=True)
class ErrorBudget:
    """Standard deviations of the true robot's frame errors (every component, every frame).

    Defaults are those of a new industrial arm before calibration: joint frames off their
    drawings by tenths of a millimetre and a few hundredths of a degree, the tracker
    placement and the marker body known to a millimetre and a tenth of a degree.
    """

    length_mm: float = 0.5
    angle_deg: float = 0.05
    placement_length_mm: float = 1.0
    placement_angle_deg: float = 0.1

    def std_of(self, is_length: np.ndarray) -> np.ndarray:
        """The joint frames' std for parameters marked as lengths (m) or angles (rad)."""
        return np.where(is_length, self.length_mm / MM_PER_M, np.radians(self.angle_deg))

    def sample(self, robot: SerialRobot, rng: np.random.Generator) -> np.ndarray:
        """True frame errors ``(6 (J + 1),)`` (m, rad) for the measured chain ``robot``."""
        n = robot.n_errors
        length = np.full(n, self.length_mm / MM_PER_M)
        angle = np.full(n, np.radians(self.angle_deg))
        for first in (0, n - 6):                   # tracker placement, marker body
            length[first:first + 6] = self.placement_length_mm / MM_PER_M
            angle[first:first + 6] = np.radians(self.placement_angle_deg)
        return rng.standard_normal(n) * np.where(robot.is_length, length, angle)


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera frame at ``eye`` whose -z points at ``target`` (z of the base is up in view)."""
    back = eye - target
    z = back / np.linalg.norm(back)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return transform(eye, np.column_stack([x, np.cross(z, x), z]))


def measured_chain(robot: SerialRobot, measure_kind: str = "pose", standoff_m: float = 1.0,
                   seed: int = 0) -> SerialRobot:
    """The robot seen from the tracker: tracker frame -> chain -> marker body (or point).

    Parameters
    ----------
    robot : SerialRobot
        The robot in its base frame.
    measure_kind : {"pose", "position"}
        A marker body's pose, or one reflector's position.
    standoff_m : float
        Distance from the far edge of the reach to the tracker (m); with the tracker's
        0.95-2.4 m depth range the near half of the workspace is in view.
    seed : int
        Seed of the poses that estimate the reach.
    """
    poses = robot.forward(robot.sample_joints(512, np.random.default_rng(seed)))
    tips = poses[:, :3, 3]
    centre = tips.mean(axis=0)
    reach = float(np.max(np.linalg.norm(tips - centre, axis=1)))
    eye = centre + np.array([reach + standoff_m, 0.0, 0.0])
    camera_in_base = _look_at(eye, centre)
    chain = robot.chain
    first = chain.joints[0]
    joints = (dataclasses.replace(first, origin=np.linalg.inv(camera_in_base) @ first.origin),
              *chain.joints[1:])
    tool = chain.tool_transform
    if measure_kind == "pose":
        # mount the markers on the tool face that most often faces the tracker
        to_camera = eye - tips
        to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
        faces = np.vstack([np.eye(3), -np.eye(3)])
        facing = np.einsum("nij,fj,ni->fn", poses[:, :3, :3], faces, to_camera) >= np.cos(
            np.radians(70.0))
        normal = faces[int(np.argmax(facing.mean(axis=1)))]
        y = -normal                               # the markers face the body's -y axis
        x = np.cross(y, faces[(int(np.argmax(np.abs(normal))) + 1) % 3])
        x /= np.linalg.norm(x)
        tool = tool @ transform(np.zeros(3), np.column_stack([x, y, np.cross(x, y)]))
    return SerialRobot(dataclasses.replace(chain, joints=joints, tool_transform=tool,
                                           base="tracker"))


@functools.lru_cache(maxsize=8)
def measured_robot(robot: str, base: str, tool: str,
                   tool_offset: tuple[float, float, float] | None = None,
                   measure_kind: str = "pose") -> tuple[SerialRobot, SelfCollision | None]:
    """A robot file as the tracker sees it, with its self-collision checker (once per process).

    Parameters
    ----------
    robot, base, tool : str
        URDF or MJCF file (an absolute path keeps the cache key unique) and the chain's
        frames.
    tool_offset : tuple of float, optional
        The measured point in the tool frame (m).
    measure_kind : {"pose", "position"}
        What the tracker measures.

    Returns
    -------
    seen : SerialRobot
        The chain from the tracker frame to the marker body or point (:func:`measured_chain`).
    collision : SelfCollision or None
        Self-collision checker (None without usable collision geometry).
    """
    from sim.serial.collision import self_collision
    from sim.serial.robot import load_robot

    loaded = load_robot(robot, base, tool, None if tool_offset is None else np.array(tool_offset))
    return measured_chain(loaded, measure_kind), self_collision(robot, loaded.chain)


@dataclass
class SerialMeasurements:
    """Poses of one batch that the tracker saw (and their readings).

    Attributes
    ----------
    q : ndarray, shape (n, J)
        True joint values (rad, m).
    readings : ndarray, shape (n, J)
        Encoder readings.
    measured : ndarray, shape (n, 4, 4)
        Tracker poses in the tracker frame (m); position measurements fill the translation
        and leave an identity rotation.
    fit_error_mm : ndarray, shape (n,)
        The tracker's fit error of each pose (RMS marker residual of its rigid fit, mm), as
        the platform's; NaN for position measurements (one reflector, nothing to fit).
    index : ndarray of int, shape (n,), optional
        Each pose's row in the joint values :meth:`TrackedArm.measure` was given (None for
        poses gathered over several batches).
    rejected : dict of str to int
        Poses left out, by reason (a :class:`sim.robots.Measured`).
    """

    q: np.ndarray
    readings: np.ndarray
    measured: np.ndarray
    fit_error_mm: np.ndarray
    index: np.ndarray | None = None
    rejected: dict[str, int] = dataclasses.field(default_factory=dict)

    def subset(self, keep: np.ndarray, reason: str) -> SerialMeasurements:
        """The measurements at the mask ``keep``; the others counted as rejected for ``reason``."""
        dropped = int(np.size(keep) - np.count_nonzero(keep))
        rejected = _counted(self.rejected, {reason: dropped})
        return SerialMeasurements(self.q[keep], self.readings[keep], self.measured[keep],
                                  self.fit_error_mm[keep],
                                  None if self.index is None else self.index[keep], rejected)


def _counted(*counts: dict[str, int]) -> dict[str, int]:
    """Rejection counts added up by reason (reasons with none left out)."""
    total: dict[str, int] = {}
    for count in counts:
        for reason, n in count.items():
            if n:
                total[reason] = total.get(reason, 0) + int(n)
    return total


@dataclass(frozen=True)
class TrackedArm:
    """A serial robot as the harness simulates it: its true robots, measured by the tracker.

    The one place that draws a serial robot's truth and measures it, for every command
    (``simulate``, Monte-Carlo worlds, the envs, the z-score and lack-of-fit checks).

    Attributes
    ----------
    seen : SerialRobot
        The chain from the tracker frame to the marker body or point.
    collision : SelfCollision or None
        Self-collision checker (None: not checked).
    measure_kind : {"pose", "position"}
    budget : ErrorBudget
        The true robots' frame errors.
    """

    seen: SerialRobot
    collision: SelfCollision | None
    measure_kind: str = "pose"
    budget: ErrorBudget = dataclasses.field(default_factory=ErrorBudget)

    @classmethod
    def load(cls, robot: str, base: str, tool: str,
             tool_offset: tuple[float, float, float] | None = None, measure_kind: str = "pose",
             budget: ErrorBudget | None = None, self_collision: bool = True) -> TrackedArm:
        """The robot file as the tracker sees it (:func:`measured_robot`, cached).

        Raises
        ------
        ValueError
            A measurement kind other than :data:`sim.measured.MEASURE_KINDS` (one line).
        """
        if measure_kind not in MEASURE_KINDS:
            raise ValueError(f"unknown measurement {measure_kind!r}; the tracker measures the "
                             f"tool's {' or '.join(MEASURE_KINDS)}")
        seen, collision = measured_robot(robot, base, tool, tool_offset, measure_kind)
        return cls(seen, collision if self_collision else None, measure_kind,
                   budget or ErrorBudget())

    @property
    def name(self) -> str:
        """The robot's name (its file's)."""
        return self.seen.chain.name

    @property
    def mm_per_length(self) -> float:
        """Millimetres per metre: the chain and its tracker poses are in m."""
        return MM_PER_M

    @property
    def limits(self) -> np.ndarray:
        """Joint limits ``(J, 2)`` (rad; m for prismatic joints), reading order."""
        return self.seen.chain.limits.copy()

    def check_joints(self, q: np.ndarray) -> np.ndarray:
        """Joint values ``(n, J)`` inside the limits, validated."""
        return self.seen.check_joints(q)

    def spread(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` uniform random joint values ``(n, J)`` inside the limits."""
        return self.seen.sample_joints(n, rng)

    def sample_truth(self, scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
        """True frame errors ``(6 (J + 1),)`` (m, rad) from the arm's error budget.

        A serial robot's frame errors come from :attr:`budget` (the scenario's error budget
        is the platform's): only ``rng`` is read.
        """
        return self.budget.sample(self.seen, rng)

    def measure(self, truth: np.ndarray, q: np.ndarray, scenario: Scenario,
                rng: np.random.Generator, noise_scale: float = 1.0,
                compliance: np.ndarray | None = None) -> SerialMeasurements:
        """Measure the true robot at commanded joint values ``(n, J)``; keep what it saw.

        No self-collision check (see :meth:`colliding`).

        Parameters
        ----------
        truth : ndarray, shape (6 (J + 1),)
            The true frame errors (m, rad).
        q : ndarray, shape (n, J)
            Commanded joint values.
        scenario : Scenario
            Tracker and encoder models.
        rng : numpy.random.Generator
            Tracker noise, then encoder noise.
        noise_scale : float
            Scales every random error (0: exact measurements; the same draws either way).
        compliance : ndarray, shape (J,), optional
            The true joints' compliance (rad/(N m), m/N): the link sides deflect by the
            gravity torque of each pose (:mod:`sim.serial.compliance`); the encoders read
            ``q``.
        """
        seen, measure_kind = self.seen, self.measure_kind
        if compliance is not None and np.any(compliance):
            from sim.serial.compliance import gravity_torque, link_side

            poses = seen.forward(link_side(q, compliance, gravity_torque(seen.chain).of(q)), truth)
        else:
            poses = seen.forward(q, truth)
        poses_mm = poses.copy()
        poses_mm[:, :3, 3] *= MM_PER_M
        if measure_kind == "pose":
            markers = (np.einsum("nij,mj->nmi", poses_mm[:, :3, :3], TOOL_DEFINITION)
                       + poses_mm[:, None, :3, 3])
            tracked = measure(markers, poses_mm, rng, scenario.tracker, noise_scale)
            keep = tracked.passes_filter(scenario.tracker.cutoff_mm)
            rejected = {"not visible to the tracker": int(np.count_nonzero(~tracked.visible)),
                        "fit error above the cut-off": int(np.count_nonzero(tracked.visible
                                                                            & ~keep))}
            measured = tracked.poses
            fit_error = tracked.fit_error
        else:
            point = poses_mm[:, :3, 3]
            model = scenario.tracker
            distance = np.linalg.norm(point, axis=1)
            sigma = np.array([model.sigma_lateral_mm, model.sigma_lateral_mm,
                              model.sigma_depth_mm])
            noise = rng.standard_normal((q.shape[0], 3)) * sigma * (distance / model.reference_mm
                                                                   )[:, None]
            keep = in_volume(point, model)
            rejected = {"not visible to the tracker": int(np.count_nonzero(~keep))}
            fit_error = np.full(q.shape[0], np.nan)
            measured = np.broadcast_to(np.eye(4), poses.shape).copy()
            measured[:, :3, 3] = point + noise_scale * noise
        measured = measured.copy()
        measured[:, :3, 3] /= MM_PER_M
        revolute = np.array([j.kind == REVOLUTE for j in seen.chain.actuated])
        readings = q.copy()
        readings[:, revolute] = scenario.encoder.read(q[:, revolute], np.zeros(revolute.sum()),
                                                      rng, noise_scale)
        return SerialMeasurements(q[keep], readings[keep], measured[keep], fit_error[keep],
                                  np.flatnonzero(keep), _counted(rejected))

    def colliding(self, q: np.ndarray) -> np.ndarray:
        """Which joint values ``(n, J)`` self-collide (all False without a checker)."""
        if self.collision is None:
            return np.zeros(q.shape[0], dtype=bool)
        return self.collision.colliding(q)

    def collect(self, truth: np.ndarray, count: int, scenario: Scenario,
                rng: np.random.Generator, noise_scale: float = 1.0,
                compliance: np.ndarray | None = None) -> SerialMeasurements:
        """``count`` random poses inside the limits, seen and free of self-collision.

        Drawn in batches (twice what is missing, at least 32); the self-collision check
        runs after the tracker, so only for the poses it saw.

        Raises
        ------
        RuntimeError
            Too few poses are kept after 50 batches (the message gives the counts).
        """
        def batch(n: int) -> SerialMeasurements:
            part = self.measure(truth, self.seen.sample_joints(n, rng), scenario, rng,
                                noise_scale, compliance)
            if self.collision is not None and part.q.shape[0]:
                part = part.subset(~self.collision.colliding(part.q), "self-collision")
            return part

        got = collect_rounds(batch, count, lambda kept: max(2 * (count - kept), 32))
        return dataclasses.replace(got, index=None)

    def draw(self, scenario: Scenario | str, sizes: list[int],
             seed: int | np.random.SeedSequence | np.random.Generator,
             noise_scale: float = 1.0, compliance: np.ndarray | None = None) -> Drawn:
        """A true robot, then one collected set per size, all from ``default_rng(seed)``.

        A size of 0 draws nothing; a Generator ``seed`` is drawn from (and returned). The
        returned stream goes on where the sets ended. ``compliance`` as :meth:`measure`
        takes it.
        """
        from sim.measured import scenario_of

        sc, rng = scenario_of(scenario), np.random.default_rng(seed)
        truth = self.sample_truth(sc, rng)
        joints = self.seen.chain.n_joints
        none = SerialMeasurements(np.zeros((0, joints)), np.zeros((0, joints)),
                                  np.zeros((0, 4, 4)), np.zeros(0))
        sets = [self.collect(truth, n, sc, rng, noise_scale, compliance) if n else none
                for n in sizes]
        return Drawn(truth, sets, None, rng)
