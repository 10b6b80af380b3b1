"""Joint limits of QTrobot in the project's joint order, from a model or the installed description."""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.robot import QT_JOINT_NAMES

#: QTrobot URDF joint limits (deg, QT_JOINT_NAMES order), used only while the
#: robot-model loaders cannot be imported.
_URDF_V1_LIMITS_DEG = np.array([[-60.0, 60.0], [-15.0, 25.0], [-140.0, 140.0], [-75.0, 7.0],
                                [-90.0, -7.0], [-140.0, 140.0], [-75.0, 7.0], [-90.0, -7.0]])


def joint_limits(model: Any = None, joint_names: tuple[str, ...] = QT_JOINT_NAMES) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` in radians, ordered like ``joint_names``.

    Args:
        model: anything with ``joint_names``, ``lower``, ``upper`` (a RobotModel or
            JointLimits); default: ``retarget.robot.load_limits("v1")``.
    """
    if model is None:
        try:
            from retarget.robot import load_limits  # type: ignore[attr-defined]
        except ImportError:
            names = QT_JOINT_NAMES
            lower, upper = np.radians(_URDF_V1_LIMITS_DEG[:, 0]), np.radians(_URDF_V1_LIMITS_DEG[:, 1])
        else:
            model = load_limits("v1")
    if model is not None:
        names = tuple(model.joint_names if hasattr(model, "joint_names") else model.names)
        lower, upper = np.asarray(model.lower, float), np.asarray(model.upper, float)
    idx = [names.index(n) for n in joint_names]
    return lower[idx].copy(), upper[idx].copy()
