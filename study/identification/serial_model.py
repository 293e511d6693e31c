"""The identifiable (base) error parameters of a serial robot, found numerically.

The ``6 (J + 1)`` frame errors of :class:`sim.serial.SerialRobot` are complete but
redundant. Stacking their Jacobian over random poses inside the joint limits (columns
scaled to unit norm, so metres and radians weigh alike), a preference-order selection keeps
a column, in the model's order (joint 1 first, ``tx .. rz`` per frame, the tool last), when
the kept set with it still has its smallest singular value above ``SVD_RANK_RTOL`` times the
largest (the rank test's tolerance), until the SVD rank is reached: the platform's
selection (:func:`study.identification.identifiability.preference_base_set`), with the same
:class:`~study.identification.identifiability.Dependency` for each dropped column. The kept
columns are the base parameters.
Expected counts for ``R`` revolute and ``P`` prismatic joints: ``4 R + 2 P + 6`` (pose) and
``4 R + 2 P + 3`` (position only).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from sim.parameters import ShownParameters
from sim.serial import SerialRobot
from sim.serial.measure import TrackedArm
from sim.units import MM_PER_M
from study.identification.conventions import Conventions
from study.identification.identifiability import (
    SVD_RANK_RTOL,
    Dependency,
    explain_columns,
    preference_base_set,
)

#: Measurement kinds: full pose (6 rows per pose) or tool position (3 rows).
MEASURES: tuple[str, ...] = ("pose", "position")
#: Columns whose norm is below this share of the largest do not move what is measured.
RANK_RTOL = 1e-8


def measured_rows(measure: str) -> slice:
    """Rows of the 6-row Jacobian a measurement kind observes."""
    if measure not in MEASURES:
        raise ValueError(f"unknown measure {measure!r}; use 'pose' or 'position'")
    return slice(0, 6) if measure == "pose" else slice(0, 3)


def expected_count(robot: SerialRobot, measure: str) -> int:
    """``4 R + 2 P + 6`` (pose) or ``4 R + 2 P + 3`` (position)."""
    r, p = robot.chain.counts
    return 4 * r + 2 * p + (6 if measure == "pose" else 3)


@dataclass(frozen=True)
class SerialModel:
    """The base parameter set of a robot for one measurement kind.

    Attributes
    ----------
    robot : SerialRobot
    measure : {"pose", "position"}
    kept : ndarray of int
        Indices of the base parameters among the robot's error parameters.
    dependencies : tuple of Dependency
        Every dropped parameter.
    singular_values : ndarray
        Of the stacked, column-normalised Jacobian of the kept columns (descending).
    full_rank : int
        Rank of all ``6 (J + 1)`` columns (SVD): equals ``len(kept)``.
    n_poses : int
        Random poses stacked.
    compliant : ndarray of int
        Actuated joints (columns of ``q``) whose compliance is identified too (after the
        frame errors, in joint order; :func:`with_compliance`); empty for geometry only.
    """

    robot: SerialRobot
    measure: str
    kept: np.ndarray
    dependencies: tuple[Dependency, ...]
    singular_values: np.ndarray
    full_rank: int
    n_poses: int
    compliant: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def name(self) -> str:
        """What reports call it: ``"<robot> base set"``."""
        return f"{self.robot.chain.name} base set"

    @property
    def rank(self) -> int:
        """Number of identifiable parameters: base frame errors, then compliances."""
        return int(self.kept.size + self.compliant.size)

    @property
    def names(self) -> list[str]:
        """Names of the parameters (``JOINT.compliance`` for a compliance)."""
        all_names = self.robot.error_names
        joints = self.robot.chain.actuated
        return ([all_names[i] for i in self.kept]
                + [f"{joints[j].name}.compliance" for j in self.compliant])

    @property
    def is_length(self) -> np.ndarray:
        """Which parameters are lengths (m); frame angles and compliances are not."""
        return np.concatenate([self.robot.is_length[self.kept],
                               np.zeros(self.compliant.size, dtype=bool)])

    def shown(self) -> ShownParameters:
        """Names, display units (mm, deg, urad/Nm) and nominal values (0) of the parameters."""
        factors = np.where(self.is_length, MM_PER_M,
                           np.where(self.is_compliance, 1e6, float(np.degrees(1.0))))
        units = ["mm" if length else "urad/Nm" if c else "deg"
                 for length, c in zip(self.is_length, self.is_compliance, strict=True)]
        return ShownParameters(self.names, units, factors, np.zeros(self.rank))

    @property
    def is_compliance(self) -> np.ndarray:
        """Which parameters are compliances (rad/(N m))."""
        return np.arange(self.rank) >= self.kept.size

    def compliance_of(self, x: np.ndarray) -> np.ndarray:
        """Every actuated joint's compliance ``(J,)`` (rad/(N m)) in parameters ``x``."""
        out = np.zeros(self.robot.chain.n_joints)
        out[self.compliant] = np.asarray(x)[self.kept.size:]
        return out

    @property
    def rows(self) -> slice:
        """Rows of the Jacobian the measurement observes."""
        return measured_rows(self.measure)

    def blocks(self, q: np.ndarray, errors: np.ndarray | None = None,
               torque: np.ndarray | None = None) -> np.ndarray:
        """Identification blocks ``(n, rows, rank)`` at joint values ``(n, J)`` (m, rad).

        A compliance's column is its joint's derivative times the pose's gravity torque
        (``torque`` ``(n, J)`` when already known, else computed).
        """
        _, jac = self.robot.pose_and_jacobian(q, errors)
        geometric = jac[:, self.rows][:, :, self.kept]
        if not self.compliant.size:
            return geometric
        return np.concatenate([geometric, self.compliance_columns(q, jac, torque)], axis=2)

    def compliance_columns(self, q: np.ndarray, jac: np.ndarray,
                           torque: np.ndarray | None = None) -> np.ndarray:
        """Columns ``(n, rows, len(compliant))``: ``d pose / d q_j`` times ``tau_j(q)``.

        Parameters
        ----------
        q : ndarray, shape (n, J)
            Joint readings (the torques' poses).
        jac : ndarray, shape (n, 6, n_errors)
            The error Jacobian at the link-side joint values.
        torque : ndarray, shape (n, J), optional
            The gravity torques at ``q`` (computed when not given).
        """
        from sim.serial.compliance import gravity_torque

        tau = gravity_torque(self.robot.chain).of(q) if torque is None else torque
        joint = self.robot.joint_jacobian(jac)[:, self.rows]
        return joint[:, :, self.compliant] * tau[:, None, self.compliant]

    def convention_blocks(self, q: np.ndarray, conventions: Conventions,
                          expected: np.ndarray | None = None) -> np.ndarray:
        """Blocks ``(n, rows, rank)`` under index conventions, by the platform's arithmetic.

        The raw blocks are in SI (rows m|rad, columns per m|rad) and go through
        :func:`study.identification.jacobian.scale_blocks` with ``raw_unit="m"``:
        ``length_unit`` "mm" gives translation rows in mm and length columns per mm;
        ``row_weighting`` "noise" divides rows by the default noise (0.2 mm, 0.3 deg);
        ``column_scaling`` "unit" scales columns to unit norm, "expected" by ``expected``
        (the error budget's std per base parameter, m or rad).
        """
        from study.identification.jacobian import scale_blocks

        blocks, _, _ = scale_blocks(self.blocks(q), self.is_length,
                                    self.names, conventions.row_weighting,
                                    conventions.column_scaling, conventions.length_unit, "m",
                                    expected)
        return blocks


