"""Synthetic data sets: from a scenario and a seed, a true robot measured at many poses.

Pipeline for each candidate pose (drawn in rounds until enough are kept):

1. commanded joint angles from a seeded Latin hypercube over the joint ranges
   (well spread);
2. placement of the true mechanism in MuJoCo: exact, or held against gravity by the
   tensioned wires (feed-forward) and the servos, then settled (``paper``);
3. wire tension feasibility (the wires can only pull);
4. bearing clearance (each joint tilts to the side its static load pushes it, a
   deterministic function of the pose: :mod:`sim.clearance`), then encoder readings of the
   settled joint angles (the encoders sit on the joints): offset, resolution, eccentricity,
   backlash;
5. tracker: noisy markers, volume and visibility, rigid fit, fit error;
6. the fit-error cut-off (0.30 mm by default).

Rejected candidates are counted by reason, never kept. The pool and the verification poses
are independent draws of the same robot. Randomness: ``SeedSequence(seed).spawn(3)`` gives
independent streams for the true robot, the workspace and the measurement noise, so the
same seed gives the same bytes.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from sim.clearance import tilt_points
from sim.dataset import DataSet, poses_table
from sim.kinematics import JOINT_RANGES
from sim.measured import collect_rounds
from sim.placement import Mechanism
from sim.scenarios import Scenario, get_scenario
from sim.tracker import TrackerMeasurement, measure, rigid_fit
from sim.truth import TrueRobot, true_marker_positions, true_marker_positions_many
from sim.truth_record import TruthRecord

log = logging.getLogger(__name__)

VERSION = "0.1.0"


@dataclass
class Measurements:
    """Kept poses of one batch, with the rejection counts (a :class:`sim.robots.Measured`).

    ``readings`` (rad) and ``theta`` (the settled joint angles, rad) are ``(n, 4)``,
    ``poses`` the tracker's ``(n, 4, 4)`` (mm), ``fit_error`` ``(n,)`` (mm) and ``markers``
    ``(n, 3, 3)`` (mm).
    """

    readings: np.ndarray
    poses: np.ndarray
    fit_error: np.ndarray
    markers: np.ndarray
    theta: np.ndarray
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def q(self) -> np.ndarray:
        """The joint angles reached ``(n, 4)`` (rad)."""
        return self.theta

    @property
    def measured(self) -> np.ndarray:
        """The tracker's poses ``(n, 4, 4)`` (mm)."""
        return self.poses

    @property
    def fit_error_mm(self) -> np.ndarray:
        """The tracker's fit error ``(n,)`` (mm)."""
        return self.fit_error


@functools.lru_cache(maxsize=16)
def _strata(n: int) -> np.ndarray:
    """``(4, n)``: each row ``0 .. n-1`` (read-only; ``permuted`` copies)."""
    rows = np.tile(np.arange(n), (4, 1))
    rows.setflags(write=False)
    return rows


def spread_joint_angles(n: int, rng: np.random.Generator) -> np.ndarray:
    """Latin-hypercube joint angles ``(n, 4)`` (rad) over the joint ranges, seeded.

    Each joint's range is cut into ``n`` equal strata; every stratum holds exactly one
    pose, at a uniform position inside it, and the strata are matched across joints by
    independent random permutations.
    """
    strata = rng.permuted(_strata(n), axis=1).T
    unit = (strata + rng.random((n, 4))) / n
    return JOINT_RANGES[:, 0] + unit * (JOINT_RANGES[:, 1] - JOINT_RANGES[:, 0])


def measure_poses(mechanism: Mechanism, scenario: Scenario, commanded: np.ndarray,
                  rng: np.random.Generator, noise_scale: float = 1.0) -> Measurements:
    """Place, check, read and track a batch of commanded poses; keep the good ones."""
    n = commanded.shape[0]
    if scenario.compliant:
        placement = mechanism.place_compliant(commanded, wires=True)
        theta = placement.qpos[:, [0, 1, 3, 4]]
    else:
        placement = mechanism.place_exact(commanded)
        theta = commanded
        _, feasible = mechanism.wire_tensions(placement.qpos)
        for i in np.flatnonzero(~feasible):
            placement.reasons[i] = placement.reasons[i] or "no feasible wire tension"
    reasons = list(placement.reasons)
    # the encoders sit on the joints: they read where the joints settled, not the command
    readings = scenario.encoder.read(np.where(np.isfinite(theta), theta, commanded),
                                     mechanism.truth.offsets, rng, noise_scale)
    markers = placement.markers
    finite = np.all(np.isfinite(markers), axis=(1, 2))
    if mechanism.truth.clearance > 0 and finite.any():
        markers = markers.copy()
        anchors, tilts = mechanism.clearance_tilts(placement.qpos[finite])
        markers[finite] = tilt_points(markers[finite], anchors, tilts)
    body = np.full((n, 4, 4), np.nan)
    if finite.any():
        body[finite], _ = rigid_fit(mechanism.truth.markers, markers[finite])
    tracked = measure(markers, body, rng, scenario.tracker, noise_scale)
    for i in np.flatnonzero(~tracked.visible):
        reasons[i] = reasons[i] or "not visible to the tracker"
    over = tracked.visible & ~tracked.passes_filter(scenario.tracker.cutoff_mm)
    for i in np.flatnonzero(over):
        reasons[i] = reasons[i] or "fit error above the cut-off"
    keep = np.array([r == "" for r in reasons])
    counts: dict[str, int] = {}
    for r in reasons:
        if r:
            counts[r] = counts.get(r, 0) + 1
    return Measurements(readings[keep], tracked.poses[keep], tracked.fit_error[keep],
                        tracked.markers[keep], theta[keep], counts)


