"""Joint compliance driven by gravity: the link side of a joint deflects with its load.

A joint's gear and bearings are springs: under the gravity torque ``tau_j(q)`` of a pose
the link side of joint ``j`` sits at ``q_j + c_j tau_j(q)`` while the encoder, on the motor
side as on most industrial arms, reads ``q_j``. ``c_j`` is the joint's compliance (rad per
N m, m per N for a prismatic joint; the inverse of its stiffness). The torques come from
the robot file's masses and centres of mass (URDF ``<inertial>``, MJCF bodies) compiled by
MuJoCo, at the nominal geometry, with gravity along the file's world ``-z`` (the robot
mounted as its file has it): ``tau = -qfrc_bias`` at zero velocity. A mimic joint's
torque loads its master through the multiplier (virtual work), and it follows its
master's link side.
"""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco
import numpy as np

from sim.serial.spec import REVOLUTE, SerialChain


class GravityTorque:
    """Gravity torques of a chain's actuated joints from the robot file's inertias.

    Parameters
    ----------
    model : mujoco.MjModel
        The robot file compiled with its masses.
    chain : SerialChain
        The chain whose joints (by name) are loaded.

    Raises
    ------
    ValueError
        A chain joint is not in the model, or the chain's links carry no mass.
    """

    def __init__(self, model: mujoco.MjModel, chain: SerialChain) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.chain = chain
        try:
            ids = [model.joint(j.name).id for j in chain.joints]
        except KeyError as exc:
            raise ValueError(f"joint {exc} of the chain is not in the compiled model"
                             ) from None
        self.qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dofadr = np.array([model.jnt_dofadr[i] for i in ids])
        bodies = {int(model.jnt_bodyid[i]) for i in ids}
        moving = [b for b in range(1, model.nbody)
                  if any(_descends(model, b, a) for a in bodies)]
        if not moving or float(np.sum(model.body_mass[moving])) < 1e-6:
            raise ValueError(f"{chain.source}: the links moved by the chain carry no mass "
                             "(no <inertial>); joint compliance needs the file's masses")
        self._drive = chain.drive()

    def of(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques ``(n, J)`` (N m; N for prismatic joints) at joint values ``(n, J)``."""
        values = self.chain.frame_values(q)
        m, d = self.model, self.data
        bias = np.empty(m.nv)
        out = np.zeros((values.shape[0], self.chain.n_joints))
        for i, v in enumerate(values):
            d.qpos[:] = m.qpos0
            d.qpos[self.qadr] = v
            d.qvel[:] = 0.0
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_rne(m, d, 0, bias)
            for frame, (column, multiplier, _) in enumerate(self._drive):
                out[i, column] -= multiplier * bias[self.dofadr[frame]]
        return out


def _descends(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


@functools.lru_cache(maxsize=8)
def _torque_of(source: str, names: tuple[str, ...], mtime: float) -> mujoco.MjModel:
    from sim.mujoco_log import route_mujoco_warnings

    route_mujoco_warnings()
    path = Path(source)
    try:
        if path.suffix.lower() == ".urdf":
            from sim.serial.collision import urdf_for_mujoco

            return mujoco.MjModel.from_xml_string(urdf_for_mujoco(path, geometry=False,
                                                                  inertia=True))
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ValueError(f"{source}: MuJoCo could not compile its inertias for the gravity "
                         f"torques ({str(exc).splitlines()[0]})") from None


def gravity_torque(chain: SerialChain) -> GravityTorque:
    """The :class:`GravityTorque` of ``chain``'s robot file (compiled once per file)."""
    path = Path(chain.source)
    if not path.is_file():
        raise ValueError(f"robot file {chain.source!r} is gone; gravity torques need its "
                         "masses")
    model = _torque_of(str(path.resolve()), tuple(j.name for j in chain.joints),
                       path.stat().st_mtime)
    return GravityTorque(model, chain)


def revolute_compliance(chain: SerialChain, values: float | np.ndarray) -> np.ndarray:
    """Each actuated joint's compliance ``(J,)`` (rad/(N m)), 0 on prismatic joints.

    ``values``: one compliance for every revolute joint, or one per actuated joint.
    """
    revolute = np.array([j.kind == REVOLUTE for j in chain.actuated])
    return np.where(revolute, np.broadcast_to(np.asarray(values, dtype=float),
                                              revolute.shape), 0.0)


def link_side(q: np.ndarray, compliance: np.ndarray | None, torque: np.ndarray | None,
              ) -> np.ndarray:
    """Link-side joint values ``q + c tau`` ``(n, J)``; ``q`` when there is no compliance."""
    if compliance is None or torque is None or not np.any(compliance):
        return q
    return q + torque * compliance
