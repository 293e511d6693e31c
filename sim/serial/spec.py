"""A serial chain as loaded from URDF or MJCF: fixed transforms, joint axes, joint limits.

Conventions (SI, as URDF and MJCF): lengths in metres, angles in rad. A chain runs from a
base frame to a tool frame through revolute and prismatic joints; fixed joints and link
offsets are folded into the transform before the next moving joint. Every joint frame is
rotated so that the joint moves about (or along) its local z axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REVOLUTE, PRISMATIC = "revolute", "prismatic"
#: One step of a chain as loaders read it: (joint name, kind or None for a fixed step, the
#: fixed transform before the joint, the joint axis in that frame, lower, upper).
Step = tuple[str, str | None, np.ndarray, np.ndarray, float, float]


@dataclass(frozen=True)
class Joint:
    """One moving joint of a serial chain.

    Attributes
    ----------
    name : str
        The joint's name in the source file.
    kind : {"revolute", "prismatic"}
    origin : ndarray, shape (4, 4)
        Previous joint frame (after its motion; the base frame for the first joint) to this
        joint's frame, whose z axis is the joint axis (m).
    lower, upper : float
        Joint limits (rad or m).
    mimic : (str, float, float) or None
        A joint driven by another (URDF ``<mimic>``): the master joint's name, the
        multiplier and the offset (rad or m); its value is ``multiplier * master + offset``
        and it has no reading of its own. None for an actuated joint.
    """

    name: str
    kind: str
    origin: np.ndarray
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None = None


@dataclass(frozen=True)
class SerialChain:
    """Base frame -> moving joints -> tool frame.

    Attributes
    ----------
    name : str
        Robot name (from the file).
    base, tool : str
        Frame names the chain runs between.
    joints : tuple of Joint
    tool_transform : ndarray, shape (4, 4)
        Last joint frame (after its motion) to the tool frame (m).
    source : str
        The file it was loaded from.
    """

    name: str
    base: str
    tool: str
    joints: tuple[Joint, ...]
    tool_transform: np.ndarray
    source: str = ""

    @property
    def actuated(self) -> tuple[Joint, ...]:
        """The joints with readings (every joint but mimic joints): the columns of ``q``."""
        return tuple(j for j in self.joints if j.mimic is None)

    @property
    def n_joints(self) -> int:
        """Number of actuated joints (columns of the joint values ``q``)."""
        return len(self.actuated)

    @property
    def n_frames(self) -> int:
        """Number of moving joint frames, mimic joints included (each has 6 errors)."""
        return len(self.joints)

    @property
    def limits(self) -> np.ndarray:
        """Limits of the actuated joints, shape ``(n_joints, 2)`` (rad or m)."""
        return np.array([[j.lower, j.upper] for j in self.actuated])

    @property
    def counts(self) -> tuple[int, int]:
        """Revolute and prismatic joint frames (mimic joints included)."""
        r = sum(j.kind == REVOLUTE for j in self.joints)
        return r, self.n_frames - r

    def drive(self) -> list[tuple[int, float, float]]:
        """Per joint frame: (column of ``q``, multiplier, offset) that gives its value."""
        column = {j.name: i for i, j in enumerate(self.actuated)}
        out = []
        for joint in self.joints:
            if joint.mimic is None:
                out.append((column[joint.name], 1.0, 0.0))
            else:
                master, multiplier, offset = joint.mimic
                out.append((column[master], multiplier, offset))
        return out

    def frame_values(self, q: np.ndarray) -> np.ndarray:
        """Every joint frame's value ``(n, n_frames)`` from the actuated values ``(n, J)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        drive = self.drive()
        columns = np.array([d[0] for d in drive], dtype=int)
        multiplier = np.array([d[1] for d in drive])
        offset = np.array([d[2] for d in drive])
        return q[:, columns] * multiplier + offset

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Tool poses in the base frame, shape ``(n, 4, 4)`` (m), for joint values ``(n, J)``.

        A plain reference (a product per joint and pose); the error model's compiled chain
        is the fast path.
        """
        values = self.frame_values(q)
        out = np.empty((values.shape[0], 4, 4))
        for i, row in enumerate(values):
            frame = np.eye(4)
            for joint, value in zip(self.joints, row, strict=True):
                frame = frame @ joint.origin @ joint_motion(joint.kind, value)
            out[i] = frame @ self.tool_transform
        return out


def joint_motion(kind: str, value: float) -> np.ndarray:
    """The 4 x 4 motion of a joint about or along its local z axis."""
    m = np.eye(4)
    if kind == PRISMATIC:
        m[2, 3] = value
    else:
        c, s = np.cos(value), np.sin(value)
        m[:2, :2] = [[c, -s], [s, c]]
    return m


def transform(xyz: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Homogeneous transform from a translation (3,) and a rotation matrix (3, 3)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = xyz
    return m


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) as a rotation matrix: ``Rz(y) Ry(p) Rx(r)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix taking the z axis to the unit vector ``axis`` (the smallest one)."""
    a = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(a)
    if not norm > 0:
        raise ValueError(f"joint axis {a.tolist()} has zero length")
    a = a / norm
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, a)
    s, c = np.linalg.norm(v), float(z @ a)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    angle = np.arctan2(s, c)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def aligned_chain(name: str, base: str, tool: str, steps: list[Step],
                  tool_transform: np.ndarray, source: str,
                  mimics: dict[str, tuple[str, float, float]] | None = None) -> SerialChain:
    """Build a chain from raw steps, rotating each joint frame so its axis is local z.

    Parameters
    ----------
    name, base, tool : str
        Robot name and the frames the chain runs between.
    steps : list of Step
        From the base outwards: the fixed transform before the joint (in the previous
        frame), then the joint (``kind`` None for a fixed step, folded into the next).
    tool_transform : ndarray, shape (4, 4)
        After the last step, to the tool frame (m).
    source : str
        The file, for messages.
    mimics : dict, optional
        Joint name -> (master joint name, multiplier, offset) of joints driven by another
        joint of the chain.

    Raises
    ------
    ValueError
        No moving joint, or a mimic joint whose master is not an actuated joint of the
        chain.
    """
    mimics = mimics or {}
    joints: list[Joint] = []
    pending = np.eye(4)
    for joint_name, kind, before, axis, lower, upper in steps:
        pending = pending @ before
        if kind is None:
            continue
        align = transform(np.zeros(3), z_to(axis))
        joints.append(Joint(joint_name, kind, pending @ align, float(lower), float(upper),
                            mimics.get(joint_name)))
        pending = np.linalg.inv(align)
    if not joints:
        raise ValueError(f"no revolute or prismatic joint between {base!r} and {tool!r} in "
                         f"{source}")
    actuated = {j.name for j in joints if j.mimic is None}
    for joint in joints:
        if joint.mimic is not None and joint.mimic[0] not in actuated:
            raise ValueError(f"{source}: joint {joint.name!r} mimics {joint.mimic[0]!r}, "
                             "which is not an actuated joint between "
                             f"{base!r} and {tool!r}")
    if not actuated:
        raise ValueError(f"{source}: every joint between {base!r} and {tool!r} mimics "
                         "another; none is actuated")
    return SerialChain(name, base, tool, tuple(joints), pending @ tool_transform, source)