def measure_rigid(theta: np.ndarray, truth: TrueRobot, scenario: Scenario,
                  rng: np.random.Generator) -> tuple[np.ndarray, TrackerMeasurement, np.ndarray]:
    """Track and read poses of the rigid mechanism placed exactly (the fast path).

    The analytic placement equals MuJoCo's exact placement (``sim.placement``); wire
    settling, bearing clearance and the wire-tension check are not simulated, so this is for many
    candidate poses at once (the ``PoseSelection`` env's pools). :func:`measure_poses` is
    the full path.

    Parameters
    ----------
    theta : ndarray, shape (n, 4)
        Physical joint angles J1, J2, J4, J5 (rad).
    truth : TrueRobot
        The robot measured.
    scenario : Scenario
        Tracker and encoder models.
    rng : numpy.random.Generator
        Tracker noise first, then encoder noise.

    Returns
    -------
    readings : ndarray, shape (n, 4)
        Encoder readings (rad).
    tracked : TrackerMeasurement
        Every pose, visible or not.
    keep : ndarray of bool, shape (n,)
        Visible and within the tracker's fit-error cut-off.
    """
    markers, bodies = true_marker_positions(theta, truth)
    tracked = measure(markers, bodies, rng, scenario.tracker)
    keep = tracked.passes_filter(scenario.tracker.cutoff_mm)
    readings = scenario.encoder.read(theta, truth.offsets, rng)
    return readings, tracked, keep


def measure_rigid_many(theta: np.ndarray, truths: list[TrueRobot], scenario: Scenario,
                       rng: np.random.Generator,
                       ) -> tuple[np.ndarray, TrackerMeasurement, np.ndarray]:
    """:func:`measure_rigid` of many robots, each at its own poses, as one batch.

    With one robot the draws, and so the result, are those of :func:`measure_rigid`.

    Parameters
    ----------
    theta : ndarray, shape (B, n, 4)
        Physical joint angles (rad), one row of poses per robot.
    truths : list of TrueRobot
        ``B`` robots.
    scenario : Scenario
        Tracker and encoder models.
    rng : numpy.random.Generator
        Tracker noise of all ``B n`` poses first, then their encoder noise.

    Returns
    -------
    readings : ndarray, shape (B, n, 4)
        Encoder readings (rad).
    tracked : TrackerMeasurement
        Every pose, visible or not, flattened robot-major (``B n`` rows).
    keep : ndarray of bool, shape (B, n)
        Visible and within the tracker's fit-error cut-off.
    """
    count, n = theta.shape[:2]
    markers, bodies = true_marker_positions_many(theta, truths)
    tracked = measure(markers.reshape(count * n, 3, 3), bodies.reshape(count * n, 4, 4), rng,
                      scenario.tracker)
    keep = tracked.passes_filter(scenario.tracker.cutoff_mm).reshape(count, n)
    offsets = np.repeat(np.stack([t.offsets for t in truths]), n, axis=0)
    readings = scenario.encoder.read(theta.reshape(count * n, 4), offsets, rng)
    return readings.reshape(count, n, 4), tracked, keep


def collect(mechanism: Mechanism, scenario: Scenario, count: int,
            workspace_rng: np.random.Generator, noise_rng: np.random.Generator,
            noise_scale: float = 1.0, batch: int | None = None,
            max_rounds: int = 50) -> Measurements:
    """Measure spread candidates in batches until ``count`` poses are kept.

    Raises
    ------
    RuntimeError
        If ``max_rounds`` rounds do not give enough poses (the message gives the counts).
    """
    size = batch or max(16, int(1.3 * count))
    return collect_rounds(
        lambda n: measure_poses(mechanism, scenario, spread_joint_angles(n, workspace_rng),
                                noise_rng, noise_scale),
        count, lambda kept: size, max_rounds)


