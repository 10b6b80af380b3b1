"""Calibration zero offsets on the robot path: the wire carries the robot's readings
(model angle + zero offset), this side works in model angles.

Unit level with the dry-run robot and with :class:`RosRobot` over a stand-in rospy, and end to
end on the real middleware (roscore, the simulated driver, ``retarget play``) when ROS is installed.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from retarget.robot import QT_JOINT_NAMES, Robot, RobotProfile, stock_robot

RSP = QT_JOINT_NAMES.index("RightShoulderPitch")
OFFSET_DEG = 5.0


def _calibration(tmp_path: Path, stops: bool = False) -> Path:
    f = tmp_path / "robot.yaml"
    extra = ", lower: -100.0, upper: 80.0" if stops else ""
    f.write_text(f"units: degrees\nrobot: test\njoints:\n  RightShoulderPitch: {{zero_offset: {OFFSET_DEG}{extra}}}\n")
    return f


def _pose() -> np.ndarray:
    q = np.asarray(stock_robot("v1").home.copy(), dtype=float).copy()
    q[RSP] = math.radians(-40.0)
    return q


def test_dry_run_records_robot_readings_and_reads_back_model_angles(tmp_path) -> None:
    from retarget.backends.ros.backend import DryRunRobot

    robot = DryRunRobot(_pose(), calibration=_calibration(tmp_path), robot=stock_robot("v1"))  # the gate allows no jump: start there
    q = _pose()
    sent = robot.command(q)
    np.testing.assert_allclose(sent, q)  # the model command
    np.testing.assert_allclose(robot.read(), q)  # read-back model pose unchanged
    wire = robot.sent[-1]["topics"]
    assert wire["right_arm"][0] == pytest.approx(-40.0 + OFFSET_DEG)
    assert wire["right_arm"][1:] == pytest.approx(np.degrees(q[RSP + 1:RSP + 3]).tolist())
    assert wire["head"] == pytest.approx(np.degrees(q[:2]).tolist())  # no offset: unchanged
    doc = json.loads(robot.save(tmp_path / "dry.json").read_text())
    assert doc["calibration"]["zero_offset_deg"]["RightShoulderPitch"] == pytest.approx(OFFSET_DEG)
    assert doc["commands"][-1]["topics"]["right_arm"][0] == pytest.approx(-35.0)


def test_guard_checks_model_limits_and_the_wire_stays_within_measured_stops(tmp_path) -> None:
    from retarget.backends.ros.backend import DryRunRobot

    robot = DryRunRobot(stock_robot("v1").home.copy(), calibration=_calibration(tmp_path, stops=True), robot=stock_robot("v1"))
    # measured stops are readings: model limits = stop - offset = [-105, 75] deg
    assert math.degrees(robot.limits.upper[RSP]) == pytest.approx(75.0)
    assert math.degrees(robot.limits.lower[RSP]) == pytest.approx(-105.0)
    q = np.asarray(stock_robot("v1").home, dtype=float).copy()
    clipped = 0
    for target, model, reading in ((78.0, 75.0, 80.0), (-104.0, -104.0, -99.0), (-120.0, -105.0, -100.0)):
        start = q.copy()
        start[RSP] = math.radians(model)  # the gate allows no jump: each robot starts at the clipped pose
        robot = DryRunRobot(start, calibration=_calibration(tmp_path, stops=True), collision_model=None, robot=stock_robot("v1"))
        q[RSP] = math.radians(target)
        sent = robot.command(q)
        assert math.degrees(sent[RSP]) == pytest.approx(model)
        assert robot.sent[-1]["topics"]["right_arm"][0] == pytest.approx(reading)
        clipped += robot.guard.report.clipped_position
    assert clipped == 2


def test_dry_run_takes_the_robots_calibration(tmp_path) -> None:
    from retarget.backends.ros.backend import DryRunRobot

    calibrated = Robot(RobotProfile(calibration=str(_calibration(tmp_path))))
    robot = DryRunRobot(_pose(), robot=calibrated)
    robot.command(_pose())
    assert robot.sent[-1]["topics"]["right_arm"][0] == pytest.approx(-35.0)
    plain = DryRunRobot(_pose(), robot=stock_robot("v1"))  # no calibration: readings are model angles
    plain.command(_pose())
    assert plain.sent[-1]["topics"]["right_arm"][0] == pytest.approx(-40.0)


class _FakeRospy(types.SimpleNamespace):
    """Just what RosRobot touches: publishers that record, a subscriber whose callback we call."""

    def __init__(self) -> None:
        super().__init__(published={}, callbacks={})
        rospy = self

        class Publisher:
            def __init__(self, topic, _type, queue_size=1):  # noqa: ANN001
                self.name, self.msgs = topic, rospy.published.setdefault(topic, [])

            def publish(self, msg):  # noqa: ANN001
                self.msgs.append(list(msg.data))

            def get_num_connections(self) -> int:
                return 1

            def unregister(self) -> None:
                pass

        class Subscriber:
            def __init__(self, topic, _type, callback, queue_size=1):  # noqa: ANN001
                rospy.callbacks[topic] = callback

            def unregister(self) -> None:
                pass

        self.Publisher, self.Subscriber = Publisher, Subscriber
        self.is_shutdown = lambda: False


def test_ros_robot_converts_commands_and_joint_states(tmp_path, monkeypatch) -> None:
    import retarget.backends.ros.env as env
    import retarget.backends.ros.messages as messages
    from retarget.backends.ros.backend import RosRobot
    from retarget.backends.ros.messages import COMMAND_TOPICS, JOINT_STATE_ORDER, JOINT_STATE_TOPIC

    fake = _FakeRospy()

    class Float64MultiArray:
        def __init__(self, data):  # noqa: ANN001
            self.data = data

    monkeypatch.setattr(env, "import_rospy", lambda: fake)
    monkeypatch.setattr(env, "init_node", lambda *a, **k: fake)
    monkeypatch.setattr(messages, "std_msgs", lambda: (Float64MultiArray, object))
    robot = RosRobot(robot=stock_robot("v1"), control_rate_hz=30.0, calibration=_calibration(tmp_path, stops=True), claim=False,
                     watchdog=None)
    q = _pose()
    # the robot reports its reading; read() gives the model angle back
    readings = dict(zip(QT_JOINT_NAMES, np.degrees(robot.wire.to_wire(q))))
    stamp = types.SimpleNamespace(to_sec=lambda: 0.0)
    msg = types.SimpleNamespace(name=list(JOINT_STATE_ORDER), position=[readings[n] for n in JOINT_STATE_ORDER],
                                header=types.SimpleNamespace(stamp=stamp))
    fake.callbacks[JOINT_STATE_TOPIC](msg)
    np.testing.assert_allclose(robot.read(), q, atol=1e-12)
    robot.command(q)  # the gate starts from the measured pose
    arm = fake.published[COMMAND_TOPICS["right_arm"]][-1]
    assert arm[0] == pytest.approx(-40.0 + OFFSET_DEG)
    np.testing.assert_allclose(np.degrees(robot.last_wire[RSP]), -35.0)
    # the guard clips in model space before the offset: the wire never passes the measured stop
    q[RSP] = math.radians(75.0)
    robot.gate.arm(q)  # (the gate allows no jump: start next to the stop)
    q[RSP] = math.radians(79.0)
    robot.command(q)
    assert fake.published[COMMAND_TOPICS["right_arm"]][-1][0] == pytest.approx(80.0)


def _ros_available() -> bool:
    try:
        from retarget.backends.ros.env import ros_available

        return ros_available()
    except Exception:  # noqa: BLE001
        return False


@pytest.mark.ros
@pytest.mark.skipif(not _ros_available(), reason="ROS 1 (rospy, roscore) not available")
def test_play_on_the_real_middleware_sends_readings_and_tracks_model_angles(tmp_path) -> None:
    """roscore + the simulated driver (calibrated like the robot) + ``retarget --calibration F play``."""
    from retarget.motion.path import JointPath
    from retarget.backends.ros.harness import RosGraph

    cal = _calibration(tmp_path)
    q0 = np.asarray(stock_robot("v1").home.copy(), dtype=float)
    q1 = q0.copy()
    q1[RSP] -= math.radians(30.0)
    t = np.arange(0.0, 2.3 + 1e-9, 1.0 / 30.0)
    s = np.clip(t / 1.5, 0.0, 1.0)
    s = (1 - np.cos(np.pi * s)) / 2  # at rest at both ends, then held 0.8 s
    motion = JointPath(QT_JOINT_NAMES, t, q0 + (q1 - q0) * s[:, None], method="test").save(tmp_path / "m.json")
    report = tmp_path / "report.json"
    with RosGraph() as graph:
        log = tmp_path / "driver.jsonl"
        graph.start("retarget.backends.ros.driver_sim", "--log", str(log), "--calibration", str(cal), name="driver",
                    wait_topic="/qt_robot/joints/state", wait_service="/qt_robot/motors/setVelocity")
        out = subprocess.run([sys.executable, "-m", "retarget.cli.main", "--calibration", str(cal), "play",
                              str(motion), "--robot", "ros", "--master", graph.master_uri, "--report", str(report)],
                             env=graph.env, capture_output=True, text=True, timeout=90)
        assert out.returncode == 0, out.stdout + out.stderr
        entries = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    arm = [e["deg"] for e in entries if e.get("part") == "right_arm"]
    assert arm, "no right-arm command reached the driver"
    assert arm[-1][0] == pytest.approx(math.degrees(q1[RSP]) + OFFSET_DEG, abs=1e-6)  # wire = model + 5 deg
    summary = json.loads(report.read_text())
    # the read-back model pose follows the model command: no 5 deg bias. A bias survives any
    # shift in time; lag does not (servo lag, transport, a busy machine): after the best shift
    # what is left is bounded by how much the recorded delays varied (tick gaps, state ages)
    assert max(abs(v) for v in summary["final_error_deg"].values()) < 0.5, summary
    peak = math.degrees(math.radians(30.0) * math.pi / (2 * 1.5))  # deg/s of the cosine move
    jitter_s = summary["max_tick_interval_s"] - 1 / 30 + summary["max_state_age_s"]
    assert summary["tracking_max_deg_lag_aligned"] < 0.5 + peak * (1 / 30 + jitter_s), summary


@pytest.mark.ros
@pytest.mark.skipif(not _ros_available(), reason="ROS 1 (rospy, roscore) not available")
def test_a_reading_outside_the_limits_is_refused_not_clipped(tmp_path) -> None:
    """A robot whose HeadPitch reads 35 deg (limit 25; its calibration, +10 deg, is one the player
    was not given): ``play`` refuses in one line, exit 2, and sends nothing."""
    from retarget.motion.path import JointPath
    from retarget.backends.ros.harness import RosGraph

    cal = tmp_path / "head10.yaml"
    cal.write_text("units: degrees\nrobot: test\njoints:\n  HeadPitch: {zero_offset: 10.0}\n")
    q0 = np.asarray(stock_robot("v1").home, dtype=float)
    start = q0.copy()
    start[QT_JOINT_NAMES.index("HeadPitch")] = math.radians(25.0)  # the model's limit: reading 35 deg
    motion = JointPath(QT_JOINT_NAMES, [0.0, 1.0], [q0, q0], method="test").save(tmp_path / "m.json")
    with RosGraph() as graph:
        log = tmp_path / "driver.jsonl"
        graph.start("retarget.backends.ros.driver_sim", "--log", str(log), "--calibration", str(cal), "--initial-deg",
                    *[f"{d:.3f}" for d in np.degrees(start)], name="driver",
                    wait_topic="/qt_robot/joints/state", wait_service="/qt_robot/motors/setVelocity")
        out = subprocess.run([sys.executable, "-m", "retarget.cli.main", "play", str(motion), "--robot", "ros",
                              "--master", graph.master_uri], env=graph.env, capture_output=True, text=True, timeout=90)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "HeadPitch 35.0 deg outside" in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    entries = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    assert not [e for e in entries if "part" in e]
