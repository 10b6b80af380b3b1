"""The one send gate (retarget.backends.gate): nothing reaches the wire that breaks the limits,
the speed bound from the last command sent, or clearance; refusals stop and hold; the watchdog
runs on its own clock; one claim per robot.

Every test drives a :class:`SendGate` with a transport that records what reached the "wire" and
a clock the test sets, so nothing depends on scheduling (the watchdog-thread test asserts on the
gate's recorded stop, not on sleep lengths).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.robot import QT_JOINT_NAMES, stock_robot

RATE = 30.0
T = 1.0 / RATE
RSP = QT_JOINT_NAMES.index("RightShoulderPitch")
#: right arm raised in front: RightShoulderPitch 50.6 -> 130.6 deg sweeps the forearm through the head
BEFORE_HEAD = np.radians([-4.1, 0.0, 50.6, -46.6, -73.1, 90.0, -55.0, -35.0])


class Wire:
    """A transport that records every command put on it, with the clock's time."""

    def __init__(self, clock) -> None:
        self.clock = clock
        self.log: list[tuple[float, np.ndarray]] = []

    def send_raw(self, q: np.ndarray) -> None:
        self.log.append((self.clock.t, np.array(q, dtype=float)))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _gate(start=None, *, reader=None, collision=True, **kw):
    from retarget.backends.gate import SendGate

    qt = stock_robot("v1")
    clock = Clock()
    wire = Wire(clock)
    gate = SendGate(qt, wire, collision_model=qt.collision_model if collision else None, rate_hz=RATE, clock=clock,
                    reader=reader, **kw)
    gate.arm(np.asarray(qt.home if start is None else start, dtype=float))
    return gate, wire, clock, qt


def test_a_command_that_is_not_finite_is_refused_and_the_robot_holds() -> None:
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate()
    q = np.array(qt.home)
    q[0] += 0.01
    gate.send(q)
    clock.t += T
    with pytest.raises(GateRefused, match="not 8 finite numbers"):
        gate.send(np.full(8, np.nan))
    assert len(wire.log) == 2 and np.array_equal(wire.log[-1][1], q)  # the hold: the last command again
    clock.t += T
    q2 = q.copy()
    q2[0] += 0.01
    with pytest.raises(GateRefused, match="stopped earlier"):  # the stop latches until a new motion
        gate.send(q2)
    assert gate.stopped == "command is not 8 finite numbers" and len(wire.log) == 2


def test_the_velocity_scale_regression_never_reaches_the_wire() -> None:
    """`live --velocity-scale -1` sent about +-4.8e300 deg: the gate refuses it whatever shaped it."""
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate()
    for bad in (np.full(8, 4.8e300), np.full(8, -4.8e300), np.r_[np.array(qt.home)[:-1], 1e300]):
        with pytest.raises(GateRefused, match="outside"):
            gate.send(bad)
        gate.arm(np.array(qt.home))
    assert wire.log == []  # nothing was sent, so there was nothing to hold


def test_outside_the_limits_is_refused_naming_the_joint() -> None:
    from retarget.backends.gate import GateRefused

    gate, wire, _, qt = _gate()
    q = np.array(qt.home)
    q[QT_JOINT_NAMES.index("HeadPitch")] = math.radians(25.5)  # V1's HeadPitch upper is 25 deg
    with pytest.raises(GateRefused, match=r"HeadPitch 25\.5 deg outside \[-\d+\.\d, 25\.0\] deg"):
        gate.send(q)


def test_speed_is_judged_from_the_last_command_sent_by_the_real_elapsed_time() -> None:
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate()
    v = gate.limits.velocity[0]
    q = np.array(qt.home)
    clock.t += 10.0  # a long pause allows at most two periods' worth in one command (the per-tick bound)
    q[0] += 2.0 * T * v
    gate.send(q)
    clock.t += 10.0
    q3 = q.copy()
    q3[0] += 2.2 * 1.05 * T * v
    with pytest.raises(GateRefused, match="from the last command sent"):
        gate.send(q3)
    # a burst: commands one tick's worth apart but sent at the same instant add up to a jump
    gate.arm(np.array(qt.home))
    q = np.array(qt.home)
    q[0] += T * v
    gate.send(q)
    q = q.copy()
    q[0] += T * v
    with pytest.raises(GateRefused, match="within the last second"):
        gate.send(q)


