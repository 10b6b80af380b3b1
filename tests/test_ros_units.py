"""ROS backend pieces that need rospy/genpy but no running master: messages, guard, player, live maths."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from retarget.errors import InputError
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.backends.ros.env import ros_available

pytestmark = [pytest.mark.ros, pytest.mark.skipif(not ros_available(), reason="ROS 1 (rospy, genpy) not importable")]


# ----------------------------------------------------------------- helpers
def arm_direction(pitch: float, roll: float, side: str) -> np.ndarray:
    """QTrobot FK of the upper-arm direction (QTROBOT_FACTS.md §1 chain, derived by hand)."""
    v = np.array([-math.sin(roll) * math.cos(pitch), math.cos(roll), math.sin(roll) * math.sin(pitch)])
    return v if side == "left" else v * np.array([1.0, -1.0, -1.0])


def skeleton_from_angles(q: np.ndarray, yaw: float = 0.0, offset=(2.0, 0.3, 0.0)) -> tuple[np.ndarray, tuple[str, ...]]:
    """A human-proportioned skeleton (performer frame, metres) whose arms point as QTrobot's would at ``q``."""
    from retarget.backends.ros.live import LIVE_JOINTS

    idx = {n: i for i, n in enumerate(QT_JOINT_NAMES)}
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    pts = {
        "pelvis": np.array([0, 0, 1.0]), "torso": np.array([0, 0, 1.2]), "collar": np.array([0, 0, 1.45]),
        "neck": np.array([0, 0, 1.5]),
        "right_shoulder": np.array([0, -0.18, 1.45]), "left_shoulder": np.array([0, 0.18, 1.45]),
    }  # fmt: skip
    hp = q[idx["HeadPitch"]]
    pts["head"] = pts["neck"] + 0.2 * np.array([math.sin(hp), 0, math.cos(hp)])
    for side, prefix in (("right", "Right"), ("left", "Left")):
        p, r, e = (q[idx[f"{prefix}{j}"]] for j in ("ShoulderPitch", "ShoulderRoll", "ElbowRoll"))
        elbow = pts[f"{side}_shoulder"] + 0.30 * arm_direction(p, r, side)
        wrist = elbow + 0.25 * arm_direction(p, r + e, side)
        pts[f"{side}_elbow"], pts[f"{side}_wrist"] = elbow, wrist
        pts[f"{side}_hand"] = elbow + 0.33 * arm_direction(p, r + e, side)
    P = np.array([Rz @ pts[n] + np.asarray(offset) for n in LIVE_JOINTS])
    return P, LIVE_JOINTS


angle = st.floats(min_value=-1.0, max_value=1.0)


def reachable_q(draw_vals) -> np.ndarray:
    """Map unit draws to joint values inside the limits, away from the roll≈0 singularity."""
    hp, rp, rr, re, lp, lr, le = draw_vals
    return np.array([
        0.0, 0.1 + 0.15 * hp,
        2.2 * rp, -0.75 - 0.5 * rr, -0.85 - 0.6 * re,
        2.2 * lp, -0.75 - 0.5 * lr, -0.85 - 0.6 * le,
    ])  # fmt: skip


# ----------------------------------------------------------------- messages
def test_generated_md5_matches_debian_for_the_same_definition(tmp_path: Path) -> None:
    """Our genpy path gives Debian's md5 for std_msgs/MultiArrayLayout (nested, arrays) and ColorRGBA."""
    from retarget.backends.ros.env import import_rospy
    from retarget.backends.ros.messages import generate_package

    import_rospy()
    import std_msgs.msg as real

    d = tmp_path / "msg"
    d.mkdir()
    (d / "MultiArrayDimension.msg").write_text("string label\nuint32 size\nuint32 stride\n")
    (d / "MultiArrayLayout.msg").write_text("# comment\nMultiArrayDimension[] dim\nuint32 data_offset\n")
    (d / "ColorRGBA.msg").write_text("float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n")
    ours = generate_package("retarget_md5_probe", d, None, register=True)
    assert ours["MultiArrayLayout"]._md5sum == real.MultiArrayLayout._md5sum
    assert ours["ColorRGBA"]._md5sum == real.ColorRGBA._md5sum
    assert ours["MultiArrayLayout"]._type == "retarget_md5_probe/MultiArrayLayout"


