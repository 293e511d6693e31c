"""Relative joint encoders on the joints: offset, eccentricity, backlash, resolution.

Readings in rad (files: degrees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Counts per revolution of the default encoder (after quadrature): 0.018 deg per count.
COUNTS_PER_REVOLUTION = 20_000


@dataclass(frozen=True)
class EncoderModel:
    """Encoders on J1, J2, J4, J5.

    A reading is ``theta - offset + eccentricity * sin(theta) + backlash``, rounded to the
    resolution. Relative encoders are zeroed at power-up near the zero configuration, so
    ``offset`` (a chain parameter, about a degree) is what calibration identifies; the
    eccentricity term (a disc mounted off its shaft's centre reads a once-per-revolution
    sinusoid, here with its zero at the zero configuration) is not in any model.

    Attributes
    ----------
    resolution_deg : float
        Angle of one count (deg); readings are rounded to it.
    backlash_deg : float
        Full backlash (deg): each reading is off by +-backlash/2, the sign drawn per pose and
        joint (the side the joint last approached from).
    eccentricity_deg : float
        Amplitude of the once-per-revolution eccentricity error (deg).
    """

    resolution_deg: float = 360.0 / COUNTS_PER_REVOLUTION
    backlash_deg: float = 0.0
    eccentricity_deg: float = 0.0

    def read(self, theta: np.ndarray, offsets: np.ndarray, rng: np.random.Generator,
             noise_scale: float = 1.0) -> np.ndarray:
        """Encoder readings of physical angles.

        Parameters
        ----------
        theta : ndarray, shape (n, 4)
            Physical joint angles (rad).
        offsets : ndarray, shape (4,)
            True encoder offsets (rad).
        rng : numpy.random.Generator
            Draws the backlash sides.
        noise_scale : float
            Scales resolution and backlash; 0 gives exact readings.

        Returns
        -------
        ndarray, shape (n, 4)
            Readings (rad).
        """
        theta = np.asarray(theta, dtype=float)
        reading = theta - offsets + np.radians(self.eccentricity_deg) * np.sin(theta)
        sides = rng.choice([-1.0, 1.0], size=reading.shape)
        reading = reading + sides * 0.5 * np.radians(self.backlash_deg) * noise_scale
        step = np.radians(self.resolution_deg) * noise_scale
        if step > 0:
            reading = np.round(reading / step) * step
        return reading
