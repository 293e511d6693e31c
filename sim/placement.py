"""Placing the MuJoCo mechanism at joint angles: exactly, or held by compliant servos.

- :meth:`Mechanism.place_exact` sets the four encoder joints, then solves the passive joints
  (J3 on the coupler, J2b of the second bar) by Gauss-Newton on the loop-closure residual,
  started from the ideal parallelogram ``q3 = -q2, q2b = q2`` (a bad start finds the other
  assembly branch).
- :meth:`Mechanism.place_compliant` starts there, holds the encoder joints with position
  servos commanded to the angles, and steps the simulation (``mujoco.rollout`` on all cores)
  until it settles. The encoders are read on the drive side, so the servo's static
  deflection under gravity is an unmodelled error. Poses that do not settle, or that leave
  the joint ranges, are rejected and counted.

Wire tension feasibility (:meth:`Mechanism.wire_tensions`): at a static pose the wires, which
can only pull, must balance gravity in the directions the linkage does not constrain.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from sim.kinematics import R_BASE_FRAME0, check_joint_angles
from sim.mjcf import (
    ENCODER_JOINT_NAMES,
    MARKER_SITES,
    ModelOptions,
    body_frames,
    build_model,
)
from sim.truth import TrueRobot
from sim.units import M_PER_MM

log = logging.getLogger(__name__)

#: Gauss-Newton stops when the loop residual is below this (mm) or after MAX_ITERATIONS.
LOOP_TOLERANCE_MM = 1e-9
MAX_ITERATIONS = 20
#: Poses per rollout thread in compliant placement (small batches run on one thread).
ROLLOUT_POSES_PER_THREAD = 128
#: Cores (os.cpu_count costs 25 us, and every single-pose placement asked).
_CPUS = os.cpu_count() or 1


@dataclass
class Placement:
    """Result of placing the mechanism at ``n`` poses.

    Attributes
    ----------
    markers : ndarray, shape (n, 3, 3)
        Marker positions in the tracker frame (mm); NaN rows for rejected poses.
    qpos : ndarray, shape (n, 6)
        Joint angles J1, J2, J3, J4, J5, J2b (rad).
    loop_residual : ndarray, shape (n,)
        Loop-closure residual |bar2 tip - coupler J3b| (mm).
    accepted : ndarray of bool, shape (n,)
        Poses kept.
    reasons : list of str
        Why each rejected pose was rejected ("" for accepted ones).
    """

    markers: np.ndarray
    qpos: np.ndarray
    loop_residual: np.ndarray
    accepted: np.ndarray
    reasons: list[str]

    @property
    def rejected_counts(self) -> dict[str, int]:
        """How many poses were rejected for each reason."""
        counts: dict[str, int] = {}
        for r in self.reasons:
            if r:
                counts[r] = counts.get(r, 0) + 1
        return counts


class Mechanism:
    """A compiled true robot with fast placement.

    Parameters
    ----------
    truth : TrueRobot, optional
        The mechanism (nominal when omitted).
    options : ModelOptions, optional
        Physical options (servo gains, time step).
    """

    def __init__(self, truth: TrueRobot | None = None, options: ModelOptions | None = None,
                 ) -> None:
        self.truth = truth or TrueRobot()
        self.options = options or ModelOptions()
        self.model = build_model(self.truth, self.options)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
               for name in (*ENCODER_JOINT_NAMES, "J3", "J2b")}
        self.qadr = {k: int(m.jnt_qposadr[v]) for k, v in jid.items()}
        self.dadr = {k: int(m.jnt_dofadr[v]) for k, v in jid.items()}
        self.encoder_q = np.array([self.qadr[j] for j in ENCODER_JOINT_NAMES])
        self.passive_q = np.array([self.qadr["J3"], self.qadr["J2b"]])
        self.passive_d = np.array([self.dadr["J3"], self.dadr["J2b"]])
        def site(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)

        self.tip, self.j3b = site("bar2_tip"), site("coupler_j3b")
        self.marker_ids = np.array([site(s) for s in MARKER_SITES])
        frames = body_frames(self.truth)            # kept from build_model's call
        world = frames["frame0"].copy()
        world[:3, :3] = world[:3, :3] @ R_BASE_FRAME0[:3, :3].T
        self.world_in_tracker = world            # W -> tracker, mm
        qorder = [self.qadr[j] for j in ("J1", "J2", "J3", "J4", "J5", "J2b")]
        self.qorder = np.array(qorder)
        self._jac1 = np.zeros((3, m.nv))
        self._jac2 = np.zeros((3, m.nv))
        self._rollout_datas: list[mujoco.MjData] = []   # grown on demand, ~1 ms each
        #: Which bodies and load points lie distal of each joint (kept by sim.statics).
        self.statics_layout: tuple[np.ndarray, ...] | None = None

    # --- geometry helpers ---------------------------------------------------------------
    def to_tracker(self, points_world_m: np.ndarray) -> np.ndarray:
        """World points (m, ``(..., 3)``) -> tracker frame (mm)."""
        R, t = self.world_in_tracker[:3, :3], self.world_in_tracker[:3, 3]
        return points_world_m / M_PER_MM @ R.T + t

    def _solve_loop(self, theta: np.ndarray) -> tuple[float, int]:
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        d.qpos[self.encoder_q] = theta
        d.qpos[self.qadr["J3"]] = -theta[1]
        d.qpos[self.qadr["J2b"]] = theta[1]
        residual = np.inf
        for it in range(MAX_ITERATIONS):
            mujoco.mj_kinematics(m, d)
            r = d.site_xpos[self.tip] - d.site_xpos[self.j3b]
            residual = float(np.linalg.norm(r)) / M_PER_MM
            if residual < LOOP_TOLERANCE_MM:
                return residual, it
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, self._jac1, None, self.tip)
            mujoco.mj_jacSite(m, d, self._jac2, None, self.j3b)
            jac = (self._jac1 - self._jac2)[:, self.passive_d]
            # 2 unknowns: solve the normal equations in closed form (faster than lstsq)
            a, b, c = jac[:, 0] @ jac[:, 0], jac[:, 0] @ jac[:, 1], jac[:, 1] @ jac[:, 1]
            g0, g1 = jac[:, 0] @ r, jac[:, 1] @ r
            det = a * c - b * b
            d.qpos[self.passive_q] -= ((c * g0 - b * g1) / det, (a * g1 - b * g0) / det)
        return residual, MAX_ITERATIONS

    def place_exact(self, theta: np.ndarray, markers: bool = True) -> Placement:
        """Exact placement at physical joint angles.

        Parameters
        ----------
        theta : ndarray, shape (n, 4)
            Physical angles of J1, J2, J4, J5 (rad).
        markers : bool
            Also compute marker positions (skip when only joint angles are needed).

        Returns
        -------
        Placement
            A pose is rejected when the loop does not close (no assembly).
        """
        theta = check_joint_angles(theta)
        n = theta.shape[0]
        world_markers = np.full((n, 3, 3), np.nan)
        qpos = np.zeros((n, 6))
        residuals = np.zeros(n)
        reasons = [""] * n
        for i in range(n):
            residual, _ = self._solve_loop(theta[i])
            residuals[i] = residual
            qpos[i] = self.data.qpos[self.qorder]
            if residual > 1e-6:
                reasons[i] = "loop does not close"
            elif markers:
                world_markers[i] = self.data.site_xpos[self.marker_ids]
        accepted = np.array([r == "" for r in reasons])
        return Placement(self.to_tracker(world_markers), qpos, residuals, accepted, reasons)

    def place_compliant(self, theta: np.ndarray, settle_time: float = 0.05,
                        velocity_tolerance: float = 1e-4, threads: int | None = None,
                        wires: bool = False) -> Placement:
        """Servo-held placement settled under gravity.

        Parameters
        ----------
        theta : ndarray, shape (n, 4)
            Commanded angles of J1, J2, J4, J5 (rad): the servo targets, and what the
            drive-side encoders read.
        settle_time : float
            Simulated time (s), started from the exact placement at the predicted static
            sag (holding torque / kp).
        velocity_tolerance : float
            A pose has settled when every joint speed is below this (rad/s).
        threads : int, optional
            Rollout threads (default: one per 128 poses, at most the cores).
        wires : bool
            Also pull the wires with the tensions that hold the mechanism against gravity
            (:meth:`wire_tensions`, applied as constant actuator forces); the servos then
            only correct what is left. Poses without a feasible tension are rejected.

        Returns
        -------
        Placement
            Marker positions of the settled mechanism; rejected poses (not settled, loop
            opened, no feasible wire tension) have NaN markers and a reason.
        """
        theta = check_joint_angles(theta)
        tensions = None
        if wires:
            exact = self.place_exact(theta)
            tensions, feasible = self.wire_tensions(exact.qpos)
        else:
            # start near the static equilibrium: sag each servo by its holding torque / kp
            # at the sagged pose (a fixed point; two rounds reach ~1e-8 rad for 3 mrad)
            sagged = theta
            for _ in range(2):
                sagged = theta - self.holding_torques(sagged) / self.options.servo_kp
            exact = self.place_exact(sagged)
        m = self.model
        n = theta.shape[0]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        size = mujoco.mj_stateSize(m, spec)
        initial = np.zeros((n, size))
        d = self.data
        for i in range(n):
            mujoco.mj_resetData(m, d)
            d.qpos[self.qorder] = exact.qpos[i]
            mujoco.mj_getState(m, d, initial[i], spec)
        control = np.zeros((n, 1, m.nu))
        control[:, 0, :4] = theta
        if tensions is not None:
            control[:, 0, 4:] = -tensions              # wire actuators pull: force <= 0
            for bad in np.flatnonzero(~feasible):
                exact.reasons[bad] = exact.reasons[bad] or "no feasible wire tension"
        nstep = max(1, round(settle_time / m.opt.timestep))
        # a thread per ROLLOUT_POSES_PER_THREAD poses: for small batches a second thread
        # costs more than it saves (and much more on a loaded machine)
        wanted = threads or -(-n // ROLLOUT_POSES_PER_THREAD)
        nthread = max(1, min(wanted, _CPUS, n))
        while len(self._rollout_datas) < nthread:
            self._rollout_datas.append(mujoco.MjData(m))
        datas = self._rollout_datas[:nthread]
        markers = np.full((n, 3, 3), np.nan)
        qpos = exact.qpos.copy()
        residuals = exact.loop_residual.copy()
        reasons = list(exact.reasons)
        chunk = 256
        for start in range(0, n, chunk):
            stop = min(n, start + chunk)
            state, _ = rollout.rollout(m, datas, initial[start:stop],
                                       np.repeat(control[start:stop], nstep, axis=1),
                                       nstep=nstep)
            final = state[:, -1, :]
            for i, row in zip(range(start, stop), final, strict=True):
                if reasons[i]:
                    continue
                mujoco.mj_setState(m, d, row, spec)
                mujoco.mj_kinematics(m, d)
                qpos[i] = d.qpos[self.qorder]
                residuals[i] = float(np.linalg.norm(
                    d.site_xpos[self.tip] - d.site_xpos[self.j3b])) / M_PER_MM
                if np.max(np.abs(d.qvel)) > velocity_tolerance:
                    reasons[i] = "did not settle"
                elif residuals[i] > 1e-3:
                    reasons[i] = "loop opened"
                else:
                    markers[i] = self.to_tracker(d.site_xpos[self.marker_ids])
        accepted = np.array([r == "" for r in reasons])
        if not accepted.all():
            log.info("compliant placement rejected %d of %d poses", (~accepted).sum(), n)
        return Placement(markers, qpos, residuals, accepted, reasons)

    def joint_axes(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Anchors and unit axes of the serial joints J1, J2, J3, J4, J5 at given poses.

        Parameters
        ----------
        qpos : ndarray, shape (n, 6)
            Joint angles J1, J2, J3, J4, J5, J2b (rad), e.g. ``Placement.qpos``.

        Returns
        -------
        anchors : ndarray, shape (n, 5, 3)
            Points on the joint axes, tracker frame (mm).
        axes : ndarray, shape (n, 5, 3)
            Unit axis directions, tracker frame.
        """
        m, d = self.model, self.data
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
               for j in ("J1", "J2", "J3", "J4", "J5")]
        n = qpos.shape[0]
        anchors, axes = np.zeros((n, 5, 3)), np.zeros((n, 5, 3))
        R = self.world_in_tracker[:3, :3]
        for i in range(n):
            d.qpos[self.qorder] = qpos[i]
            mujoco.mj_kinematics(m, d)
            anchors[i] = self.to_tracker(d.xanchor[ids])
            axes[i] = d.xaxis[ids] @ R.T
        return anchors, axes

    def holding_torques(self, theta: np.ndarray) -> np.ndarray:
        """Static encoder-joint torques (N m) that hold the exactly placed mechanism.

        Solves ``S tau + J_loop^T lambda = gravity`` (least norm) at each exact pose, where
        ``S`` selects the encoder joints; the passive joints carry no torque.

        Parameters
        ----------
        theta : ndarray, shape (n, 4)
            Physical joint angles (rad).

        Returns
        -------
        ndarray, shape (n, 4)
        """
        theta = check_joint_angles(theta)
        placement = self.place_exact(theta, markers=False)
        m, d = self.model, self.data
        select = np.zeros((m.nv, 4))
        for k, name in enumerate(ENCODER_JOINT_NAMES):
            select[self.dadr[name], k] = 1.0
        torques = np.zeros((theta.shape[0], 4))
        for i in range(theta.shape[0]):
            mujoco.mj_resetData(m, d)
            d.qpos[self.qorder] = placement.qpos[i]
            mujoco.mj_forward(m, d)
            mujoco.mj_jacSite(m, d, self._jac1, None, self.tip)
            mujoco.mj_jacSite(m, d, self._jac2, None, self.j3b)
            system = np.hstack([select, (self._jac1 - self._jac2).T])
            solution, *_ = np.linalg.lstsq(system, d.qfrc_bias, rcond=None)
            torques[i] = solution[:4]
        return torques

    def clearance_tilts(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bearing-clearance tilts of J1-J5 (:func:`sim.clearance.mechanism_tilts`)."""
        from sim.clearance import mechanism_tilts

        return mechanism_tilts(self, qpos)

    def wire_tensions(self, qpos: np.ndarray, min_tension: float = 5.0,
                      max_tension: float = 400.0) -> tuple[np.ndarray, np.ndarray]:
        """Wire tensions that hold the mechanism against gravity, and their feasibility.

        At a static pose the wires (pull only) must balance gravity in the motion space of the
        closed linkage (the null space of the loop constraint); the loop takes the rest.
        Tensions are ``min_tension + s`` with ``s >= 0`` from non-negative least squares.

        Parameters
        ----------
        qpos : ndarray, shape (n, 6)
            Joint angles J1, J2, J3, J4, J5, J2b (rad), e.g. ``Placement.qpos``.
        min_tension, max_tension : float
            Tension limits (N).

        Returns
        -------
        tensions : ndarray, shape (n, n_wires)
            Wire tensions (N, positive = pulling).
        feasible : ndarray of bool, shape (n,)
        """
        from sim.statics import static_balance

        tensions, feasible, _ = static_balance(self, qpos, min_tension, max_tension, False)
        return tensions, feasible
