"""Position limits of QTrobot as ``(lower, upper)`` arrays in a chosen joint order.

A thin adapter over the one limits type, :class:`solvers.robot_model.JointLimits`,
and its one loader, :func:`retarget.robot.load_limits`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.robot import QT_JOINT_NAMES, load_limits


def joint_limits(model: Any = None, joint_names: tuple[str, ...] = QT_JOINT_NAMES) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` in radians, ordered like ``joint_names`` (fresh, writable arrays).

    Args:
        model: anything with ``joint_names`` or ``names``, ``lower``, ``upper`` (a
            RobotModel or JointLimits); default: ``retarget.robot.load_limits()`` (the
            active robot profile's).
    """
    if model is None:
        model = load_limits()
    names = tuple(model.joint_names if hasattr(model, "joint_names") else model.names)
    idx = [names.index(n) for n in joint_names]
    return np.asarray(model.lower, float)[idx].copy(), np.asarray(model.upper, float)[idx].copy()
