"""End to end on the real middleware: roscore, the simulated QTrobot driver node, a skeleton publisher.

One ``roscore`` on a free loopback port serves the whole module; this test
process is one rospy node (``init_node`` can run once per process), every
other node is a subprocess, and all of them are killed at the end even when a
test fails.

Tolerances (justified, not tuned):
* final pose: 1.0 deg after a 1 s settle — the authors' PID stops at
  epsilon = 1 deg (SBDL ``PID_online``), and the servo model's lag decays as
  exp(-t / 0.08 s), i.e. to nothing in 1 s;
* tracking while moving: ``v_peak * (tau + 2 / rate) + 0.5 deg`` — a
  first-order servo with time constant tau trails a ramp by ``v * tau``; the
  measurement is up to one joint-state period old and the command one
  control period, so two periods of ``v`` more; 0.5 deg for transport jitter.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.backends.ros.env import ros_available
from tests.conftest import wait_for

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(not ros_available(), reason="ROS 1 (rospy, roscore) not available"),
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # inside Debian rospy
]

TAU = 0.08  # DriverServos time constant (s)
RATE = 30.0


def idx(name: str) -> int:
    return QT_JOINT_NAMES.index(name)


def there_and_back(q_a: np.ndarray, q_b: np.ndarray, half_s: float, rate: float = 30.0):
    """A timed JointPath q_a -> q_b -> q_a, cosine blends (at rest at both ends)."""
    from retarget.motion.path import JointPath

    t = np.arange(0.0, 2 * half_s + 1e-9, 1.0 / rate)
    s = (1 - np.cos(np.pi * t / half_s)) / 2  # 0 -> 1 -> 0
    q = q_a + (q_b - q_a) * s[:, None]
    return JointPath(QT_JOINT_NAMES, t, q, method="test")


def peak_speed(path) -> float:
    return float(np.max(np.abs(np.diff(path.positions, axis=0)) / np.diff(path.times)[:, None]))


def read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def frames_a_busy_subscriber_keeps(live, span_s: float, period_s: float) -> float:
    """Lower bound on the frames a queue-1 subscriber takes from a stream of ``span_s`` seconds
    published every ``period_s``, from its own recorded processing times: each frame it takes
    occupies it for its latency, then it waits at most one period for the next; frames that
    arrive meanwhile are stale and dropped by design. Half of that, for descheduling between
    callbacks that no latency records."""
    busy = float(np.mean(live.stats.latency_s)) if live.stats.latency_s else 0.0
    return 0.5 * span_s / (busy + period_s)


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def graph():
    from retarget.backends.ros.harness import RosGraph

    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")}
    with RosGraph() as g:
        g.command_log = g.home / "driver_commands.jsonl"
        g.start_driver = lambda: g.start("retarget.backends.ros.driver_sim", "--log", str(g.command_log), name="driver",
                                         wait_topic="/qt_robot/joints/state",
                                         wait_service="/qt_robot/motors/setVelocity")
        g.driver = g.start_driver()
        for k in saved:
            os.environ[k] = g.env[k]
        try:
            yield g
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


@pytest.fixture(scope="module")
def robot(graph):
    from retarget.backends.ros.backend import RosRobot

    # an observer that also commands: it shares the robot with the CLI players the tests start
    r = RosRobot(robot=stock_robot("v1"), node_name="retarget_test", control_rate_hz=RATE, claim=False)
    r.wait_for_state()
    yield r
    r.close()
    r.rospy.signal_shutdown("ROS tests done")  # stop rospy's threads before roscore goes away


def go_home(robot) -> np.ndarray:

    assert robot.set_velocity(100)
    assert robot.home()
    home = np.asarray(stock_robot("v1").home.copy())
    assert wait_for(lambda: np.max(np.abs(robot.read() - home)) < math.radians(0.2), timeout=15)
    return home


def assert_log_within_limits(entries: list[dict], limits) -> int:
    from retarget.robot import QT_PARTS

    lo, hi = dict(zip(QT_JOINT_NAMES, np.degrees(limits.lower))), dict(zip(QT_JOINT_NAMES, np.degrees(limits.upper)))
    n = 0
    for e in entries:
        if "part" not in e:
            continue
        for joint, value in zip(QT_PARTS[e["part"]], e["deg"]):
            assert lo[joint] - 1e-6 <= value <= hi[joint] + 1e-6, f"{joint} command {value} deg out of limits"
            n += 1
    return n


# --------------------------------------------------------------------- tests
def test_types_on_the_wire_are_the_robots(graph, robot) -> None:
    """The master sees our topics with QTrobot's message types (checked via rostopic's XML-RPC)."""
    import xmlrpc.client

    _, _, types = xmlrpc.client.ServerProxy(graph.master_uri).getTopicTypes("/test")
    types = dict(types)
    assert types["/qt_robot/joints/state"] == "sensor_msgs/JointState"
    for part in ("head", "right_arm", "left_arm"):
        assert types[f"/qt_robot/{part}_position/command"] == "std_msgs/Float64MultiArray"
    q = robot.read()
    assert q.shape == (8,) and np.all(np.isfinite(q))


@pytest.mark.parametrize("pid", [False, True], ids=["open", "pid"])
def test_playback_reaches_targets_and_never_sends_out_of_limits(graph, robot, pid: bool) -> None:
    from retarget.backends.ros.player import PidGains, play
    from retarget.checks.verdict import check
    from retarget.robot import stock_robot

    home = go_home(robot)
    target = home.copy()
    target[idx("RightShoulderPitch")] = math.radians(-20)  # arm forward
    target[idx("RightShoulderRoll")] = math.radians(6.5)  # 0.5 deg below the +7 deg limit
    target[idx("LeftShoulderPitch")] = math.radians(40)
    target[idx("HeadYaw")] = math.radians(25)
    full = there_and_back(home, target, half_s=2.0)  # peak 55 deg/s < 60
    half = len(full.times) // 2 + 1  # end at the target, not back home
    path = full.replace(times=full.times[:half], positions=full.positions[:half])
    verdict = check(stock_robot("v1"), path, start=None)  # starts where the robot is
    assert verdict.ok, verdict.problems

    before = len(read_log(graph.command_log))
    report = play(robot, path, pid=PidGains() if pid else None, settle_s=1.0)
    assert not report.interrupted

    final_err = np.degrees(np.abs(report.final_target - report.final_measured))
    assert final_err.max() < 1.0, dict(zip(QT_JOINT_NAMES, final_err.round(2)))
    # servo lag plus the delays this run actually had (its recorded tick gaps and state ages)
    delay = TAU + float(np.diff(report.times).max()) + 1 / RATE + float(report.state_age_s.max())
    assert np.degrees(np.abs(report.tracking_error)).max() < math.degrees(peak_speed(path)) * delay + 0.5

    sent = 3 * report.times.size  # whole-part commands: three messages per tick
    wait_for(lambda: sum("part" in e for e in read_log(graph.command_log)[before:]) >= sent)
    entries = read_log(graph.command_log)[before:]
    assert assert_log_within_limits(entries, robot.limits) >= sent
    if pid:  # the PID pushes past the reference near +7 deg; the tube keeps it within the limits
        assert report.safety["commands_shaped_by_tube"] > 0 and report.guard["clipped_position"] == 0


def test_out_of_limit_and_nan_commands_never_reach_the_wire(graph, robot) -> None:
    from retarget.backends.gate import GateRefused

    home = go_home(robot)
    before = len(read_log(graph.command_log))
    q = home.copy()
    q[idx("HeadYaw")] = 3.0  # ~172 deg: clipped to the limit, still a jump of 60 deg in one tick
    q[idx("LeftElbowRoll")] = 0.5  # elbow hyper-extended
    with pytest.raises(GateRefused, match="velocity limit"):
        robot.command(q)
    robot.gate.arm()  # a new motion, from the measured pose
    with pytest.raises(GateRefused, match="not 8 finite numbers"):
        robot.command(np.full(8, np.nan))
    robot.gate.arm()
    q = home.copy()
    q[idx("HeadYaw")] += math.radians(1.0)  # a step the gate allows goes through
    sent = robot.command(q)
    assert sent[idx("HeadYaw")] == pytest.approx(q[idx("HeadYaw")])
    assert wait_for(lambda: len(read_log(graph.command_log)) >= before + 3)
    time.sleep(0.2)
    entries = [e for e in read_log(graph.command_log)[before:] if "part" in e]
    assert len(entries) == 3  # the refused commands sent nothing (nothing had been sent to hold)
    assert_log_within_limits(entries, robot.limits)
    head = next(e for e in entries if e.get("part") == "head")
    assert head["deg"][0] == pytest.approx(math.degrees(q[idx("HeadYaw")]))


def test_motor_services(graph, robot) -> None:
    from retarget.errors import VerificationError

    go_home(robot)
    assert robot.set_velocity(20, ["right_arm"])
    q = robot.read()
    q[idx("RightShoulderPitch")] += math.radians(30)
    t_sent = time.monotonic()
    while time.monotonic() - t_sent < 0.5:  # 30 deg at the gate's 60 deg/s; the servo is slowed to 12
        robot.command(robot.gate.fit(q))
        robot.tick()
    moved = math.degrees(robot.read()[idx("RightShoulderPitch")] - (q[idx("RightShoulderPitch")] - math.radians(30)))
    elapsed = time.monotonic() - t_sent  # as long as the machine let it be
    assert 0.5 < moved < 0.2 * 60.0 * elapsed + 0.5  # 20 % of 60 deg/s for the time that passed
    with pytest.raises(VerificationError):
        robot.set_velocity(0)
    assert robot.set_control_mode("brake", ["right_arm"])
    held = robot.read()
    time.sleep(0.3)
    assert np.degrees(np.abs(robot.read() - held)).max() < 0.2
    assert robot.set_control_mode("on", ["right_arm"])
    go_home(robot)
    services = [e["service"] for e in read_log(graph.command_log) if "service" in e]
    assert {"home", "setVelocity", "setControlMode"} <= set(services)


def test_live_path_reproduces_the_recorded_demonstration(graph, robot, tmp_path: Path) -> None:
    """Known answer: a demonstration built from a robot trajectory q(t), replayed as Nuitrack
    messages (mm, sensor frame), retargeted live, gives back q(t) on the command topics."""
    from test_ros_units import skeleton_from_angles

    from retarget.backends.ros.live import LiveSession, load_demonstration, make_retargeter, save_demonstration
    from retarget.backends.ros.player import model_clearance, worst_clearance
    from retarget.skeleton.demonstration import Demonstration

    home = go_home(robot)
    target = home.copy()
    target[[idx("RightShoulderPitch"), idx("RightShoulderRoll"), idx("RightElbowRoll")]] = np.radians([-40, -40, -60])
    target[[idx("LeftShoulderPitch"), idx("LeftShoulderRoll"), idx("LeftElbowRoll")]] = np.radians([60, -30, -20])
    target[idx("HeadPitch")] = math.radians(10)
    truth = there_and_back(home, target, half_s=1.5)  # 3 s at 30 Hz, peak 52 deg/s < 60 deg/s
    assert worst_clearance(truth.positions, model_clearance(stock_robot("v1").collision_model))[0] > 0  # the demonstration is collision-free
    frames = [skeleton_from_angles(q, yaw=0.3)[0] for q in truth.positions]
    names = skeleton_from_angles(home)[1]
    demo = Demonstration(positions=np.asarray(frames), joint_names=names, times=truth.times,
                         valid=np.ones((len(frames), len(names))), confidence=np.ones((len(frames), len(names))))
    recording = save_demonstration(demo, tmp_path / "wave.skel.json")

    robot.max_velocity_scale = 1.0  # live's shaping: the velocity limits from the last command sent
    stamps: list[float] = []
    live = LiveSession(robot, retargeter=make_retargeter(stock_robot("v1"), "analytic")[0], on_command=lambda t, q: stamps.append(t),
                       smoothing=None)  # known answer: the raw frames are exact
    recorder = LiveSession(None, chosen=stock_robot("v1"))
    try:
        # one node, one connection per topic however many subscribers it has
        replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "1",
                             "--start-delay", "0.3", name="replay")
        assert replay.wait(20) == 0, graph.log("replay")
        time.sleep(1.0)  # the robot settles on the last frame
    finally:
        live.close()
        recorder.close()
        robot.max_velocity_scale = None

    # imitating keeps only the newest frame (queue 1): a busy machine drops stale ones by design;
    # how many it keeps follows from its own recorded processing times
    span, period = float(demo.times[-1] - demo.times[0]), float(np.median(np.diff(demo.times)))
    assert live.stats.commanded >= min(0.9 * demo.n_frames, frames_a_busy_subscriber_keeps(live, span, period)), live.stats
    cmds = np.degrees(np.asarray(live.commands))
    ref = np.degrees(truth.positions)
    dist = np.abs(cmds[:, None, :] - ref[None, :, :]).max(axis=2)  # (commands, frames)
    assert dist.min(axis=1).max() < 0.1  # every command is a frame of q(t) ...
    # ... and q(t) is covered but for the dropped frames: the largest gap is what the largest recorded
    # receive gap lets q(t) move (at most 52 deg/s)
    gap_s = float(np.diff(stamps).max()) if len(stamps) > 1 else 0.0
    assert dist.min(axis=0).max() < 52.0 * gap_s + 0.1
    assert np.degrees(np.abs(robot.read() - truth.positions[-1])).max() < 1.0

    saved = load_demonstration(save_demonstration(recorder.demonstration(), tmp_path / "rec.skel.json"))
    assert saved.n_frames >= 0.9 * demo.n_frames
    got = saved.positions[:, [saved.joint_names.index(n) for n in ("left_elbow", "right_wrist")]]
    want = demo.positions[:, [names.index(n) for n in ("left_elbow", "right_wrist")]]
    err = np.abs(got[:, None] - want[None]).max(axis=(2, 3)).min(axis=1)  # each recorded frame is a demo frame
    assert err.max() < 1e-4  # float32 millimetres on the wire


class InputRecorder:
    """Passes commands to the robot, keeping what the live path asked for (before the guard)."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.gate = robot.gate
        self.max_velocity_scale = robot.max_velocity_scale  # the robot shapes (not the live session)
        self.asked: list[np.ndarray] = []
        self.sent: list[np.ndarray] = []
        self.times: list[float] = []
        self.reads: list[np.ndarray] = []

    def read(self) -> np.ndarray:
        self.reads.append(self.robot.read())
        return self.reads[-1]

    def command(self, q):
        self.asked.append(np.array(q, dtype=float))
        sent = self.robot.command(q)
        self.sent.append(sent)
        self.times.append(self.robot.guard.last_time)
        return sent


