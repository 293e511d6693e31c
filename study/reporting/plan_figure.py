"""A measurement plan drawn in the tracker's volume (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def plan_picture(plan: Any, tracker: Any, path: Path | str) -> Path:
    """Top and side views (tracker frame, mm) of the candidates, the plan and its tour.

    ``plan`` is a :class:`study.selection.plan.Plan`, ``tracker`` a
    :class:`sim.tracker.TrackerModel` (its field of view and depth range are drawn).
    """
    pool = plan.pool_points * 1000.0
    chosen = plan.expected[:, :3, 3] * 1000.0
    near, far = tracker.depth_range_mm
    slope = np.tan(np.radians(tracker.half_angle_deg))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, lateral, name in ((axes[0], 0, "x"), (axes[1], 1, "y")):
        depth = np.array([near, far])
        for sign in (-1, 1):
            ax.plot(sign * slope * depth, -depth, color="0.6", lw=1)
        for d in (near, far):
            ax.plot([-slope * d, slope * d], [-d, -d], color="0.6", lw=1, ls=":")
        ax.scatter(pool[:, lateral], pool[:, 2], s=8, c="0.75", label="candidates")
        ax.plot(chosen[:, lateral], chosen[:, 2], "-o", c="tab:blue", ms=4, lw=1,
                label="plan, in measuring order")
        for i, point in enumerate(chosen, start=1):
            ax.annotate(str(i), (point[lateral], point[2]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel(f"{name} (mm, tracker frame)")
        ax.set_ylabel("z (mm; the tracker looks along -z)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{len(chosen)} poses of {len(pool)} candidates (the order is short in "
                 "joint space); grey: the tracker's field of view and depth range")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
