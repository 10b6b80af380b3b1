"""Both QTrobot motor modes over a real roscore, against a stand-in robot that shares none of our code.

``tests/ros_mode_driver.py`` is the robot as LuxAI describes it: normal mode runs its motor loop and
joint states at 3 Hz in degrees (position topics); advanced mode publishes radians at 30 Hz and
takes ``FollowJointTrajectoryActionGoal`` goals. ``retarget play`` measures the mode at connect
(no flag), plays a motion through to its end with the watchdog armed, and stops within 1 s when
the joint states stop. Every timing assertion reads the recorded timestamps (the driver's log,
the play report), never a wall-clock budget.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from retarget.robot import QT_JOINT_NAMES
from retarget.backends.ros.env import ros_available
from tests.conftest import wait_for

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(not ros_available(), reason="ROS 1 (rospy, roscore) not available"),
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),
]

DRIVER = Path(__file__).with_name("ros_mode_driver.py")
CLI = [sys.executable, "-m", "retarget.cli.main"]
REST_DEG = {"HeadYaw": 0.0, "HeadPitch": 0.0, "RightShoulderPitch": -90.0, "RightShoulderRoll": -55.0,
            "RightElbowRoll": -35.0, "LeftShoulderPitch": 90.0, "LeftShoulderRoll": -55.0, "LeftElbowRoll": -35.0}
RSP = QT_JOINT_NAMES.index("RightShoulderPitch")
#: staleness bounds the play must use: modes.staleness_bound at 3 Hz and 30 Hz
BOUND = {"normal": 0.65, "advanced": 0.3}


def _log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def _rsp_commands_deg(entries: list[dict]) -> list[tuple[float, float]]:
    """``(receive time, RightShoulderPitch deg)`` of every right-arm command or goal the driver got."""
    out = []
    for e in entries:
        if e.get("part") != "right_arm":
            continue
        if "deg" in e:
            out.append((e["t"], e["deg"][0]))
        else:  # a goal: radians, by name
            out.append((e["t"], math.degrees(e["rad"][e["names"].index("RightShoulderPitch")])))
    return out


@pytest.fixture(params=["normal", "advanced"])
def robot_in(request, tmp_path):
    """A roscore and the stand-in robot in one mode: yields (graph, driver process, its log, mode)."""
    from retarget.backends.ros.harness import RosGraph

    mode = request.param
    log = tmp_path / f"{mode}_driver.jsonl"
    with RosGraph() as graph:
        proc = graph._spawn([sys.executable, str(DRIVER), "--mode", mode, "--log", str(log)], "mode_driver")
        assert wait_for(lambda: graph.has_publisher("/qt_robot/joints/state"), 20), graph.log("mode_driver")
        yield graph, proc, log, mode


def _motion(tmp_path: Path, half_s: float, lift_deg: float = 30.0) -> Path:
    """Rest -> RightShoulderPitch raised by ``lift_deg`` -> rest, cosine blends, 30 Hz frames."""
    from retarget.motion.path import JointPath

    rest = np.radians([REST_DEG[n] for n in QT_JOINT_NAMES])
    t = np.arange(0.0, 2 * half_s + 1e-9, 1 / 30)
    s = (1 - np.cos(np.pi * t / half_s)) / 2
    q = np.repeat(rest[None], len(t), axis=0)
    q[:, RSP] += math.radians(lift_deg) * s
    out = tmp_path / "lift.json"
    JointPath(QT_JOINT_NAMES, t, q, method="test").save(out)
    return out


def _play(graph, motion: Path, report: Path) -> subprocess.Popen:
    return subprocess.Popen([*CLI, "play", str(motion), "--robot", "ros", "--master", graph.master_uri,
                             "--report", str(report)], env=graph.env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, start_new_session=True)


def test_play_runs_to_its_end_with_the_watchdog_armed(robot_in, tmp_path: Path) -> None:
    graph, _, log, mode = robot_in
    motion, report = _motion(tmp_path, half_s=2.0), tmp_path / "report.json"
    proc = _play(graph, motion, report)
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        graph.stop(proc)
    text = out.decode()
    assert proc.returncode == 0, text
    units = "deg" if mode == "normal" else "rad"
    assert f"motor mode: {mode} ({units}, joint states" in text and "measured" in text, text
    summary = json.loads(report.read_text())
    assert summary["stopped"] is None and not summary["interrupted"], summary
    safety = summary["safety"]
    assert safety["motor_mode"]["mode"] == mode and safety["motor_mode"]["units"] == units
    assert safety["watchdog"]["max_state_age_s"] == pytest.approx(BOUND[mode], abs=0.03)
    # the watchdog was armed and looked at every tick: ages recorded, all within the bound
    print(f"{mode}: {summary['ticks']} ticks, max state age {summary['max_state_age_s']:.3f} s "
          f"(bound {safety['watchdog']['max_state_age_s']:.2f} s), rate {safety['motor_mode']['state_rate_hz']:.2f} Hz")
    assert 0.0 < summary["max_state_age_s"] <= safety["watchdog"]["max_state_age_s"], summary
    if mode == "normal":  # at 3 Hz a state is up to 0.33 s old at a tick: no margin left under the old 0.3 s bound
        assert summary["max_state_age_s"] > 0.25, summary
        assert safety["motor_mode"]["loop_moves_checked"] > 0
    assert summary["ticks"] >= (4.0 + 1.0) * 30 - 1  # motion and settle, every tick
    entries = _log(log)
    rsp = _rsp_commands_deg(entries)
    peak = max(v for _, v in rsp)
    assert peak == pytest.approx(REST_DEG["RightShoulderPitch"] + 30.0, abs=0.5)  # the top was commanded
    assert rsp[-1][1] == pytest.approx(REST_DEG["RightShoulderPitch"], abs=0.05)  # and the end
    if mode == "advanced":  # commands were trajectory goals in radians, one point one period ahead
        goals = [e for e in entries if "rad" in e]
        assert goals and all(abs(e["reach_s"] - 1 / 30) < 1e-6 for e in goals)
        assert not any("deg" in e for e in entries)
    # the robot ended where the motion ends (its final reading, from the report)
    assert abs(summary["final_error_deg"]["RightShoulderPitch"]) < 1.0, summary


def test_play_stops_within_one_second_of_the_last_joint_state(robot_in, tmp_path: Path) -> None:
    graph, driver, log, mode = robot_in
    motion, report = _motion(tmp_path, half_s=4.0), tmp_path / "report.json"
    proc = _play(graph, motion, report)
    try:
        moving = lambda: any(v > REST_DEG["RightShoulderPitch"] + 8.0 for _, v in _rsp_commands_deg(_log(log)))  # noqa: E731
        assert wait_for(moving, 60), proc.stdout.read1().decode() if proc.poll() is not None else "no motion"
        driver.send_signal(signal.SIGUSR1)  # the joint states stop; the motors keep taking commands
        out, _ = proc.communicate(timeout=30)
    finally:
        graph.stop(proc)
    text = out.decode()
    assert proc.returncode == 3, text
    assert "STOPPED" in text and "joint states" in text and "Traceback" not in text, text
    entries = _log(log)
    muted = next(e for e in entries if e.get("muted"))
    last_state = muted["last_state"]
    commands = [t for t, _ in _rsp_commands_deg(entries)]
    assert commands[-1] > last_state  # it kept commanding while the states were fresh enough
    print(f"{mode}: last command {commands[-1] - last_state:.3f} s after the last joint state")
    assert commands[-1] - last_state <= 1.0, (commands[-1] - last_state, mode)
    summary = json.loads(report.read_text())
    assert summary["stopped"] is not None and "joint states" in summary["stopped"]


@pytest.fixture()
def normal_robot_sagging(tmp_path):
    """The 3 Hz normal-mode robot with its right elbow read 2 deg past its -7 deg limit (motors off)."""
    from retarget.backends.ros.harness import RosGraph

    log = tmp_path / "sag_driver.jsonl"
    with RosGraph() as graph:
        proc = graph._spawn([sys.executable, str(DRIVER), "--mode", "normal", "--log", str(log),
                             "--start", "RightElbowRoll=-5.0"], "mode_driver")
        assert wait_for(lambda: graph.has_publisher("/qt_robot/joints/state"), 20), graph.log("mode_driver")
        yield graph, log


def test_a_start_past_a_soft_limit_is_brought_back_inside_over_the_wire(normal_robot_sagging, tmp_path: Path) -> None:
    from retarget.robot import stock_robot

    graph, log = normal_robot_sagging
    motion, report = _motion(tmp_path, half_s=1.5), tmp_path / "report.json"
    proc = _play(graph, motion, report)
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        graph.stop(proc)
    assert proc.returncode == 0, out.decode()
    summary = json.loads(report.read_text())
    back = summary["safety"]["reentry"]
    assert back["joint"] == "RightElbowRoll" and back["reading_deg"] == pytest.approx(-5.0, abs=0.01)
    lim = stock_robot("v1").limits.reordered(QT_JOINT_NAMES)
    elbow = [e["deg"][2] for e in _log(log) if e.get("part") == "right_arm"]
    assert elbow and max(elbow) <= math.degrees(lim.upper[QT_JOINT_NAMES.index("RightElbowRoll")]) + 1e-6


def test_a_flag_that_contradicts_the_robot_is_one_line(robot_in, tmp_path: Path) -> None:
    """--motor-mode advanced against a normal-mode robot: the contradiction is one line, and with no
    trajectory controller to command, play ends in one line without sending anything."""
    graph, _, log, mode = robot_in
    if mode != "normal":
        pytest.skip("one direction is enough")
    motion = _motion(tmp_path, half_s=1.0)
    run = subprocess.run([*CLI, "play", str(motion), "--robot", "ros", "--master", graph.master_uri,
                          "--motor-mode", "advanced"], env=graph.env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stdout + run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines[0] == ("motor mode: --motor-mode advanced given, but the joint states read as deg (normal mode); "
                        "using advanced"), run.stderr
    assert len(lines) == 2 and "follow_joint_trajectory/goal" in lines[1] and "Traceback" not in run.stderr
    assert not [e for e in _log(log) if "part" in e]  # nothing reached the robot