def test_nuitrack_and_motor_types() -> None:
    from retarget.backends.ros.messages import motor_srvs, nuitrack_msgs

    m, s = nuitrack_msgs(), motor_srvs()
    assert m.Skeletons._type == "qt_nuitrack_app/Skeletons"
    assert m.JointInfo.__slots__ == ["type", "confidence", "real", "projection", "orientation"]
    assert m.JointInfo._slot_types == ["uint8", "float32", "float32[]", "float32[]", "float32[]"]
    assert s.set_control_mode._type == "qt_motors_controller/set_control_mode"
    assert (s.set_control_modeRequest.M_ON, s.set_control_modeRequest.M_OFF, s.set_control_modeRequest.M_BREAK) == (0, 1, 2)
    assert s.set_velocityRequest._slot_types == ["string[]", "uint8"]
    assert s.homeResponse._slot_types == ["bool"]


def test_skeleton_message_round_trip_through_bytes() -> None:
    """performer m -> Nuitrack mm sensor frame -> wire bytes -> performer m."""
    from retarget.backends.ros.live import LIVE_JOINTS
    from retarget.backends.ros.messages import nuitrack_msgs, skeleton_frames, skeleton_message

    P, names = skeleton_from_angles(np.zeros(8) + np.array([0, 0.1, 1, -0.8, -1, -1, -0.8, -1]))
    msg = skeleton_message(P, names)
    buf = io.BytesIO()
    msg.serialize(buf)
    back = nuitrack_msgs().Skeletons()
    back.deserialize(buf.getvalue())
    (frame,) = skeleton_frames(back, LIVE_JOINTS)
    np.testing.assert_allclose(frame.positions, P, atol=1e-6)  # float32 mm: < 1 µm here


def test_sensor_axes_follow_nuitrack_conventions() -> None:
    """Nuitrack: +y up, +z away from the sensor, the performer's left shoulder at larger x."""
    from retarget.backends.ros.messages import NUITRACK_TYPES, performer_from_sensor_mm, skeleton_message

    left_mm, right_mm = np.array([-55.0, 1400.0, 3300.0]), np.array([-377.0, 1400.0, 3300.0])
    left, right = performer_from_sensor_mm(left_mm), performer_from_sensor_mm(right_mm)
    assert left[1] > right[1]  # performer's left = +y
    assert performer_from_sensor_mm(np.array([0, 1000.0, 0]))[2] == pytest.approx(1.0)  # up
    assert performer_from_sensor_mm(np.array([0, 0, 1000.0]))[0] == pytest.approx(-1.0)  # away = backward
    msg = skeleton_message(np.array([left]), ["left_shoulder"])
    (j,) = msg.skeletons[0].joints
    assert j.type == NUITRACK_TYPES["left_shoulder"] == 6
    np.testing.assert_allclose(j.real, left_mm, atol=1e-9)


def test_malformed_joint_is_an_input_error() -> None:
    from retarget.backends.ros.messages import nuitrack_msgs, skeleton_frames

    m = nuitrack_msgs()
    msg = m.Skeletons(skeletons=[m.SkeletonInfo(id=1, joints=[m.JointInfo(type=7, real=[1.0, 2.0])])])
    with pytest.raises(InputError, match="left_elbow"):
        skeleton_frames(msg)


def test_joint_state_parsed_by_name_in_any_order() -> None:
    from retarget.backends.ros.messages import JOINT_STATE_ORDER, joint_state_message, parse_joint_state

    q = np.radians([10, -5, -80, -50, -30, 70, -40, -20])
    msg = joint_state_message(q)
    assert list(msg.name) == list(JOINT_STATE_ORDER)
    np.testing.assert_allclose(parse_joint_state(msg.name, msg.position), q, atol=1e-12)
    perm = np.random.default_rng(0).permutation(8)
    names = [msg.name[i] for i in perm] + ["SomeOtherJoint"]
    pos = [msg.position[i] for i in perm] + [123.0]
    np.testing.assert_allclose(parse_joint_state(names, pos), q, atol=1e-12)
    assert msg.position[JOINT_STATE_ORDER.index("LeftShoulderPitch")] == pytest.approx(70.0)  # degrees on the wire
    with pytest.raises(InputError, match="HeadYaw"):
        parse_joint_state(["HeadYaw"], [float("nan")])
    partial = parse_joint_state(["HeadYaw"], [20.0])
    assert partial[0] == pytest.approx(math.radians(20)) and np.isnan(partial[1:]).all()


