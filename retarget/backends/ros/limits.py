"""Joint limits every command to the robot is checked against (radians, ``QT_JOINT_NAMES`` order).

They are the chosen robot's limits (:attr:`retarget.robot.Robot.limits`, one source for the
whole project); ``CommandLimits`` is that type, kept as the name the ROS code uses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from retarget.robot import QT_JOINT_NAMES
from solvers.robot_model import JointLimits as CommandLimits

if TYPE_CHECKING:
    from retarget.robot import Robot

__all__ = ["CommandLimits", "command_limits"]


def command_limits(robot: Robot) -> CommandLimits:
    """``robot``'s limits in ``QT_JOINT_NAMES`` order."""
    return robot.limits.reordered(QT_JOINT_NAMES)
