"""Candidate pools of the 4-DOF platform, drawn many episodes at a time.

A pool is a true robot, its candidate poses, their encoder readings and tracker poses, and
their identification blocks. Drawn one by one, the fixed cost of each numpy call dominates
(a reset of ``PoseSelection-v1`` was 1.3 ms); drawn in blocks, the robots' kinematics, the
tracker, the encoders and the blocks are one batched call each
(:func:`sim.simulate.measure_rigid_many`).

:class:`PoolStream` hands out the pools of successive episodes. After every seeded reset its
blocks start at one pool and grow eightfold up to ``max_block``, so the first episode after
``reset(seed=s)`` is the one an unbatched draw gives (``env-eval`` seeds every episode and
pays for no unused pools), while a training run's unseeded resets are served from blocks.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.scenarios import Scenario
from sim.simulate import measure_rigid_many
from study.env.base import normalise_angles
from study.env.features import RIDGE
from study.identification.conventions import Conventions

#: Pools drawn without one measurable enough before a reset gives up.
MAX_POOL_DRAWS = 20
#: Largest block of pools drawn at once.
MAX_BLOCK = 64


@dataclass(frozen=True)
class EpisodePool:
    """One episode's true robot and candidate poses, as measured (any robot).

    Attributes
    ----------
    truth : object
        The episode's true robot (the robot's own type: the platform's ``TrueRobot``, a
        serial robot's frame errors).
    theta : ndarray, shape (n, J)
        Commanded joint values (rad; m for prismatic joints).
    readings : ndarray, shape (n, J)
        Their joint readings.
    tracked_poses : ndarray, shape (n, 4, 4)
        Their tracker poses (the robot's native unit: platform mm, serial m; NaN where not
        visible).
    visible : ndarray of bool, shape (n,)
        Seen by the tracker and within its fit-error cut-off.
    blocks : ndarray, shape (n, rows, p)
        Identification blocks at the readings, in the env's conventions.
    ridge : ndarray, shape (p, p), or None
        The features' prior: :data:`~study.env.features.RIDGE` times the candidates' mean
        information matrix (``blocksᵀ blocks`` summed over the pool, over ``n``); None lets
        :class:`~study.env.features.CandidateFeatures` derive it.
    candidates : ndarray, shape (n, J)
        ``theta`` over the joint limits, in [-1, 1] (float32, the observation's rows).
    """

    truth: Any
    theta: np.ndarray
    readings: np.ndarray
    tracked_poses: np.ndarray
    visible: np.ndarray
    blocks: np.ndarray
    ridge: np.ndarray | None
    candidates: np.ndarray


def draw_platform_pools(count: int, scenario: Scenario, conventions: Conventions,
                        rng: np.random.Generator, pool_theta: Callable[[], np.ndarray],
                        ) -> list[EpisodePool]:
    """Draw ``count`` robots with a pool each, as one batch.

    Parameters
    ----------
    count : int
        Pools.
    scenario : Scenario
        Error budget, tracker and encoders.
    conventions : Conventions
        Units and scaling of the blocks.
    rng : numpy.random.Generator
        Robots first (one after another), then the tracker noise of every candidate, then
        the encoder noise; with ``count=1`` the draws of one unbatched reset.
    pool_theta : callable
        Returns one pool's joint angles ``(n, 4)`` (rad); called once per pool, after that
        pool's robot is drawn.

    Returns
    -------
    list of EpisodePool
    """
    truths, thetas = [], []
    for _ in range(count):
        truths.append(scenario.sample_truth(rng))
        thetas.append(pool_theta())
    theta = np.stack(thetas)
    n = theta.shape[1]
    readings, tracked, visible = measure_rigid_many(theta, truths, scenario, rng)
    if conventions.column_scaling == "unit":          # scaled by each pool's own norms
        blocks = np.stack([conventions.blocks(r).blocks for r in readings])
    else:
        flat = conventions.blocks(readings.reshape(count * n, 4)).blocks
        blocks = flat.reshape(count, n, *flat.shape[1:])
    blocks = np.ascontiguousarray(blocks)
    stacked = blocks.reshape(count, -1, blocks.shape[-1])          # each pool's rows
    ridge = (RIDGE / n) * (stacked.transpose(0, 2, 1) @ stacked)
    candidates = normalise_angles(theta).clip(-1.0, 1.0)
    poses = tracked.poses.reshape(count, n, 4, 4)
    return [EpisodePool(truths[b], theta[b], readings[b], poses[b], visible[b], blocks[b],
                         ridge[b], candidates[b]) for b in range(count)]


class PoolStream:
    """Successive episodes' pools, drawn in blocks.

    Parameters
    ----------
    scenario, conventions
        As in :func:`draw_platform_pools`.
    pool_theta : callable
        One pool's joint angles.
    least_visible : int
        Pools with fewer measurable candidates are skipped (redrawn).
    max_block : int
        Largest block.
    """

    def __init__(self, scenario: Scenario, conventions: Conventions,
                 pool_theta: Callable[[], np.ndarray], least_visible: int,
                 max_block: int = MAX_BLOCK) -> None:
        self.scenario = scenario
        self.conventions = conventions
        self.pool_theta = pool_theta
        self.least_visible = int(least_visible)
        self.max_block = int(max_block)
        self._pending: deque[EpisodePool] = deque()
        self._block = 1

    def restart(self) -> None:
        """Forget drawn pools; the next block is a single pool (after a seeded reset)."""
        self._pending.clear()
        self._block = 1

    def next(self, rng: np.random.Generator) -> EpisodePool:
        """The next episode's pool.

        Raises
        ------
        RuntimeError
            :data:`MAX_POOL_DRAWS` pools in a row had too few measurable candidates.
        """
        failed = 0
        while not self._pending:
            pools = draw_platform_pools(self._block, self.scenario, self.conventions, rng,
                                        self.pool_theta)
            self._block = min(8 * self._block, self.max_block)
            good = [p for p in pools if int(p.visible.sum()) >= self.least_visible]
            failed += len(pools) - len(good)
            self._pending.extend(good)
            if not good and failed >= MAX_POOL_DRAWS:
                n = pools[0].theta.shape[0]
                raise RuntimeError(f"{failed} pools of {n} candidates had fewer than "
                                   f"k={self.least_visible} measurable poses under scenario "
                                   f"{self.scenario.name!r}; use a larger pool or smaller k")
        return self._pending.popleft()