def test_part_commands_are_whole_parts_in_degrees() -> None:
    from retarget.backends.ros.messages import part_commands_deg

    q = np.radians([1, 2, 3, 4, 5, 6, 7, 8])
    cmd = part_commands_deg(q)
    assert list(cmd) == ["head", "right_arm", "left_arm"]
    for part, expected in {"head": [1, 2], "right_arm": [3, 4, 5], "left_arm": [6, 7, 8]}.items():
        assert cmd[part] == pytest.approx(expected)


# -------------------------------------------------------------------- guard
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(min_value=-10, max_value=10), min_size=8, max_size=8))
def test_guard_output_is_always_inside_the_limits(values: list[float]) -> None:
    from retarget.backends.ros.backend import CommandGuard

    lim = stock_robot("v1").limits
    g = CommandGuard(lim)
    out = g(values)
    assert out is not None and not lim.violations(out)
    inside = not lim.violations(np.asarray(values))
    assert (g.report.clipped_position == 0) == inside


def test_guard_refuses_nan_and_bounds_steps() -> None:
    from retarget.backends.ros.backend import CommandGuard

    lim = stock_robot("v1").limits
    g = CommandGuard(lim, max_velocity_scale=0.5)
    q0 = np.array([0, 0, -1.5, -0.9, -0.6, 1.5, -0.9, -0.6])
    assert g(q0, t=0.0) is not None
    assert g(np.full(8, np.nan), t=0.01) is None and g.report.refused_nonfinite == 1
    q1 = q0.copy()
    q1[2] += 1.0
    out = g(q1, t=0.1)
    assert out[2] - q0[2] == pytest.approx(0.5 * lim.velocity[2] * 0.1)
    assert g.report.clipped_velocity == 1


def test_dry_run_records_what_would_be_sent(tmp_path: Path) -> None:
    import json

    from retarget.backends.ros.backend import DryRunRobot

    from retarget.backends.gate import GateRefused

    start = stock_robot("v1").home.copy()
    start[0] = math.radians(89.0)  # next to HeadYaw's upper limit: the clipped command is one small step
    r = DryRunRobot(start, robot=stock_robot("v1"))
    upper = r.limits.upper[0]
    q = stock_robot("v1").home.copy().copy()
    q[0] = 5.0  # far outside HeadYaw's range
    sent = r.command(q)
    assert sent[0] == pytest.approx(upper)
    r.tick()
    with pytest.raises(GateRefused, match="velocity limit"):  # a jump back is refused, nothing recorded
        r.command(stock_robot("v1").home.copy())
    doc = json.loads(r.save(tmp_path / "dry.json").read_text())
    assert doc["commands"][0]["topics"]["head"][0] == pytest.approx(math.degrees(upper))
    assert all(c["topics"]["head"][0] == pytest.approx(math.degrees(upper)) for c in doc["commands"])  # + the hold
    assert doc["guard"]["clipped_position"] == 1 and doc["guard"]["joints_clipped"] == {"HeadYaw": 1}
    assert doc["gate"]["refused"] == 1 and "velocity limit" in doc["gate"]["stopped"]


