"""QTrobot over ROS 1: :class:`RosRobot`, and :class:`DryRunRobot` that records instead of sending.

Both implement :class:`retarget.execution.interface.RobotInterface` — ``read()``
returns the measured joint positions, ``command(q)`` sends a set-point (radians,
``QT_JOINT_NAMES`` order), ``tick()`` waits for the next control cycle and
``time_s`` is the time since start — so playback (:mod:`retarget.backends.ros.player`)
and the PID executor (:mod:`retarget.execution.pid`) are the same code for the
simulated, dry-run and real robot.

Safety: every command is first shaped by a :class:`CommandGuard` (positions clipped to
the model limits, counted in :attr:`CommandGuard.report`; ``live`` also shortens the step
to what the gate allows), then passes the one :class:`~retarget.backends.gate.SendGate`,
the last thing before the wire: it refuses (and stops, holding the last command sent)
anything not finite, outside the limits, faster than the velocity limits from the last
command sent, or whose move from there collides. The publishers are reachable through the
gate only. A :class:`RosRobot` also takes the one claim on its ROS master
(:func:`~retarget.backends.gate.claim_robot`).

Calibration: this side works in MODEL angles; the wire carries the robot's own
readings. With a per-robot calibration (``solvers.robot_model.Calibration``; by
default the chosen robot's, ``retarget --calibration FILE``) every command
is checked by the guard in model space, then converted with ``to_robot`` (reading =
model + zero offset) and kept within the measured stops; every joint state is
converted back with ``to_model``. A dry run records the wire values.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from retarget.errors import RobotConnectionError, UnknownNameError, VerificationError  # noqa: F401 (RobotConnectionError: re-exported)
from retarget.motion.path import write_atomic
from retarget.robot import QT_JOINT_NAMES, QT_PARTS, Robot, load_calibration
from retarget.backends.ros.limits import CommandLimits, command_limits
from retarget.backends.ros.messages import COMMAND_TOPICS, PartPublishers, parse_joint_state, part_commands_deg
from retarget.backends.gate import SendGate, claim_robot
from retarget.backends.ros.modes import StateSample
from retarget.backends.ros.safety import WatchdogConfig

ALL_PARTS: tuple[str, ...] = tuple(QT_PARTS)
#: How far (m) into a margin the straight move to home may go before the home service is refused
#: (the robot's controller makes that move on its own path: the check catches a move through the body).
HOME_SLACK_M = 0.005


@dataclass
class GuardReport:
    """What :class:`CommandGuard` changed, over all commands so far."""

    commands: int = 0
    clipped_position: int = 0
    clipped_velocity: int = 0
    refused_nonfinite: int = 0
    worst_excess_rad: float = 0.0
    joints_clipped: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class CommandGuard:
    """Validates every command against the model limits.

    Args:
        limits: position/velocity bounds (radians).
        max_velocity_scale: if not None, the step from the previous command is
            shortened (all joints by one factor, so the command stays on the line
            towards the request) until every joint moves at most ``scale * velocity * dt``
            (``dt`` = time since that command, at least ``min_dt``); None leaves velocity
            to the caller (timed paths).
        min_dt: seconds; the smallest interval assumed between commands.
    """

    def __init__(
        self, limits: CommandLimits, *, max_velocity_scale: float | None = None, min_dt: float = 1.0 / 30.0
    ) -> None:
        self.limits = limits
        self.max_velocity_scale = max_velocity_scale
        self.min_dt = min_dt
        self.report = GuardReport()
        self._last: np.ndarray | None = None
        self._last_t: float | None = None

    @property
    def last_time(self) -> float | None:
        """Time (s, the caller's clock) of the last command that passed."""
        return self._last_t

    def reset(self, q: np.ndarray | None = None, t: float | None = None) -> None:
        """Forget the previous command (or set it, e.g. to the measured pose)."""
        self._last = None if q is None else self.limits.clip(q)
        self._last_t = t

    def __call__(self, q: Sequence[float], t: float | None = None) -> np.ndarray | None:
        """The command to send, or None if ``q`` must be refused."""
        q = np.asarray(q, dtype=float).reshape(len(self.limits.names))
        self.report.commands += 1
        if not np.all(np.isfinite(q)):
            self.report.refused_nonfinite += 1
            return None
        excess = np.maximum(self.limits.lower - q, q - self.limits.upper)
        if np.any(excess > 1e-9):
            self.report.clipped_position += 1
            self.report.worst_excess_rad = max(self.report.worst_excess_rad, float(excess.max()))
            for n in np.asarray(self.limits.names)[excess > 1e-9]:
                self.report.joints_clipped[str(n)] = self.report.joints_clipped.get(str(n), 0) + 1
            q = self.limits.clip(q)
        if self.max_velocity_scale is not None and self._last is not None:
            dt = self.min_dt if t is None or self._last_t is None else max(t - self._last_t, self.min_dt)
            step = self.max_velocity_scale * self.limits.velocity * dt
            d = q - self._last
            # Shorten the whole step, not each joint: the command stays on the straight line from
            # the last command to the request, the segment a live collision filter has checked.
            scale = float(np.min(np.where(np.abs(d) > step, step / np.maximum(np.abs(d), 1e-300), 1.0)))
            if scale < 1.0:
                self.report.clipped_velocity += 1
                q = self._last + scale * d
        self._last, self._last_t = q.copy(), t
        return q


# ------------------------------------------------------------------ calibration
class WireCalibration:
    """Model angles <-> the robot's readings on the wire (radians, ``QT_JOINT_NAMES`` order).

    Args:
        calibration: a ``solvers.robot_model.Calibration`` or a calibration YAML path (the
            chosen robot's ``robot.calibration``); None: identity (readings are model angles).
    """

    def __init__(self, calibration: Any = None) -> None:
        self.calibration = None if calibration is None else load_calibration(calibration)
        n = len(QT_JOINT_NAMES)
        if self.calibration is None:
            self.zero_offset = np.zeros(n)
            self.lower_reading = np.full(n, -np.inf)
            self.upper_reading = np.full(n, np.inf)
        else:
            self.zero_offset = self.calibration.to_robot(np.zeros(n), QT_JOINT_NAMES)
            idx = {name: i for i, name in enumerate(self.calibration.names)}
            pick = (lambda a, fill: np.array([a[idx[j]] if j in idx and np.isfinite(a[idx[j]]) else fill
                                              for j in QT_JOINT_NAMES]))
            self.lower_reading = pick(self.calibration.lower_reading, -np.inf)
            self.upper_reading = pick(self.calibration.upper_reading, np.inf)
        self.clipped_at_stops = 0

    @property
    def source(self) -> str | None:
        return None if self.calibration is None else self.calibration.source

    def to_wire(self, q_model: np.ndarray) -> np.ndarray:
        """Robot readings for a (guarded) model command, never beyond the measured stops."""
        wire = np.asarray(q_model, dtype=float) + self.zero_offset
        clipped = np.clip(wire, self.lower_reading, self.upper_reading)
        if np.any(np.abs(clipped - wire) > 1e-9):  # only with limits that ignore this calibration
            self.clipped_at_stops += 1
        return clipped

    def from_wire(self, q_robot: np.ndarray) -> np.ndarray:
        """Model angles for the robot's readings."""
        return np.asarray(q_robot, dtype=float) - self.zero_offset

    def describe(self) -> dict[str, Any]:
        return {"file": self.source, "zero_offset_deg": dict(zip(QT_JOINT_NAMES, np.degrees(self.zero_offset).tolist())),
                "clipped_at_measured_stops": self.clipped_at_stops}


def _calibration(robot: Robot, calibration: Any) -> Any:
    """``calibration`` if given (a test's), else the robot's (None: identity)."""
    return robot.calibration if calibration is None else calibration


def _calibrated_limits(robot: Robot, limits: CommandLimits | None, calibration: Any) -> CommandLimits:
    """``limits``, else ``robot``'s; with another calibration than the robot's, the robot's
    limits files under that calibration's stops."""
    if limits is not None:
        return limits
    if calibration is None or calibration is robot.calibration:
        return command_limits(robot)
    return robot.limits_under(calibration).reordered(QT_JOINT_NAMES)


_DEFAULT_COLLISION: Any = "robot"


def _collision_of(robot: Robot, collision_model: Any) -> Any:
    """The gate's collision model: the one given (None: unchecked), else ``robot``'s."""
    return robot.collision_model if collision_model is _DEFAULT_COLLISION else collision_model


# ------------------------------------------------------------------ dry run
class DryRunRobot:
    """Records what would be sent, without a robot; ``read()`` returns the last command.

    The recorded topics hold what would go on the wire: the robot's readings
    (model angle + zero offset, degrees); ``read()`` returns model angles.

    Args:
        initial: starting pose (model radians, ``QT_JOINT_NAMES`` order).
        robot: the chosen robot (its limits and calibration).
        limits: command limits in model angles overriding ``robot``'s.
        calibration: see :class:`WireCalibration`, overriding ``robot``'s.
    """

    joint_names: tuple[str, ...] = QT_JOINT_NAMES

    def __init__(
        self, initial: Sequence[float], *, limits: CommandLimits | None = None, control_rate_hz: float = 30.0,
        calibration: Any = None, robot: Robot, collision_model: Any = _DEFAULT_COLLISION,
    ) -> None:

        calibration = _calibration(robot, calibration)
        self.wire = WireCalibration(calibration)
        self.limits = _calibrated_limits(robot, limits, calibration)
        self.guard = CommandGuard(self.limits, min_dt=1.0 / control_rate_hz)
        self.control_rate_hz = float(control_rate_hz)
        self._q = np.asarray(initial, dtype=float).copy()
        self._t = 0.0  # virtual clock: a dry run does not wait
        self.sent: list[dict[str, Any]] = []
        self.services: list[dict[str, Any]] = []
        dry = self

        class _Record:  # the dry run's "wire": reachable through the gate only
            def send_raw(self, q: np.ndarray) -> None:
                dry._q = q.copy()
                dry.sent.append({"t": dry.now(), "topics": part_commands_deg(dry.wire.to_wire(q))})

        self.gate = SendGate(robot, _Record(), limits=self.limits, collision_model=_collision_of(robot, collision_model),
                             rate_hz=control_rate_hz, clock=self.now, reader=lambda: (self._q.copy(), 0.0))

    def now(self) -> float:
        return self._t

    @property
    def time_s(self) -> float:
        return self._t

    def tick(self) -> None:
        self._t += 1.0 / self.control_rate_hz

    def read(self) -> np.ndarray:
        return self._q.copy()

    def command(self, q: Sequence[float]) -> np.ndarray:
        """Clip to the limits, then the gate (:class:`~retarget.backends.gate.GateRefused` on a refusal)."""
        q_in = np.asarray(q, dtype=float)
        shaped = self.guard(q_in, self.now())
        return self.gate.send(q_in if shaped is None else shaped)

    def hold(self) -> np.ndarray | None:
        return self.gate.hold_at(self.read())

    def hold_last(self) -> np.ndarray | None:
        return self.gate.hold()

    def set_velocity(self, percent: int, parts: Sequence[str] = ALL_PARTS) -> bool:
        self.services.append({"service": "setVelocity", "parts": list(parts), "velocity": int(percent)})
        return True

    def home(self, parts: Sequence[str] = ALL_PARTS) -> bool:
        self.services.append({"service": "home", "parts": list(parts)})
        return True

    def save(self, path: str | Path) -> Path:
        """Write the recorded commands (degrees per topic, seconds) as JSON."""
        doc = {
            "format": "retarget.ros.dry_run",
            "topics": COMMAND_TOPICS,
            "units": "degrees",
            "values": "robot readings (model angle + calibration zero offset)",
            "calibration": self.wire.describe(),
            "services": self.services,
            "commands": self.sent,
            "guard": self.guard.report.to_dict(),
            "gate": self.gate.report.to_dict(),
        }
        path = Path(path)
        write_atomic(path, json.dumps(doc, indent=1))
        return path


# --------------------------------------------------------------------- ROS
class RosRobot:
    """QTrobot's standard-mode ROS 1 interface (degrees on the wire, radians here).

    Subscribes to ``/qt_robot/joints/state`` and publishes whole-part
    ``std_msgs/Float64MultiArray`` commands on ``/qt_robot/<part>_position/command``.
    Calls ``rospy.init_node`` once per process unless a node already exists.

    Positions here are model angles; the wire carries robot readings (see
    :class:`WireCalibration`): commands are guarded in model space, then converted
    with ``to_robot``; joint states are converted with ``to_model``.

    Args:
        node_name: ROS node name (made anonymous).
        robot: the chosen robot (its limits and calibration).
        limits: command limits in model angles overriding ``robot``'s.
        calibration: see :class:`WireCalibration`, overriding ``robot``'s.
        policy: ``"clip"`` sends the clipped command; ``"refuse"`` raises
            :class:`~retarget.errors.VerificationError` for an out-of-limit command.
        max_velocity_scale: in (0, 1]: every command is first shortened (on the straight line from
            the last command sent) to this fraction of the step the gate allows (``live``); None:
            the caller times its commands (``play``), the gate refuses a step too fast.
        connect_timeout: seconds to wait for the first joint state and for
            the command topics' subscribers.
        control_rate_hz: rate :meth:`tick` paces the caller to (commands per second).
        robot: the chosen :class:`retarget.robot.Robot` (limits, calibration, home, the gate's
            collision model).
        claim: take the one claim on the ROS master (:func:`~retarget.backends.gate.claim_robot`);
            False only for an observer that shares a robot with a player (tests).
        allow_servo_steps: the gate accepts servo-speed steps (``robot measure-limits`` only).
        watchdog: :class:`~retarget.backends.ros.safety.WatchdogConfig` of the gate's watchdog
            thread (None: no thread).
        motor_mode: None: normal mode's topics and degrees, nothing measured (as before);
            ``"detect"``: measured at connect from the joint states' units and rate
            (:func:`retarget.backends.ros.modes.connect_mode`); ``"normal"``/``"advanced"``: the
            flag wins (the rate is still measured, a contradiction is one line). Advanced mode
            reads radians and commands through the trajectory controllers
            (:class:`retarget.backends.ros.trajectory.TrajectoryWire`); the gate's staleness bound
            follows the measured rate (:attr:`motor_mode`).
    """

    joint_names: tuple[str, ...] = QT_JOINT_NAMES

    def __init__(
        self,
        *,
        node_name: str = "retarget",
        control_rate_hz: float = 30.0,
        limits: CommandLimits | None = None,
        policy: Literal["clip", "refuse"] = "clip",
        max_velocity_scale: float | None = None,
        connect_timeout: float = 5.0,
        wait_for_subscribers: bool = True,
        calibration: Any = None,
        robot: Robot,
        collision_model: Any = _DEFAULT_COLLISION,
        claim: bool = True,
        allow_servo_steps: bool = False,
        watchdog: Any = "default",
        motor_mode: str | None = None,
    ) -> None:
        import os

        from retarget.backends.ros.env import import_rospy
        from retarget.backends.ros.messages import COMMAND_TOPICS, JOINT_STATE_TOPIC, std_msgs

        if max_velocity_scale is not None and not (isinstance(max_velocity_scale, (int, float))
                                                   and 0.0 < max_velocity_scale <= 1.0):
            raise VerificationError(f"max_velocity_scale must be in (0, 1], got {max_velocity_scale!r}")
        if not (isinstance(control_rate_hz, (int, float)) and np.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise VerificationError(f"control rate must be a positive number of Hz, got {control_rate_hz!r}")
        self.master_uri = os.environ.get("ROS_MASTER_URI", "http://localhost:11311")
        # the one claim on this robot, before anything can be published
        self.claim = claim_robot(self.master_uri) if claim else None
        self.rospy = rospy = import_rospy()
        Float64MultiArray, JointState = std_msgs()
        self._Float64MultiArray = Float64MultiArray
        calibration = _calibration(robot, calibration)
        self.wire = WireCalibration(calibration)
        self.limits = _calibrated_limits(robot, limits, calibration)
        self.policy = policy
        self.control_rate_hz = float(control_rate_hz)
        self.max_velocity_scale = max_velocity_scale
        self.guard = CommandGuard(self.limits, min_dt=1.0 / control_rate_hz)
        self.connect_timeout = connect_timeout
        self._t0 = time.monotonic()
        self._next_tick = self._t0
        from retarget.backends.ros.env import init_node

        init_node(node_name, timeout=connect_timeout)
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None  # model angles
        self._q_robot: np.ndarray | None = None  # the robot's readings, as received
        self._stamp = float("nan")
        self._received = float("nan")
        self._state_event = threading.Event()
        self.state_count = 0
        #: when a list, every joint state is appended as ``(header stamp s, model angles rad)``
        self.state_log: list[tuple[float, np.ndarray]] | None = None
        #: units of the joint states on the wire ("deg" normal mode, "rad" advanced; None: not decided yet)
        self.units: str | None = "deg" if motor_mode is None else None
        self._raw_log: list[Any] | None = None  # StateSamples while the motor mode is measured
        self.motor_mode: Any = None  # retarget.backends.ros.modes.MotorMode once decided
        self._sub = rospy.Subscriber(JOINT_STATE_TOPIC, JointState, self._on_state, queue_size=1)
        if motor_mode is not None:
            from retarget.backends.ros.modes import connect_mode

            self.motor_mode = connect_mode(self, None if motor_mode == "detect" else motor_mode)
        if self.motor_mode is not None and self.motor_mode.name == "advanced":
            from retarget.backends.ros.trajectory import TrajectoryWire

            wire_out = TrajectoryWire(rospy, self.wire, reach_s=1.0 / control_rate_hz)
        else:
            wire_out = _RosWire(rospy, Float64MultiArray, COMMAND_TOPICS, self.wire)
        self._publisher_names = wire_out.names
        self._unregister = wire_out.unregister
        self.last_command: np.ndarray | None = None
        self.last_wire: np.ndarray | None = None
        if wait_for_subscribers:
            self._wait_for_subscribers(wire_out)
        self._wire_out = wire_out.last  # what went on the wire last (readings, rad), for last_wire
        #: the pose the home service moves to (model angles)
        self.home_pose = np.asarray(robot.home, dtype=float)
        self.gate = SendGate(robot, wire_out, limits=self.limits, collision_model=_collision_of(robot, collision_model),
                             rate_hz=control_rate_hz, clock=time.monotonic,
                             reader=lambda: (self.read(), self.state_age_s()),
                             watchdog=self._mode_watchdog(WatchdogConfig() if watchdog == "default" else watchdog),
                             allow_servo_steps=allow_servo_steps)
        if watchdog is not None:
            self.gate.start_watchdog()

    # -------------------------------------------------------------- state
    def _mode_watchdog(self, config: Any) -> Any:
        """``config`` with the staleness bound of the measured state rate (unchanged without a mode)."""
        return config if config is None or self.motor_mode is None else self.motor_mode.watchdog(config)

    def _on_state(self, msg: Any) -> None:

        try:
            sample = StateSample(time.monotonic(), float(msg.header.stamp.to_sec()), tuple(msg.name),
                                 tuple(float(v) for v in msg.position))
        except Exception:  # noqa: BLE001 - a malformed message must not kill the subscriber thread
            return
        raw_log = self._raw_log
        if raw_log is not None:
            raw_log.append(sample)
        if self.units is not None:  # None while the motor mode (the units) is being measured
            self._apply_state(sample)

    def _apply_state(self, sample: Any) -> None:
        """Take one joint state (robot units on the wire) as the newest reading."""
        positions = sample.positions if self.units == "deg" else np.degrees(sample.positions)  # radians: never read as degrees
        try:
            q_robot = parse_joint_state(sample.names, positions, previous=self._q_robot)
        except Exception:  # noqa: BLE001 - a malformed message must not kill the subscriber thread
            return
        msg_stamp = sample.stamp_s
        with self._lock:
            self._q_robot = q_robot
            self._q = self.wire.from_wire(q_robot)
            self._stamp = msg_stamp
            self._received = sample.arrival_s
            self.state_count += 1
            if self.state_log is not None:
                self.state_log.append((self._stamp, self._q.copy()))
        self._state_event.set()

    def _wait_for_subscribers(self, wire_out: _RosWire) -> None:
        deadline = time.monotonic() + self.connect_timeout
        while wire_out.missing():
            if time.monotonic() > deadline or self.rospy.is_shutdown():
                raise RobotConnectionError(f"no robot subscribes to {', '.join(wire_out.missing())} "
                                           "(is qt_motor running?)")
            time.sleep(0.02)

    def wait_for_state(self, timeout: float | None = None) -> np.ndarray:
        """The first (or latest) measured pose, waiting up to ``timeout`` seconds."""
        timeout = self.connect_timeout if timeout is None else timeout
        if not self._state_event.wait(timeout):
            raise RobotConnectionError(f"no message on /qt_robot/joints/state within {timeout:g} s")
        q = self.read()
        if not np.all(np.isfinite(q)):
            missing = [n for n, v in zip(QT_JOINT_NAMES, q) if not np.isfinite(v)]
            raise RobotConnectionError(f"/qt_robot/joints/state lacks joints {', '.join(missing)}")
        return q

    def now(self) -> float:
        return time.monotonic()

    @property
    def time_s(self) -> float:
        """Seconds since this interface was created (monotonic clock)."""
        return time.monotonic() - self._t0

    def tick(self) -> None:
        """Sleep until the next control cycle (fixed schedule; no catch-up bursts after a stall)."""
        period = 1.0 / self.control_rate_hz
        now = time.monotonic()
        self._next_tick = max(self._next_tick + period, now)
        if self.rospy.is_shutdown():
            raise RobotConnectionError("ROS is shutting down")
        time.sleep(max(0.0, self._next_tick - now))

    def read(self) -> np.ndarray:
        """Latest measured positions (radians, ``QT_JOINT_NAMES`` order)."""
        with self._lock:
            if self._q is None:
                raise RobotConnectionError("no joint state received yet (call wait_for_state)")
            return self._q.copy()

    def state_age_s(self) -> float:
        """Seconds since the newest joint state arrived (local monotonic clock, so the robot's
        clock need not be synchronised with ours); infinite before the first one."""
        with self._lock:
            received = self._received
        return float("inf") if not np.isfinite(received) else time.monotonic() - received

    # ------------------------------------------------------------ command
    def command(self, q: Sequence[float]) -> np.ndarray | None:
        """Send ``q`` (model radians) as three whole-part commands in degrees (robot readings).

        Clipped to the limits (``policy="clip"``; ``"refuse"`` raises instead); with
        ``max_velocity_scale`` (``live``) shortened to that fraction of the velocity limits and
        to a clear move (None: not sent, the robot holds); then through the gate:
        returns the model command sent (:attr:`last_wire` holds the readings);
        :class:`~retarget.backends.gate.GateRefused` when the gate refuses (the motion stops)."""
        q_in = np.asarray(q, dtype=float)
        if self.policy == "refuse" and q_in.shape == (len(QT_JOINT_NAMES),):
            bad = self.limits.violations(q_in)
            if bad:
                raise VerificationError(f"command outside the joint limits at {', '.join(bad)}")
        shaped = self.guard(q_in, self.now())
        shaped = q_in if shaped is None else shaped  # not finite: the gate refuses it
        if self.max_velocity_scale is not None:
            if self.gate.last_sent is None and self.gate.stopped is None:
                self.gate.arm()
            fitted = self.gate.fit(shaped, self.max_velocity_scale)
            if fitted is not None:
                if np.any(np.abs(fitted - shaped) > 1e-12):
                    self.guard.report.clipped_velocity += 1
                # a move that grazes a margin between the caller's own checks is shortened, or not sent
                shaped = self.gate.fit_clear(fitted)
                if shaped is None:
                    return None
        sent = self.gate.send(shaped)
        self.guard.reset(sent, self.now())
        self.last_command, self.last_wire = sent, self._wire_out()
        return sent

    def hold(self) -> np.ndarray | None:
        """Hold the measured pose if the gate passes it (a hold is a command like any other),
        else the last command sent."""
        try:
            q = self.read()
        except RobotConnectionError:
            return self.gate.hold()
        return self.gate.hold_at(q)

    def hold_last(self) -> np.ndarray | None:
        """Send the last command sent again."""
        return self.gate.hold()

    def servo_step(self, q: Sequence[float]) -> np.ndarray:
        """One command at the servo's own speed (``robot measure-limits``; the gate must allow it):
        limits and the clearance of the straight move are still checked."""
        sent = self.gate.send(np.asarray(q, dtype=float), servo_step=True)
        self.last_command, self.last_wire = sent, self._wire_out()
        return sent

    # ----------------------------------------------------------- services
    def _call(self, name: str, srv: type, **kwargs: Any) -> bool:
        try:
            self.rospy.wait_for_service(name, timeout=self.connect_timeout)
            return bool(self.rospy.ServiceProxy(name, srv)(**kwargs).status)
        except self.rospy.ROSException as exc:
            raise RobotConnectionError(f"service {name} unavailable ({exc})") from None
        except self.rospy.ServiceException as exc:
            raise RobotConnectionError(f"service {name} failed ({exc})") from None

    def set_velocity(self, percent: int, parts: Sequence[str] = ALL_PARTS) -> bool:
        """``/qt_robot/motors/setVelocity`` (percent of each motor's maximum, 1..100)."""
        from retarget.backends.ros.messages import VELOCITY_SERVICE, motor_srvs

        if not 1 <= int(percent) <= 100:
            raise VerificationError(f"velocity must be 1..100 percent, got {percent}")
        return self._call(VELOCITY_SERVICE, motor_srvs().set_velocity, parts=list(parts), velocity=int(percent))

    def set_control_mode(self, mode: Literal["on", "off", "brake"], parts: Sequence[str] = ALL_PARTS) -> bool:
        """``/qt_robot/motors/setControlMode``."""
        from retarget.backends.ros.messages import CONTROL_MODE_SERVICE, motor_srvs

        modes = {"on": 0, "off": 1, "brake": 2}
        if mode not in modes:
            raise UnknownNameError("control mode", mode, modes)
        ok = self._call(CONTROL_MODE_SERVICE, motor_srvs().set_control_mode, parts=list(parts), mode=modes[mode])
        self.gate.disarm()  # the motors' own state changed: the next command starts from the measured pose
        return ok

    def home(self, parts: Sequence[str] = ALL_PARTS) -> bool:
        """``/qt_robot/motors/home``."""
        from retarget.backends.ros.messages import HOME_SERVICE, motor_srvs

        # the robot's controller moves there itself: its (joint-space) move is checked first
        if self._q is not None:  # (no joint state yet: nothing to check against; the robot knows)
            q_from = self.read()
            q_home = self.home_pose.copy()
            for part in set(ALL_PARTS) - set(parts):  # parts not homed stay where they are
                for j in QT_PARTS[part]:
                    q_home[QT_JOINT_NAMES.index(j)] = q_from[QT_JOINT_NAMES.index(j)]
            # the controller's path is its own, near the straight line, not on it: this catches a
            # move through the body (HOME_SLACK_M below the margin), not a grazed margin
            problem = self.gate.move_problem(self.limits.clip(q_from), q_home, slack_m=HOME_SLACK_M)
            if problem is not None:
                raise VerificationError(f"refusing to call home: {problem.replace('the move to the command', 'the move home')}")
        ok = self._call(HOME_SERVICE, motor_srvs().home, parts=list(parts))
        self.gate.disarm()  # the robot's own controller moves it home
        return ok

    def close(self) -> None:
        self.gate.close()
        self._sub.unregister()
        self._unregister()
        if self.claim is not None:
            self.claim.release()


class _RosWire(PartPublishers):
    """The three command publishers: :meth:`send_raw` converts model radians to the robot's
    readings in degrees and publishes whole parts. Handed to the gate only."""

    def __init__(self, rospy: Any, message_type: type, topics: dict[str, str], calibration: WireCalibration) -> None:
        super().__init__(rospy, message_type, topics)
        self._type = message_type
        self._calibration = calibration

    def send_raw(self, q: np.ndarray) -> None:
        wire = self._calibration.to_wire(q)
        for part, values in part_commands_deg(wire).items():
            self._pubs[part].publish(self._type(data=values))
        self._last = wire
