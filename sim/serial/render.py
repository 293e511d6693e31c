"""A URDF/MJCF robot drawn from its own file, with the tracker where the harness puts it.

The scene is the robot file (:func:`sim.serial.mujoco_truth.true_spec` at zero errors, its
meshes when MuJoCo reads them) plus a tracker housing at the measured chain's tracker frame,
a floor under the lowest point of the workspace (with a stand up to the base when the arm
reaches below it), a sky, a light and a headlight.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim.render import SceneView
from sim.serial.mujoco_truth import TOOL_SITE, true_spec
from sim.serial.robot import SerialRobot

#: Half sizes (m) of the tracker housing, in its frame (wide along x, facing -z).
TRACKER_HALF_SIZE = (0.2, 0.04, 0.03)
#: Radius of the stand drawn under a base the arm reaches below (m).
STAND_RADIUS = 0.08
#: Joint values of the workspace sample the camera frames.
WORKSPACE_POSES = 64


def _scenery(spec: mujoco.MjSpec) -> None:
    """Sky, floor material and a key light (the floor plane is added once its height is known)."""
    # the robot file may discard "visual" assets: the sky and the floor would go with them
    spec.compiler.discardvisual = False
    spec.add_texture(name="posecal_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.78, 0.84, 0.9],
                     rgb2=[0.36, 0.42, 0.5], width=256, height=1536)
    spec.add_texture(name="posecal_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.82, 0.84, 0.86],
                     rgb2=[0.72, 0.74, 0.76], width=256, height=256)
    material = spec.add_material(name="posecal_floor", texrepeat=[6, 6])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "posecal_grid"
    spec.worldbody.add_light(name="posecal_key_light", pos=[0.5, -1.5, 3.0],
                             dir=[-0.2, 0.5, -1.0])


def serial_view(robot: SerialRobot, seen: SerialRobot, width: int = 320, height: int = 240,
                fast: bool = True, workspace: np.ndarray | None = None) -> SceneView:
    """The robot file's scene; joint values are the chain's actuated joints (rad, m).

    Parameters
    ----------
    robot : SerialRobot
        The robot in its base frame (:func:`sim.serial.load_robot`).
    seen : SerialRobot
        The same robot as the tracker sees it (:func:`sim.serial.measure.measured_chain`):
        its first joint's origin places the tracker.
    width, height : int
        Image size (pixels).
    fast : bool
        As :class:`~sim.render.SceneView`.
    workspace : ndarray, shape (m, J), optional
        Joint values the camera frames the robot at (default: 64 random joint values inside
        the limits, seed 0; the poses the tracker sees make a closer view).
    """
    chain = robot.chain
    spec = true_spec(robot, np.zeros(robot.n_errors))
    _scenery(spec)
    # tracker frame in the base frame, from the two chains' first joint origins
    tracker_in_base = chain.joints[0].origin @ np.linalg.inv(seen.chain.joints[0].origin)
    parent = spec.worldbody if chain.base == "world" else spec.body(chain.base)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(tracker_in_base[:3, :3]).ravel())
    tracker = parent.add_body(name="posecal_tracker", pos=tracker_in_base[:3, 3], quat=quat)
    tracker.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TRACKER_HALF_SIZE),
                     rgba=[0.1, 0.1, 0.1, 1.0], contype=0, conaffinity=0)
    floor = spec.worldbody.add_geom(name="posecal_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                    size=[4.0, 4.0, 0.01], material="posecal_floor",
                                    contype=0, conaffinity=0)
    model = spec.compile()
    addresses = [int(model.jnt_qposadr[model.joint(j.name).id]) for j in chain.joints]
    qpos0 = model.qpos0.copy()

    def qpos_of(q: np.ndarray) -> np.ndarray:
        out = np.tile(qpos0, (q.shape[0], 1))
        out[:, addresses] = chain.frame_values(q)
        return out

    if workspace is None:
        workspace = robot.sample_joints(WORKSPACE_POSES, np.random.default_rng(0))
    # a view that is never drawn (a named camera skips the framing) finds the floor's height
    probe = SceneView(model, qpos_of, model.site(TOOL_SITE).id, model.body("posecal_tracker").id,
                      workspace[:1], width, height, camera="probe")
    lowest = min(float(probe.body_points(q)[:, 2].min()) for q in workspace) - 0.02
    floor.pos = [0.0, 0.0, lowest]
    # a stand from the floor to the base when the arm reaches below its base
    mujoco.mj_kinematics(probe.model, probe.data)
    base_origin = probe.data.xpos[probe.model.body(chain.base).id]
    if base_origin[2] - lowest > STAND_RADIUS:
        spec.worldbody.add_geom(name="posecal_stand", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                size=[STAND_RADIUS, 0.5 * (base_origin[2] - lowest), 0.0],
                                pos=[base_origin[0], base_origin[1],
                                     0.5 * (base_origin[2] + lowest)],
                                rgba=[0.45, 0.45, 0.5, 1.0], contype=0, conaffinity=0)
    model = spec.compile()
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.6
    return SceneView(model, qpos_of, model.site(TOOL_SITE).id,
                     model.body("posecal_tracker").id, workspace, width, height, fast=fast)