def truth_record(scenario: Scenario, seed: int, truth: TrueRobot, noise_scale: float,
                 rejected: dict[str, dict[str, int]]) -> TruthRecord:
    """The :class:`~sim.truth_record.TruthRecord` (``truth.json``) of a simulated robot."""
    from sim.parameters import Parameters

    record = truth.to_dict()
    return TruthRecord(scenario=scenario.name, seed=int(seed), true=record["parameters"],
                       nominal=Parameters.nominal().to_dict(),
                       extra_errors={k: v for k, v in record.items() if k != "parameters"},
                       error_budget=scenario.summary(), rejected=rejected,
                       noise_scale=float(noise_scale), version=VERSION)


def simulate_pools(scenario: str | Scenario, sizes: list[int], seed: int = 0,
                   noise_scale: float = 1.0) -> tuple[list, TruthRecord]:
    """Several independent pose sets of one true robot.

    Parameters
    ----------
    scenario : str or Scenario
        ``"clean"``, ``"paper"`` or a custom :class:`~sim.scenarios.Scenario`.
    sizes : list of int
        Number of poses of each set (after all filters), e.g. ``[20, 100, 110]``.
    seed : int
        Root seed.
    noise_scale : float
        Scales every random measurement error (0: noise-free data).

    Returns
    -------
    tables : list of pandas.DataFrame
        One poses table per size (ids 0..n-1).
    truth : TruthRecord
        The ``truth.json`` record.
    """
    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    if not sizes or min(sizes) < 0 or sizes[0] < 1:
        raise ValueError(f"need at least one pose in the first set and no negative counts, "
                         f"got {sizes}")
    if not (noise_scale >= 0 and np.isfinite(noise_scale)):
        raise ValueError(f"noise scale must be a finite number >= 0, got {noise_scale}")
    truth_seq, workspace_seq, noise_seq = np.random.SeedSequence(seed).spawn(3)
    truth = sc.sample_truth(np.random.default_rng(truth_seq))
    mechanism = Mechanism(truth, sc.model_options)
    workspace_rng = np.random.default_rng(workspace_seq)
    noise_rng = np.random.default_rng(noise_seq)
    tables: list[pd.DataFrame | None] = []
    rejected: dict[str, dict[str, int]] = {}
    for k, size in enumerate(sizes):
        if size == 0:
            tables.append(None)
            continue
        part = collect(mechanism, sc, size, workspace_rng, noise_rng, noise_scale)
        tables.append(poses_table(np.arange(size), part.readings, part.poses, part.fit_error,
                                  part.markers))
        rejected[f"set{k + 1}" if len(sizes) > 2 else ("poses", "verification")[k]] = \
            part.rejected
    log.info("simulated %s poses (%s, seed %d); rejected %s", sizes, sc.name, seed, rejected)
    return tables, truth_record(sc, seed, truth, noise_scale, rejected)


def simulate(scenario: str | Scenario, n_poses: int, n_verification: int = 0, seed: int = 0,
             noise_scale: float = 1.0) -> DataSet:
    """Simulate a data set: a calibration pool and independent verification poses.

    Parameters
    ----------
    scenario : str or Scenario
        ``"clean"``, ``"paper"`` or a custom :class:`~sim.scenarios.Scenario`.
    n_poses : int
        Calibration pool size (after all filters).
    n_verification : int
        Independent verification poses of the same robot.
    seed : int
        Root seed.
    noise_scale : float
        Scales every random measurement error (0: noise-free data).

    Returns
    -------
    DataSet
        With ``truth`` set.
    """
    if n_poses < 1 or n_verification < 0:
        raise ValueError(f"need at least one pose and no negative counts, got poses={n_poses}, "
                         f"verification={n_verification}")
    (poses, verification), record = simulate_pools(scenario, [n_poses, n_verification], seed,
                                                   noise_scale)
    return DataSet(poses, verification, record)


def raw_fit_errors(scenario: str | Scenario, n_poses: int, seed: int = 0,
                   noise_scale: float = 1.0) -> np.ndarray:
    """Tracker fit errors (mm) of ``n_poses`` visible poses *before* the cut-off filter.

    The paper's reported spread (about 0.1-1.5 mm, mean 0.23 mm) is of this quantity.
    """
    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    truth_seq, workspace_seq, noise_seq = np.random.SeedSequence(seed).spawn(3)
    truth = sc.sample_truth(np.random.default_rng(truth_seq))
    mechanism = Mechanism(truth, sc.model_options)
    commanded = spread_joint_angles(int(1.2 * n_poses) + 10, np.random.default_rng(workspace_seq))
    placement = mechanism.place_exact(commanded)
    body, _ = rigid_fit(truth.markers, placement.markers)
    tracked = measure(placement.markers, body, np.random.default_rng(noise_seq), sc.tracker,
                      noise_scale)
    errors = tracked.fit_error[tracked.visible]
    if errors.size < n_poses:
        raise RuntimeError(f"only {errors.size} visible poses of {commanded.shape[0]}")
    return errors[:n_poses]
