"""Bearing clearance: each joint's distal part tilts to the side its load pushes it.

A revolute joint's bearing pair with radial clearance ``c`` over a span ``s`` lets the
distal part tilt about any axis perpendicular to the joint axis by up to ``c / s`` rad. In a
static pose the tilt is set by the bending moment the joint carries: the moment, about the
joint's anchor, of every load on its distal side (gravity of the distal bodies, the wire
tensions pulling the platform, and the loop-closure force where the loop crosses the
joint), less its component along the joint axis (that part is the actuator's torque).
The distal part turns *with* the moment until the clearance closes::

    tilt = max_tilt * M_perp / sqrt(|M_perp|^2 + M0^2)

so the side follows the sign of the load, the size never exceeds ``max_tilt``, reaches it
for ``|M_perp| >> M0`` and falls smoothly to zero as the load does (``M0``, the transition
moment, stands for the friction and preload that hold an unloaded bearing where it was).
The tilt is a deterministic function of the pose for a given robot: a systematic error,
present in every measurement and in the true-accuracy grid alike. The encoders measure
rotation about the joint axes, so they do not see it.

The tilts are applied as a product of exponentials about the joint anchors of the
untilted placement, from the platform inwards (exact composition for a serial chain; the
parallelogram's loop is treated as serial here, as in the calibration model).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.transforms import rotation_exp

if TYPE_CHECKING:
    from sim.placement import Mechanism


def mechanism_tilts(mech: Mechanism, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bearing-clearance tilts of J1-J5 of a robot at static poses.

    Parameters
    ----------
    mech : Mechanism
        The compiled robot; its truth's ``clearance`` and ``clearance_transition`` are used.
    qpos : ndarray, shape (n, 6)
        Joint angles J1, J2, J3, J4, J5, J2b (rad).

    Returns
    -------
    anchors : ndarray, shape (n, 5, 3)
        Joint anchors of the untilted placement, tracker frame (mm).
    tilts : ndarray, shape (n, 5, 3)
        Rotation vectors (rad); zero when the robot has no clearance.
    """
    from sim.statics import joint_loads

    if mech.truth.clearance == 0:
        anchors, _ = mech.joint_axes(qpos)
        return anchors, np.zeros_like(anchors)
    anchors, axes, moments = joint_loads(mech, qpos)
    return anchors, clearance_tilts(moments, axes, mech.truth.clearance,
                                    mech.truth.clearance_transition)


def clearance_tilts(moments: np.ndarray, axes: np.ndarray, max_tilt: float,
                    transition: float) -> np.ndarray:
    """Tilt rotation vectors of each joint from its load moment.

    Parameters
    ----------
    moments : ndarray, shape (n, joints, 3)
        Moment of the distal loads about each joint's anchor (N m), tracker frame.
    axes : ndarray, shape (n, joints, 3)
        Unit joint axes, same frame.
    max_tilt : float
        Largest tilt the clearance allows (rad), >= 0.
    transition : float
        Bending moment ``M0`` at which the tilt is ``1/sqrt(2)`` of its largest (N m), > 0.

    Returns
    -------
    ndarray, shape (n, joints, 3)
        Rotation vectors (rad), perpendicular to the axes, of norm below ``max_tilt``.
    """
    if not (np.isfinite(max_tilt) and max_tilt >= 0):
        raise ValueError(f"clearance tilt must be a finite angle >= 0, got {max_tilt}")
    if not (np.isfinite(transition) and transition > 0):
        raise ValueError(f"clearance transition moment must be > 0 N m, got {transition}")
    moments = np.asarray(moments, dtype=float)
    along = np.sum(moments * axes, axis=-1, keepdims=True)
    bending = moments - along * axes
    size = np.sqrt(np.sum(bending**2, axis=-1, keepdims=True) + transition**2)
    return max_tilt * bending / size


def tilt_points(points: np.ndarray, anchors: np.ndarray, tilts: np.ndarray) -> np.ndarray:
    """Move points on the platform by every joint's tilt (platform joint first).

    Parameters
    ----------
    points : ndarray, shape (n, m, 3)
        Points carried by the platform (mm), e.g. markers.
    anchors : ndarray, shape (n, joints, 3)
        Joint anchors of the untilted placement (mm), same frame.
    tilts : ndarray, shape (n, joints, 3)
        Rotation vectors (rad) from :func:`clearance_tilts`.

    Returns
    -------
    ndarray, shape (n, m, 3)
    """
    R = rotation_exp(tilts)                                        # (n, joints, 3, 3)
    out = np.array(points, dtype=float, copy=True)
    for j in reversed(range(anchors.shape[1])):
        rel = out - anchors[:, j, None, :]
        out = np.einsum("nij,nkj->nki", R[:, j], rel) + anchors[:, j, None, :]
    return out


def tilt_poses(poses: np.ndarray, anchors: np.ndarray, tilts: np.ndarray) -> np.ndarray:
    """Marker-body poses moved by every joint's tilt, as :func:`tilt_points` moves points.

    Parameters
    ----------
    poses : ndarray, shape (n, 4, 4)
        Untilted poses (mm).
    anchors, tilts : ndarray, shape (n, joints, 3)
        As in :func:`tilt_points`.

    Returns
    -------
    ndarray, shape (n, 4, 4)
    """
    R = rotation_exp(tilts)
    out = np.array(poses, dtype=float, copy=True)
    for j in reversed(range(anchors.shape[1])):
        a = anchors[:, j]
        out[:, :3, :3] = R[:, j] @ out[:, :3, :3]
        out[:, :3, 3] = np.einsum("nij,nj->ni", R[:, j], out[:, :3, 3] - a) + a
    return out