def test_a_move_through_the_body_is_refused_though_both_ends_are_clear() -> None:
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate(BEFORE_HEAD)
    step = 1.0 * T * gate.limits.velocity[RSP]
    q = BEFORE_HEAD.copy()
    with pytest.raises(GateRefused, match="collides"):
        for _ in range(200):
            q = q.copy()
            q[RSP] = min(q[RSP] + step, math.radians(130.6))
            clock.t += T
            gate.send(q)
    c, _ = qt.batch_clearance(QT_JOINT_NAMES).clearances(np.array([q for _, q in wire.log]))
    assert np.all(c >= 0.0)  # every command that went out is clear, and the hold is the last of them
    assert np.array_equal(wire.log[-1][1], wire.log[-2][1])


def test_a_hold_is_a_command_like_any_other() -> None:
    """`live`'s hold at exit sent a glitched reading (52 mm inside the body, 56x the speed):
    hold_at sends the measured pose only if the gate passes it, else the last command again."""
    gate, wire, clock, qt = _gate(BEFORE_HEAD)
    gate.send(BEFORE_HEAD)
    glitch = BEFORE_HEAD.copy()
    glitch[RSP] = math.radians(90.0)  # forearm in the head, a 40 deg step
    clock.t += 5.0
    held = gate.hold_at(glitch)
    np.testing.assert_array_equal(held, BEFORE_HEAD)
    near = BEFORE_HEAD.copy()
    near[RSP] += math.radians(0.5)
    np.testing.assert_array_equal(gate.hold_at(near), near)  # a pose the gate passes is held
    assert [tuple(q) for _, q in wire.log] == [tuple(BEFORE_HEAD)] * 2 + [tuple(near)]


def test_servo_steps_are_for_measure_limits_only() -> None:
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate()
    q = np.array(qt.home)
    q[QT_JOINT_NAMES.index("HeadPitch")] = math.radians(20.0)
    with pytest.raises(GateRefused, match="measure-limits"):
        gate.send(q, servo_step=True)
    gate, wire, clock, qt = _gate(allow_servo_steps=True)
    gate.send(q, servo_step=True)  # one step at the servo's speed, limits and clearance still checked
    assert len(wire.log) == 1


def test_fit_shapes_a_command_onto_what_the_gate_passes() -> None:
    gate, wire, clock, qt = _gate()
    far = np.array(qt.home)
    far[0] += 1.0
    far[1] += 0.2
    for k in range(40):
        clock.t += T * (0.3 if k % 3 else 1.7)  # irregular frames, as a camera gives them
        q = gate.fit(far, 1.0)
        assert gate.problem(q) is None
        gate.send(q)
        d = far - wire.log[0][1]
        assert abs(np.cross(d[:2], (q - wire.log[0][1])[:2])) < 1e-9  # on the line towards the request
    assert gate.fit(np.full(8, np.nan)) is None and gate.fit(far, -1.0) is None


def test_the_watchdog_runs_on_its_own_clock() -> None:
    """Nobody sends, the joint states go stale: the thread stops the gate and holds."""
    from retarget.backends.gate import SendGate

    qt = stock_robot("v1")
    state = {"age": 0.0}
    sent: list[np.ndarray] = []

    class Out:
        def send_raw(self, q):
            sent.append(np.array(q))

    gate = SendGate(qt, Out(), rate_hz=RATE, reader=lambda: (np.array(qt.home), state["age"]))
    gate.arm(np.array(qt.home))
    gate.send(np.array(qt.home))
    gate.start_watchdog(period_s=0.01)
    try:
        state["age"] = 0.5
        deadline = time.monotonic() + 10.0
        while gate.stopped is None and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        gate.close()
    assert gate.stopped is not None and "joint states 0.50 s old" in gate.stopped
    assert len(sent) == 2 and np.array_equal(sent[0], sent[1])  # the hold


