"""A simulated QTrobot driver node behind the real topic names and message types.

Run ``python -m retarget.backends.ros.driver_sim [--log commands.jsonl]`` with
``ROS_MASTER_URI`` set. It subscribes to ``/qt_robot/{head,right_arm,left_arm}_position/command``
(``std_msgs/Float64MultiArray``, degrees, whole part), moves a servo model and
publishes ``/qt_robot/joints/state`` (``sensor_msgs/JointState``, degrees, the
robot's name order) at 30 Hz. It serves ``/qt_robot/motors/{home,setControlMode,setVelocity}``.

Like the real motor controllers it clips targets to the joint limits, but the
``--log`` file keeps every command exactly as received (degrees, with the
receive time), so tests can prove nothing out of limits was ever sent.

Like the real robot it speaks in its own readings: with a calibration
(``--calibration FILE``, else the robot profile's ``RETARGET_CALIBRATION``) a
reading is the model angle + the zero offset, and its stops are the measured ones.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence
from typing import IO, Any

import numpy as np

from retarget.robot import QT_JOINT_NAMES, QT_PARTS, Robot, RobotProfile, robot_for
from retarget.backends.ros.limits import CommandLimits
from retarget.backends.ros.backend import WireCalibration, _calibrated_limits
from retarget.execution.servo import ServoConfig, ServoModel
from retarget.backends.ros.messages import joint_state_message

def home_pose(robot: Robot) -> np.ndarray:
    """``robot``'s home pose (radians, QT_JOINT_NAMES order), a fresh copy."""
    return robot.home.copy()


class DriverServos:
    """:class:`retarget.execution.servo.ServoModel` plus what QTrobot's motor services change.

    ``setVelocity`` scales each joint's rate limit (percent of the model's
    velocity limit); ``setControlMode`` OFF freezes a joint (no gravity model),
    BRAKE holds it where it is.
    """

    def __init__(self, q0: Sequence[float], limits: CommandLimits, time_constant_s: float = 0.08,
                 accelerate: bool = False) -> None:
        """``limits``: the servos' stops and top speeds (and, with ``accelerate``, how fast they
        speed up: ``limits.acceleration``)."""
        self.limits = limits
        self.time_constant_s = time_constant_s
        self.accelerate = accelerate
        self.velocity_percent = np.full(len(QT_JOINT_NAMES), 100.0)
        self.enabled = np.ones(len(QT_JOINT_NAMES), dtype=bool)
        self._build(np.asarray(q0, dtype=float), None)
        self.qd = np.zeros(len(QT_JOINT_NAMES))

    def _build(self, q: np.ndarray, command: np.ndarray | None) -> None:
        cfg = ServoConfig(
            time_constant_s=self.time_constant_s,
            max_velocity=tuple(self.limits.velocity * self.velocity_percent / 100.0),
            lower=tuple(self.limits.lower), upper=tuple(self.limits.upper),
            max_acceleration=tuple(self.limits.acceleration) if self.accelerate else None,
        )
        self.model = ServoModel(cfg, q, seed=None)
        if command is not None:
            self.model.command(command)

    @property
    def q(self) -> np.ndarray:
        return self.model.position

    def set_target(self, indices: Sequence[int], values: Sequence[float]) -> None:
        target = self.model.commanded
        target[np.asarray(indices)] = values
        self.model.command(target)  # clipped to the limits inside, like the motor firmware

    def set_velocity(self, indices: Sequence[int], percent: float) -> None:
        self.velocity_percent[np.asarray(indices)] = percent
        self._build(self.model.position, self.model.commanded)

    def set_mode(self, indices: Sequence[int], mode: int) -> None:
        idx = np.asarray(indices)
        self.enabled[idx] = mode != 1
        if mode == 2:
            self.set_target(idx, self.model.position[idx])

    def step(self, dt: float) -> None:
        before = self.model.position
        after = self.model.step(dt)
        frozen = ~self.enabled
        if frozen.any():  # a switched-off joint does not follow its set-point
            after[frozen] = before[frozen]
            self._build(after, self.model.commanded)
        self.qd = (after - before) / dt if dt > 0 else np.zeros_like(after)