def base_parameters(robot: SerialRobot, measure: str = "pose", n_poses: int = 200,
                    seed: int = 0) -> SerialModel:
    """The identifiable error parameters of ``robot`` from ``n_poses`` random poses.

    Parameters
    ----------
    robot : SerialRobot
        The chain and its error parameters.
    measure : {"pose", "position"}
        What the tracker measures of the tool.
    n_poses : int
        Random poses (uniform inside the joint limits) stacked for the rank test.
    seed : int
        Seed of those poses.

    Returns
    -------
    SerialModel
    """
    rows = measured_rows(measure)
    if n_poses < 1:
        raise ValueError(f"n_poses={n_poses} must be at least 1")
    q = robot.sample_joints(n_poses, np.random.default_rng(seed))
    _, jac = robot.pose_and_jacobian(q)
    stacked = jac[:, rows].reshape(-1, robot.n_errors)
    norms = np.linalg.norm(stacked, axis=0)
    live = norms > RANK_RTOL * norms.max()          # others do not move what is measured
    unit = np.where(live, stacked / np.where(live, norms, 1.0), 0.0)
    sv_all = np.linalg.svd(unit[:, live], compute_uv=False)
    full_rank = int(np.sum(sv_all > SVD_RANK_RTOL * sv_all[0]))
    live_ids = np.flatnonzero(live)
    kept = [int(live_ids[i]) for i in preference_base_set(unit[:, live], full_rank,
                                                           SVD_RANK_RTOL)]
    basis = unit[:, kept]
    # columns that move nothing measured are zero, so they explain as nothing
    dependencies, _ = explain_columns(np.where(live, stacked, 0.0), robot.error_names, kept)
    sv = np.linalg.svd(basis, compute_uv=False)
    return SerialModel(robot, measure, np.array(kept, dtype=int), tuple(dependencies), sv,
                       full_rank, n_poses)