# ------------------------------------------------------------------- player
@settings(max_examples=25, deadline=None)
@given(st.lists(angle, min_size=7, max_size=7), st.lists(angle, min_size=7, max_size=7), st.floats(0.1, 1.0))
@example([0.0] * 7, [0.0] * 6 + [1e-6], 1.0)  # found by hypothesis: a sub-microradian move ended at its start
def test_transition_respects_speed_and_ends_exactly(a: list[float], b: list[float], scale: float) -> None:
    """The streamed move is retarget.motion.transitions.transition at the control rate: ends exact, within scale x limits."""
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import plan

    lim = stock_robot("v1").limits
    q0, q1 = reachable_q(a), reachable_q(b)
    rate = 30.0
    schedule = plan(q0, JointPath(QT_JOINT_NAMES, [0.0], [q1]), lim, rate_hz=rate, transition_speed=scale, settle_s=0)
    move = schedule.references[schedule.phase == 0]
    np.testing.assert_allclose(move[0], q0, atol=1e-12)
    np.testing.assert_allclose(move[-1], q1, atol=1e-12)
    v = np.abs(np.diff(move, axis=0)) * rate  # the last step may be shorter than 1/rate: a bound, not equality
    assert np.all(v <= scale * lim.velocity * (1 + 1e-6) + 1e-9)
    assert all(not lim.violations(q) for q in move)
    assert schedule.transition["via"] is None and not schedule.transition["collision_checked"]


class JointBox:
    """Stand-in collision model (``distances`` protocol): (q_j, q_k) must stay out of a box; "metres"."""

    class Pair(NamedTuple):
        a: str
        b: str
        margin: float

    class Distance(NamedTuple):
        pair: "JointBox.Pair"
        distance: float

    def __init__(self, lo, hi, joints=(0, 2)) -> None:
        self.lo, self.hi, self.joints = np.asarray(lo, float), np.asarray(hi, float), list(joints)
        self.pair = JointBox.Pair("Head", "RightForearm", 0.0)

    def distances(self, q):
        x = np.asarray(q, dtype=float)[self.joints]
        return [JointBox.Distance(self.pair, float(np.max(np.concatenate([self.lo - x, x - self.hi]))))]

    def min_clearance(self, q):
        return self.distances(q)[0].distance, self.pair


def test_play_routes_a_colliding_transition_through_home() -> None:
    """One transition mechanism: play's move to the first frame is retarget.motion.transitions.transition —
    collision-checked, through home when the straight move collides, refused when no route is clear."""
    import retarget.backends.ros.player as player
    from retarget.errors import VerificationError
    from retarget.motion.path import JointPath

    assert not hasattr(player, "transition")  # the ROS layer's own minimum-jerk move is gone
    lim = stock_robot("v1").limits
    q_home = np.asarray(stock_robot("v1").home.copy())
    start = q_home + np.radians([40, 0, 0, 0, 0, 0, 0, 0])
    first = q_home + np.radians([0, 0, 40, 0, 0, 0, 0, 0])
    mid = 0.5 * (start + first)[[0, 2]]
    box = JointBox(mid - 0.05, mid + 0.05)  # on the straight line start -> first frame, not on the route via home
    path = JointPath(QT_JOINT_NAMES, [0.0, 1.0], [first, first])
    rep = player.play(IdealRobot(start), path, collision_model=box, settle_s=0.1, limits=stock_robot("v1").limits)
    assert rep.transition["via"] == "home" and rep.transition["collision_checked"]
    move = rep.reference[rep.phase == 0]
    assert min(box.distances(q)[0].distance for q in move) > 0
    assert np.min(np.abs(move - q_home).max(axis=1)) < 1e-4  # it rests at home on the way (between two ticks)
    assert np.all(np.abs(np.diff(move, axis=0)) * IdealRobot.control_rate_hz <= 0.5 * lim.velocity * (1 + 1e-6))
    straight = player.play(IdealRobot(start), path, collision_model=None, settle_s=0.1, limits=stock_robot("v1").limits)
    assert straight.transition["via"] is None and not straight.transition["collision_checked"]
    assert min(box.distances(q)[0].distance for q in straight.reference[straight.phase == 0]) < 0
    wall = JointBox([start[0] - 0.4, -3.0], [start[0] - 0.3, 3.0])  # a HeadYaw slab every route crosses
    robot = IdealRobot(start)
    with pytest.raises(VerificationError, match="Head / RightForearm"):
        player.play(robot, path, collision_model=wall, limits=stock_robot("v1").limits)
    np.testing.assert_array_equal(robot.pending, start)  # nothing was sent