class SimulatedDriver:
    """The node's logic (topics, services, logging) around a :class:`ServoModel`."""

    def __init__(self, robot: Robot, q0: np.ndarray, log: IO[str] | None, rate_hz: float = 30.0,
                 servo_limits: Any = None) -> None:
        """``robot``: the simulated robot (its limits, home and calibration: see
        ``backend.WireCalibration``); ``q0``: initial pose in model angles (rad);
        ``servo_limits``: a limits YAML the simulated servos obey (stops, top speed and
        acceleration: the robot's physics, e.g. to test ``retarget robot measure-limits``);
        default: the model's stops and speeds, no acceleration bound."""
        from retarget.backends.ros.env import import_rospy
        from retarget.backends.ros.messages import (
            COMMAND_TOPICS, CONTROL_MODE_SERVICE, HOME_SERVICE, JOINT_STATE_TOPIC, VELOCITY_SERVICE,
            motor_srvs, std_msgs,
        )

        self.rospy = rospy = import_rospy()
        Float64MultiArray, JointState = std_msgs()
        srvs = motor_srvs()
        self.srvs = srvs

        # the servos move in the robot's readings: model limits shifted by the zero offsets
        self.wire = WireCalibration(robot.calibration)
        model_limits = _calibrated_limits(robot, None, robot.calibration)
        if servo_limits is not None:  # the servos' physics: the variant's limits with this file over them
            import dataclasses

            physics = robot_for(dataclasses.replace(robot.profile, limits=str(servo_limits)))
            model_limits = physics.limits.reordered(QT_JOINT_NAMES)
        self.limits = CommandLimits(model_limits.names, model_limits.lower + self.wire.zero_offset,
                                    model_limits.upper + self.wire.zero_offset, model_limits.velocity,
                                    model_limits.acceleration)
        self.home_reading = self.wire.to_wire(robot.home)
        self.servo = DriverServos(self.wire.to_wire(q0), self.limits, accelerate=servo_limits is not None)
        self.rate_hz = rate_hz
        self.log = log
        self.lock = threading.Lock()
        self.index = {n: i for i, n in enumerate(QT_JOINT_NAMES)}
        self.state_pub = rospy.Publisher(JOINT_STATE_TOPIC, JointState, queue_size=10)
        self.subs = [
            rospy.Subscriber(topic, Float64MultiArray, self._on_command, callback_args=part, queue_size=10)
            for part, topic in COMMAND_TOPICS.items()
        ]
        self.services = [
            rospy.Service(HOME_SERVICE, srvs.home, self._on_home),
            rospy.Service(CONTROL_MODE_SERVICE, srvs.set_control_mode, self._on_mode),
            rospy.Service(VELOCITY_SERVICE, srvs.set_velocity, self._on_velocity),
        ]

    def _write(self, record: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(json.dumps(record) + "\n")
            self.log.flush()

    def _on_command(self, msg: Any, part: str) -> None:
        joints = QT_PARTS[part]
        data = list(msg.data)
        self._write({"t": time.time(), "part": part, "deg": data})
        if len(data) != len(joints) or not np.all(np.isfinite(data)):
            self.rospy.logwarn(f"ignoring {part} command {data}: need {len(joints)} finite values")
            return
        with self.lock:
            self.servo.set_target([self.index[j] for j in joints], np.radians(data))

    def _joints_of(self, parts: Sequence[str]) -> list[int]:
        out: list[int] = []
        for p in parts:
            out.extend(self.index[j] for j in QT_PARTS.get(p, (p,) if p in self.index else ()))
        return out

    def _on_home(self, req: Any) -> Any:
        idx = self._joints_of(req.parts)
        self._write({"t": time.time(), "service": "home", "parts": list(req.parts)})
        with self.lock:
            if idx:
                self.servo.set_target(idx, self.home_reading[idx])
        return self.srvs.homeResponse(status=bool(idx))

    def _on_mode(self, req: Any) -> Any:
        idx = self._joints_of(req.parts)
        self._write({"t": time.time(), "service": "setControlMode", "parts": list(req.parts), "mode": req.mode})
        with self.lock:
            if idx and req.mode in (0, 1, 2):
                self.servo.set_mode(idx, int(req.mode))
        return self.srvs.set_control_modeResponse(status=bool(idx) and req.mode in (0, 1, 2))

    def _on_velocity(self, req: Any) -> Any:
        idx = self._joints_of(req.parts)
        ok = bool(idx) and 1 <= req.velocity <= 100
        self._write({"t": time.time(), "service": "setVelocity", "parts": list(req.parts), "velocity": req.velocity})
        if ok:
            with self.lock:
                self.servo.set_velocity(idx, float(req.velocity))
        return self.srvs.set_velocityResponse(status=ok)

    def spin(self) -> None:

        period = 1.0 / self.rate_hz
        last = time.monotonic()
        next_t = last
        while not self.rospy.is_shutdown():
            now = time.monotonic()
            stamp = self.rospy.Time.from_sec(time.time())  # the instant the servos are stepped to
            with self.lock:
                self.servo.step(now - last)
                q, qd = self.servo.q.copy(), self.servo.qd.copy()
            last = now
            self.state_pub.publish(joint_state_message(q, stamp=stamp, velocity=qd))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", help="append every received command/service call as JSON lines")
    parser.add_argument("--initial-deg", type=float, nargs=8, metavar="DEG",
                        help=f"initial pose in model degrees, order {' '.join(QT_JOINT_NAMES)} (default: home)")
    parser.add_argument("--rate", type=float, default=30.0, help="joint state rate, Hz (default 30)")
    parser.add_argument("--calibration", metavar="FILE", default=None,
                        help="per-robot calibration YAML: readings = model angle + zero offset, measured "
                             "stops (default: RETARGET_CALIBRATION, else none)")
    parser.add_argument("--servo-limits", metavar="FILE", default=None,
                        help="limits YAML the simulated servos obey (stops, velocity, acceleration), "
                             "e.g. to test `retarget robot measure-limits` (default: the model's, no acceleration bound)")
    args = parser.parse_args(argv)

    import dataclasses

    from retarget.backends.ros.env import init_node

    # this process's robot: the environment's profile (RETARGET_*), --calibration over it
    profile = RobotProfile.from_env() or RobotProfile()
    if args.calibration is not None:
        profile = dataclasses.replace(profile, calibration=args.calibration)
    robot = robot_for(profile)
    rospy = init_node("qt_robot_sim", anonymous=False)
    q0 = np.radians(args.initial_deg) if args.initial_deg else robot.home.copy()
    log = open(args.log, "a", encoding="utf-8") if args.log else None  # noqa: SIM115
    try:
        driver = SimulatedDriver(robot, q0, log, rate_hz=args.rate, servo_limits=args.servo_limits)
        print("driver_sim ready", flush=True)
        driver.spin()
    except KeyboardInterrupt:
        pass
    finally:
        rospy.signal_shutdown("driver_sim exit")
        if log is not None:
            log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
