"""The V3 robot's own motor table (``robot.motor.list()``) as joint limits, a limits file and a calibration note.

The hub reports per motor ``position_min``, ``position_max``, ``position_home``, ``velocity_max``
(degrees, deg/s), ``calibration_offset`` (degrees) and ``overload_threshold``. Positions on V3's
wire (commands, joint states, the range above) are the hub's own calibrated joint angles: the
hub applies ``calibration_offset`` itself between its servos and the wire. So this project never
adds that offset again; a ``--calibration`` file whose zero offsets would shift the same joints a
second time is refused (:func:`check_calibration`).

Limits used on V3 are never looser than either source: the chosen profile's (``--robot-variant``,
``--limits``) and the robot's own table, intersected per joint in model angles (:func:`robot_limits`).
The robot reports no acceleration limit: the profile's stays.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.robot import QT_JOINT_NAMES
from retarget.backends.qtrobot_v3.sdk import rpc
from solvers.robot_model import JointLimits


@dataclass(frozen=True)
class MotorInfo:
    """One motor as the robot reports it (degrees, deg/s)."""

    name: str
    part: str
    position_min: float
    position_max: float
    position_home: float
    velocity_max: float
    calibration_offset: float


@dataclass(frozen=True)
class MotorTable:
    """The eight QTrobot joints of ``motor.list()``, validated (``QT_JOINT_NAMES`` order)."""

    motors: tuple[MotorInfo, ...]
    robot_id: str | None = None

    @classmethod
    def parse(cls, table: Any, robot_id: str | None = None) -> "MotorTable":
        """InputError naming the motor and field if the robot's table is unusable."""
        where = f"motor.list() of {robot_id or 'the robot'}"
        if not isinstance(table, Mapping):
            raise InputError(f"{where}: expected a mapping of motor names, got {type(table).__name__}")
        missing = [n for n in QT_JOINT_NAMES if n not in table]
        if missing:
            raise InputError(f"{where}: lacks motors {', '.join(missing)}")
        out = []
        for name in QT_JOINT_NAMES:
            m = table[name]
            if not isinstance(m, Mapping):
                raise InputError(f"{where}: {name} is not a mapping")
            values = {}
            for key in ("position_min", "position_max", "position_home", "velocity_max", "calibration_offset"):
                v = m.get(key, 0.0 if key == "calibration_offset" else None)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise InputError(f"{where}: {name}.{key} is {v!r}, not a finite number")
                values[key] = float(v)
            if not values["position_min"] < values["position_max"]:
                raise InputError(f"{where}: {name} position_min {values['position_min']:g} is not below "
                                 f"position_max {values['position_max']:g}")
            if not values["velocity_max"] > 0:
                raise InputError(f"{where}: {name}.velocity_max {values['velocity_max']:g} must be > 0")
            if not values["position_min"] <= values["position_home"] <= values["position_max"]:
                raise InputError(f"{where}: {name}.position_home {values['position_home']:g} outside its range")
            out.append(MotorInfo(name, str(m.get("part", "")), **values))
        return cls(tuple(out), robot_id)

    def array(self, key: str) -> np.ndarray:
        """One field for every joint (degrees or deg/s), ``QT_JOINT_NAMES`` order."""
        return np.array([getattr(m, key) for m in self.motors], dtype=float)

    def offsets_deg(self) -> dict[str, float]:
        return {m.name: m.calibration_offset for m in self.motors}


def read_table(client: Any) -> MotorTable:
    """``client.motor.list()``, validated."""
    return MotorTable.parse(rpc("motor.list()", client.motor.list), getattr(client, "robot_id", None))


def robot_limits(base: Any, table: MotorTable, zero_offset_rad: np.ndarray) -> Any:
    """``base`` (a JointLimits, ``QT_JOINT_NAMES`` order, model angles) narrowed to the robot's table.

    The table is in wire angles; model = wire - ``zero_offset_rad`` (the calibration file's, zero
    without one). InputError if a joint's two ranges do not overlap."""
    base = base.reordered(QT_JOINT_NAMES)
    lo = np.radians(table.array("position_min")) - zero_offset_rad
    hi = np.radians(table.array("position_max")) - zero_offset_rad
    lower, upper = np.maximum(base.lower, lo), np.minimum(base.upper, hi)
    for i, name in enumerate(QT_JOINT_NAMES):
        if not lower[i] < upper[i]:
            raise InputError(f"{name}: the robot's range [{math.degrees(lo[i]):.1f}, {math.degrees(hi[i]):.1f}] deg "
                             f"and the profile's [{math.degrees(base.lower[i]):.1f}, {math.degrees(base.upper[i]):.1f}] "
                             "deg do not overlap")
    velocity = np.minimum(base.velocity, np.radians(table.array("velocity_max")))
    return JointLimits(QT_JOINT_NAMES, lower, upper, velocity, base.acceleration)


def check_calibration(table: MotorTable, zero_offset_rad: np.ndarray, source: str | None) -> list[str]:
    """Lines describing the robot's own calibration; InputError if a file would apply it twice.

    A joint the robot already calibrates (``calibration_offset != 0``) may not get a zero offset
    from ``--calibration`` too: the V3 wire carries calibrated angles."""
    offsets = table.array("calibration_offset")
    ours = np.degrees(np.asarray(zero_offset_rad, dtype=float))
    twice = [n for n, a, b in zip(QT_JOINT_NAMES, offsets, ours) if abs(a) > 1e-9 and abs(b) > 1e-9]
    if twice:
        raise InputError(f"{source or 'the calibration file'} sets zero offsets for {', '.join(twice)}, which the "
                         "robot already corrects itself (motor.list() calibration_offset); its positions are "
                         "calibrated angles: drop those offsets from the file")
    set_ = {n: round(float(o), 3) for n, o in zip(QT_JOINT_NAMES, offsets) if abs(o) > 1e-9}
    lines = ["robot calibration offsets (applied by the robot, not again here): "
             + (", ".join(f"{n} {o:+g} deg" for n, o in set_.items()) if set_ else "none")]
    if np.any(np.abs(ours) > 1e-9):
        lines.append(f"calibration file {source}: zero offsets applied on the wire for "
                     + ", ".join(n for n, b in zip(QT_JOINT_NAMES, ours) if abs(b) > 1e-9))
    return lines


def limits_yaml(table: MotorTable, *, sdk: str | None = None, endpoint: str | None = None) -> str:
    """A partial limits YAML for ``retarget --limits FILE``: the robot's ranges and top speeds.

    Written in the robot's wire angles, which are model angles unless a calibration file adds
    zero offsets (then re-read the table with that file: ``robot_limits`` does it on every run)."""
    lines = [f"# Read from QTrobot V3 {table.robot_id or ''} by `retarget robot measure-limits --robot qtrobot-v3`"
             + (f" ({endpoint})" if endpoint else "") + f", {time.strftime('%Y-%m-%d %H:%M:%S')}.",
             "# lower/upper: the robot's position_min/position_max; velocity: its velocity_max (motor.list()).",
             "# The robot reports no acceleration limit: the profile's stays.",
             "# calibration_offset (applied by the robot itself, not a limit): "
             + ", ".join(f"{m.name} {m.calibration_offset:+g}" for m in table.motors),
             *( [f"# luxai-robot {sdk}"] if sdk else []),
             "units: degrees", "joints:"]
    for m in table.motors:
        lines.append(f"  {m.name}: {{lower: {m.position_min:.3f}, upper: {m.position_max:.3f}, "
                     f"velocity: {m.velocity_max:.3f}}}")
    return "\n".join(lines) + "\n"
