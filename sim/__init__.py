"""The simulated robot and its measurement.

Its parameters, the true robot, MuJoCo placement, encoders, tracker and data sets, and the
robot interface every robot is simulated through (:mod:`sim.robots`). ``sim`` never imports
``study``.

The names below are the public API (imported on first use). ``simulate`` is not among
them: it would clash with the module :mod:`sim.simulate` (use
``from sim.simulate import simulate``).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

# MuJoCo picks its OpenGL backend when it is first imported: without a display, choose the
# headless EGL one unless the user chose (render() otherwise fails with mujoco.FatalError)
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from sim.lazy_exports import lazy_exports

_EXPORTS = {
    "CalibrationModel": "sim.parameters", "Parameters": "sim.parameters",
    "get_model": "sim.parameters",
    "forward_kinematics": "sim.kinematics", "pose_and_jacobian": "sim.kinematics",
    "JOINT_RANGES": "sim.kinematics",
    "TrueRobot": "sim.truth",
    "Scenario": "sim.scenarios", "get_scenario": "sim.scenarios",
    "Mechanism": "sim.placement",
    "simulate_pools": "sim.simulate",
    "measure_poses": "sim.simulate",
    "DataSet": "sim.dataset", "load_dataset": "sim.dataset", "write_dataset": "sim.dataset",
    "encoder_angles": "sim.dataset", "measured_poses": "sim.dataset",
    "DataSetRobot": "sim.dataset", "PLATFORM": "sim.dataset",
    "SerialDataRobot": "sim.serial.dataset", "simulate_serial": "sim.serial.simulate",
    "SimulatedRobot": "sim.robots", "PlatformArm": "sim.robots",
    "simulated_robot": "sim.robots", "TrackedArm": "sim.serial.measure",
    "TruthRecord": "sim.truth_record",
    "render_image": "sim.render",
    "PosecalError": "sim.errors", "InputError": "sim.errors",
    "RankDeficientError": "sim.errors",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from sim.dataset import (
        PLATFORM,
        DataSet,
        DataSetRobot,
        encoder_angles,
        load_dataset,
        measured_poses,
        write_dataset,
    )
    from sim.errors import InputError, PosecalError, RankDeficientError
    from sim.kinematics import JOINT_RANGES, forward_kinematics, pose_and_jacobian
    from sim.parameters import CalibrationModel, Parameters, get_model
    from sim.placement import Mechanism
    from sim.render import render_image
    from sim.robots import PlatformArm, SimulatedRobot, simulated_robot
    from sim.scenarios import Scenario, get_scenario
    from sim.serial.dataset import SerialDataRobot
    from sim.serial.measure import TrackedArm
    from sim.serial.simulate import simulate_serial
    from sim.simulate import measure_poses, simulate_pools
    from sim.truth import TrueRobot
    from sim.truth_record import TruthRecord