def test_the_verdict_with_the_robot_collision_model() -> None:
    """Arms hanging at home are clear; the right forearm folded into the torso is not (the one
    verdict, retarget.checks.verdict.check, that play asks before anything is sent)."""
    from retarget.checks.verdict import check
    from retarget.motion.path import JointPath
    from retarget.robot import stock_robot

    qt = stock_robot("v1")
    home = np.asarray(qt.home)
    assert check(qt, JointPath(QT_JOINT_NAMES, [0], [home])).ok
    inward = home.copy()
    inward[2:5] = np.radians([-30.0, -75.0, -90.0])  # right arm low and forward, elbow folded in
    res = check(qt, JointPath(QT_JOINT_NAMES, [0, 10], [home, inward]))
    assert not res.ok and res.min_clearance_m < 0


class IdealRobot:
    """Reaches every command after one tick (for exercising the loop without ROS)."""

    joint_names = QT_JOINT_NAMES
    control_rate_hz = 50.0

    def __init__(self, q0: np.ndarray) -> None:
        self.q = q0.copy()
        self.pending = q0.copy()
        self.time_s = 0.0

    def tick(self) -> None:
        self.time_s += 1.0 / self.control_rate_hz

    def read(self) -> np.ndarray:
        self.q = self.pending.copy()
        return self.q.copy()

    def command(self, q: np.ndarray) -> np.ndarray:
        self.pending = np.asarray(q, dtype=float).copy()
        return self.pending


