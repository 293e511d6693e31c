"""Episodes on a serial robot from URDF or MJCF for ``PoseSelection-v1`` (``robot=``).

Each episode: a true robot (:class:`sim.serial.measure.ErrorBudget`), a pool of poses the
tracker sees and that do not self-collide, their blocks at the encoder readings (the base
parameters, under the env's conventions), and at the end a calibration of the chosen poses
scored against the truth: verification RMS on fresh poses and true accuracy on random poses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.scenarios import Scenario
from study.identification.conventions import Conventions

MM = 1000.0


class SerialPools:
    """Draws pools of a serial robot and scores calibrations of chosen poses.

    Parameters
    ----------
    robot, base, tool : str
        The robot file and its frames.
    measure : {"pose", "position"}
    tool_offset : sequence of float, optional
        The measured point in the tool frame (m).
    """

    def __init__(self, robot: str, base: str, tool: str, measure: str = "pose",
                 tool_offset: Any = None) -> None:
        from study.experiments.serial_trials import _setup

        offset = None if tool_offset is None else tuple(float(v) for v in tool_offset)
        self.seen, self.model, self.collision = _setup(robot, base, tool, offset, measure)
        self.measure = measure
        self.rows = 6 if measure == "pose" else 3
        self.n_joints = self.seen.chain.n_joints
        limits = self.seen.chain.limits
        self._lo, self._span = limits[:, 0], limits[:, 1] - limits[:, 0]

    def normalise(self, q: np.ndarray) -> np.ndarray:
        """Joint values mapped to [-1, 1] over the limits (float32)."""
        return np.clip(2.0 * (q - self._lo) / self._span - 1.0, -1.0, 1.0).astype(np.float32)

    def draw(self, pool_size: int, scenario: Scenario, conventions: Conventions,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A new true robot and pool: ``(joint values (n, J), blocks (n, rows, rank))``."""
        from sim.serial.measure import ErrorBudget, collect_serial

        self.scenario = scenario
        self.truth = ErrorBudget().sample(self.seen, rng)
        self.pool = collect_serial(self.seen, self.truth, pool_size, scenario, self.measure,
                                   rng, collision=self.collision)
        length = self.seen.is_length[self.model.kept]
        expected = np.where(length, ErrorBudget().length_mm / MM,
                            np.radians(ErrorBudget().angle_deg))
        return self.pool.q, self.model.convention_blocks(self.pool.readings, conventions,
                                                         expected)

    def score(self, chosen: list[int], verification: int, failure_penalty: float,
              rng: np.random.Generator) -> dict[str, Any]:
        """Calibrate on the chosen poses; verification RMS and true accuracy (mm, deg)."""
        from sim.errors import RankDeficientError
        from sim.serial.measure import collect_serial
        from sim.transforms import pose_error
        from study.calibration.serial_fit import calibrate_serial

        ids = sorted(chosen)
        try:
            fit = calibrate_serial(self.model, self.pool.readings[ids], self.pool.measured[ids])
        except RankDeficientError:
            return {"calibrated": False, "true_translation_mm": float(failure_penalty),
                    "true_rotation_deg": 0.0, "verification_translation_mm": 0.0}
        grid = self.seen.sample_joints(128, rng)
        true = pose_error(self.seen.forward(grid, fit.errors), self.seen.forward(grid,
                                                                               self.truth))
        out = {"calibrated": True,
               "true_translation_mm": float(np.sqrt(np.mean(np.sum(true[:, :3] ** 2, 1)))) * MM,
               "true_rotation_deg": float(np.degrees(np.sqrt(np.mean(np.sum(true[:, 3:] ** 2,
                                                                             1))))),
               "verification_translation_mm": 0.0}
        if verification:
            ver = collect_serial(self.seen, self.truth, verification, self.scenario,
                                 self.measure, rng, collision=self.collision)
            gap = pose_error(self.seen.forward(ver.readings, fit.errors), ver.measured)
            out["verification_translation_mm"] = float(np.sqrt(np.mean(np.sum(
                gap[:, :3] ** 2, 1)))) * MM
        return out