def test_live_real_recording_matches_offline_retargeting(graph, robot) -> None:
    """A real Kinect v2 recording (wave) through the wire: what arrives is the recording, what
    the live path commands is the offline retargeting of it (One Euro filtered on the receive
    times), the filter removes jitter, and the guard bounds every step."""
    from retarget.data import __file__ as data_init
    from retarget.backends.ros.live import LIVE_JOINTS, LiveSession, load_demonstration, make_retargeter
    from retarget.skeleton.filters import OneEuroFilter

    recording = Path(data_init).parent / "samples" / "Ges01_wavehand.csv"
    demo = load_demonstration(recording)
    go_home(robot)
    robot.max_velocity_scale = 1.0  # live's shaping: the velocity limits from the last command sent
    proxy = InputRecorder(robot)
    live = LiveSession(proxy, chosen=stock_robot("v1"))  # default: One Euro filter, the paper's linear mapping + collision filter
    try:
        replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "1",
                             "--start-delay", "0.3", "--all-joints", "--rate-scale", "1.5", name="replay_real")
        assert replay.wait(30) == 0, graph.log("replay_real")
        time.sleep(1.0)
    finally:
        live.close()
        robot.max_velocity_scale = None

    # (a) the frames that arrived are the recording's, in order (float32 millimetres)
    got = np.asarray(live.frames)
    span, period = float(demo.times[-1] - demo.times[0]) / 1.5, float(np.median(np.diff(demo.times))) / 1.5
    assert len(got) >= min(0.9 * demo.n_frames, frames_a_busy_subscriber_keeps(live, span, period)), live.stats
    cols = [demo.joint_names.index(n) for n in LIVE_JOINTS if n in demo.joint_names]
    mine = [LIVE_JOINTS.index(n) for n in LIVE_JOINTS if n in demo.joint_names]
    diff = np.abs(got[:, None, mine] - demo.positions[None, :, cols]).max(axis=(2, 3))
    match = diff.argmin(axis=1)
    assert diff.min(axis=1).max() < 1e-4 and np.all(np.diff(match) > 0)
    # (b) the live commands are the offline retargeting of those frames (same code path, no drift)
    smoother = OneEuroFilter()
    offline, _ = make_retargeter(stock_robot("v1"), "linear")
    offline.reset(robot.limits.clip(proxy.reads[0]))  # where the live session started from
    expected = []
    for f, t, sent in zip(got, live.times, proxy.sent):
        expected.append(offline(smoother(f, t), LIVE_JOINTS, t))
        offline.commanded(sent)  # the collision filter walks on from what the guard let through
    assert len(proxy.asked) == live.stats.commanded == len(expected)
    np.testing.assert_allclose(np.asarray(proxy.asked), np.asarray(expected), atol=1e-9)
    # (b') the filter removes jitter: mapped alone (no collision filter, no speed bound coupling the
    # joints), the head and the resting left arm step far less with the filter than without
    bare, _ = make_retargeter(stock_robot("v1"), "linear", collision=False)
    smoother = OneEuroFilter()
    smoothed = np.asarray([bare(smoother(f, t), LIVE_JOINTS, t) for f, t in zip(got, live.times)])
    unfiltered = np.asarray([bare(f, LIVE_JOINTS, t) for f, t in zip(got, live.times)])
    resting = [idx(n) for n in ("HeadPitch", "LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll")]
    jitter = lambda q: np.percentile(np.abs(np.diff(q[:, resting], axis=0)), 90, axis=0).sum()  # noqa: E731
    assert jitter(smoothed) < 0.7 * jitter(unfiltered)
    # (c) the guard kept every sent step within the velocity limits (the raw stream exceeds them)
    sent, t = np.asarray(proxy.sent), np.asarray(proxy.times)
    steps = np.abs(np.diff(sent, axis=0))
    allowed = robot.limits.velocity * np.maximum(np.diff(t), robot.guard.min_dt)[:, None]
    assert np.all(steps <= allowed + 1e-9)
    assert all(not robot.limits.violations(q) for q in sent)
    # (d) the robot ends where the last command put it
    assert np.degrees(np.abs(robot.read() - sent[-1])).max() < 1.0


