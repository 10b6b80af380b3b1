"""What `play` sends is what was checked: the attacks of issue 10 without a ROS master.

Each test drives :func:`retarget.backends.ros.player.play` (the loop ``retarget play`` runs) on a
stand-in robot with a simulated clock, so nothing depends on scheduling. The same attacks
on a real roscore are in ``test_ros_graph.py`` and ``test_calibration_wire.py``.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.robot import QT_JOINT_NAMES, stock_robot

RSP = QT_JOINT_NAMES.index("RightShoulderPitch")
#: right arm raised in front, head turned a little: RightShoulderPitch 50.6 -> 130.6 deg sweeps
#: the forearm through the head (22 mm deep at the worst sample) while both ends are clear
BEFORE_HEAD = np.radians([-4.1, 0.0, 50.6, -46.6, -73.1, 90.0, -55.0, -35.0])


def _checker():
    from retarget.robot import stock_robot
    from retarget.backends.ros.safety import SendChecker

    return SendChecker(stock_robot("v1").limits, stock_robot("v1").collision_model)


def _through_the_head():
    from retarget.motion.path import JointPath

    behind = BEFORE_HEAD.copy()
    behind[RSP] = math.radians(130.6)
    return JointPath(QT_JOINT_NAMES, [0.0, 2.0], [BEFORE_HEAD, behind], method="test")  # 40 deg/s < 60


class StuckRobot:
    """Accepts every command, never moves (a switched-off or blocked robot); simulated clock."""

    joint_names = QT_JOINT_NAMES
    control_rate_hz = 30.0

    def __init__(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float).copy()
        self.sent: list[np.ndarray] = []
        self.time_s = 0.0

    def read(self) -> np.ndarray:
        return self.q.copy()

    def command(self, q: np.ndarray) -> np.ndarray:
        self.sent.append(np.asarray(q, dtype=float).copy())
        return self.sent[-1]

    def tick(self) -> None:
        self.time_s += 1.0 / self.control_rate_hz


class FollowingRobot(StuckRobot):
    """Reaches each command one tick later; optionally its joint states stop at ``stale_after`` s
    (the driver died) or one reading jumps at ``jump_at`` s."""

    def __init__(self, q, *, stale_after: float = math.inf, jump_at: float = math.inf, jump=None) -> None:
        super().__init__(q)
        self.pending = self.q.copy()
        self.stale_after, self.jump_at, self.jump = stale_after, jump_at, jump
        self.last_state_t = 0.0

    def tick(self) -> None:
        super().tick()
        if self.time_s <= self.stale_after:
            self.q, self.last_state_t = self.pending.copy(), self.time_s
        if self.time_s >= self.jump_at:
            self.q = self.q + self.jump

    def command(self, q):
        self.pending = super().command(q)
        return self.pending

    def state_age_s(self) -> float:
        return self.time_s - self.last_state_t


def test_frames_clear_but_the_move_between_them_collides_is_refused(tmp_path: Path, capsys) -> None:
    from retarget.checks.verdict import check
    from retarget.cli.main import main
    from retarget.robot import stock_robot

    motion = _through_the_head()
    c, _ = _checker().clearances(motion.positions)
    assert np.all(c > 0.005)  # each frame alone is clear
    res = check(stock_robot("v1"), motion, start=None)
    assert not res.ok
    assert "Head|RightForearm" in res.problems[0] and res.min_clearance_pair == "Head|RightForearm"
    assert res.min_clearance_m < -0.02  # 10 mm margin + 22 mm inside the head
    motion.save(tmp_path / "head.json")
    assert main(["play", str(tmp_path / "head.json"), "--dry-run", str(tmp_path / "dry.json")]) == 2
    assert "Head|RightForearm" in capsys.readouterr().err and not (tmp_path / "dry.json").exists()


def test_commands_are_checked_between_ticks_not_only_at_them() -> None:
    """Two commands 0.1 s apart, each clear: the 5 ms samples of the move between them are not."""
    checker = _checker()
    a, b = BEFORE_HEAD, BEFORE_HEAD.copy()
    b[RSP] = math.radians(130.6)
    assert checker.check(np.vstack([a, b])[:, :], np.array([0.0, 2.0])).ok is False
    dense, row = checker.densify(np.vstack([a, b]), np.array([0.0, 2.0]))
    assert len(dense) == 401 and row[0] == 0 and np.all(row[1:] == 1)  # 2 s at 5 ms
    np.testing.assert_allclose(dense[[0, -1]], [a, b])


def _near_the_head() -> tuple[np.ndarray, np.ndarray]:
    """A start and an end 2 mm short of the head on the line of :data:`BEFORE_HEAD`."""
    start = BEFORE_HEAD.copy()
    start[RSP] = math.radians(20.0)
    end = BEFORE_HEAD.copy()
    end[RSP] = math.radians(54.0)
    return start, end


def test_pid_on_a_robot_that_does_not_move_never_leaves_the_tube_nor_collides() -> None:
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import PidGains, play
    from retarget.backends.ros.safety import WatchdogConfig

    checker = _checker()
    start, end = _near_the_head()
    path = JointPath(QT_JOINT_NAMES, [0.0, 1.0], [start, end], method="test")  # 34 deg/s toward the head
    assert checker.check(path.positions, path.times).ok  # the checked path itself is clear
    robot = StuckRobot(start)
    # watchdog bound opened so the PID runs the whole motion against the head
    rep = play(robot, path, pid=PidGains(), watchdog=WatchdogConfig(max_tracking_error_rad=math.pi), settle_s=2.0, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    sent = np.asarray(robot.sent)
    assert rep.stopped is None and len(sent) == len(rep.reference)
    offset = np.abs(sent - rep.reference)
    assert offset.max() <= math.radians(5.0) + 1e-12  # the tube
    assert offset.max() > math.radians(4.0)  # ... and the PID did push to its edge
    lim = checker.limits
    assert np.all(sent >= lim.lower - 1e-12) and np.all(sent <= lim.upper + 1e-12)
    sent_check = checker.check(sent, np.arange(len(sent)) / robot.control_rate_hz)
    assert sent_check.ok, sent_check.problem  # clear at 5 ms, within velocity limits
    assert rep.safety["commands_replaced_by_reference"] > 0  # the tube's edge collides; the reference does not
    # with the default watchdog the same robot is stopped by its tracking error
    robot = StuckRobot(start)
    rep = play(robot, path, pid=PidGains(), limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert rep.stopped is not None and "tracking error RightShoulderPitch" in rep.stopped
    assert len(robot.sent) == rep.times.size + 1  # the loop's commands, then the hold of the last one
    np.testing.assert_array_equal(robot.sent[-1], robot.sent[-2])


def test_start_pose_in_collision_is_left_with_rising_clearance() -> None:
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play
    from retarget.backends.ros.safety import leaves_monotonically

    checker = _checker()
    home = np.asarray(stock_robot("v1").home.copy())
    start = home.copy()
    start[2:5] = np.radians([-90.2, -62.68, -40.0])  # right hand 10 mm inside the body's margin
    assert checker.clearances(start)[0][0] < -0.009
    first = home.copy()
    first[0] = math.radians(20)
    robot = FollowingRobot(start)
    rep = play(robot, JointPath(QT_JOINT_NAMES, [0.0, 1.0], [first, first]), settle_s=0.2, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert rep.stopped is None and rep.transition["escape_ticks"] > 0
    dense, _ = checker.densify(np.asarray(robot.sent), np.arange(len(robot.sent)) / 30.0)
    c = checker.clearances(dense)[0]
    assert c[0] < 0 and leaves_monotonically(c) is not None  # rising until clear, clear after


def test_a_start_pose_with_no_rising_escape_is_refused_before_anything_is_sent() -> None:
    from retarget.errors import VerificationError
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play

    class Everywhere:  # stand-in model: in collision wherever the robot is
        def min_clearance(self, q):
            return -0.01, "Body|RightHand"

    home = np.asarray(stock_robot("v1").home.copy())
    robot = StuckRobot(home)
    with pytest.raises(VerificationError, match="start pose is in self-collision"):
        play(robot, JointPath(QT_JOINT_NAMES, [0.0], [home]), collision_model=Everywhere(), limits=stock_robot("v1").limits)
    assert robot.sent == []


def test_readings_outside_the_limits_refuse_the_start_and_stop_the_motion() -> None:
    from retarget.errors import VerificationError
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play

    home = np.asarray(stock_robot("v1").home.copy())
    target = home.copy()
    target[0] = math.radians(30)
    path = JointPath(QT_JOINT_NAMES, [0.0, 2.0], [home, target])
    bad = home.copy()
    bad[1] = math.radians(40.0)  # HeadPitch, limit 25 deg
    robot = StuckRobot(bad)
    with pytest.raises(VerificationError, match="HeadPitch 40.0 deg outside"):
        play(robot, path, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert robot.sent == []
    jump = np.zeros(8)
    jump[1] = math.radians(40.0)
    robot = FollowingRobot(home, jump_at=1.0, jump=jump)
    rep = play(robot, path, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert rep.stopped is not None and "HeadPitch" in rep.stopped
    assert rep.times[-1] < 1.0  # nothing sent once the reading was read
    assert np.all(np.asarray(robot.sent)[:, 1] <= math.radians(25.0) + 1e-12)


def test_stale_joint_states_stop_within_the_bound() -> None:
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play

    home = np.asarray(stock_robot("v1").home.copy())
    target = home.copy()
    target[RSP] = math.radians(-20)
    path = JointPath(QT_JOINT_NAMES, [0.0, 3.0], [home, target])
    robot = FollowingRobot(home, stale_after=1.0)  # the driver dies 1 s in
    rep = play(robot, path, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert rep.stopped is not None and "joint states" in rep.stopped
    assert rep.state_age_s.max() <= 0.3  # no command was sent on a state older than the bound
    last_command_t = 1.0 + rep.state_age_s[-1]
    assert 1.0 + 0.3 - 1 / 30 <= last_command_t <= 1.0 + 0.3  # ... and it stopped at the bound


@functools.lru_cache(maxsize=1)
def _limits():

    return stock_robot("v1").limits


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=8, max_size=8), st.lists(st.floats(-0.2, 0.2), min_size=8, max_size=8),
       st.lists(st.floats(-0.1, 0.1), min_size=8, max_size=8), st.lists(st.floats(-0.087, 0.087), min_size=8, max_size=8))
def test_the_tube_keeps_every_command_near_its_reference_and_within_the_limits(cand, ref1, step, prev_off) -> None:
    from retarget.backends.ros.safety import CommandTube

    lim = _limits()
    mid = 0.5 * (lim.lower + lim.upper)
    r0 = np.clip(mid + np.asarray(ref1), lim.lower, lim.upper)
    r1 = np.clip(r0 + np.asarray(step) * lim.velocity / 30.0, lim.lower, lim.upper)
    tube = CommandTube(lim, np.vstack([r0, r1]), 30.0)
    previous = np.clip(r0 + np.asarray(prev_off), np.maximum(lim.lower, r0 - tube.tube_rad),
                       np.minimum(lim.upper, r0 + tube.tube_rad))  # the invariant at tick 0
    u = tube(1, r1 + np.asarray(cand), previous)
    assert np.all(np.abs(u - r1) <= tube.tube_rad + 1e-12)
    assert np.all(u >= lim.lower - 1e-12) and np.all(u <= lim.upper + 1e-12)
    assert np.all(np.abs(u - previous) <= np.maximum(tube.max_step, np.abs(r1 - r0)) + 1e-12)


def test_one_tracking_law_for_the_player_and_the_simulator() -> None:
    """PidGains' rule (integral of ki*e clipped to the windup) is TrackingLaw's with limit windup/ki."""
    from retarget.execution.tracking import TrackingLaw
    from retarget.backends.ros.player import PidGains

    g = PidGains(kp=0.5, ki=2.0, kd=0.1, windup_rad=0.01)
    law = TrackingLaw(g.tracking_gains(), 8, 1 / 30)
    rng = np.random.default_rng(3)
    integral, prev = np.zeros(8), None
    for _ in range(60):
        ref, y = rng.normal(size=8), rng.normal(size=8) * 0.05
        e = ref - y
        integral = np.clip(integral + g.ki * e / 30, -g.windup_rad, g.windup_rad)
        de = np.zeros(8) if prev is None else (e - prev) * 30
        prev = e
        np.testing.assert_allclose(law(ref, None, y), ref + g.kp * e + integral + g.kd * de, atol=1e-12)


def test_watchdog_tracks_against_the_range_of_recent_commands():
    """``Watchdog.check`` (live): the tracking error is the distance to the per-joint range of the
    newest command and the recent ones; play's form (no ``recent``) is |reference - y|."""
    from retarget.execution.tracking import StopMotion
    from retarget.backends.ros.safety import Watchdog, WatchdogConfig

    dog = Watchdog(WatchdogConfig(), stock_robot("v1").limits, ())
    home = np.asarray(stock_robot("v1").home.copy())
    ahead = home.copy()
    ahead[RSP] += math.radians(30)
    halfway = home.copy()
    halfway[RSP] += math.radians(15)
    dog.check(halfway, 0.0, ahead, np.asarray([home]))  # on its way from home: no error
    assert dog.max_error_seen == 0.0
    with pytest.raises(StopMotion, match="tracking error RightShoulderPitch 30.0 deg"):
        dog.check(home, 0.0, ahead)  # play's form: 30 deg from the reference
    behind = home.copy()
    behind[RSP] -= math.radians(25)
    with pytest.raises(StopMotion, match="tracking error RightShoulderPitch 25.0 deg"):
        dog.check(behind, 0.0, ahead, np.asarray([home, halfway]))  # 25 deg outside the range
    with pytest.raises(StopMotion, match="joint states 0.40 s old"):
        dog.check(home, 0.4, None)
