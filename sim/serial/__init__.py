"""Serial robots from URDF or MJCF: the chain, its error model, a loader.

``load_robot(path, base, tool)`` gives a :class:`SerialRobot` (forward kinematics and the
Jacobian over ``6 (J + 1)`` frame errors, SI units); :class:`SerialChain` is the nominal
chain as loaded.
"""

from sim.serial.robot import COMPONENTS, SerialRobot, load_robot
from sim.serial.spec import Joint, SerialChain

__all__ = ["COMPONENTS", "Joint", "SerialChain", "SerialRobot", "load_robot"]