def test_a_stop_whose_hold_cannot_be_sent_is_latched_without_a_traceback() -> None:
    """The link closes (the command exiting) while the watchdog thread finds the same stale
    readings: the stop is latched, the failed hold recorded, the thread ends quietly, and every
    later command is refused."""
    import threading

    from retarget.backends.gate import GateRefused, SendGate

    qt = stock_robot("v1")
    state = {"age": 0.0, "closed": False}
    sent: list[np.ndarray] = []
    crashes: list[BaseException] = []

    class Link:
        def send_raw(self, q):
            if state["closed"]:
                raise RuntimeError("publish() to a closed topic")
            sent.append(np.array(q))

    previous_hook = threading.excepthook
    threading.excepthook = lambda info: crashes.append(info.exc_value)
    gate = SendGate(qt, Link(), rate_hz=RATE, reader=lambda: (np.array(qt.home), state["age"]))
    try:
        gate.arm(np.array(qt.home))
        gate.send(np.array(qt.home))
        gate.start_watchdog(period_s=0.01)
        state["closed"], state["age"] = True, 0.5
        deadline = time.monotonic() + 10.0
        while gate.stopped is None and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.05)  # further watchdog rounds after the stop
    finally:
        gate.close()
        threading.excepthook = previous_hook
    assert gate.stopped is not None and "joint states 0.50 s old" in gate.stopped
    assert gate.report.hold_failed is not None and "closed topic" in gate.report.hold_failed
    assert crashes == [] and len(sent) == 1
    with pytest.raises(GateRefused, match="stopped earlier"):
        gate.send(np.array(qt.home) + 0.01)


# ------------------------------------------------------------------ property
_KINDS = st.sampled_from(["small", "fast", "jump", "nan", "same", "outside"])
_DTS = st.sampled_from([0.0, 0.002, T * 0.5, T, T, 2 * T, 0.5])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_KINDS, _DTS, st.lists(st.floats(-1, 1), min_size=8, max_size=8)), min_size=1, max_size=25))
def test_no_stream_of_commands_gets_anything_unsafe_onto_the_wire(stream) -> None:
    """Random command streams in (small and fast steps, jumps, NaN, out of the limits, bursts and
    pauses); out on the wire: within the limits, every step within 1.05 x the velocity limits over
    clamp(elapsed, T, 2T), every straight move between sent commands clear at <= 5 ms."""
    from retarget.backends.gate import GateRefused

    gate, wire, clock, qt = _gate()
    lim = gate.limits
    batch = qt.batch_clearance(QT_JOINT_NAMES)
    asked = np.array(qt.home)
    for kind, dt, u in stream:
        u = np.asarray(u)
        clock.t += dt
        if kind == "small":
            asked = asked + 0.9 * u * lim.velocity * T
        elif kind == "fast":
            asked = asked + 3.0 * u * lim.velocity * T
        elif kind == "jump":
            asked = 0.5 * (lim.lower + lim.upper) + 0.5 * u * (lim.upper - lim.lower)
        elif kind == "outside":
            asked = asked + u * 0.5
        q = np.full(8, np.nan) if kind == "nan" else asked
        try:
            gate.send(q)
        except GateRefused:
            if gate.last_sent is not None:
                gate.arm(gate.last_sent)  # a new motion from where the robot was sent
            asked = gate.last_sent
    if len(wire.log) < 1:
        return
    times = np.array([t for t, _ in wire.log])
    Q = np.array([q for _, q in wire.log])
    assert np.all(np.isfinite(Q))
    assert np.all(Q >= lim.lower - 1e-9) and np.all(Q <= lim.upper + 1e-9)
    previous = np.vstack([np.array(qt.home)[None], Q[:-1]])
    elapsed = np.diff(np.r_[times[0], times])  # the first command's pause is the arming's: at most 2T
    elapsed[0] = 2 * T
    bound = 1.05 * lim.velocity[None] * np.clip(elapsed, T, 2 * T)[:, None] + 1e-9
    assert np.all(np.abs(Q - previous) <= bound)
    for a, b in zip(previous, Q):
        n = max(1, min(math.ceil(T / 0.005 - 1e-9), math.ceil(float(np.abs(b - a).max()) / math.radians(0.1) - 1e-9)))
        samples = a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a)
        assert batch.clearances(samples)[0].min() >= 0.0


