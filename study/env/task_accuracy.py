"""``criterion="IA"`` in the v1 envs: O5 (gram) of blocks transformed by the robot's region.

IA is the predicted mean squared pose error over the robot's accuracy region
(:mod:`study.selection.accuracy`): with each pose's noise-weighted block ``B_i`` and the
region's factor ``L`` (``W = L L^T``), ``tr(W M^-1)`` is O5 (gram) of the blocks ``B_i L^-T``,
so an env only transforms its blocks and keeps its O5 machinery. ``predicted_rms_mm`` in
``info`` is ``sqrt(1 / value)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from study.identification.conventions import DEFAULT_PRESET, Conventions, get_conventions
from study.selection.accuracy import (
    POOL_CONVENTIONS,
    REGION_CONVENTIONS,
    region_weights,
    transformed_blocks,
)

#: The status line's name of the criterion.
TASK_NAME = "IA (O5 of region-transformed blocks)"


def is_task(criterion: Any) -> bool:
    """Whether ``criterion`` is IA; GA (select's and montecarlo's) is refused in one line."""
    name = str(criterion).upper()
    if name == "GA":
        raise ValueError("criterion='GA' (the predicted worst error) is offered by select, "
                         "plan and montecarlo, not by the envs; use 'IA' (the predicted mean "
                         "error) or one of O1..O5")
    return name == "IA"


def accuracy_settings(conventions: Any, spectrum: str | None, blocks: Any = None,
                      ) -> tuple[str, None, Conventions]:
    """``criterion="IA"``'s (criterion, spectrum, conventions); one line for what clashes."""
    if blocks is not None:
        raise ValueError("criterion='IA' predicts accuracy over the robot's workspace; blocks= "
                         "has no robot (give candidates= joint angles, or robot=)")
    if spectrum is not None or get_conventions(conventions) != get_conventions(DEFAULT_PRESET):
        raise ValueError("criterion='IA' does not depend on the index conventions (it is "
                         "invariant to the parameters' scaling and weighs rows by the noise "
                         "model); drop conventions= and spectrum=")
    return "O5", None, POOL_CONVENTIONS


def region_factor(robot: Any) -> np.ndarray:
    """The factor ``(p, p)`` of the robot's accuracy region (``robot.accuracy_region()``)."""
    region = robot.blocks(robot.accuracy_region(), REGION_CONVENTIONS)
    return region_weights(region, "mm")[1]


def transform(blocks: np.ndarray, factor: np.ndarray | None) -> np.ndarray:
    """Blocks ``(n, rows, p)`` in IA's frame (unchanged without a factor)."""
    return blocks if factor is None else transformed_blocks(blocks, factor)


def predicted_rms(value: float) -> dict[str, float]:
    """``{"predicted_rms_mm": ...}`` from the IA index, or nothing before it is finite."""
    return {"predicted_rms_mm": float(np.sqrt(1.0 / value))} if value > 0 else {}
