"""Headless picture of the mechanism (MuJoCo's renderer; set ``MUJOCO_GL=egl``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.truth import TrueRobot


def render_image(theta_deg: np.ndarray | None = None, truth: TrueRobot | None = None,
                 width: int = 960, height: int = 720, camera: str = "overview") -> np.ndarray:
    """The mechanism at physical joint angles (deg, J1 J2 J4 J5): an RGB array (h, w, 3)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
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
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()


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
