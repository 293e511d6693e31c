"""The true serial robot as a MuJoCo model: the robot file with its frame errors (MjSpec).

Each joint frame error ``d`` (``Tx Ty Tz Rx Ry Rz`` in the joint's aligned frame, as in
:mod:`sim.serial.robot`) becomes an edit of the pose of the body that carries the joint:
``T_body <- T_body G d G^-1`` with ``G`` the joint's anchor and axis alignment in that
body; the tool error becomes the pose of a site on the tool's body. The compiled model's
kinematics are then the true robot's, independently of the compiled chain
(``tests/test_serial.py`` checks that the two agree), and its contacts are the true
robot's self-collisions.
"""

from __future__ import annotations

import logging
from pathlib import Path

import mujoco
import numpy as np

from sim.serial.mjcf_chain import quat_matrix
from sim.serial.robot import SerialRobot
from sim.serial.spec import transform, z_to

log = logging.getLogger(__name__)

TOOL_SITE = "posecal_true_tool"


def frame_error(d: np.ndarray) -> np.ndarray:
    """The 4 x 4 transform of one frame's six errors ``Tx Ty Tz Rx Ry Rz`` (m, rad)."""
    out = np.eye(4)
    out[:3, 3] = d[:3]
    rotation = np.eye(3)
    for axis, angle in enumerate(d[3:]):
        c, s = np.cos(angle), np.sin(angle)
        i, j = ((1, 2), (2, 0), (0, 1))[axis]
        r = np.eye(3)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        rotation = rotation @ r
    out[:3, :3] = rotation
    return out


def _pose_of(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    return transform(data.xpos[body], data.xmat[body].reshape(3, 3))


def _quat(rotation: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, rotation.ravel())
    return out


def _spec_of(path: Path, geometry: bool = True) -> mujoco.MjSpec:
    if path.suffix.lower() == ".urdf":
        from sim.serial.collision import urdf_for_mujoco

        return mujoco.MjSpec.from_string(urdf_for_mujoco(path, geometry))
    return mujoco.MjSpec.from_file(str(path))


def _compiled_spec(path: Path) -> tuple[mujoco.MjSpec, mujoco.MjModel]:
    """The file's spec and its compiled model.

    For a URDF whose meshes or inertias MuJoCo refuses (unsupported mesh formats, inertias
    that break the triangle rule), the kinematics only.
    """
    try:
        return _spec_of(path), _spec_of(path).compile()
    except ValueError:
        if path.suffix.lower() != ".urdf":
            raise
        log.info("%s: MuJoCo refuses its geometry; the true model keeps the kinematics only",
                 path.name)
        return _spec_of(path, geometry=False), _spec_of(path, geometry=False).compile()


def true_mujoco_model(robot: SerialRobot, errors: np.ndarray) -> mujoco.MjModel:
    """The robot file compiled with the frame errors ``(6 (J + 1),)`` (m, rad) applied.

    ``robot`` must be loaded in its base frame (:func:`sim.serial.load_robot`, optionally
    with a tool offset); its tool frame is the site :data:`TOOL_SITE`.

    Raises
    ------
    ValueError
        As :func:`true_spec`.
    """
    return true_spec(robot, errors).compile()


def true_spec(robot: SerialRobot, errors: np.ndarray) -> mujoco.MjSpec:
    """The robot file's spec with the frame errors ``(6 (J + 1),)`` (m, rad) applied.

    As :func:`true_mujoco_model`, before compiling (a caller may add to the scene).

    Raises
    ------
    ValueError
        A body carries more than one of the chain's joints (its errors cannot be edits of
        one body pose), or the file does not compile.
    """
    chain = robot.chain
    path = Path(chain.source)
    spec, nominal = _compiled_spec(path)
    data = mujoco.MjData(nominal)
    data.qpos[:] = nominal.qpos0
    mujoco.mj_kinematics(nominal, data)
    bodies = []
    for j, joint in enumerate(chain.joints):
        jid = nominal.joint(joint.name).id
        body = int(nominal.jnt_bodyid[jid])
        if body in bodies:
            raise ValueError(f"body {nominal.body(body).name!r} carries two joints of the "
                             "chain; its frame errors cannot be one body edit")
        bodies.append(body)
        g = transform(nominal.jnt_pos[jid], np.eye(3)) @ transform(
            np.zeros(3), z_to(nominal.jnt_axis[jid]))
        edit = g @ frame_error(errors[6 * j:6 * j + 6]) @ np.linalg.inv(g)
        target = spec.body(nominal.body(body).name)
        # from the compiled pose (the file may give euler angles, axis-angle, ...)
        local = transform(nominal.body_pos[body], quat_matrix(nominal.body_quat[body])) @ edit
        target.pos, target.quat = local[:3, 3], _quat(local[:3, :3])
        target.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    # the tool frame in its body (constant: both move with the last joint), then its error
    base_id = nominal.body(chain.base).id
    tool_body = _tool_body(nominal, chain.tool)
    q0 = np.zeros(chain.n_joints)
    qadr = [nominal.jnt_qposadr[nominal.joint(jt.name).id] for jt in chain.joints]
    data.qpos[qadr] = chain.frame_values(q0)[0]
    mujoco.mj_kinematics(nominal, data)
    in_base = np.linalg.inv(_pose_of(nominal, data, base_id)) @ _pose_of(nominal, data,
                                                                           tool_body)
    local = np.linalg.inv(in_base) @ robot.forward(q0[None])[0] @ frame_error(errors[-6:])
    spec.body(nominal.body(tool_body).name).add_site(name=TOOL_SITE, pos=local[:3, 3],
                                                     quat=_quat(local[:3, :3]))
    return spec


def _tool_body(model: mujoco.MjModel, tool: str) -> int:
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tool)
    if site >= 0:
        return int(model.site_bodyid[site])
    return model.body(tool).id


def mujoco_tool_poses(model: mujoco.MjModel, robot: SerialRobot, q: np.ndarray) -> np.ndarray:
    """Tool poses ``(n, 4, 4)`` in the base frame from the MuJoCo model, by mj_kinematics."""
    data = mujoco.MjData(model)
    qadr = [model.jnt_qposadr[model.joint(j.name).id] for j in robot.chain.joints]
    base = model.body(robot.chain.base).id
    site = model.site(TOOL_SITE).id
    out = np.empty((q.shape[0], 4, 4))
    for i, qi in enumerate(robot.chain.frame_values(robot.check_joints(q))):
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = qi
        mujoco.mj_kinematics(model, data)
        tool = transform(data.site_xpos[site], data.site_xmat[site].reshape(3, 3))
        out[i] = np.linalg.inv(_pose_of(model, data, base)) @ tool
    return out
