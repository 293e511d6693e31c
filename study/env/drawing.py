"""An env's ``rgb_array`` frames: the robot at the pose just measured, the episode's marks.

:class:`EpisodePicture` keeps one :class:`sim.render.SceneView` per env (the robot's scene
and renderer, built at the first frame), so a frame costs a forward pass and a render. It
draws the candidates the episode may still choose (grey), the poses chosen so far (green)
and the one just measured (red, with the tracker's sight line to it), and writes the env's
status (name, poses measured, the index) over the picture. The robot drawn is the nominal
one: the true robot's millimetre errors are invisible at a few hundred pixels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sim.kinematics import JOINT_RANGES
from sim.render import CANDIDATE_RGBA, CHOSEN_RGBA, LATEST_RGBA, Mark

#: Frame size of the envs' ``rgb_array`` render (pixels).
FRAME_WIDTH, FRAME_HEIGHT = 320, 240
#: Mark radii as shares of the camera's distance: candidates, chosen poses, the latest.
CANDIDATE_RADIUS, CHOSEN_RADIUS, LATEST_RADIUS = 0.005, 0.007, 0.009


def overlay_lines(status: str, latest: int | None = None) -> list[str]:
    """The text of a frame from an env's status line (``name | measured i/k | ...``).

    ``latest``: the 0-based pool index of the pose just measured (shown 1-based, as the
    status line numbers poses).
    """
    parts = [p.strip() for p in status.strip().split(" | ")]
    lines = [" | ".join(parts[:2])]
    rest = [p for p in parts[2:] if not p.startswith("poses")]
    if rest:
        lines.append(" | ".join(rest))
    if latest is not None:
        lines.append(f"just measured: candidate {latest + 1}")
    return lines


class EpisodePicture:
    """One env's pictures (see the module docstring).

    Parameters
    ----------
    make_view : callable
        Builds the robot's :class:`~sim.render.SceneView` (called at the first frame).
    """

    def __init__(self, make_view: Callable[[], Any]) -> None:
        self.make_view = make_view
        self.view: Any = None
        self._pool: tuple[np.ndarray, np.ndarray] | None = None

    def _pool_points(self, pool: np.ndarray) -> np.ndarray:
        """Tool points ``(n, 3)`` (m) of a pool's joint values, kept while the pool is."""
        if self._pool is None or self._pool[0] is not pool:
            self._pool = (pool, self.view.tool_points(pool))
        return self._pool[1]

    def frame(self, pose: np.ndarray, text: Sequence[str], pool: np.ndarray | None = None,
              open_candidates: np.ndarray | None = None, chosen: Sequence[int] = (),
              measured: np.ndarray | None = None) -> np.ndarray:
        """An RGB frame ``(h, w, 3)`` uint8.

        Parameters
        ----------
        pose : ndarray, shape (J,)
            Joint values the robot is drawn at.
        text : sequence of str
            Lines written over the picture.
        pool : ndarray, shape (n, J), optional
            The episode's candidates (the same array object while the episode lasts).
        open_candidates : ndarray of bool, shape (n,), optional
            Candidates that may still be chosen (drawn grey).
        chosen : sequence of int
            Pool indices chosen so far, in order (the last one drawn red).
        measured : ndarray, shape (m, J), optional
            Poses measured so far without a pool (the last one drawn red).
        """
        if self.view is None:
            self.view = self.make_view()
        distance = self.view.view_distance
        marks: list[Mark] = []
        points = np.empty((0, 3))
        order = list(chosen)
        if pool is not None:
            points = self._pool_points(pool)
            if open_candidates is not None:
                marks += [Mark(p, CANDIDATE_RADIUS * distance, CANDIDATE_RGBA)
                          for p in points[np.asarray(open_candidates, bool)]]
        elif measured is not None and len(measured):
            points = self.view.tool_points(np.asarray(measured, dtype=float))
            order = list(range(points.shape[0]))
        marks += [Mark(points[i], CHOSEN_RADIUS * distance, CHOSEN_RGBA) for i in order[:-1]]
        if order:
            marks.append(Mark(points[order[-1]], LATEST_RADIUS * distance, LATEST_RGBA, True))
        return self.view.draw(pose, marks, text)

    def close(self) -> None:
        """Free the renderer."""
        if self.view is not None:
            self.view.close()


class PictureMixin:
    """An env's ``render()``: ``ansi`` status lines and kept-scene ``rgb_array`` frames.

    The env provides ``render_mode``, ``robot`` (a v1 env's robot, or None: the platform),
    ``_status()`` and ``_frame_content()`` (:meth:`EpisodePicture.frame`'s arguments).
    """

    render_mode: str | None
    robot: Any
    #: The rgb_array frames' renderer (:class:`EpisodePicture`), built at the first frame.
    picture: EpisodePicture | None = None

    def _status(self) -> str:
        raise NotImplementedError

    def _frame_content(self) -> dict[str, Any]:
        """What the frame shows (:meth:`EpisodePicture.frame`'s arguments)."""
        raise NotImplementedError

    def _scene_view(self, width: int, height: int) -> Any:
        """The scene the frames show: the env's robot (v1) or the platform (v0)."""
        if self.robot is not None:
            return self.robot.scene_view(width, height)
        from sim.render import platform_view

        return platform_view(None, width, height)

    def _rest_pose(self) -> np.ndarray:
        """Joint values drawn before anything is measured: the middle of the ranges."""
        if self.robot is not None:
            return self.robot.rest_pose()
        return JOINT_RANGES.mean(axis=1)

    def render(self) -> str | np.ndarray | None:
        """``ansi``: a status line; ``rgb_array``: the robot at the last measured pose.

        The frame (320 x 240) shows the episode's candidates, the poses chosen and the one
        just measured with the tracker's sight line, and the status; the scene and its
        renderer are built at the first frame and kept (:mod:`study.env.drawing`).
        """
        if self.render_mode == "ansi":
            return self._status()
        if self.render_mode == "rgb_array":
            if self.picture is None:
                self.picture = EpisodePicture(lambda: self._scene_view(FRAME_WIDTH,
                                                                       FRAME_HEIGHT))
            return self.picture.frame(**self._frame_content())
        return None

    def close(self) -> None:
        """Free the renderer of ``rgb_array`` frames."""
        if self.picture is not None:
            self.picture.close()
            self.picture = None
        super().close()  # type: ignore[misc]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["picture"] = None           # a renderer does not pickle; the next frame rebuilds it
        return state
