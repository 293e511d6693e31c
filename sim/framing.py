"""Where a picture's camera stands: the view that frames a robot and its tracker.

:func:`frame_points` puts a free camera (MuJoCo's convention: azimuth about z, elevation
below 0 looks down) as close as it can stand while every point is in frame, centred;
:func:`framing_camera` chooses among :data:`AZIMUTHS_DEG` x :data:`ELEVATIONS_DEG` the
direction in which the robot looks largest. Projections only: nothing is rendered.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: The directions a framing camera chooses from (deg, MuJoCo's free camera: azimuth about z,
#: elevation below 0 looks down).
AZIMUTHS_DEG = tuple(float(a) for a in range(0, 360, 15))
ELEVATIONS_DEG = (-10.0, -20.0, -30.0)


@dataclass(frozen=True)
class Framing:
    """Where a free camera stands: target, distance and direction (m, deg)."""

    lookat: np.ndarray
    distance: float
    azimuth_deg: float
    elevation_deg: float

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The view's forward, right and up unit vectors (MuJoCo's free-camera convention)."""
        az, el = np.radians(self.azimuth_deg), np.radians(self.elevation_deg)
        forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        return forward, right, np.cross(right, forward)

    def image_height(self, points: np.ndarray, fovy_deg: float) -> float:
        """The share of the frame's height that points ``(n, 3)`` (m) span."""
        forward, _, up = self.basis()
        rel = np.asarray(points, dtype=float).reshape(-1, 3) - self.lookat
        v = (rel @ up) / ((self.distance + rel @ forward) * np.tan(np.radians(fovy_deg) / 2))
        return float(v.max() - v.min()) / 2.0

    def camera(self) -> Any:
        """The framing as a ``mujoco.MjvCamera``."""
        import mujoco

        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance = max(self.distance, 1e-3)
        camera.azimuth, camera.elevation = self.azimuth_deg, self.elevation_deg
        return camera


def frame_points(points: np.ndarray, aspect: float, fovy_deg: float, azimuth_deg: float,
                 elevation_deg: float, margin: float = 0.06) -> Framing:
    """The closest free camera looking along ``(azimuth, elevation)`` that sees every point.

    ``points`` ``(n, 3)`` (m) lie inside the frame less ``margin`` (a share of the half
    width and height), and the target is moved so that their image is centred.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    framing = Framing(0.5 * (points.min(axis=0) + points.max(axis=0)), 1.0,
                      float(azimuth_deg), float(elevation_deg))
    forward, right, up = framing.basis()
    ty = np.tan(np.radians(fovy_deg) / 2.0) * (1.0 - margin)
    tx = ty * aspect
    lookat = framing.lookat

    def closest(target: np.ndarray) -> tuple[float, np.ndarray]:
        rel = points - target
        offset = rel @ forward
        return float(np.max(np.maximum(np.abs(rel @ right) / tx, np.abs(rel @ up) / ty)
                            - offset)), rel

    for _ in range(4):                 # centre the image, then stand as close as it allows
        distance, rel = closest(lookat)
        depth = distance + rel @ forward
        u, v = (rel @ right) / (depth * tx), (rel @ up) / (depth * ty)
        lookat = lookat + distance * (0.5 * (u.min() + u.max()) * tx * right
                                      + 0.5 * (v.min() + v.max()) * ty * up)
    distance, _ = closest(lookat)
    return Framing(lookat, distance, float(azimuth_deg), float(elevation_deg))


def framing_camera(robot_at_poses: list[np.ndarray], fixed: np.ndarray, aspect: float,
                   fovy_deg: float = 45.0) -> Framing:
    """The view in which the robot looks largest while robot and scenery stay in frame.

    Parameters
    ----------
    robot_at_poses : list of ndarray, shape (b, 3)
        Points (m) that bound the robot, one array per workspace pose.
    fixed : ndarray, shape (f, 3)
        Points (m) that must be seen too (the tracker).
    aspect, fovy_deg : float
        Width over height, and the vertical field of view (deg).

    Returns
    -------
    Framing
        Of the :data:`AZIMUTHS_DEG` x :data:`ELEVATIONS_DEG` directions, the one with the
        largest median robot height over the poses (projected, no rendering), each at the
        distance where every pose and the fixed points are in frame.
    """
    everything = np.vstack([*robot_at_poses, fixed])
    best: tuple[float, Framing] | None = None
    for azimuth in AZIMUTHS_DEG:
        for elevation in ELEVATIONS_DEG:
            framing = frame_points(everything, aspect, fovy_deg, azimuth, elevation)
            share = float(np.median([framing.image_height(p, fovy_deg)
                                     for p in robot_at_poses]))
            if best is None or share > best[0]:
                best = (share, framing)
    assert best is not None
    return best[1]