#: A joint's compliance is identified only where its gravity torque matters: its RMS over
#: random poses at least this share of the most loaded joint's (a wrist joint carrying a
#: few hundred grams has a column the tracker cannot tell from noise at any real stiffness).
COMPLIANCE_TORQUE_SHARE = 0.01


def with_compliance(model: SerialModel, n_poses: int = 200, seed: int = 0) -> SerialModel:
    """``model`` with the compliance of every revolute joint its data can identify.

    A joint's compliance is kept when its gravity torque matters
    (:data:`COMPLIANCE_TORQUE_SHARE`) and its column, over ``n_poses`` random poses (unit
    norm), adds to the rank of the frame errors' base set and the compliances kept before
    it (the base set's :func:`preference_base_set`, frame errors first). A first joint
    about the vertical carries no torque and is never kept.

    Raises
    ------
    ValueError
        The robot file carries no masses, or no joint's compliance is identifiable.
    """
    from sim.serial.compliance import gravity_torque
    from sim.serial.spec import REVOLUTE

    robot = model.robot
    q = robot.sample_joints(n_poses, np.random.default_rng(seed))
    tau = gravity_torque(robot.chain).of(q)
    rms = np.sqrt(np.mean(tau**2, axis=0))
    revolute = np.array([j.kind == REVOLUTE for j in robot.chain.actuated])
    candidates = np.flatnonzero(revolute & (rms >= COMPLIANCE_TORQUE_SHARE * rms.max()))
    trial = dataclasses.replace(model, compliant=candidates)
    stacked = trial.blocks(q, torque=tau).reshape(-1, trial.rank)
    unit = stacked / np.linalg.norm(stacked, axis=0)
    sv = np.linalg.svd(unit, compute_uv=False)
    rank = int(np.sum(sv > SVD_RANK_RTOL * sv[0]))
    kept = [i for i in preference_base_set(unit, rank, SVD_RANK_RTOL)
            if i >= model.kept.size]
    if not kept:
        raise ValueError(f"no joint compliance of {robot.chain.name!r} is identifiable from "
                         f"{model.measure} measurements (no joint carries a gravity torque "
                         "that varies apart from the frame errors)")
    compliant = candidates[np.array(kept, dtype=int) - model.kept.size]
    return dataclasses.replace(model, compliant=np.sort(compliant))


@functools.lru_cache(maxsize=8)
def measured_setup(robot: str, base: str, tool: str,
                   tool_offset: tuple[float, float, float] | None, measure: str,
                   ) -> tuple[TrackedArm, SerialModel]:
    """The robot as the tracker measures it and its base set (once per process).

    :meth:`sim.serial.measure.TrackedArm.load` plus :func:`base_parameters` for
    ``measure``; the arguments are the same.

    Returns
    -------
    arm : TrackedArm
        The chain from the tracker frame to the marker body or point, its self-collision
        checker, the measurement kind and the default error budget.
    model : SerialModel
        Its base parameters for ``measure``.
    """
    arm = TrackedArm.load(robot, base, tool, tool_offset, measure)
    return arm, base_parameters(arm.seen, measure)