def test_play_loop_with_a_one_tick_delay_tracks_exactly() -> None:
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import play

    q0 = np.array([0, 0, -1.5, -0.9, -0.6, 1.5, -0.9, -0.6])
    q1 = q0 + np.array([0.2, 0.1, 0.5, 0.2, -0.3, -0.5, 0.2, -0.3])
    path = JointPath(QT_JOINT_NAMES, [0, 1], [q0, q1])
    rep = play(IdealRobot(q0 - 0.1), path, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
    assert np.max(np.abs(rep.tracking_error)) < 1e-12
    np.testing.assert_allclose(rep.final_measured, q1, atol=1e-12)
    assert set(np.unique(rep.phase)) == {0, 1, 2}


# --------------------------------------------------------------------- live
@settings(max_examples=60, deadline=None)
@given(st.lists(angle, min_size=7, max_size=7), st.floats(-0.6, 0.6))
def test_analytic_retargeter_inverts_the_arm_kinematics(vals: list[float], yaw: float) -> None:
    """Known answer: skeleton built from q (body turned by yaw) -> the same q."""
    from retarget.backends.ros.live import AnalyticArmRetargeter

    q = reachable_q(vals)
    P, names = skeleton_from_angles(q, yaw=yaw)
    out = AnalyticArmRetargeter(stock_robot("v1").limits)(P, names, 0.0)
    np.testing.assert_allclose(out, q, atol=1e-9)


def test_analytic_retargeter_needs_shoulders_and_elbows() -> None:
    from retarget.backends.ros.live import AnalyticArmRetargeter

    P, names = skeleton_from_angles(np.array([0, 0.1, 1, -0.8, -1, -1, -0.8, -1]))
    P[names.index("left_elbow")] = np.nan
    with pytest.raises(InputError, match="left_elbow"):
        AnalyticArmRetargeter(stock_robot("v1").limits)(P, names, 0.0)


def test_demonstration_file_round_trip(tmp_path: Path) -> None:
    from retarget.backends.ros.live import load_demonstration, save_demonstration
    from retarget.skeleton.demonstration import Demonstration

    P, names = skeleton_from_angles(np.array([0, 0.1, 1, -0.8, -1, -1, -0.8, -1]))
    demo = Demonstration(positions=np.stack([P, P + 0.01]), joint_names=names, times=[0, 0.033],
                         valid=np.ones((2, len(names))), confidence=np.full((2, len(names)), 0.75))
    back = load_demonstration(save_demonstration(demo, tmp_path / "d.skel.json"))
    np.testing.assert_allclose(back.positions, demo.positions, atol=1e-6)
    assert back.joint_names == names and back.frame == "performer"
    (tmp_path / "empty.skel.json").write_text("")
    with pytest.raises(InputError, match="empty.skel.json"):
        load_demonstration(tmp_path / "empty.skel.json")


def test_play_is_shared_with_the_simulated_robot() -> None:
    """The same loop drives retarget.execution's SimulatedRobot (servo model, simulated clock)."""
    from retarget.execution.interface import SimulatedRobot
    from retarget.motion.path import JointPath
    from retarget.backends.ros.player import PidGains, play

    q0 = np.asarray(stock_robot("v1").home.copy())
    q1 = q0 + np.radians([20, 10, 30, 10, -20, -30, 10, -20])
    path = JointPath(QT_JOINT_NAMES, [0, 2], [q0, q1])
    for pid in (None, PidGains()):
        rep = play(SimulatedRobot(start=q0), path, pid=pid, settle_s=1.0, limits=stock_robot("v1").limits, collision_model=stock_robot("v1").collision_model)
        assert not rep.interrupted
        assert np.max(np.abs(np.degrees(rep.final_target - rep.final_measured))) < 0.5


class WallAtZero:
    """Stand-in collision model: HeadYaw above 0.3 rad collides."""

    def min_clearance(self, q: np.ndarray) -> tuple[float, str]:
        return 0.3 - float(q[0]), "Wall-Head"


def test_collision_filter_stops_at_the_last_safe_point() -> None:
    from retarget.backends.ros.live import CollisionFilter

    targets = iter([np.r_[0.0, np.zeros(7)], np.r_[0.2, np.zeros(7)], np.r_[0.6, np.zeros(7)], np.r_[0.1, np.zeros(7)]])
    f = CollisionFilter(lambda p, n, t: next(targets), collision=WallAtZero(), step_rad=0.01)
    outs = [f(None, (), 0.0)[0] for _ in range(4)]
    assert outs[0] == 0.0 and outs[1] == pytest.approx(0.2)
    assert 0.29 < outs[2] <= 0.3  # the wall, approached by bisection, never crossed
    assert outs[3] == pytest.approx(0.1) and f.filtered == 1
    g = CollisionFilter(lambda p, n, t: np.r_[0.5, np.zeros(7)], collision=WallAtZero())
    with pytest.raises(InputError, match="collides"):
        g(None, (), 0.0)
    # started inside the wall: a clear target is taken at once, a colliding one refused
    h = CollisionFilter(lambda p, n, t: np.r_[0.1, np.zeros(7)], collision=WallAtZero())
    h.reset(np.r_[0.5, np.zeros(7)])
    assert h(None, (), 0.0)[0] == pytest.approx(0.1)


def test_guard_shortens_a_fast_step_along_its_line() -> None:
    """The velocity bound scales the whole step: the command stays on the segment last -> request."""
    from retarget.backends.ros.backend import CommandGuard

    lim = stock_robot("v1").limits
    g = CommandGuard(lim, max_velocity_scale=1.0, min_dt=0.1)
    q0 = np.array([0, 0, -1.5, -0.9, -0.6, 1.5, -0.9, -0.6])
    g.reset(q0, 0.0)
    request = q0 + np.array([0.3, 0.0, 1.0, 0.0, 0.0, -0.05, 0.0, 0.0])
    sent = g(request, 0.1)
    step = sent - q0
    allowed = lim.velocity * 0.1
    assert np.all(np.abs(step) <= allowed + 1e-12)
    assert np.isclose(np.abs(step / allowed).max(), 1.0)  # as far as the tightest joint allows
    np.testing.assert_allclose(step, (request - q0) * (step[2] / (request - q0)[2]), atol=1e-12)  # same direction
    assert g.report.clipped_velocity == 1
    np.testing.assert_array_equal(g(sent, 0.2), sent)  # a slow step passes unchanged


def test_collision_filter_walks_from_what_was_sent() -> None:
    """After the guard shortened a step, the next step is checked from the sent pose, not the unsent target."""
    from retarget.backends.ros.live import CollisionFilter

    targets = iter([np.r_[0.25, np.zeros(7)], np.r_[0.25, np.zeros(7)]])
    f = CollisionFilter(lambda p, n, t: next(targets), collision=WallAtZero(), step_rad=0.01)
    f.reset(np.zeros(8))
    assert f(None, (), 0.0)[0] == pytest.approx(0.25)
    f.commanded(np.r_[0.1, np.zeros(7)])  # the guard let only 0.1 rad through
    np.testing.assert_array_equal(f.previous, np.r_[0.1, np.zeros(7)])

    class Stateful:
        def __init__(self) -> None:
            self.resets: list = []

        def reset(self, q):  # noqa: ANN001, ANN201
            if q is not None and q[0] > 0.3:
                raise InputError("reset pose is in self-collision")
            self.resets.append(None if q is None else q.copy())

        def __call__(self, p, n, t):  # noqa: ANN001, ANN204
            return np.zeros(8)

    inner = Stateful()
    g = CollisionFilter(inner, collision=WallAtZero())
    g.reset(np.r_[0.1, np.zeros(7)])
    g.reset(np.r_[0.5, np.zeros(7)])  # refused by the inner retargeter: it starts afresh
    assert inner.resets[0][0] == pytest.approx(0.1) and inner.resets[1] is None


def test_play_refuses_a_failing_motion_and_dry_runs_a_good_one(tmp_path: Path, capsys) -> None:
    import json

    from retarget.cli.main import main
    from retarget.motion.path import JointPath

    home = np.asarray(stock_robot("v1").home.copy())
    bad = home.copy()
    bad[QT_JOINT_NAMES.index("LeftElbowRoll")] = 0.3  # elbow bent backwards, beyond -7 deg
    JointPath(QT_JOINT_NAMES, [0, 2], [home, bad]).save(tmp_path / "bad.json")
    assert main(["play", str(tmp_path / "bad.json"), "--dry-run", str(tmp_path / "bad-dry.json")]) == 2
    assert "LeftElbowRoll" in capsys.readouterr().err and not (tmp_path / "bad-dry.json").exists()

    good = home.copy()
    good[QT_JOINT_NAMES.index("HeadYaw")] = 0.5
    JointPath(QT_JOINT_NAMES, [0, 2], [home, good]).save(tmp_path / "good.json")
    assert main(["play", str(tmp_path / "good.json"), "--dry-run", str(tmp_path / "dry.json"), "--home-after"]) == 0
    doc = json.loads((tmp_path / "dry.json").read_text())
    heads = np.array([c["topics"]["head"] for c in doc["commands"]])
    assert heads[-1, 0] == pytest.approx(math.degrees(0.5)) and heads.shape[1] == 2
    assert doc["services"] == [{"service": "home", "parts": ["head", "right_arm", "left_arm"]}]


def test_unreachable_master_is_a_clear_error_not_a_hang(monkeypatch) -> None:
    from retarget.backends.ros.env import MasterUnreachableError, check_master
    from retarget.backends.ros.harness import free_port

    monkeypatch.setenv("ROS_MASTER_URI", f"http://127.0.0.1:{free_port()}")
    with pytest.raises(MasterUnreachableError, match="--master"):
        check_master(timeout=1.0)


def test_ros_available_has_no_side_effects(monkeypatch) -> None:
    import sys

    from retarget.backends.ros.env import ros_available

    before = list(sys.path)
    assert ros_available()
    assert sys.path == before
    monkeypatch.setenv("RETARGET_ROS_PYTHONPATH", "/nonexistent")
    monkeypatch.setattr(sys, "path", [p for p in sys.path if "dist-packages" not in p])
    monkeypatch.delitem(sys.modules, "rospy", raising=False)
    assert not ros_available()


def test_play_on_the_simulated_servos_reports_tracking(tmp_path: Path) -> None:
    import json

    from retarget.cli.main import main
    from retarget.motion.path import JointPath
    from retarget.robot import stock_robot

    home = np.asarray(stock_robot("v1").home.copy())
    good = home.copy()
    good[QT_JOINT_NAMES.index("HeadYaw")] = 0.5
    JointPath(QT_JOINT_NAMES, np.linspace(0, 2, 61), np.linspace(home, good, 61)).save(tmp_path / "m.json")
    rms = {}
    for flag in ([], ["--pid"]):
        out = tmp_path / f"r{len(flag)}.json"
        assert main(["play", str(tmp_path / "m.json"), "--robot", "sim", "--report", str(out), *flag]) == 0
        rep = json.loads(out.read_text())
        assert max(abs(v) for v in rep["final_error_deg"].values()) < 0.5
        rms[bool(flag)] = rep["tracking_rms_deg"]
    assert rms[True] < rms[False]  # the outer loop removes part of the servo lag
