"""Headless pictures of a robot and its tracker (MuJoCo's renderer), built once, drawn often.

:class:`SceneView` holds one robot's compiled scene, its data and an offscreen renderer, and
draws the robot at joint values with marks (points, sight lines) and a text overlay: after
the first frame a frame costs a forward pass and a render (``python -m study bench render``).
Its camera frames the robot over its workspace and the tracker (:func:`framing_camera`).
:func:`platform_view` is the 4-DOF platform's view; :func:`sim.serial.render.serial_view` a
URDF/MJCF robot's. ``import sim`` chooses the EGL backend when there is no display and
``MUJOCO_GL`` is unset; when no backend works, drawing says in one line what to install.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import PosecalError
from sim.framing import Framing, framing_camera
from sim.truth import TrueRobot

#: Colours (RGBA) of the marks: candidates, chosen poses, the pose just measured.
CANDIDATE_RGBA = (0.55, 0.58, 0.62, 0.8)
CHOSEN_RGBA = (0.15, 0.65, 0.25, 1.0)
LATEST_RGBA = (0.9, 0.15, 0.1, 1.0)


class RenderError(PosecalError):
    """No OpenGL backend MuJoCo can render with; the message says what to install."""


@dataclass(frozen=True)
class Mark:
    """A point drawn over the robot: a sphere, optionally with a sight line from the tracker.

    Attributes
    ----------
    position : ndarray, shape (3,)
        World position (m).
    radius : float
        Sphere radius (m).
    rgba : tuple of 4 float
    sight_line : bool
        Draw the line from the tracker to the point.
    """

    position: np.ndarray
    radius: float
    rgba: tuple[float, float, float, float]
    sight_line: bool = False


def _render_error(exc: Exception) -> RenderError:
    backend = os.environ.get("MUJOCO_GL", "glfw")
    return RenderError(f"MuJoCo cannot render with MUJOCO_GL={backend} ({type(exc).__name__}): "
                       "install EGL (Debian: apt install libegl1 libgl1-mesa-dri) or OSMesa "
                       "(libosmesa6, then MUJOCO_GL=osmesa), or run with a display")


class SceneView:
    """One robot's scene, drawn again and again by one offscreen renderer.

    Parameters
    ----------
    model : mujoco.MjModel
        The scene (robot, tracker body, floor, light).
    qpos_of : callable
        Joint values ``(n, J)`` (the robot's units) to the model's ``qpos`` ``(n, nq)``.
    tool_site : int
        The site whose position is the robot's measured point.
    tracker_body : int
        The body of the tracker (sight lines start at its origin).
    workspace : ndarray, shape (m, J)
        Joint values the camera must see the robot at (with the tracker).
    width, height : int
        Image size (pixels).
    camera : str, optional
        A named camera of the model instead of the framing camera (``framing`` is then
        None).
    fast : bool
        Draw for speed (no shadows, no multisampling, coarser round shapes: about 20 ms a
        320 x 240 frame on a software renderer) instead of for print.
    """

    def __init__(self, model: Any, qpos_of: Callable[[np.ndarray], np.ndarray],
                 tool_site: int, tracker_body: int, workspace: np.ndarray, width: int,
                 height: int, camera: str | None = None, fast: bool = True) -> None:
        import mujoco

        self.model, self.data = model, mujoco.MjData(model)
        self.qpos_of, self.tool_site, self.tracker_body = qpos_of, tool_site, tracker_body
        self.width, self.height = int(width), int(height)
        # the offscreen framebuffer must hold the image
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.height)
        self.fast = bool(fast)
        if self.fast:   # shadows, multisampling and lights cost 5-10x on a software renderer
            quality = model.vis.quality
            quality.offsamples, quality.numslices, quality.numstacks = 0, 12, 6
            model.light_active[:] = 0                      # the headlight alone
            model.vis.headlight.diffuse[:] = np.maximum(model.vis.headlight.diffuse, 0.7)
        self.robot_bodies = np.setdiff1d(np.arange(1, model.nbody), [tracker_body])
        self.framing: Framing | None = None
        if camera is not None:
            self.camera: Any = camera
        else:
            robot = [self.body_points(q) for q in np.asarray(workspace, dtype=float)]
            mujoco.mj_kinematics(model, self.data)
            self.framing = framing_camera(robot, self._geom_boxes([tracker_body]),
                                          self.width / self.height,
                                          float(model.vis.global_.fovy))
            self.camera = self.framing.camera()
        self._renderer: Any = None

    def _geom_boxes(self, bodies: np.ndarray | list[int]) -> np.ndarray:
        """World corners ``(8 g, 3)`` (m) of the bodies' geoms' boxes, and the bodies' origins."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        geoms = np.flatnonzero(np.isin(self.model.geom_bodyid, bodies))
        box = self.model.geom_aabb[geoms, None]
        local = box[..., :3] + signs * box[..., 3:]
        rotation = self.data.geom_xmat[geoms].reshape(-1, 3, 3)
        corners = np.einsum("gij,gkj->gki", rotation, local) + self.data.geom_xpos[geoms, None]
        return np.vstack([corners.reshape(-1, 3), self.data.xpos[bodies]])

    @property
    def view_distance(self) -> float:
        """The framing camera's distance (m; 2 under a named camera): the scale of marks."""
        return self.framing.distance if self.framing is not None else 2.0

    def _place(self, q: np.ndarray) -> None:
        self.data.qpos[:] = self.qpos_of(np.asarray(q, dtype=float)[None])[0]

    def set_pose(self, q: np.ndarray) -> None:
        """Put the robot at joint values ``(J,)`` and compute the scene's positions."""
        import mujoco

        self._place(q)
        mujoco.mj_forward(self.model, self.data)

    def body_points(self, q: np.ndarray) -> np.ndarray:
        """World points ``(b, 3)`` (m) that bound the robot and its tool at ``q`` ``(J,)``."""
        import mujoco

        self._place(q)
        mujoco.mj_kinematics(self.model, self.data)
        return np.vstack([self._geom_boxes(self.robot_bodies),
                          self.data.site_xpos[[self.tool_site]]])

    def tool_points(self, q: np.ndarray) -> np.ndarray:
        """World positions ``(n, 3)`` (m) of the measured point at joint values ``(n, J)``."""
        import mujoco

        qpos = self.qpos_of(np.asarray(q, dtype=float))
        out = np.empty((qpos.shape[0], 3))
        for i, row in enumerate(qpos):
            self.data.qpos[:] = row
            mujoco.mj_kinematics(self.model, self.data)
            out[i] = self.data.site_xpos[self.tool_site]
        return out

    def draw(self, q: np.ndarray, marks: Sequence[Mark] = (),
             text: Sequence[str] = ()) -> np.ndarray:
        """The robot at joint values ``(J,)`` with marks and text lines: RGB ``(h, w, 3)``."""
        import mujoco

        self.set_pose(q)
        try:
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
                if self.fast:
                    self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self._renderer.update_scene(self.data, camera=self.camera)
            self._add_marks(self._renderer.scene, marks)
            image = self._renderer.render().copy()
        except Exception as exc:         # mujoco.FatalError, or the GL library's own error
            raise _render_error(exc) from None
        return overlay_text(image, text) if text else image

    def _add_marks(self, scene: Any, marks: Sequence[Mark]) -> None:
        import mujoco

        tracker = self.data.xpos[self.tracker_body].copy()
        for mark in marks:
            needed = 2 if mark.sight_line else 1
            if scene.ngeom + needed > scene.maxgeom:
                break
            rgba = np.array(mark.rgba, dtype=np.float32)
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE,
                                np.full(3, mark.radius), np.asarray(mark.position, float),
                                np.eye(3).ravel(), rgba)
            scene.ngeom += 1
            if mark.sight_line:
                line = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(line, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                                    np.eye(3).ravel(), rgba)
                mujoco.mjv_connector(line, mujoco.mjtGeom.mjGEOM_LINE, 2.0, tracker,
                                     np.asarray(mark.position, float))
                scene.ngeom += 1

    def segmentation(self, q: np.ndarray) -> np.ndarray:
        """Which pixels ``(h, w)`` show the robot's links at ``q`` (bool)."""
        import mujoco

        self.set_pose(q)
        with mujoco.Renderer(self.model, self.height, self.width) as renderer:
            renderer.enable_segmentation_rendering()
            renderer.update_scene(self.data, camera=self.camera)
            ids = renderer.render()
        geoms = ids[..., 0].astype(int)
        kinds = ids[..., 1]
        robot_geoms = np.isin(self.model.geom_bodyid, self.robot_bodies)
        valid = (kinds == mujoco.mjtObj.mjOBJ_GEOM) & (geoms >= 0)
        out = np.zeros(geoms.shape, dtype=bool)
        out[valid] = robot_geoms[geoms[valid]]
        return out

    def close(self) -> None:
        """Free the renderer (drawing again makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SceneView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@functools.lru_cache(maxsize=4)
def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def overlay_text(image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``image`` ``(h, w, 3)`` uint8 with text lines at its top left on a dark band."""
    from PIL import Image, ImageDraw

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture, "RGBA")
    size = max(10, image.shape[0] // 24)
    font = _font(size)
    height = int(1.25 * size) * len(lines) + 6
    width = max(int(draw.textlength(line, font=font)) for line in lines) + 10
    draw.rectangle((0, 0, width, height), fill=(0, 0, 0, 150))
    for i, line in enumerate(lines):
        draw.text((5, 3 + i * int(1.25 * size)), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(picture).copy()


def platform_view(truth: TrueRobot | None = None, width: int = 960, height: int = 720,
                  camera: str | None = None, fast: bool = True) -> SceneView:
    """The platform's scene (robot, wires, tracker, floor): joint values are J1 J2 J4 J5 (rad).

    The framing camera sees the robot over 64 spread poses and the tracker (the wires run
    out of the frame to their anchors on the fixed frame); ``camera="overview"`` is the
    scene file's fixed camera, which sees the whole frame.
    """
    from sim.mjcf import build_model
    from sim.placement import Mechanism
    from sim.simulate import spread_joint_angles

    truth = truth or TrueRobot()
    mechanism = Mechanism(truth)
    model = build_model(truth, scene=True)
    names = ("J1", "J2", "J3", "J4", "J5", "J2b")
    addresses = [int(model.jnt_qposadr[model.joint(name).id]) for name in names]
    qpos0 = model.qpos0.copy()

    def qpos_of(theta: np.ndarray) -> np.ndarray:
        placed = mechanism.place_exact(theta, markers=False).qpos
        out = np.tile(qpos0, (theta.shape[0], 1))
        out[:, addresses] = placed
        return out

    workspace = spread_joint_angles(64, np.random.default_rng(0))
    return SceneView(model, qpos_of, model.site("tool_frame").id, model.body("tracker").id,
                     workspace, width, height, camera, fast=fast)


def render_image(theta_deg: np.ndarray | None = None, truth: TrueRobot | None = None,
                 width: int = 960, height: int = 720, camera: str = "overview") -> np.ndarray:
    """The mechanism at physical joint angles (deg, J1 J2 J4 J5): an RGB array (h, w, 3).

    ``camera``: a camera of the scene file (``overview``) or ``"framed"`` (robot, wires and
    tracker in view).
    """
    theta = np.radians(np.zeros(4) if theta_deg is None else np.asarray(theta_deg, float))
    with platform_view(truth, width, height, None if camera == "framed" else camera,
                       fast=False) as view:
        return view.draw(theta)


def render_png(path: Path | str, theta_deg: np.ndarray | None = None,
               truth: TrueRobot | None = None, width: int = 960, height: int = 720,
               camera: str = "overview") -> Path:
    """Draw the mechanism at physical joint angles (deg, J1 J2 J4 J5) into a PNG file."""
    import matplotlib.pyplot as plt

    image = render_image(theta_deg, truth, width, height, camera)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(path, image)
    return path
