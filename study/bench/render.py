"""Render benchmark: an env's ``rgb_array`` frame after the first, and how much of it is robot."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from study.bench.timing import BenchResult, median_time

#: The frame time the envs' renderer must stay within after its first frame (s).
FRAME_TARGET_S = 0.020
#: The share of the frame's height the platform must fill.
HEIGHT_TARGET = 0.40


def _episode_frames(env: Any, repeats: int) -> tuple[float, float]:
    """First frame's time and the median frame time over an episode's steps (s)."""
    env.reset(seed=0)
    start = time.perf_counter()
    env.render()
    first = time.perf_counter() - start
    times = []
    for i in range(repeats):
        if i % env.unwrapped.k == 0:
            env.reset(seed=i)
        mask = env.unwrapped.action_masks()
        env.step(int(np.flatnonzero(mask)[0]))
        start = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - start)
    return first, float(np.median(times))


def _height_shares(env: Any, seeds: range) -> np.ndarray:
    """The robot's share of the frame's height at the first pose chosen, per seed."""
    shares = []
    for seed in seeds:
        env.reset(seed=seed)
        mask = env.unwrapped.action_masks()
        env.step(int(np.flatnonzero(mask)[0]))
        env.render()
        inner = env.unwrapped
        view = inner.picture.view
        rows = np.flatnonzero(view.segmentation(inner.theta[inner.order[-1]]).any(axis=1))
        shares.append((rows.max() - rows.min() + 1) / view.height if rows.size else 0.0)
    return np.array(shares)


def bench_render(repeats: int = 21) -> BenchResult:
    """PoseSelection-v1's ``rgb_array`` frames (platform, and the UR10 when installed).

    The reference is what ``render()`` did before the scene was kept: a new mechanism,
    MuJoCo model and renderer for every frame (:func:`sim.render.render_image`, same size).
    """
    import gymnasium as gym

    import study.env  # noqa: F401  (registers the envs)
    from sim.render import render_image
    from study.env.drawing import FRAME_HEIGHT, FRAME_WIDTH

    result = BenchResult("render")
    robots: list[str | None] = [None]
    try:
        from sim.serial.examples import example_robot

        example_robot("ur10")
        robots.append("ur10")
    except FileNotFoundError:
        result.notes.append("example-robot-data not installed: the UR10 row is left out")
    reference = median_time(lambda: render_image(np.array([20.0, 15.0, -25.0, 10.0]),
                                                 width=FRAME_WIDTH, height=FRAME_HEIGHT),
                            max(3, repeats // 4))
    for robot in robots:
        kwargs: dict[str, Any] = {} if robot is None else {"robot": robot}
        env = gym.make("posecal/PoseSelection-v1", render_mode="rgb_array", **kwargs)
        first, median = _episode_frames(env, repeats)
        shares = _height_shares(env, range(20))
        env.close()
        name = robot or "platform"
        row: dict[str, Any] = {
            "case": f"PoseSelection-v1 {name}: a {FRAME_WIDTH} x {FRAME_HEIGHT} frame after "
                    f"the first (first frame {first:.2f} s)",
            "median_s": median, "target": f"<= {FRAME_TARGET_S * 1e3:.0f} ms",
            "meets_target": median <= FRAME_TARGET_S,
            "reference_median_s": reference if robot is None else float("nan"),
            "speedup": reference / median if robot is None else float("nan")}
        result.rows.append(row)
        share_row: dict[str, Any] = {
            "case": f"{name}: the robot's share of the frame's height, 20 episodes' first pose "
                    f"(median {np.median(shares):.2f}, min {shares.min():.2f})",
            "median_share": float(np.median(shares)), "min_share": float(shares.min())}
        if robot is None:
            share_row.update(target=f"median >= {HEIGHT_TARGET:.2f}",
                             meets_target=bool(np.median(shares) >= HEIGHT_TARGET))
        else:
            share_row.update(target="reported (no target: the tracker stands 1 m beyond the "
                                    "reach)", meets_target=True)
        result.rows.append(share_row)
    result.notes.append("reference: sim.render.render_image at the same size (new mechanism, "
                        "model and renderer, shadows and multisampling, as render() was); "
                        "frames: median over steps of episodes, resets not timed")
    return result
