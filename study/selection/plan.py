"""A measurement plan for a serial robot: which poses to measure, in which order.

The candidates are random joint values inside the limits that the tracker would see (the
marker in its field of view and range, facing it) and that are free of self-collision, each
with the tracker reading the nominal robot predicts. A search picks ``k`` of them by a
criterion on the base parameters' identification blocks; the chosen poses are then ordered
to keep joint travel short: a nearest-neighbour path from the pose closest to the joints'
mid-range, improved by 2-opt (reversing any stretch, the first pose's included, while that
shortens it), over the Euclidean distance of the joint vectors (rad, m). The plan reports
the criterion value and the RMS pose error the design predicts over random poses of the
workspace (seed 0, the same for every criterion) for the tracker's noise. ``--criterion IA``
chooses for that prediction directly (:mod:`study.selection.accuracy`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

#: A compliance's column is multiplied by this in the criterion's blocks: a typical joint
#: compliance (1e-5 rad/(N m)) over a typical frame error (1e-3 m or rad), so that a
#: compliance weighs in the criterion as much as a frame error of its usual size (the frame
#: errors' columns are per m and per rad). The predicted accuracy does not depend on it.
COMPLIANCE_COLUMN_SCALE = 1e-5 / 1e-3
#: Random poses over which the predicted accuracy is averaged.
PREDICTION_POSES = 256
#: The noise the prediction assumes: tracker translation (m) and rotation (rad) per axis.
PREDICTION_SIGMA = (1e-4, 1e-4)


@dataclass(frozen=True)
class Plan:
    """What :func:`plan_measurements` chose.

    Attributes
    ----------
    joints : ndarray, shape (k, J)
        Joint targets in measuring order (rad, m).
    expected : ndarray, shape (k, 4, 4)
        The nominal tracker reading of each (tracker frame, m).
    pool_ids : ndarray of int, shape (k,)
        Their positions in the candidate pool.
    value : float
        The criterion's value of the chosen set.
    travel, travel_unordered : float
        Joint travel of the tour, and of the poses in pool order (rad and m summed).
    predicted_mm, predicted_deg : float
        RMS pose error over :data:`PREDICTION_POSES` random poses that calibrating on the plan
        predicts for :data:`PREDICTION_SIGMA` (the design's covariance; no model error).
    pool_points : ndarray, shape (pool, 3)
        Every candidate's expected measured point (tracker frame, m), for a picture.
    candidates_left_out : dict
        For the user's own candidates: how many the tracker would not see
        (``not_seen``) and how many touch the robot or the scene (``colliding``); empty for
        random candidates.
    """

    joints: np.ndarray
    expected: np.ndarray
    pool_ids: np.ndarray
    value: float
    travel: float
    travel_unordered: float
    predicted_mm: float
    predicted_deg: float
    pool_points: np.ndarray
    candidates_left_out: dict[str, int] = dataclasses.field(default_factory=dict)


def tour_length(q: np.ndarray, order: np.ndarray) -> float:
    """Joint travel of visiting ``q[order]`` in turn (no return), rad and m summed."""
    path = q[order]
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def short_tour(q: np.ndarray) -> np.ndarray:
    """An order of the rows of ``q`` ``(n, J)``: nearest neighbour, then 2-opt (an open path).

    The nearest-neighbour path starts from the pose nearest the middle of ``q``'s spread;
    2-opt may then move the start (an open path has no fixed ends).
    """
    n = q.shape[0]
    if n < 3:
        return np.arange(n)
    distance = np.linalg.norm(q[:, None] - q[None], axis=2)
    start = int(np.argmin(np.linalg.norm(q - 0.5 * (q.min(axis=0) + q.max(axis=0)), axis=1)))
    order, left = [start], set(range(n)) - {start}
    while left:
        here = order[-1]
        nxt = min(left, key=lambda j: (distance[here, j], j))
        order.append(nxt)
        left.remove(nxt)
    route = np.array(order)
    improved = True
    while improved:                      # 2-opt on an open path: reverse route[i..j]
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                a = route[i - 1] if i > 0 else None
                b, c = route[i], route[j]
                d = route[j + 1] if j + 1 < n else None
                before = ((distance[a, b] if a is not None else 0.0)
                          + (distance[c, d] if d is not None else 0.0))
                after = ((distance[a, c] if a is not None else 0.0)
                         + (distance[b, d] if d is not None else 0.0))
                if after < before - 1e-12:
                    route[i:j + 1] = route[i:j + 1][::-1]
                    improved = True
    return route


def predicted_accuracy(model: Any, chosen: np.ndarray) -> tuple[float, float]:
    """RMS translation (mm) and rotation (deg) error over random poses a design predicts.

    ``sigma^2 mean_w trace(J_w C J_w^T)`` per row kind over :func:`prediction_poses`, with
    ``C`` the base parameters' covariance from the chosen poses' blocks ``chosen`` ``(k,
    rows, p)`` (rows divided by :data:`PREDICTION_SIGMA`).
    """
    rows = chosen.shape[1]
    sigma = np.array([PREDICTION_SIGMA[0]] * 3 + [PREDICTION_SIGMA[1]] * 3)[:rows]
    weighted = chosen / sigma[None, :, None]
    information = np.einsum("nrp,nrq->pq", weighted, weighted)
    covariance = np.linalg.pinv(information)
    grid = planning_blocks(model, prediction_poses(model))
    variance = np.einsum("nrp,pq,nrq->nr", grid, covariance, grid)          # (w, rows)
    translation = float(np.sqrt(np.mean(variance[:, :3].sum(axis=1)))) * 1000.0
    rotation = (float(np.degrees(np.sqrt(np.mean(variance[:, 3:].sum(axis=1)))))
                if rows == 6 else float("nan"))
    return translation, rotation


def prediction_poses(model: Any) -> np.ndarray:
    """The :data:`PREDICTION_POSES` random joint values (seed 0) of a plan's prediction.

    The same for every criterion and search, so their predictions compare.
    """
    return model.robot.sample_joints(PREDICTION_POSES, np.random.default_rng(0))


def planning_blocks(model: Any, q: np.ndarray) -> np.ndarray:
    """The criterion's blocks ``(n, rows, rank)``: the model's, compliance columns scaled.

    See :data:`COMPLIANCE_COLUMN_SCALE`; a model without compliances gives its own blocks.
    """
    blocks = model.blocks(q)
    if getattr(model, "compliant", np.zeros(0)).size:
        blocks[:, :, model.is_compliance] *= COMPLIANCE_COLUMN_SCALE
    return blocks


def _select_for_accuracy(model: Any, q: np.ndarray, k: int, search: str,
                         rng: np.random.Generator, criterion: str = "IA") -> Any:
    """``k`` of the candidates ``q`` by IA or GA; ``value``: the predicted RMS or worst (mm).

    The same noise model and region as :func:`predicted_accuracy`: rows divided by
    :data:`PREDICTION_SIGMA`, the error predicted over :data:`PREDICTION_POSES` random joint
    values (seed 0), 1 deg counted as 1 mm (:mod:`study.selection.accuracy`).
    """
    import dataclasses

    from study.selection import select
    from study.selection.accuracy import accuracy_design

    pool = planning_blocks(model, q)
    sigma = np.array([PREDICTION_SIGMA[0]] * 3 + [PREDICTION_SIGMA[1]] * 3)[:pool.shape[1]]
    design = accuracy_design(pool / sigma[None, :, None],
                             planning_blocks(model, prediction_poses(model)), "m")
    if criterion == "GA":
        from study.selection.worst_case_search import select_worst_case

        found = select_worst_case(design, k, search, rng=rng)
    else:
        found = select(design.blocks, k, "O5", search=search, rng=rng, spectrum="gram")
    return dataclasses.replace(found, value=design.rms_of(found.value))


def plan_measurements(arm: Any, model: Any, k: int, pool: int, criterion: str, search: str,
                      rng: np.random.Generator, scenario: Any, scene: Any | None = None,
                      candidates: np.ndarray | None = None) -> Plan:
    """Choose ``k`` of ``pool`` measurable candidates and order them (module docstring).

    Parameters
    ----------
    arm : sim.serial.measure.TrackedArm
        The robot as the tracker sees it, with its self-collision checker.
    model : study.identification.serial_model.SerialModel
        Its base parameters for the measurement kind.
    k, pool : int
        Poses to measure, candidates to choose from (``k <= pool``).
    criterion, search : str
        As :func:`study.selection.select` takes them.
    rng : numpy.random.Generator
        Draws the candidates and the prediction's poses.
    scenario : sim.scenarios.Scenario
        The tracker's field of view, range and fit-error cut-off.
    scene : sim.serial.collision.SelfCollision, optional
        A checker of the robot in its cell (:func:`sim.serial.collision.scene_collision`):
        candidates touching the scene are dropped too.
    candidates : ndarray, shape (m, J), optional
        The user's own candidate joint values (rad, m) instead of ``pool`` random ones: those
        the tracker would not see or that collide are left out (and counted), and
        :attr:`Plan.pool_ids` are rows of ``candidates``.

    Raises
    ------
    ValueError
        ``k`` out of range, or fewer than ``k`` usable candidates of the user's.
    """
    from study.selection import select

    if not 0 < k <= pool:
        raise ValueError(f"--poses {k} must be between 1 and --pool {pool}")
    if scene is not None:              # it checks the robot's own contacts too
        arm = dataclasses.replace(arm, collision=scene)
    left_out: dict[str, int] = {}
    if candidates is None:
        found_pool = arm.collect(np.zeros(arm.seen.n_errors), pool, scenario, rng,
                                 noise_scale=0.0)
        rows = np.arange(found_pool.q.shape[0])
    else:
        seen = arm.measure(np.zeros(arm.seen.n_errors), candidates, scenario, rng,
                           noise_scale=0.0)
        free = ~arm.colliding(seen.q)
        found_pool = seen.subset(free, "self-collision")
        assert found_pool.index is not None
        rows = found_pool.index
        left_out = {"not_seen": int(candidates.shape[0] - seen.q.shape[0]),
                    "colliding": int(np.sum(~free))}
        if found_pool.q.shape[0] < k:
            raise ValueError(f"only {found_pool.q.shape[0]} of the {candidates.shape[0]} "
                             f"candidates are usable ({left_out['not_seen']} out of the "
                             f"tracker's view, {left_out['colliding']} colliding); --poses "
                             f"{k} needs at least {k}")
    candidates_found = found_pool
    blocks = planning_blocks(model, candidates_found.q)
    if criterion.upper() in ("IA", "GA"):
        found = _select_for_accuracy(model, candidates_found.q, k, search, rng,
                                     criterion.upper())
    else:
        found = select(blocks, k, criterion, search=search, rng=rng)
    chosen = np.asarray(found.selected, dtype=int)
    q = candidates_found.q
    order = short_tour(q[chosen])
    ordered = chosen[order]
    predicted = predicted_accuracy(model, blocks[chosen])
    return Plan(q[ordered], candidates_found.measured[ordered], rows[ordered],
                float(found.value), tour_length(q, ordered), tour_length(q, chosen),
                *predicted, candidates_found.measured[:, :3, 3], left_out)
