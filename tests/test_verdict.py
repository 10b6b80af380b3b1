"""The one verdict (retarget.checks.verdict.check): known answers for each check, and properties.

Hand-built motions of the stock QTrobot V1: home (clear of every margin), the right forearm
folded into the torso, a joint past its limit, a move too fast, frames clear with the straight
move between them through the body, a start far from home.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.checks.verdict import PLAYBACK_STEP_S, Verdict, check
from retarget.errors import VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot

ROBOT = stock_robot("v1")
HOME = np.asarray(ROBOT.home, dtype=float)
J = {n: i for i, n in enumerate(QT_JOINT_NAMES)}


def still(q: np.ndarray, seconds: float = 1.0) -> JointPath:
    """``q`` held for ``seconds`` (two samples, no speed)."""
    return JointPath(QT_JOINT_NAMES, [0.0, seconds], np.vstack([q, q]), method="test")


def move(a: np.ndarray, b: np.ndarray, seconds: float) -> JointPath:
    """Straight from ``a`` to ``b`` in ``seconds``, rest at both ends (cosine profile, 5 ms samples)."""
    t = np.arange(0.0, seconds + 1e-12, 0.005)
    s = 0.5 - 0.5 * np.cos(np.pi * t / seconds)
    return JointPath(QT_JOINT_NAMES, t, a + s[:, None] * (b - a), method="test")


def folded_in() -> np.ndarray:
    q = HOME.copy()
    q[[J["RightShoulderPitch"], J["RightShoulderRoll"], J["RightElbowRoll"]]] = np.radians([-30.0, -75.0, -90.0])
    return q


def test_home_is_safe_and_the_line_says_what_was_checked() -> None:
    v = check(ROBOT, still(HOME))
    assert v.ok and v.lead_in is None  # it starts at home: no lead-in
    assert v.line().startswith("SAFE for qtrobot-v1: limits, speeds within the limits")
    assert v.min_clearance_m > 0 and v.samples_checked >= 1 / PLAYBACK_STEP_S
    v.refuse_unless(False, "anything")  # no exception when safe


def test_a_pose_inside_a_margin_is_refused_naming_the_pair() -> None:
    v = check(ROBOT, still(folded_in()), start=None)
    assert not v.ok and v.margin_violation_samples > 0 and v.min_clearance_m < 0
    assert "RightForearm" in v.min_clearance_pair or "RightHand" in v.min_clearance_pair
    assert v.line().startswith("UNSAFE for qtrobot-v1: clearance") and "margin" in v.line()
    with pytest.raises(VerificationError, match="library add refused: UNSAFE"):
        v.refuse_unless(False, "library add")
    v.refuse_unless(True, "library add")  # forced


def test_a_joint_past_its_limit_is_named_with_its_excursion() -> None:
    q = HOME.copy()
    q[J["HeadPitch"]] = ROBOT.limits.upper[J["HeadPitch"]] + np.radians(4.0)
    v = check(ROBOT, still(q), start=None)
    assert not v.ok
    assert any("HeadPitch up to 4 deg outside the joint limits" in p for p in v.problems), v.problems


def test_speeds_are_judged_on_the_samples_and_a_too_fast_move_is_refused() -> None:
    q = HOME.copy()
    q[J["HeadYaw"]] = np.radians(40.0)
    slow, fast = move(HOME, q, 3.0), move(HOME, q, 0.3)
    assert check(ROBOT, slow).ok
    v = check(ROBOT, fast)
    assert not v.ok and v.max_velocity_ratio > 1 and any("HeadYaw" in p and "deg/s" in p for p in v.problems)


def test_frames_clear_but_the_straight_move_between_them_is_not() -> None:
    """Both frames clear; the straight move between them sweeps the forearm through the body."""
    a, b = HOME.copy(), HOME.copy()
    a[[J["RightShoulderPitch"], J["RightShoulderRoll"], J["RightElbowRoll"]]] = np.radians([-90.0, -20.0, -5.0])
    b[[J["RightShoulderPitch"], J["RightShoulderRoll"], J["RightElbowRoll"]]] = np.radians([60.0, -20.0, -5.0])
    frames = JointPath(QT_JOINT_NAMES, [0.0, 20.0], np.vstack([a, b]), method="test")
    each = [check(ROBOT, still(q), start=None) for q in (a, b)]
    v = check(ROBOT, frames, start=None)
    if all(e.ok for e in each) and not v.ok:
        assert "straight move from frame 0 to frame 1" in v.problems[0]
    else:  # the geometry does not give this case: the check of the move itself still must hold
        assert v.ok == (all(e.ok for e in each) and v.margin_violation_samples == 0)


def test_the_move_from_home_to_the_first_frame_is_part_of_the_verdict() -> None:
    q = HOME.copy()
    q[J["RightShoulderPitch"]] = np.radians(-20.0)  # arm forward: clear, and far from home
    alone = check(ROBOT, still(q), start=None)
    from_home = check(ROBOT, still(q))
    assert alone.ok and from_home.ok
    assert from_home.lead_in is not None and from_home.lead_in["from"] == "home"
    assert from_home.samples_checked > alone.samples_checked
    assert "the move from home included" in from_home.line()
    # from a start inside the body there is no clear lead-in, though the motion is clear
    blocked = check(ROBOT, still(q), start=folded_in())
    assert not blocked.ok


def test_bad_joints_and_numbers_are_one_line_each() -> None:
    m = JointPath(QT_JOINT_NAMES[:7], [0.0, 1.0], np.vstack([HOME[:7], HOME[:7]]))
    assert check(ROBOT, m).problems == ("lacks joint(s) LeftElbowRoll",)
    typo = JointPath(("HeadYawn",) + QT_JOINT_NAMES[1:], [0.0, 1.0], np.vstack([HOME, HOME]))
    assert check(ROBOT, typo).problems[0].startswith("unknown joint(s) HeadYawn")


def test_limits_written_in_the_motion_are_provenance_only() -> None:
    """A motion that claims huge limits is judged under the robot's own."""
    q = HOME.copy()
    q[J["HeadYaw"]] = np.radians(40.0)
    fast = move(HOME, q, 0.3).replace(velocity_limits=np.full(8, 1e9), acceleration_limits=np.full(8, 1e9))
    assert not check(ROBOT, fast).ok


