"""What an executor needs from a robot: :class:`RobotInterface`, and two implementations.

* :class:`SimulatedRobot`: a :class:`~retarget.execution.servo.ServoModel` run at a
  fixed control rate (QTrobot's advanced motor mode runs at 30 Hz).
* :class:`OpenLoopRobot`: the paper's open-loop evaluation (Fig. 4): the control
  output is taken as the measurement, i.e. a perfect, instantaneous robot.

A ROS implementation would read ``/qt_robot/joints/state`` in :meth:`read`,
publish whole parts in :meth:`command` and ``rospy.Rate.sleep()`` in :meth:`tick`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from retarget.execution.servo import ServoConfig, ServoModel
from retarget.robot import QT_JOINT_NAMES

#: QTrobot advanced motor mode control-loop rate (QTROBOT_FACTS.md §2).
QT_ADVANCED_CONTROL_RATE_HZ = 30.0

#: The authors' start pose (SBDL ``PID_online``): right arm [-90, -60, -35],
#: left arm [90, -60, -35], head [0, 1] degrees; QT_JOINT_NAMES order, radians.
AUTHORS_START_POSE = np.radians([0.0, 1.0, -90.0, -60.0, -35.0, 90.0, -60.0, -35.0])


@runtime_checkable
class RobotInterface(Protocol):
    """A position-controlled robot as an executor sees it (radians, ``joint_names`` order).

    ``read()`` returns the latest measured joint positions; ``command(q)`` sets a
    position set-point for all joints; ``tick()`` waits for the next control
    cycle (a real robot sleeps, a simulation advances its clock by
    ``1 / control_rate_hz``); ``time_s`` is the time since the interface started.
    A robot whose measurements can go stale (ROS) also has ``state_age_s()``: seconds since
    its newest joint state; :func:`retarget.execution.tracking.track` hands it to the watchdog.
    """

    joint_names: tuple[str, ...]
    control_rate_hz: float

    def read(self) -> np.ndarray: ...

    def command(self, q: np.ndarray) -> None: ...

    def tick(self) -> None: ...

    @property
    def time_s(self) -> float: ...


class SimulatedRobot:
    """QTrobot simulated by servo models at a fixed control rate.

    Args:
        servo_config: servo parameters (joint limits inside, or None).
        control_rate_hz: control-loop rate; each :meth:`tick` advances 1/rate s.
        start: initial joint positions (rad); default :data:`AUTHORS_START_POSE`.
        seed: seed of the measurement noise.
        joint_names: joint order (default QT_JOINT_NAMES).
    """

    def __init__(self, servo_config: ServoConfig | None = None, control_rate_hz: float = QT_ADVANCED_CONTROL_RATE_HZ,
                 start: np.ndarray | None = None, seed: int | None = 0,
                 joint_names: tuple[str, ...] = QT_JOINT_NAMES) -> None:
        if not control_rate_hz > 0:
            raise ValueError(f"control_rate_hz must be > 0, got {control_rate_hz}")
        self.joint_names = tuple(joint_names)
        self.control_rate_hz = float(control_rate_hz)
        start = AUTHORS_START_POSE if start is None else np.asarray(start, float)
        self.servo = ServoModel(servo_config or ServoConfig(), start, seed=seed)

    def read(self) -> np.ndarray:
        return self.servo.measure()

    def command(self, q: np.ndarray) -> None:
        self.servo.command(q)

    def tick(self) -> None:
        self.servo.step(1.0 / self.control_rate_hz)

    @property
    def time_s(self) -> float:
        return self.servo.time_s


class OpenLoopRobot:
    """The paper's open-loop evaluation: the measurement is the last control output.

    Commands take effect instantly; ``tick()`` advances the clock by
    ``1 / control_rate_hz`` (bookkeeping only). Commands are clipped to
    ``lower``/``upper`` when given, as a real robot would.
    """

    def __init__(self, start: np.ndarray | None = None, control_rate_hz: float = 100.0,
                 lower: np.ndarray | None = None, upper: np.ndarray | None = None,
                 joint_names: tuple[str, ...] = QT_JOINT_NAMES) -> None:
        self.joint_names = tuple(joint_names)
        self.control_rate_hz = float(control_rate_hz)
        self._q = np.array(AUTHORS_START_POSE if start is None else start, dtype=float)
        self._lower = lower
        self._upper = upper
        self._t = 0.0

    def read(self) -> np.ndarray:
        return self._q.copy()

    def command(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float).reshape(self._q.shape)
        if self._lower is not None:
            q = np.clip(q, self._lower, self._upper)
        self._q = q.copy()

    def tick(self) -> None:
        self._t += 1.0 / self.control_rate_hz

    @property
    def time_s(self) -> float:
        return self._t
