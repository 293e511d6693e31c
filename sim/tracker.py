"""A Polaris-like optical tracker: noisy markers, measurement volume, rigid-body fit, filter.

Markers are measured in the camera (tracker) frame, whose z axis points back from the
camera: the scene is at negative z, and z is the depth axis. Noise per marker is Gaussian
with a lateral and a larger depth standard deviation, both growing linearly with distance
from the camera; with a small probability a marker is an outlier (seen off angle) with a
larger error. A marker outside the measurement volume, or facing away, makes the pose
missing, as on the real device.

The pose is recovered as the camera does it: a least-squares rigid fit (Kabsch) of the tool
definition to the measured markers. The RMS distance between fitted definition and measured
markers is the per-pose fit error (NDI's "Error" column); poses above the cut-off are
dropped before selection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.transforms import homogeneous
from sim.truth import TOOL_DEFINITION

#: The paper's fit-error cut-off (mm).
DEFAULT_CUTOFF_MM = 0.30
#: Mean fit error of three markers with isotropic per-axis noise sigma is this * sigma:
#: RSS / sigma^2 ~ chi2(3N - 6 = 3), error = sqrt(RSS / 3).
THREE_MARKER_FIT_FACTOR = float(2.0 * np.sqrt(2.0 / np.pi) / np.sqrt(3.0))


@dataclass(frozen=True)
class TrackerModel:
    """Noise model and measurement volume of the tracker.

    Attributes
    ----------
    sigma_lateral_mm, sigma_depth_mm : float
        Per-axis noise std across and along the camera's depth axis at ``reference_mm``.
    reference_mm : float
        Distance at which the sigmas hold; they scale linearly with distance.
    outlier_probability : float
        Chance that a marker is an outlier.
    outlier_sigma_mm : float
        Extra isotropic noise std of an outlier marker.
    depth_range_mm : tuple of float
        Nearest and farthest depth measured (mm, positive).
    half_angle_deg : float
        Half opening angle of the measurement pyramid.
    max_view_angle_deg : float
        A marker whose normal is further than this from the line of sight is hidden.
    cutoff_mm : float
        Fit-error filter threshold.
    """

    sigma_lateral_mm: float = 0.05
    sigma_depth_mm: float = 0.13
    reference_mm: float = 1500.0
    outlier_probability: float = 0.03
    outlier_sigma_mm: float = 0.9
    depth_range_mm: tuple[float, float] = (950.0, 2400.0)
    half_angle_deg: float = 28.0
    max_view_angle_deg: float = 75.0
    cutoff_mm: float = DEFAULT_CUTOFF_MM


@dataclass
class TrackerMeasurement:
    """What the tracker reports for ``n`` poses.

    Attributes
    ----------
    poses : ndarray, shape (n, 4, 4)
        Fitted marker-body poses (mm); NaN where missing.
    fit_error : ndarray, shape (n,)
        RMS fit residual (mm); NaN where missing.
    markers : ndarray, shape (n, 3, 3)
        Measured marker positions (mm).
    visible : ndarray of bool, shape (n,)
        False where a marker was outside the volume or hidden.
    """

    poses: np.ndarray
    fit_error: np.ndarray
    markers: np.ndarray
    visible: np.ndarray

    def passes_filter(self, cutoff_mm: float = DEFAULT_CUTOFF_MM) -> np.ndarray:
        """Visible poses whose fit error is at most ``cutoff_mm``."""
        return self.visible & (np.nan_to_num(self.fit_error, nan=np.inf) <= cutoff_mm)


def rigid_fit(definition: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms mapping ``definition`` onto measured markers (Kabsch).

    Parameters
    ----------
    definition : ndarray, shape (m, 3)
        Marker positions in the body frame (mm).
    measured : ndarray, shape (n, m, 3)
        Measured marker positions (mm).

    Returns
    -------
    poses : ndarray, shape (n, 4, 4)
        ``measured ~ R @ definition + t``.
    rms : ndarray, shape (n,)
        RMS distance between fitted and measured markers (mm).
    """
    c_def = definition.mean(axis=0)
    c_meas = measured.mean(axis=1)
    a = definition - c_def
    b = measured - c_meas[:, None, :]
    h = np.einsum("mi,nmj->nij", a, b)
    u, _, vt = np.linalg.svd(h)
    det = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    fix = np.ones((measured.shape[0], 3))
    fix[:, 2] = det
    R = np.swapaxes(vt, 1, 2) @ (fix[:, :, None] * np.swapaxes(u, 1, 2))
    t = c_meas - np.einsum("nij,j->ni", R, c_def)
    fitted = np.einsum("nij,mj->nmi", R, definition) + t[:, None, :]
    rms = np.sqrt(np.mean(np.sum((fitted - measured) ** 2, axis=2), axis=1))
    return homogeneous(R, t), rms


def in_volume(points: np.ndarray, model: TrackerModel) -> np.ndarray:
    """Whether points ``(..., 3)`` (tracker frame, mm) lie in the measurement pyramid."""
    depth = -points[..., 2]
    lateral = np.maximum(np.abs(points[..., 0]), np.abs(points[..., 1]))
    near, far = model.depth_range_mm
    return (depth >= near) & (depth <= far) & (
        lateral <= np.tan(np.radians(model.half_angle_deg)) * depth)


def measure(markers: np.ndarray, body_poses: np.ndarray, rng: np.random.Generator,
            model: TrackerModel | None = None, noise_scale: float = 1.0,
            definition: np.ndarray = TOOL_DEFINITION) -> TrackerMeasurement:
    """Simulate the tracker on true marker positions.

    Parameters
    ----------
    markers : ndarray, shape (n, 3, 3)
        True marker positions in the tracker frame (mm).
    body_poses : ndarray, shape (n, 4, 4)
        True marker-body poses (for the markers' facing direction).
    rng : numpy.random.Generator
        The only source of randomness (always draws the same amount, whatever the scale).
    model : TrackerModel, optional
        Noise and volume (default: ``TrackerModel()``).
    noise_scale : float
        Scales every random error (noise and outliers); 0 gives exact markers.
    definition : ndarray, shape (3, 3)
        The tool definition the fit uses (mm, body frame).

    Returns
    -------
    TrackerMeasurement
    """
    model = model or TrackerModel()
    n = markers.shape[0]
    distance = np.linalg.norm(markers, axis=2)
    scale = distance / model.reference_mm
    sigma = np.array([model.sigma_lateral_mm, model.sigma_lateral_mm, model.sigma_depth_mm])
    noise = rng.standard_normal((n, 3, 3)) * sigma * scale[:, :, None]
    outlier = rng.random((n, 3)) < model.outlier_probability
    noise += outlier[:, :, None] * rng.standard_normal((n, 3, 3)) * model.outlier_sigma_mm
    measured = markers + noise_scale * noise
    placed = np.all(np.isfinite(markers), axis=(1, 2))    # rejected placements are NaN
    normal = -body_poses[:, :3, 1]              # markers face the body's -y axis
    to_camera = -markers / distance[:, :, None]
    with np.errstate(invalid="ignore"):
        facing = np.einsum("ni,nmi->nm", normal, to_camera) >= np.cos(
            np.radians(model.max_view_angle_deg))
        visible = placed & np.all(in_volume(markers, model) & facing, axis=1)
    poses = np.full((n, 4, 4), np.nan)
    rms = np.full(n, np.nan)
    if visible.any():
        poses[visible], rms[visible] = rigid_fit(definition, measured[visible])
    return TrackerMeasurement(poses, rms, measured, visible)
