"""Issue 21's attacks over a real roscore, judged from an independent driver's own log.

The driver (``tests/ros_plain_driver.py``) imports nothing of ``retarget``: it logs every command
exactly as received. Each attack must end in one line (no traceback, no "internal error"), and
nothing in the log may break the limits or the per-command speed bound (1.05 x the velocity
limits over two control periods: the most the gate lets one command step, whatever the timing).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from retarget.robot import QT_JOINT_NAMES, QT_PARTS
from retarget.backends.ros.env import ros_available
from tests.conftest import wait_for

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(not ros_available(), reason="ROS 1 (rospy, roscore) not available"),
]

DRIVER = Path(__file__).with_name("ros_plain_driver.py")
CLI = [sys.executable, "-m", "retarget.cli.main"]


@pytest.fixture()
def plain(tmp_path):
    """A roscore and the independent driver; yields (graph, log path)."""
    from retarget.backends.ros.harness import RosGraph

    log = tmp_path / "received.jsonl"
    with RosGraph() as graph:
        graph.log_path = log

        def start(*extra: str):
            proc = graph._spawn([sys.executable, str(DRIVER), "--log", str(log), *extra], "plain_driver")
            assert wait_for(lambda: graph.has_publisher("/qt_robot/joints/state"), 20), graph.log("plain_driver")
            return proc

        graph.start_plain = start
        yield graph, log


def _received(log: Path) -> dict[str, np.ndarray]:
    """Per part, every command received (degrees), in order."""
    out: dict[str, list[list[float]]] = {p: [] for p in QT_PARTS}
    if log.exists():
        for line in log.read_text().splitlines():
            e = json.loads(line)
            out[e["part"]].append(e["deg"])
    return {p: np.asarray(v, dtype=float).reshape(-1, len(QT_PARTS[p])) for p, v in out.items()}


def _assert_safe_on_the_wire(log: Path) -> int:
    from retarget.robot import stock_robot

    lim = stock_robot("v1").limits.reordered(QT_JOINT_NAMES)
    n = 0
    for part, cmds in _received(log).items():
        j = [QT_JOINT_NAMES.index(name) for name in QT_PARTS[part]]
        lo, hi, v = np.degrees(lim.lower[j]), np.degrees(lim.upper[j]), np.degrees(lim.velocity[j])
        assert np.all(np.isfinite(cmds)), part
        assert np.all(cmds >= lo - 1e-6) and np.all(cmds <= hi + 1e-6), part
        if len(cmds) > 1:
            steps = np.abs(np.diff(cmds, axis=0))
            assert np.all(steps <= 1.05 * v * 2 / 30.0 + 1e-6), (part, steps.max(axis=0))
        n += len(cmds)
    return n


def _one_line(text: str) -> None:
    assert "Traceback" not in text and "internal error" not in text, text


def test_live_with_a_negative_velocity_scale_sends_nothing(plain) -> None:
    graph, log = plain
    graph.start_plain()
    run = subprocess.run(CLI + ["live", "--robot", "ros", "--master", graph.master_uri, "--velocity-scale", "-1",
                                "--duration", "2"], env=graph.env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "--velocity-scale: -1 is not in (0, 1]" in run.stderr, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    _one_line(run.stdout + run.stderr)
    assert _assert_safe_on_the_wire(log) == 0


def _wave(tmp_path: Path) -> Path:
    from retarget.motion.path import JointPath
    from retarget.robot import stock_robot

    home = np.asarray(stock_robot("v1").home)
    target = home.copy()
    target[QT_JOINT_NAMES.index("RightShoulderPitch")] = math.radians(-30)
    target[QT_JOINT_NAMES.index("HeadYaw")] = math.radians(20)
    t = np.arange(0.0, 4.0 + 1e-9, 1 / 30)
    s = (1 - np.cos(np.pi * t / 2.0)) / 2
    path = JointPath(QT_JOINT_NAMES, t, home + (target - home) * s[:, None], method="test")
    out = tmp_path / "wave.json"
    path.save(out)
    return out


def test_a_second_player_on_one_robot_is_refused_naming_the_holder(plain, tmp_path) -> None:
    graph, log = plain
    graph.start_plain()
    motion = _wave(tmp_path)
    first = subprocess.Popen(CLI + ["play", str(motion), "--robot", "ros", "--master", graph.master_uri],
                             env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: sum(len(v) for v in _received(log).values()) > 30, 60), "the first player never sent"
        # the same master spelled another way is the same robot
        master = graph.master_uri.replace("127.0.0.1", "localhost")
        second = subprocess.run(CLI + ["play", str(motion), "--robot", "ros", "--master", master],
                                env=graph.env, capture_output=True, text=True, timeout=60)
        out, err = first.communicate(timeout=90)
    finally:
        first.kill()
    assert first.returncode == 0, out + err
    assert second.returncode == 2, second.stdout + second.stderr
    assert f"is in use by pid {first.pid} (retarget play {motion}" in second.stderr, second.stderr
    _one_line(second.stdout + second.stderr)
    assert _assert_safe_on_the_wire(log) > 90


def test_lives_hold_at_exit_never_sends_a_glitched_reading(plain) -> None:
    """The performer leaves; the driver's RightShoulderPitch reading then glitches to +60 deg
    (a 150 deg jump): the hold at exit, or the watchdog thread before it, keeps the last command."""
    from retarget.data import __file__ as data_init

    graph, log = plain
    graph.start_plain("--glitch-when-idle", "0.4", "RightShoulderPitch", "60")
    recording = Path(data_init).parent / "samples" / "Ges02_balancinghands.csv"
    live = subprocess.Popen(CLI + ["live", "--robot", "ros", "--master", graph.master_uri, "--duration", "12"],
                            env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    replay = graph.start("retarget.backends.ros.skeleton_replay", str(recording), "--wait-subscribers", "1",
                         "--start-delay", "0.2", name="replay_glitch")
    try:
        out, err = live.communicate(timeout=90)
    finally:
        live.kill()
        graph.stop(replay)
    _one_line(out + err)
    assert live.returncode in (0, 3), out + err
    if live.returncode == 3:
        assert len(err.strip().splitlines()) == 1 and "STOPPED" in err, err
    arm = _received(log)["right_arm"]
    assert len(arm) > 10, out + err
    assert np.all(np.abs(arm[:, 0] - 60.0) > 30.0)  # the glitch never went out
    np.testing.assert_allclose(arm[-1], arm[-2], atol=1e-9)  # the last command is a hold of the one before
    _assert_safe_on_the_wire(log)
