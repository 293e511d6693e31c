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
        from study.identification.serial_model import measured_setup

        offset = None if tool_offset is None else tuple(float(v) for v in tool_offset)
        self.seen, self.model, self.collision = measured_setup(robot, base, tool, offset, measure)
        self.measure = measure
        self.rows = 6 if measure == "pose" else 3
        self.n_joints = self.seen.chain.n_joints
        limits = self.seen.chain.limits
        self._lo, self._span = limits[:, 0], limits[:, 1] - limits[:, 0]

    def normalise(self, q: np.ndarray) -> np.ndarray:
        """Joint values mapped to [-1, 1] over the limits (float32)."""
        return np.clip(2.0 * (q - self._lo) / self._span - 1.0, -1.0, 1.0).astype(np.float32)

    def feasible_poses(self, n: int, seed: int, scenario: Scenario) -> np.ndarray:
        """``n`` random joint values ``(n, J)`` worth commanding (probes, generic poses).

        Free of self-collision, and seen by the tracker on the nominal robot.
        """
        from sim.serial.measure import collect_serial

        rng = np.random.default_rng(seed)
        return collect_serial(self.seen, np.zeros(self.seen.n_errors), n, scenario,
                              self.measure, rng, collision=self.collision).q

    def expected(self) -> np.ndarray:
        """The error budget's std per base parameter (m, rad): the ``expected`` scaling."""
        from sim.serial.measure import ErrorBudget

        return ErrorBudget().std_of(self.seen.is_length[self.model.kept])

    def new_robot(self, scenario: Scenario, rng: np.random.Generator) -> None:
        """Draw the episode's true robot."""
        from sim.serial.measure import ErrorBudget, SerialMeasurements

        self.scenario = scenario
        self.truth = ErrorBudget().sample(self.seen, rng)
        empty = np.zeros((0, self.n_joints))
        self.pool = SerialMeasurements(empty, empty.copy(), np.zeros((0, 4, 4)))

    def draw(self, pool_size: int, scenario: Scenario, conventions: Conventions,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A new true robot and pool: ``(joint values (n, J), blocks (n, rows, rank))``."""
        from sim.serial.measure import collect_serial

        self.new_robot(scenario, rng)
        self.pool = collect_serial(self.seen, self.truth, pool_size, scenario, self.measure,
                                   rng, collision=self.collision)
        return self.pool.q, self.model.convention_blocks(self.pool.readings, conventions,
                                                         self.expected())

    def measure_one(self, q: np.ndarray, conventions: Conventions, rng: np.random.Generator,
                    ) -> tuple[str, np.ndarray | None]:
        """Command one pose ``(J,)``: ``(rejection reason or "", its block or None)``.

        A measured pose joins :attr:`pool` (what :meth:`score` calibrates on).
        """
        from sim.serial.measure import SerialMeasurements, measure_serial

        if self.collision is not None and self.collision.colliding(q[None])[0]:
            return "self-collision", None
        got = measure_serial(self.seen, self.truth, q[None], self.scenario, self.measure, rng)
        if got.q.shape[0] == 0:
            return "not visible to the tracker", None
        self.pool = SerialMeasurements(*(np.concatenate([getattr(self.pool, f),
                                                         getattr(got, f)])
                                         for f in ("q", "readings", "measured")))
        return "", self.model.convention_blocks(got.readings, conventions, self.expected())[0]

    def score(self, chosen: list[int], verification: int, failure_penalty: float,
              rng: np.random.Generator) -> dict[str, Any]:
        """Calibrate on the chosen poses; verification RMS and true accuracy (mm, deg)."""
        from sim.errors import RankDeficientError
        from sim.serial.measure import collect_serial
        from sim.transforms import pose_error
        from study.calibration.serial_fit import calibrate_serial, pose_rms

        ids = sorted(chosen)
        try:
            fit = calibrate_serial(self.model, self.pool.readings[ids], self.pool.measured[ids])
        except RankDeficientError:
            return {"calibrated": False, "true_translation_mm": float(failure_penalty),
                    "true_rotation_deg": 0.0, "verification_translation_mm": 0.0}
        grid = self.seen.sample_joints(128, rng)
        true = pose_error(self.seen.forward(grid, fit.errors), self.seen.forward(grid,
                                                                               self.truth))
        true_mm, true_deg = pose_rms(true)
        out = {"calibrated": True, "true_translation_mm": true_mm,
               "true_rotation_deg": true_deg, "verification_translation_mm": 0.0}
        if verification:
            ver = collect_serial(self.seen, self.truth, verification, self.scenario,
                                 self.measure, rng, collision=self.collision)
            gap = pose_error(self.seen.forward(ver.readings, fit.errors), ver.measured)
            out["verification_translation_mm"] = pose_rms(gap[:, :3])[0]
        return out