def test_live_optimised_never_commands_a_colliding_pose(graph, robot, tmp_path: Path) -> None:
    """A demonstration folding both forearms into the torso (its own robot poses collide by 6 cm),
    replayed over ROS and retargeted live by the optimised mapping (warm-started, velocity
    bounds, collision rows) behind the guard: every pose sent is clear, and so is every
    straight move between two consecutive commands."""
    from test_ros_units import skeleton_from_angles

    from retarget.backends.ros.live import LIVE_JOINTS, AnalyticArmRetargeter, LiveSession, make_retargeter, save_demonstration
    from retarget.skeleton.demonstration import Demonstration

    retargeter, name = make_retargeter(stock_robot("v1"), "optimised")
    assert name.startswith("optimised (live)"), name  # the QP mapping's stateful live API, not per-frame solves
    home = go_home(robot)
    inward = home.copy()
    inward[[idx("RightShoulderPitch"), idx("RightShoulderRoll"), idx("RightElbowRoll")]] = np.radians([-30, -75, -90])
    inward[[idx("LeftShoulderPitch"), idx("LeftShoulderRoll"), idx("LeftElbowRoll")]] = np.radians([30, -75, -90])
    truth = there_and_back(home, inward, half_s=1.2)
    cm = stock_robot("v1").collision_model
    assert min(cm.min_clearance(q)[0] for q in truth.positions) < -0.03  # the demonstration asks for contact
    frames = np.asarray([skeleton_from_angles(q, yaw=0.2)[0] for q in truth.positions])
    analytic = AnalyticArmRetargeter(stock_robot("v1").limits)
    assert min(cm.min_clearance(analytic(f, LIVE_JOINTS, 0.0))[0] for f in frames) < -0.03  # so would a naive map
    demo = Demonstration(positions=frames, joint_names=LIVE_JOINTS, times=truth.times,
                         valid=np.ones(frames.shape[:2]), confidence=np.ones(frames.shape[:2]))
    recording = save_demonstration(demo, tmp_path / "fold.skel.json")

    robot.max_velocity_scale = 1.0  # live's shaping: the velocity limits from the last command sent
    proxy = InputRecorder(robot)
    live = LiveSession(proxy, retargeter=retargeter, chosen=stock_robot("v1"))
    try:
        replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "1",
                             "--start-delay", "0.3", name="replay_fold")
        assert replay.wait(20) == 0, graph.log("replay_fold")
        time.sleep(0.5)
    finally:
        live.close()
        robot.max_velocity_scale = None

    span, period = float(demo.times[-1] - demo.times[0]), float(np.median(np.diff(demo.times)))
    assert live.stats.commanded >= min(0.9 * demo.n_frames, frames_a_busy_subscriber_keeps(live, span, period)), live.stats
    sent = np.asarray([q for q in proxy.sent if q is not None])
    assert len(sent) == live.stats.commanded
    assert np.degrees(np.abs(sent - home).max()) > 25  # it did follow the folding arms, as far as is safe
    assert min(cm.min_clearance(q)[0] for q in sent) >= 0.0
    for a, b in zip(sent[:-1], sent[1:]):  # every straight move between commands, 0.01 rad apart
        n = max(1, int(np.ceil(np.abs(b - a).max() / 0.01)))
        assert min(pd.distance for f in np.linspace(0, 1, n + 1) for pd in cm.distances(a + f * (b - a))) > 0
    assert cm.min_clearance(robot.read())[0] > -0.002  # and the measured robot (servo lag: near the commands)