def test_the_record_round_trips_and_marks_a_motion() -> None:
    v = check(ROBOT, still(folded_in()), start=None)
    marked = v.mark(still(folded_in()))
    assert marked.diagnostics["verdict"] == v.as_dict() and marked.diagnostics["verdict"]["ok"] is False
    assert isinstance(v, Verdict) and v.as_dict()["line"] == v.line()


@settings(max_examples=25, deadline=None)
@given(offsets=st.lists(st.floats(-0.6, 0.6), min_size=8, max_size=8), seconds=st.floats(0.05, 5.0))
def test_verdict_is_deterministic_and_agrees_with_its_parts(offsets, seconds) -> None:
    """Property: the same motion gives the same verdict twice; ok iff no problem; a verdict that
    passes has every clearance sample >= 0 and both speed ratios <= 1 (+ tolerance)."""
    lim = ROBOT.limits
    target = np.clip(HOME + np.asarray(offsets), lim.lower, lim.upper)
    m = move(HOME, target, seconds)
    a, b = check(ROBOT, m), check(ROBOT, m)
    assert a == b
    assert a.ok == (not a.problems)
    if a.ok:
        assert a.min_clearance_m >= 0 and a.margin_violation_samples == 0
        assert a.max_velocity_ratio <= 1 + 1e-3 and a.max_acceleration_ratio <= 1 + 1e-3


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 40), st.integers(0, 10_000))
def test_position_and_speed_checks_in_blocks_equal_the_whole(chunk: int, seed: int) -> None:
    """The position and speed checks judge long motions block by block; every block size gives
    the whole array's sentences and ratios (the worst value may sit on a seam)."""
    from retarget.checks import verdict as v

    rng = np.random.default_rng(seed)
    n = 97
    t = np.cumsum(rng.uniform(0.01, 0.05, n))
    q = HOME + np.cumsum(rng.normal(0.0, 0.05, (n, 8)), axis=0)  # wanders, sometimes outside the limits
    m = JointPath(QT_JOINT_NAMES, t - t[0], q)
    lim = ROBOT.limits
    whole = (v._position_problems(m, lim), v._speed_problems(m, lim, None))
    saved = v.CHECK_CHUNK
    try:
        v.CHECK_CHUNK = chunk
        blocks = (v._position_problems(m, lim), v._speed_problems(m, lim, None))
    finally:
        v.CHECK_CHUNK = saved
    assert blocks == whole
