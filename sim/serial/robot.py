"""A general kinematic error model of a serial chain, evaluated by the compiled chain.

Every joint frame (after the fixed transform that leads to it, before its motion) gets a
small 6-DOF error, and so does the tool frame: translations along and rotations about the
frame's own axes, ``Tx Ty Tz Rx Ry Rz``. With ``J`` joints that is ``6 (J + 1)`` error
parameters, complete but redundant: the first joint's error is the base's, a revolute
joint's ``Rz`` is its offset, and consecutive parallel axes share errors. Which
combinations are identifiable (``4 R + 2 P + 6`` for full-pose measurements, ``4 R + 2 P +
3`` for positions) is found numerically (:mod:`study.identification.serial_model`).
Lengths in m, angles in rad.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from sim.chain import FIXED, ROT, TRANS, CompiledChain, Op
from sim.inputs import farther_than
from sim.serial.spec import PRISMATIC, SerialChain

#: Error components of each frame, in order.
COMPONENTS: tuple[str, ...] = ("tx", "ty", "tz", "rx", "ry", "rz")


def _error_ops(first: int) -> list[Op]:
    return ([Op(TRANS, a, params=((first + a, 1.0),)) for a in range(3)]
            + [Op(ROT, a, params=((first + 3 + a, 1.0),)) for a in range(3)])


class SerialRobot:
    """A serial chain with its error parameters.

    Every moving joint frame has its 6 errors, a mimic joint's too (its axis and offset are
    machined like any other); the joint values ``q`` are the actuated joints' only.

    Parameters
    ----------
    chain : SerialChain
        The nominal kinematics.
    """

    def __init__(self, chain: SerialChain) -> None:
        self.chain = chain
        ops: list[Op] = []
        for j, (joint, (column, multiplier, offset)) in enumerate(zip(chain.joints,
                                                                     chain.drive(),
                                                                     strict=True)):
            ops.append(Op(FIXED, 0, matrix=joint.origin))
            ops.extend(_error_ops(6 * j))
            ops.append(Op(TRANS if joint.kind == PRISMATIC else ROT, 2, const=offset,
                          joints=((column, multiplier),)))
        ops.append(Op(FIXED, 0, matrix=chain.tool_transform))
        ops.extend(_error_ops(6 * chain.n_frames))
        self.ops = tuple(ops)
        self.n_errors = 6 * (chain.n_frames + 1)
        self._compiled = CompiledChain(self.ops, self.n_errors, n_joints=chain.n_joints)

    @property
    def error_names(self) -> list[str]:
        """``JOINT.tx`` .. ``JOINT.rz`` per joint, then ``tool.tx`` .. ``tool.rz``."""
        frames = [j.name for j in self.chain.joints] + ["tool"]
        return [f"{f}.{c}" for f in frames for c in COMPONENTS]

    @property
    def is_length(self) -> np.ndarray:
        """Which error parameters are lengths (m); the others are angles (rad)."""
        return np.tile([True] * 3 + [False] * 3, self.chain.n_frames + 1)

    def check_joints(self, q: np.ndarray) -> np.ndarray:
        """``q`` as float ``(n, J)``; a one-line error for a wrong shape or NaN."""
        arr = np.asarray(q, dtype=float)
        if arr.ndim == 1 and arr.size == self.chain.n_joints:
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != self.chain.n_joints:
            raise ValueError(f"joint values must have shape (n, {self.chain.n_joints}) for "
                             f"{self.chain.name!r}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("joint values contain NaN or inf")
        return arr

    def _errors(self, errors: np.ndarray | None) -> np.ndarray:
        if errors is None:
            return np.zeros(self.n_errors)
        e = np.asarray(errors, dtype=float)
        if e.shape != (self.n_errors,):
            raise ValueError(f"error vector must have shape ({self.n_errors},), got {e.shape}")
        return e

    def forward(self, q: np.ndarray, errors: np.ndarray | None = None) -> np.ndarray:
        """Tool poses in the base frame ``(n, 4, 4)`` (m) at joint values ``(n, J)``."""
        return self._compiled.evaluate(self.check_joints(q), self._errors(errors))[0]

    def pose_and_jacobian(self, q: np.ndarray, errors: np.ndarray | None = None,
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Tool poses ``(n, 4, 4)`` and the Jacobian ``(n, 6, 6 (J + 1))`` over the errors.

        Rows ``[dx, dy, dz]`` (m) and ``[wx, wy, wz]`` (rad, ``dR = [w]x R``), base frame.
        """
        poses, jac = self._compiled.evaluate(self.check_joints(q), self._errors(errors),
                                             jacobian=True)
        assert jac is not None
        return poses, jac

    def joint_jacobian(self, jac: np.ndarray) -> np.ndarray:
        """``d pose / d q`` ``(n, 6, J)`` of the revolute actuated joints from an error Jacobian.

        A revolute frame's ``rz`` error sits right before its motion about the same axis, so
        its column is the derivative by the joint's value; a joint driving mimic joints adds
        theirs times the multiplier. Prismatic joints' columns are zero (their ``tz`` error
        is not next to the motion).

        Parameters
        ----------
        jac : ndarray, shape (n, 6, n_errors)
            From :meth:`pose_and_jacobian`.
        """
        out = np.zeros((jac.shape[0], 6, self.chain.n_joints))
        for frame, (joint, (column, multiplier, _)) in enumerate(zip(self.chain.joints,
                                                                    self.chain.drive(),
                                                                    strict=True)):
            if joint.kind != PRISMATIC:
                out[:, :, column] += multiplier * jac[:, :, 6 * frame + 5]
        return out

    @property
    def joints(self) -> tuple[tuple[str, str], ...]:
        """``(name, kind)`` of each actuated joint, in reading order."""
        return tuple((j.name, j.kind) for j in self.chain.actuated)

    def sample_joints(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform joint values ``(n, J)`` inside the joint limits."""
        lim = self.chain.limits
        return lim[:, 0] + rng.random((n, self.chain.n_joints)) * (lim[:, 1] - lim[:, 0])


def load_robot(path: str | Path, base: str, tool: str,
               tool_offset: np.ndarray | None = None) -> SerialRobot:
    """A URDF (``.urdf``) or MJCF (``.xml``, ``.mjcf``) serial chain from ``base`` to ``tool``.

    ``tool_offset`` (m, tool frame) moves the measured point off the tool frame's origin,
    e.g. to a reflector on the flange (a point on the last joint's axis cannot show that
    joint's offset in position-only measurements).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        An unknown extension, or a chain the loaders refuse (the message says why).
    """
    from sim.inputs import MAX_ROBOT_BYTES, input_file

    path = input_file(path, "robot file", MAX_ROBOT_BYTES)
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        from sim.serial.urdf import load_urdf

        chain = load_urdf(path, base, tool)
    elif suffix in (".xml", ".mjcf"):
        from sim.serial.mjcf_chain import load_mjcf

        chain = load_mjcf(path, base, tool)
    else:
        raise ValueError(f"robot file {str(path)!r}: use a .urdf or an MJCF .xml file")
    from sim.serial.urdf import MAX_CHAIN_JOINTS

    if chain.n_joints > MAX_CHAIN_JOINTS:
        raise ValueError(f"robot file {str(path)!r}: {chain.n_joints} joints between "
                         f"{base!r} and {tool!r}; a serial chain here has at most "
                         f"{MAX_CHAIN_JOINTS}")
    if tool_offset is not None:
        offset = np.asarray(tool_offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"tool offset must be three finite numbers (m), got {offset}")
        if farther_than(offset, 10.0):
            raise ValueError(f"tool offset {offset.tolist()} is more than 10 m from the tool "
                             "frame; it is in metres")
        shift = np.eye(4)
        shift[:3, 3] = offset
        chain = dataclasses.replace(chain, tool_transform=chain.tool_transform @ shift)
    return SerialRobot(chain)
