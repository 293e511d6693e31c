"""Headless picture of the mechanism (MuJoCo's renderer).

``import sim`` chooses the EGL backend when there is no display and ``MUJOCO_GL`` is unset;
when no backend works, :func:`render_image` says in one line what to install.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.errors import PosecalError
from sim.truth import TrueRobot


class RenderError(PosecalError):
    """No OpenGL backend MuJoCo can render with; the message says what to install."""


def render_image(theta_deg: np.ndarray | None = None, truth: TrueRobot | None = None,
                 width: int = 960, height: int = 720, camera: str = "overview") -> np.ndarray:
    """The mechanism at physical joint angles (deg, J1 J2 J4 J5): an RGB array (h, w, 3)."""
    import mujoco

    from sim.mjcf import build_model
    from sim.placement import Mechanism

    truth = truth or TrueRobot()
    theta = np.radians(np.zeros(4) if theta_deg is None else np.asarray(theta_deg, float))
    mechanism = Mechanism(truth)
    placement = mechanism.place_exact(theta[None])
    model = build_model(truth, scene=True)
    data = mujoco.MjData(model)
    names = ("J1", "J2", "J3", "J4", "J5", "J2b")
    for name, value in zip(names, placement.qpos[0], strict=True):
        data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                       name)]] = value
    mujoco.mj_forward(model, data)
    # the offscreen framebuffer must hold the image (the scene file's is 960 x 720)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(width))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(height))
    try:
        with mujoco.Renderer(model, height, width) as renderer:
            renderer.update_scene(data, camera=camera)
            return renderer.render().copy()
    except Exception as exc:         # mujoco.FatalError, or the GL library's own error
        backend = os.environ.get("MUJOCO_GL", "glfw")
        raise RenderError(f"MuJoCo cannot render with MUJOCO_GL={backend} ({type(exc).__name__}"
                          f"): install EGL (Debian: apt install libegl1 libgl1-mesa-dri) or "
                          "OSMesa (libosmesa6, then MUJOCO_GL=osmesa), or run with a display"
                          ) from None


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