def test_cli_live_and_record(graph, tmp_path: Path) -> None:
    """``retarget live --record`` and ``retarget record`` as a user runs them."""
    from retarget.data import __file__ as data_init
    from retarget.backends.ros.live import load_demonstration

    recording = Path(data_init).parent / "samples" / "Ges02_balancinghands.csv"
    demo = load_demonstration(recording)
    out_live, out_rec = tmp_path / "live.skel.json", tmp_path / "rec.skel.json"
    base = [sys.executable, "-m", "retarget.cli.main"]
    live = subprocess.Popen(base + ["live", "--robot", "ros", "--master", graph.master_uri, "--duration", "6",
                                    "--record", str(out_live)],
                            env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    rec = subprocess.Popen(base + ["record", str(out_rec), "--master", graph.master_uri, "--duration", "5.5"],
                           env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "2",
                             "--start-delay", "0.2", "--rate-scale", "3", "--all-joints", name="replay_cli")
        assert replay.wait(30) == 0, graph.log("replay_cli")
        out_l, _ = live.communicate(timeout=30)
        out_r, _ = rec.communicate(timeout=30)
    finally:
        graph.stop(live)
        graph.stop(rec)
    assert live.returncode == 0, out_l.decode()
    assert rec.returncode == 0, out_r.decode()
    assert "latency median" in out_l.decode()
    # imitating keeps only the newest frame (stale ones are dropped at 90 Hz, more on a busy machine:
    # the bound follows from the latency it reports); recording keeps all
    import re
    from types import SimpleNamespace

    median_ms = float(re.search(r"latency median ([0-9.]+) ms", out_l.decode()).group(1))
    span, period = float(demo.times[-1] - demo.times[0]) / 3, float(np.median(np.diff(demo.times))) / 3
    busy = SimpleNamespace(stats=SimpleNamespace(latency_s=[median_ms / 1000]))
    live_share = min(0.2, frames_a_busy_subscriber_keeps(busy, span, period) / demo.n_frames)
    for path, share in ((out_live, live_share), (out_rec, 0.9)):
        got = load_demonstration(path)
        assert got.n_frames >= share * demo.n_frames, (path.name, got.n_frames)
        i, j = got.joint_names.index("right_hand"), demo.joint_names.index("right_hand")
        err = np.abs(got.positions[:, None, i] - demo.positions[None, :, j]).max(axis=2).min(axis=1)
        assert err.max() < 1e-4


def test_ctrl_c_mid_motion_leaves_the_robot_holding(graph, robot, tmp_path: Path) -> None:
    home = go_home(robot)
    target = home.copy()
    target[idx("RightShoulderPitch")] = math.radians(20)  # right arm forward-up
    target[idx("LeftShoulderPitch")] = math.radians(-20)
    path = there_and_back(home, target, half_s=3.5)  # peak 49 deg/s
    motion = tmp_path / "long.json"
    path.save(motion)
    before = len(read_log(graph.command_log))
    proc = subprocess.Popen(
        [sys.executable, "-m", "retarget.cli.main", "play", str(motion), "--robot", "ros", "--master", graph.master_uri],
        env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
    )
    try:
        # interrupt once the arm has travelled 15 deg of its 110 deg
        assert wait_for(lambda: abs(math.degrees(robot.read()[idx("RightShoulderPitch")] - home[idx("RightShoulderPitch")])) > 15,
                        timeout=30), proc.stdout.read().decode() if proc.poll() is not None else "no motion"
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    finally:
        graph.stop(proc)
    text = out.decode()
    assert proc.returncode == 130, text
    assert "holding" in text, text
    time.sleep(0.4)  # let the servos converge on the hold command
    held = robot.read()
    time.sleep(1.0)
    still = robot.read()
    assert np.degrees(np.abs(still - held)).max() < 0.2  # holding, not drifting on toward the target
    assert abs(math.degrees(still[idx("RightShoulderPitch")] - target[idx("RightShoulderPitch")])) > 30
    entries = [e for e in read_log(graph.command_log)[before:] if "part" in e]
    assert_log_within_limits(entries, robot.limits)
    last_right = [e for e in entries if e["part"] == "right_arm"][-1]["deg"]
    assert np.abs(np.array(last_right) - np.degrees(still[2:5])).max() < 2.0  # the last command was "stay here"


def test_paper_pid_executor_is_held_to_the_gate_on_the_ros_robot(graph, robot) -> None:
    """Alg. 1 (retarget.execution.pid) drives RosRobot through the same RobotInterface as the
    simulation. It steps straight to its target (10 deg in one command, 7x the velocity limit):
    the gate refuses that step, and nothing of it reaches the driver."""
    from retarget.backends.gate import GateRefused
    from retarget.execution.pid import PIDConfig, reproduce_motion
    from retarget.motion.path import JointPath

    home = go_home(robot)
    before = len(read_log(graph.command_log))
    t1 = home.copy()
    t1[idx("HeadYaw")] = math.radians(10)
    t1[idx("LeftElbowRoll")] = math.radians(-50)
    path = JointPath(QT_JOINT_NAMES, [0.0], [t1])
    with pytest.raises(GateRefused, match="velocity limit"):
        reproduce_motion(path, robot, PIDConfig(dt_s=None, max_iterations=30))
    time.sleep(0.3)
    assert [e for e in read_log(graph.command_log)[before:] if "part" in e] == []


# ------------------------------------------------------------ issue 10's attacks on the wire
def _logged_parts(entries: list[dict], part: str) -> np.ndarray:
    return np.radians([e["deg"] for e in entries if e.get("part") == part])


def test_a_motion_through_the_head_is_refused_and_nothing_is_sent(graph, tmp_path: Path) -> None:
    """Frames clear, the straight move between them through the head: ``play`` refuses (exit 2)."""
    from test_ros_safety import _through_the_head

    _through_the_head().save(tmp_path / "head.json")
    before = len(read_log(graph.command_log))
    out = subprocess.run([sys.executable, "-m", "retarget.cli.main", "play", str(tmp_path / "head.json"),
                          "--robot", "ros", "--master", graph.master_uri],
                         env=graph.env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "Head|RightForearm" in out.stderr, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert [e for e in read_log(graph.command_log)[before:] if "part" in e] == []


def test_pid_on_a_robot_that_does_not_move_stays_in_the_tube(graph, robot) -> None:
    """Motors switched off (the driver freezes them): ``--pid`` pushes no command out of the tube
    around the checked reference nor into collision, and the tracking watchdog stops the motion."""
    from test_ros_safety import _checker

    from retarget.backends.ros.player import PidGains, play

    home = go_home(robot)
    target = home.copy()
    target[idx("RightShoulderPitch")] = math.radians(-20)
    path = there_and_back(home, target, half_s=2.0)
    assert robot.set_control_mode("off")
    before = len(read_log(graph.command_log))
    try:
        report = play(robot, path, pid=PidGains())
    finally:
        assert robot.set_control_mode("on")
    assert report.stopped is not None and "tracking error RightShoulderPitch" in report.stopped, report.stopped
    offset = np.abs(report.commanded - report.reference)
    assert offset.max() <= math.radians(5.0) + 1e-9
    checker = _checker()
    sent = checker.check(report.commanded, np.arange(len(report.commanded)) / RATE)
    assert sent.ok, sent.problem
    wait_for(lambda: len(_logged_parts(read_log(graph.command_log)[before:], "right_arm")) > report.times.size)
    entries = read_log(graph.command_log)[before:]
    assert_log_within_limits(entries, robot.limits)
    wire = _logged_parts(entries, "right_arm")  # what reached the driver is what was checked (+ the hold)
    assert np.abs(wire[:, None, :] - report.commanded[None, :, 2:5]).max(axis=2).min(axis=1).max() < 1e-6
    go_home(robot)


def test_a_start_pose_in_collision_is_left_with_rising_clearance(graph, robot) -> None:
    from test_ros_safety import _checker

    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play
    from retarget.backends.ros.safety import leaves_monotonically

    home = go_home(robot)
    start = home.copy()
    start[2:5] = np.radians([-90.2, -62.68, -40.0])  # right hand 10 mm inside the body's margin
    # no command may move the robot into collision (the gate refuses it): the driver starts there,
    # as a robot moved by hand would
    graph.stop(graph.driver)
    graph.driver = graph.start("retarget.backends.ros.driver_sim", "--log", str(graph.command_log),
                               "--initial-deg", *[f"{d:.4f}" for d in np.degrees(start)], name="driver_in_collision",
                               wait_topic="/qt_robot/joints/state", wait_service="/qt_robot/motors/setVelocity")
    assert wait_for(lambda: np.abs(robot.read() - start).max() < math.radians(0.2) and robot.state_age_s() < 0.2)
    robot.gate.disarm()
    checker = _checker()
    assert checker.clearances(robot.read())[0][0] < -0.009
    first = home.copy()
    first[idx("HeadYaw")] = math.radians(20)
    report = play(robot, JointPath(QT_JOINT_NAMES, [0.0, 1.0], [first, first]), settle_s=0.5)
    assert report.stopped is None and report.transition["escape_ticks"] > 0
    dense, _ = checker.densify(report.commanded, np.arange(len(report.commanded)) / RATE)
    c = checker.clearances(dense)[0]
    assert c[0] < 0 and leaves_monotonically(c) is not None
    go_home(robot)


def test_driver_killed_mid_motion_stops_play_within_the_bound(graph, robot, tmp_path: Path) -> None:
    """Kill the driver mid-motion: ``play`` stops on stale joint states (exit 3), no command was
    sent on a state older than 0.3 s (its own recorded ages), and it does not stream on."""
    home = go_home(robot)
    target = home.copy()
    target[idx("RightShoulderPitch")] = math.radians(20)
    path = there_and_back(home, target, half_s=3.5)
    path.save(tmp_path / "long.json")
    report = tmp_path / "report.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "retarget.cli.main", "play", str(tmp_path / "long.json"), "--robot", "ros",
         "--master", graph.master_uri, "--report", str(report)],
        env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert wait_for(lambda: abs(math.degrees(robot.read()[idx("RightShoulderPitch")] - home[idx("RightShoulderPitch")])) > 15,
                        timeout=30), "no motion"
        graph.stop(graph.driver, timeout=0.0)  # SIGKILL: no goodbye
        out, _ = proc.communicate(timeout=30)
    finally:
        graph.stop(proc)
        graph.driver = graph.start_driver()
    text = out.decode()
    assert proc.returncode == 3, text
    assert "STOPPED" in text and "joint states" in text and "Traceback" not in text, text
    summary = json.loads(report.read_text())
    assert summary["max_state_age_s"] <= 0.3, summary
    planned = (path.duration_s + 1.0) * RATE
    assert summary["ticks"] < 0.8 * planned, summary  # it did not play the motion out
    assert wait_for(lambda: robot.state_age_s() < 0.2, timeout=15)  # the new driver is heard again


class WatchedStub:
    """A robot whose joint state (pose, age) the test sets; keeps what it was sent."""

    def __init__(self, q: np.ndarray) -> None:
        self.q, self.age, self.sent = np.array(q, dtype=float), 0.0, []

    def read(self) -> np.ndarray:
        return self.q.copy()

    def state_age_s(self) -> float:
        return self.age

    def command(self, q):
        self.sent.append(np.array(q, dtype=float))
        return self.sent[-1]


@pytest.mark.parametrize("fault, reason", [
    ("stale", "joint states 0.50 s old (bound 0.3 s)"),
    ("tracking", "tracking error RightShoulderPitch"),
    ("nan", "joint state HeadYaw is not a number"),
])
def test_live_watchdog_stops_the_commands_as_play_does(graph, robot, fault, reason) -> None:
    """The live path checks play's watchdog before every command: after the fault no further
    command is sent, the reason is kept, and later frames are skipped (counted, not sent).
    Frames are handed to the subscriber's callback directly: nothing depends on scheduling."""
    from test_ros_units import skeleton_from_angles

    from retarget.robot import stock_robot
    from retarget.backends.ros.live import AnalyticArmRetargeter, LiveSession
    from retarget.backends.ros.messages import skeleton_message

    home = np.asarray(stock_robot("v1").home.copy())
    stub = WatchedStub(home)
    live = LiveSession(stub, retargeter=AnalyticArmRetargeter(stock_robot("v1").limits), smoothing=None, chosen=stock_robot("v1"))
    frame = skeleton_message(*skeleton_from_angles(home))
    try:
        for _ in range(3):
            live._on_skeletons(frame)
            stub.q = stub.sent[-1].copy()  # the robot follows
        assert len(stub.sent) == 3 and live.stats.stopped is None
        if fault == "stale":
            stub.age = 0.5
        elif fault == "tracking":
            stub.q[idx("RightShoulderPitch")] += math.radians(30)
        else:
            stub.q[idx("HeadYaw")] = math.nan
        for _ in range(3):
            live._on_skeletons(frame)
    finally:
        live.close()
    assert len(stub.sent) == 3 and live.stats.commanded == 3
    assert reason in live.stats.stopped, live.stats.stopped
    assert live.stats.skipped == {"stopped": 2}

    unwatched = LiveSession(stub, retargeter=AnalyticArmRetargeter(stock_robot("v1").limits), smoothing=None, watchdog=None, chosen=stock_robot("v1"))
    try:
        unwatched._on_skeletons(frame)
    finally:
        unwatched.close()
    assert len(stub.sent) == 4 and unwatched.stats.stopped is None


def test_driver_killed_stops_live_within_the_bound(graph, robot) -> None:
    """Kill the driver while ``retarget live`` imitates a looping replay: live stops on stale
    joint states (exit 3, one STOPPED line) long before its --duration, and sends nothing more."""
    from retarget.data import __file__ as data_init

    go_home(robot)
    recording = Path(data_init).parent / "samples" / "Ges02_balancinghands.csv"
    before = len(read_log(graph.command_log))  # the driver's log holds the earlier tests' commands too
    base = [sys.executable, "-m", "retarget.cli.main"]
    live = subprocess.Popen(base + ["live", "--robot", "ros", "--master", graph.master_uri, "--duration", "60"],
                            env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "1",
                         "--start-delay", "0.2", "--loop", name="replay_watchdog")
    try:
        assert wait_for(lambda: len(read_log(graph.command_log)) > before + 30, timeout=40), graph.log("replay_watchdog")
        graph.stop(graph.driver, timeout=0.0)  # SIGKILL: no goodbye
        killed = time.monotonic()
        out, _ = live.communicate(timeout=40)
        took = time.monotonic() - killed
    finally:
        graph.stop(live)
        graph.stop(replay)
        graph.driver = graph.start_driver()
    text = out.decode()
    assert live.returncode == 3, text
    assert "live: STOPPED after" in text and "joint states" in text and "Traceback" not in text, text
    assert took < 30, took  # not the 60 s of --duration
    assert wait_for(lambda: robot.state_age_s() < 0.2, timeout=15)  # the new driver is heard again
