"""QTrobot V3 as the player's robot: :class:`V3Robot` over LuxAI's SDK (a thin transport).

The same interface as :class:`retarget.backends.ros.backend.RosRobot` offers
:func:`retarget.backends.ros.player.play` and ``retarget live``: ``read()`` (model radians,
``QT_JOINT_NAMES`` order), ``command(q)``, ``hold()``, ``tick()``, ``time_s``, ``now()``,
``state_age_s()``, ``home()``, ``set_control_mode()``, ``set_velocity()``, ``close()``.
What it does on the wire, and nothing more:

- connect (the caller passes a connected SDK client, :func:`retarget.backends.qtrobot_v3.sdk.connect`);
- send a checked command: every command passes the ROS backend's
  :class:`~retarget.backends.ros.backend.CommandGuard` (finite, within the limits, optionally
  step-bounded) in model angles, then :class:`~retarget.backends.ros.backend.WireCalibration`
  (reading = model + zero offset), then goes out through the SDK's joint command writer as
  position (deg) and velocity (deg/s: the larger of the step from the previous command and the
  distance from the latest reading, over one control period, within the joint's limit: the servo
  arrives as the next command is due and makes up any lag);
- read joint states (the SDK's state stream, its own rate; age on our monotonic clock) and
  motor errors (the SDK's error stream): any error flag latches a fault; from then on nothing
  more is sent and :meth:`tick` raises :class:`~retarget.execution.tracking.StopMotion`, which
  stops ``play``'s loop like its watchdog does.

The limits are the caller's (the profile's) narrowed to the robot's own motor table
(:func:`retarget.backends.qtrobot_v3.profile.robot_limits`): never looser than either.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.robot import QT_JOINT_NAMES, QT_PARTS
from retarget.backends.ros.backend import ALL_PARTS, CommandGuard, RobotConnectionError, WireCalibration
from retarget.backends.qtrobot_v3.profile import MotorTable, check_calibration, read_table, robot_limits
from retarget.backends.qtrobot_v3.sdk import import_sdk, rpc
from retarget.execution.tracking import StopMotion

#: slowest speed sent with a command (deg/s): a zero step still carries a sane speed for the servo
MIN_COMMAND_SPEED_DEG_S = 1.0


def wire_calibration(calibration: Any) -> WireCalibration:
    """:class:`WireCalibration` of ``calibration`` (a Calibration, a YAML path, or None: identity)."""
    if calibration is None:
        from solvers.robot_model import Calibration

        n = len(QT_JOINT_NAMES)
        calibration = Calibration(QT_JOINT_NAMES, np.zeros(n), np.full(n, np.nan), np.full(n, np.nan),
                                  source="no calibration file")
    return WireCalibration(calibration)


def joints_of(parts: Sequence[str]) -> list[str]:
    """Motor names for QTrobot parts and/or joint names (InputError for anything else)."""
    out: list[str] = []
    for p in parts:
        if p in QT_PARTS:
            out.extend(QT_PARTS[p])
        elif p in QT_JOINT_NAMES:
            out.append(p)
        else:
            from retarget.errors import UnknownNameError

            raise UnknownNameError("part or joint", p, (*QT_PARTS, *QT_JOINT_NAMES))
    return list(dict.fromkeys(out))


class V3Robot:
    """QTrobot V3 through a connected SDK client (degrees on the wire, radians here).

    Args:
        client: a connected ``luxai.robot.core.Robot``; :meth:`close` closes it.
        limits: the profile's command limits (model angles); narrowed to the robot's table.
        calibration: a Calibration / YAML path whose zero offsets go on the wire (None: none);
            refused where the robot already calibrates the joint.
        control_rate_hz: rate :meth:`tick` paces the caller to.
        max_velocity_scale: see :class:`CommandGuard` (``retarget live``); None: timed paths.
        connect_timeout: seconds to wait for the first joint state.
        table: the robot's motor table (default: read with ``motor.list()``).
    """

    joint_names: tuple[str, ...] = QT_JOINT_NAMES

    def __init__(self, client: Any, *, limits: Any, calibration: Any = None, control_rate_hz: float = 30.0,
                 max_velocity_scale: float | None = None, connect_timeout: float = 5.0,
                 policy: Literal["clip", "refuse"] = "clip", table: MotorTable | None = None) -> None:
        import_sdk()  # one line naming the extra if it is missing
        from luxai.robot.core.frames import JointCommandFrame  # noqa: PLC0415 - with the SDK

        self._Frame = JointCommandFrame
        self.client = client
        self.table = table if table is not None else read_table(client)
        self.wire = wire_calibration(calibration)
        self.calibration_notes = check_calibration(self.table, self.wire.zero_offset, self.wire.source)
        self.limits = robot_limits(limits, self.table, self.wire.zero_offset)
        self.policy = policy
        self.control_rate_hz = float(control_rate_hz)
        self.guard = CommandGuard(self.limits, max_velocity_scale=max_velocity_scale, min_dt=1.0 / control_rate_hz)
        self.connect_timeout = float(connect_timeout)
        self._t0 = time.monotonic()
        self._next_tick = self._t0
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None
        self._q_robot: np.ndarray | None = None
        self._received = float("nan")
        self._state_event = threading.Event()
        self.state_count = 0
        self.malformed_states = 0
        #: when a list, every joint state is appended as ``(receipt time s, model angles rad)``
        self.state_log: list[tuple[float, np.ndarray]] | None = None
        #: the first motor error reported (one line), latched; None while there is none
        self.fault: str | None = None
        self.last_command: np.ndarray | None = None
        self.last_wire: np.ndarray | None = None
        self.sent = 0
        stream = client.motor.stream
        self._writer = rpc("opening the joint command writer", stream.open_joints_command_writer)
        self._subs = [rpc("subscribing to joint states", stream.on_joints_state, self._on_state),
                      rpc("subscribing to motor errors", stream.on_joints_error, self._on_error)]

    # -------------------------------------------------------------- streams
    def _on_state(self, frame: Any) -> None:
        value = getattr(frame, "value", None)
        try:
            q_robot = np.radians([float(value[n]["position"]) for n in QT_JOINT_NAMES])
        except Exception:  # noqa: BLE001 - a malformed frame must not kill the SDK's callback thread
            self.malformed_states += 1
            return
        if not np.all(np.isfinite(q_robot)):
            self.malformed_states += 1
            return
        now = time.monotonic()
        with self._lock:
            self._q_robot = q_robot
            self._q = self.wire.from_wire(q_robot)
            self._received = now
            self.state_count += 1
            if self.state_log is not None:
                self.state_log.append((now, self._q.copy()))
        self._state_event.set()

    def _on_error(self, frame: Any) -> None:
        value = getattr(frame, "value", None)
        if not isinstance(value, dict) or self.fault is not None:
            return
        for motor, flags in value.items():
            raised = [k for k, v in flags.items() if v] if isinstance(flags, dict) else [str(flags)]
            if raised:
                self.fault = f"motor fault reported by the robot: {motor} {', '.join(sorted(raised))}"
                return

    # -------------------------------------------------------------- state
    def wait_for_state(self, timeout: float | None = None) -> np.ndarray:
        """The first (or latest) measured pose, waiting up to ``timeout`` seconds."""
        timeout = self.connect_timeout if timeout is None else timeout
        if not self._state_event.wait(timeout):
            raise RobotConnectionError(f"no joint state from the QTrobot V3 hub within {timeout:g} s "
                                       "(motor.joints_state stream)")
        return self.read()

    def now(self) -> float:
        return time.monotonic()

    @property
    def time_s(self) -> float:
        """Seconds since this interface was created (monotonic clock)."""
        return time.monotonic() - self._t0

    def tick(self) -> None:
        """Sleep until the next control cycle; StopMotion once a motor fault was reported."""
        period = 1.0 / self.control_rate_hz
        now = time.monotonic()
        self._next_tick = max(self._next_tick + period, now)
        time.sleep(max(0.0, self._next_tick - now))
        if self.fault is not None:
            raise StopMotion(self.fault)

    def read(self) -> np.ndarray:
        """Latest measured positions (model radians, ``QT_JOINT_NAMES`` order)."""
        with self._lock:
            if self._q is None:
                raise RobotConnectionError("no joint state received yet (call wait_for_state)")
            return self._q.copy()

    def state_age_s(self) -> float:
        """Seconds since the newest joint state arrived (our monotonic clock); infinite before the first."""
        with self._lock:
            received = self._received
        return float("inf") if not np.isfinite(received) else time.monotonic() - received

    # ------------------------------------------------------------ command
    def command(self, q: Sequence[float]) -> np.ndarray | None:
        """Send ``q`` (model radians) as one joint command (degrees, deg/s); the guarded command,
        or None if refused (non-finite, or a motor fault was reported: nothing more is sent)."""
        q_in = np.asarray(q, dtype=float)
        if self.fault is not None:
            return None
        if self.policy == "refuse":
            bad = self.limits.violations(q_in)
            if bad:
                raise VerificationError(f"command outside the joint limits at {', '.join(bad)}")
        previous = self.last_wire
        safe = self.guard(q_in, self.now())
        if safe is None:
            return None
        wire = self.wire.to_wire(safe)
        with self._lock:
            measured = self._q_robot if self._q_robot is not None else wire
        previous = measured if previous is None else previous
        # the speed that covers this step in one period, or what the robot still lags behind it
        # (so a lag is made up, not carried to the end), never above the joint's limit
        distance = np.maximum(np.abs(wire - previous), np.abs(wire - measured))
        speed = np.clip(distance * self.control_rate_hz, np.radians(MIN_COMMAND_SPEED_DEG_S), self.limits.velocity)
        frame = self._Frame()
        for name, pos, vel in zip(QT_JOINT_NAMES, np.degrees(wire), np.degrees(speed)):
            frame.set_joint(name, position=float(pos), velocity=float(vel))
        self._writer.write(frame)
        self.sent += 1
        self.last_command, self.last_wire = safe, wire
        return safe

    def hold(self) -> np.ndarray | None:
        """Command the measured pose, so the robot stops where it is."""
        q = self.read()
        self.guard.reset()
        self.last_wire = None  # its speed is from the measured pose
        return self.command(q)

    # ----------------------------------------------------------- services
    def home(self, parts: Sequence[str] = ALL_PARTS) -> bool:
        """``motor.home_all()`` (all parts) or ``motor.home(name)`` per joint."""
        joints = joints_of(parts)
        if set(joints) == set(QT_JOINT_NAMES):
            return bool(rpc("motor.home_all()", self.client.motor.home_all))
        return all(bool(rpc(f"motor.home({j})", self.client.motor.home, j)) for j in joints)

    def set_control_mode(self, mode: Literal["on", "off", "brake"], parts: Sequence[str] = ALL_PARTS) -> bool:
        """Torque on/off per joint (``motor.on``/``motor.off``); V3 has no brake mode."""
        if mode not in ("on", "off"):
            raise InputError(f"control mode {mode!r}: QTrobot V3 motors switch 'on' or 'off' only")
        call = self.client.motor.on if mode == "on" else self.client.motor.off
        return all(bool(rpc(f"motor.{mode}({j})", call, j)) for j in joints_of(parts))

    def set_velocity(self, percent: int, parts: Sequence[str] = ALL_PARTS) -> bool:
        """``motor.set_velocity`` to ``percent`` % of each joint's ``velocity_max`` (deg/s, whole)."""
        if not 1 <= int(percent) <= 100:
            raise VerificationError(f"velocity must be 1..100 percent, got {percent}")
        vmax = dict(zip(QT_JOINT_NAMES, self.table.array("velocity_max")))
        return all(bool(rpc(f"motor.set_velocity({j})", self.client.motor.set_velocity, j,
                            max(1, int(vmax[j] * int(percent) / 100.0)))) for j in joints_of(parts))

    def describe(self) -> dict[str, Any]:
        """What the robot reported and what was sent (for reports)."""
        return {"robot_id": getattr(self.client, "robot_id", None), "robot_type": getattr(self.client, "robot_type", None),
                "hub_sdk_version": getattr(self.client, "sdk_version", None), "commands_sent": self.sent,
                "joint_states": self.state_count, "malformed_states": self.malformed_states, "fault": self.fault,
                "calibration": self.wire.describe(), "robot_calibration_offset_deg": self.table.offsets_deg()}

    def close(self) -> None:
        for sub in self._subs:
            try:
                sub.cancel()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        try:
            self.client.close()
        except Exception:  # noqa: BLE001
            pass
