"""What ``retarget play|live|record|robot`` share for ``--robot qtrobot-v3`` (connect, report, close)."""

from __future__ import annotations

import argparse
from typing import Any

from retarget.backends.qtrobot_v3.backend import V3Robot
from retarget.backends.qtrobot_v3.sdk import connect, sdk_version
from retarget.backends.ros.safety import SendChecker
from retarget.robot import QT_JOINT_NAMES


def open_robot(args: argparse.Namespace, limits: Any, *, calibration: Any = None, rate_hz: float = 30.0,
               max_velocity_scale: float | None = None, verbose: bool = True) -> Any:
    """A :class:`~retarget.backends.qtrobot_v3.backend.V3Robot` from ``--endpoint``/``--serial``,
    with its first joint state received; prints what the robot reports (``verbose``)."""
    timeout = float(getattr(args, "connect_timeout", None) or 5.0)
    client = connect(getattr(args, "endpoint", None), getattr(args, "serial", None), timeout_s=timeout)
    try:
        robot = V3Robot(client, limits=limits, calibration=calibration, control_rate_hz=rate_hz,
                        max_velocity_scale=max_velocity_scale, connect_timeout=timeout)
    except BaseException:
        client.close()
        raise
    try:
        robot.wait_for_state()
    except BaseException:
        robot.close()
        raise
    if verbose:
        where = getattr(args, "endpoint", None) or f"serial {args.serial}"
        print(f"qtrobot-v3: {client.robot_id or '?'} at {where} (hub SDK {client.sdk_version or '?'}, "
              f"client luxai-robot {sdk_version()})")
        for line in robot.calibration_notes:
            print(f"qtrobot-v3: {line}")
    return robot


def connect_client(args: argparse.Namespace) -> Any:
    """A connected SDK client from ``--endpoint``/``--serial`` (for list/record/measure)."""
    return connect(getattr(args, "endpoint", None), getattr(args, "serial", None),
                   timeout_s=float(getattr(args, "connect_timeout", None) or 5.0))


def robot_limits_problem(path: Any, limits: Any) -> str | None:
    """One line if ``path``'s frames leave ``limits`` (the robot's narrowed ones) or move faster, else None."""
    import numpy as np


    p = path.reordered(QT_JOINT_NAMES)
    check = SendChecker(limits, None).check(p.positions, np.asarray(p.times, dtype=float), what="frame")
    return None if check.ok else check.problem
