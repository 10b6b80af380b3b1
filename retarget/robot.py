"""QTrobot as this project uses it: joint order, parts, and where its description lives."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The project's canonical joint order for every JointPath of QTrobot.
QT_JOINT_NAMES: tuple[str, ...] = (
    "HeadYaw",
    "HeadPitch",
    "RightShoulderPitch",
    "RightShoulderRoll",
    "RightElbowRoll",
    "LeftShoulderPitch",
    "LeftShoulderRoll",
    "LeftElbowRoll",
)

#: Joint order of each command part, as QTrobot's controllers take them.
QT_PARTS: dict[str, tuple[str, ...]] = {
    "head": ("HeadYaw", "HeadPitch"),
    "right_arm": ("RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll"),
    "left_arm": ("LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll"),
}


def description_dir() -> Path:
    """Folder of the installed robot description (URDF, limits, collision data)."""
    return Path(str(resources.files("robots.qtrobot_urdf")))
