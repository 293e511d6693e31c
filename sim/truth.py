"""The true robot: chain parameters plus the errors no calibration model here contains.

A :class:`TrueRobot` is what a simulated data set is measured from. Besides the 27 chain
parameters it has the error sources the paper's prototype had and its model did not:

- ``j1_tilt``, ``j4_tilt``: the J1 and J4 joint axes tilted about the x and y axes of the
  frame they sit in (rad), with the links unchanged at zero joint angle (outside
  ``paper18``; the ``full`` model's misalignment parameters absorb them exactly);
- ``bar2_delta``: the second parallelogram bar is longer than the first by this much (mm),
  so the loop closes with the coupler slightly rotated (solved exactly here and by MuJoCo);
- ``marker_errors``: true marker positions on the platform minus the tool definition the
  tracker fits (mm, marker-body frame);
- ``clearance``, ``clearance_transition``: the bearing clearance of J1-J5 (largest tilt,
  rad) and the bending moment at which it is mostly taken up (N m); each pose's tilts
  follow from its static loads (:mod:`sim.clearance`, :meth:`sim.placement.Mechanism.
  clearance_tilts`). The analytic functions below give the untilted chain; the tilts need
  the MuJoCo statics.

Physical joint angles ``theta`` (rad) relate to encoder readings by
``theta = reading + offset``; the chain's offsets are the true ones.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.chain import compiled
from sim.kinematics import build_chain, check_joint_angles, final_frame, tilted_fixed_matrices
from sim.parameters import CHAIN_INDEX, N_CHAIN, Parameters

#: Marker positions of the tool definition in the marker-body frame (mm): three markers in
#: the body's x-z plane (they face the camera), 65-70 mm apart, not collinear.
TOOL_DEFINITION = np.array([[-30.0, 0.0, -20.0], [35.0, 0.0, -20.0], [0.0, 0.0, 40.0]])
#: Distance between the two pivots on link 1 and on the coupler (mm).
PIVOT_SPACING = 80.0
#: Default clearance transition moment (N m): the starting torque of a small ball-bearing
#: pair (about 0.01-0.05 N m) times a few, below which friction holds an unloaded bearing
#: wherever it was and the side of the clearance is not yet decided.
CLEARANCE_TRANSITION_NM = 0.1

_OFFSETS = np.array([CHAIN_INDEX[n] for n in ("offset1", "offset2", "offset4", "offset5")])


@dataclass(frozen=True, eq=False)
class TrueRobot:
    """A true mechanism (see the module docstring).

    Attributes
    ----------
    params : Parameters
        True chain parameters (mm, rad).
    j1_tilt, j4_tilt : tuple of float
        Axis tilts about local x and y (rad).
    bar2_delta : float
        Second bar minus first bar length (mm).
    marker_errors : ndarray, shape (3, 3)
        True marker positions minus the tool definition (mm).
    pivot_spacing : float
        Pivot spacing of the parallelogram (mm).
    clearance : float
        Largest bearing-clearance tilt of each serial joint (rad).
    clearance_transition : float
        Bending moment at which the tilt reaches ``1/sqrt(2)`` of ``clearance`` (N m).
    """

    params: Parameters = field(default_factory=Parameters.nominal)
    j1_tilt: tuple[float, float] = (0.0, 0.0)
    j4_tilt: tuple[float, float] = (0.0, 0.0)
    bar2_delta: float = 0.0
    marker_errors: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    pivot_spacing: float = PIVOT_SPACING
    clearance: float = 0.0
    clearance_transition: float = CLEARANCE_TRANSITION_NM

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TrueRobot):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    @property
    def markers(self) -> np.ndarray:
        """True marker positions in the marker-body frame (mm), shape ``(3, 3)``."""
        return TOOL_DEFINITION + np.asarray(self.marker_errors, dtype=float)

    @property
    def offsets(self) -> np.ndarray:
        """True encoder offsets of J1, J2, J4, J5 (rad), shape ``(4,)``."""
        return self.params.vector[_OFFSETS]

    def ops(self) -> tuple:
        """The true chain's elementary transforms (with the axis tilts)."""
        return build_chain(self.j1_tilt, self.j4_tilt)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (chain parameters in mm and deg, extras in mm and deg)."""
        return {
            "parameters": self.params.to_dict(),
            "j1_tilt_deg": [float(np.degrees(a)) for a in self.j1_tilt],
            "j4_tilt_deg": [float(np.degrees(a)) for a in self.j4_tilt],
            "bar2_delta_mm": float(self.bar2_delta),
            "marker_errors_mm": np.asarray(self.marker_errors, dtype=float).tolist(),
            "pivot_spacing_mm": float(self.pivot_spacing),
            "clearance_deg": float(np.degrees(self.clearance)),
            "clearance_transition_nm": float(self.clearance_transition),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrueRobot:
        """Inverse of :meth:`to_dict`."""
        return cls(Parameters.from_dict(data["parameters"]),
                   tuple(np.radians(data.get("j1_tilt_deg", [0.0, 0.0]))),
                   tuple(np.radians(data.get("j4_tilt_deg", [0.0, 0.0]))),
                   float(data.get("bar2_delta_mm", 0.0)),
                   np.asarray(data.get("marker_errors_mm", np.zeros((3, 3))), dtype=float),
                   float(data.get("pivot_spacing_mm", PIVOT_SPACING)),
                   float(np.radians(data.get("clearance_deg", 0.0))),
                   float(data.get("clearance_transition_nm", CLEARANCE_TRANSITION_NM)))


def coupler_correction(theta2: np.ndarray, bar1: float | np.ndarray,
                       bar2: float | np.ndarray, spacing: float | np.ndarray) -> np.ndarray:
    """Extra rotation of the coupler (rad) when the loop closes with unequal bars.

    In the parallelogram's plane (frame 1: J2 at the origin, bar 1 at angle ``theta2`` from
    x1, the second pivots at ``-spacing`` along y1 on link 1 and on the coupler), solve
    ``|J3 + R(psi) c - b| = bar2`` for the coupler angle ``psi`` on the branch of the ideal
    parallelogram (``psi = 0`` when ``bar2 == bar1``).

    Parameters
    ----------
    theta2 : ndarray, shape (n,) or (B, n)
        Physical angle of bar 1 (rad).
    bar1, bar2, spacing : float or ndarray broadcasting with ``theta2`` (e.g. ``(B, 1)``)
        Bar lengths and pivot spacing (mm).

    Returns
    -------
    ndarray, shape of ``theta2``
        ``psi`` (rad); NaN where the loop cannot close.
    """
    e_x = bar1 * np.cos(theta2)
    e_y = bar1 * np.sin(theta2) + spacing
    k = 0.5 * (bar2**2 - e_x**2 - e_y**2 - spacing**2)
    a, b = spacing * e_x, -spacing * e_y
    radius = np.hypot(a, b)
    gamma = np.arctan2(a, b)
    with np.errstate(invalid="ignore"):
        delta = np.arccos(k / radius)
    candidates = np.stack([gamma + delta, gamma - delta])
    candidates = (candidates + np.pi) % (2 * np.pi) - np.pi
    pick = np.argmin(np.abs(candidates), axis=0)
    return np.take_along_axis(candidates, pick[None], axis=0)[0]


def closed_loop_angles(theta: np.ndarray, truth: TrueRobot) -> np.ndarray:
    """All six joint angles of the exactly placed mechanism, in closed form.

    The parallelogram closes in its plane: the coupler turns by :func:`coupler_correction`
    (``J3 = psi - theta2``) and the second bar points from its pivot on link 1 to the
    coupler's second pivot. Equal to MuJoCo's exact placement
    (:meth:`sim.placement.Mechanism.place_exact`, Gauss-Newton on the loop) to about 1e-14
    rad, without its per-pose iterations.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)
        Physical angles of J1, J2, J4, J5 (rad).
    truth : TrueRobot
        The mechanism.

    Returns
    -------
    ndarray, shape (n, 6)
        J1, J2, J3, J4, J5, J2b (rad), the order of ``Placement.qpos``; NaN rows where the
        loop cannot close.
    """
    theta = check_joint_angles(theta)
    bar1, spacing = truth.params["a2"], truth.pivot_spacing
    theta2 = theta[:, 1]
    psi = coupler_correction(theta2, bar1, bar1 + truth.bar2_delta, spacing)
    tip = np.stack([bar1 * np.cos(theta2) + spacing * np.sin(psi),
                    bar1 * np.sin(theta2) - spacing * np.cos(psi) + spacing], axis=1)
    bar2 = np.arctan2(tip[:, 1], tip[:, 0])
    qpos = np.stack([theta[:, 0], theta2, psi - theta2, theta[:, 2], theta[:, 3], bar2],
                    axis=1)
    qpos[~np.isfinite(psi)] = np.nan
    return qpos


def true_tool_poses(theta: np.ndarray, truth: TrueRobot) -> np.ndarray:
    """Marker-body poses of the true mechanism in the tracker frame.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)
        Physical angles of J1, J2, J4, J5 (rad).
    truth : TrueRobot
        The mechanism.

    Returns
    -------
    ndarray, shape (n, 4, 4)
        Homogeneous transforms (mm).
    """
    theta = check_joint_angles(theta)
    readings = theta - truth.offsets
    bar1 = truth.params["a2"]
    extra = coupler_correction(theta[:, 1], bar1, bar1 + truth.bar2_delta, truth.pivot_spacing)
    q = np.concatenate([readings, extra[:, None]], axis=1)
    return final_frame(q, truth.params.vector, ops=truth.ops())


def true_marker_positions(theta: np.ndarray, truth: TrueRobot) -> tuple[np.ndarray, np.ndarray]:
    """True marker positions and marker-body poses in the tracker frame.

    Returns
    -------
    markers : ndarray, shape (n, 3, 3)
        Marker ``j`` of pose ``i`` at ``markers[i, j]`` (mm).
    poses : ndarray, shape (n, 4, 4)
    """
    poses = true_tool_poses(theta, truth)
    markers = np.einsum("nij,mj->nmi", poses[:, :3, :3], truth.markers) + poses[:, None, :3, 3]
    return markers, poses


def true_marker_positions_many(theta: np.ndarray, truths: list[TrueRobot],
                               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`true_marker_positions` of many robots at once, each at its own poses.

    The true chains share one structure (the tilts are fixed ops), so one batched
    evaluation serves them all; the result equals robot-by-robot evaluation exactly.

    Parameters
    ----------
    theta : ndarray, shape (B, n, 4)
        Physical angles of J1, J2, J4, J5 (rad), one row of poses per robot.
    truths : list of TrueRobot
        ``B`` robots.

    Returns
    -------
    markers : ndarray, shape (B, n, 3, 3)
        True marker positions (mm, tracker frame).
    poses : ndarray, shape (B, n, 4, 4)
        True marker-body poses.
    """
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 3 or theta.shape[2] != 4 or theta.shape[0] != len(truths):
        raise ValueError(f"theta must have shape ({len(truths)}, n, 4), got {theta.shape}")
    params = np.stack([t.params.vector for t in truths])
    offsets = params[:, _OFFSETS]
    bar1 = params[:, CHAIN_INDEX["a2"], None]
    bar2 = bar1 + np.array([[t.bar2_delta] for t in truths])
    spacing = np.array([[t.pivot_spacing] for t in truths])
    extra = coupler_correction(theta[..., 1], bar1, bar2, spacing)
    q = np.concatenate([theta - offsets[:, None], extra[..., None]], axis=2)
    fixed = tilted_fixed_matrices(np.array([t.j1_tilt for t in truths]),
                                  np.array([t.j4_tilt for t in truths]))
    chain = compiled(_TILTED_CHAIN, N_CHAIN)
    poses = chain.end_frames_many(q, params, fixed)
    body = np.stack([t.markers for t in truths])                      # (B, 3, 3)
    markers = np.einsum("bnij,bmj->bnmi", poses[..., :3, :3], body) + poses[..., None, :3, 3]
    return markers, poses


#: The structure every true chain shares (its fixed matrices are replaced per robot).
_TILTED_CHAIN = build_chain((0.0, 0.0), (0.0, 0.0))