# --------------------------------------------------------------------- claim
def test_a_second_claim_on_one_robot_is_refused_naming_the_holder(tmp_path, monkeypatch) -> None:
    from retarget.backends.gate import RobotBusyError, claim_robot

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    first = claim_robot("http://localhost:11399", command="retarget play wave.json")
    with pytest.raises(RobotBusyError, match=rf"in use by pid {os.getpid()} \(retarget play wave.json\) since 20"):
        claim_robot("http://127.0.0.1:11399/")  # the same master, spelled differently
    other = claim_robot("http://127.0.0.1:11400")  # another robot
    first.release()
    claim_robot("http://127.0.0.1:11399").release()  # free again
    other.release()


def test_a_dead_holders_claim_is_recovered(tmp_path) -> None:
    from retarget.backends.gate import RobotBusyError, claim_robot

    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import sys, time
        from retarget.backends.gate import claim_robot
        c = claim_robot("http://127.0.0.1:11398", command="retarget live")
        print("claimed", flush=True)
        time.sleep(60)
    """)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "claimed"
        os.environ["XDG_RUNTIME_DIR"], saved = str(tmp_path), os.environ.get("XDG_RUNTIME_DIR")
        try:
            with pytest.raises(RobotBusyError, match=rf"pid {holder.pid} \(retarget live\)"):
                claim_robot("http://127.0.0.1:11398")
            holder.send_signal(signal.SIGKILL)  # dies without a word: the kernel drops its lock
            holder.wait(timeout=10)
            claim_robot("http://127.0.0.1:11398").release()
        finally:
            if saved is None:
                os.environ.pop("XDG_RUNTIME_DIR", None)
            else:
                os.environ["XDG_RUNTIME_DIR"] = saved
    finally:
        holder.kill()
        holder.wait(timeout=10)


def test_the_home_service_is_checked_before_it_is_asked(tmp_path, monkeypatch) -> None:
    """``home`` is a service: the robot's controller makes the move. From a pose whose straight
    move home passes through the head it is refused in one line, and nothing is called."""
    import types

    import retarget.backends.ros.env as env
    import retarget.backends.ros.messages as messages
    from retarget.backends.ros.backend import RosRobot
    from retarget.backends.ros.messages import JOINT_STATE_ORDER, JOINT_STATE_TOPIC
    from retarget.errors import VerificationError

    calls: list[str] = []

    class Pub:
        def __init__(self, topic, _type, queue_size=1):
            self.name = topic

        def publish(self, msg):
            pass

        def get_num_connections(self):
            return 1

        def unregister(self):
            pass

    callbacks = {}

    class Sub:
        def __init__(self, topic, _type, callback, queue_size=1):
            callbacks[topic] = callback

        def unregister(self):
            pass

    class ROSException(Exception):
        pass

    fake = types.SimpleNamespace(Publisher=Pub, Subscriber=Sub, is_shutdown=lambda: False,
                                 ROSException=ROSException, ServiceException=ROSException,
                                 wait_for_service=lambda name, timeout: calls.append(name),
                                 ServiceProxy=lambda name, srv: (lambda **kw: types.SimpleNamespace(status=True)))

    class Msg:
        def __init__(self, data):
            self.data = data

    monkeypatch.setattr(env, "import_rospy", lambda: fake)
    monkeypatch.setattr(env, "init_node", lambda *a, **k: fake)
    monkeypatch.setattr(messages, "std_msgs", lambda: (Msg, object))
    monkeypatch.setattr(messages, "motor_srvs", lambda: types.SimpleNamespace(home=object))
    robot = RosRobot(control_rate_hz=RATE, claim=False, watchdog=None, robot=stock_robot("v1"), calibration=None)
    behind = BEFORE_HEAD.copy()
    behind[RSP] = math.radians(130.6)  # the straight move back down sweeps the forearm through the head
    readings = dict(zip(QT_JOINT_NAMES, np.degrees(behind)))
    stamp = types.SimpleNamespace(to_sec=lambda: 0.0)
    callbacks[JOINT_STATE_TOPIC](types.SimpleNamespace(name=list(JOINT_STATE_ORDER),
                                                       position=[readings[n] for n in JOINT_STATE_ORDER],
                                                       header=types.SimpleNamespace(stamp=stamp)))
    assert "Head|RightForearm" in robot.gate.move_problem(behind, robot.home_pose)
    with pytest.raises(VerificationError, match="refusing to call home: the move home collides"):
        robot.home()
    assert calls == []
