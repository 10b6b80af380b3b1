"""Authoring: trim/segment, loop, join, speed-scale, mirror; every result checked and timed."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.motion.authoring import join, loop, mirror, segment, speed_scale, trim
from retarget.errors import InputError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES
from retarget.motion.timing import Limits, home, time_motion, verify_motion

LOWER = np.radians([-60, -15, -140, -75, -90, -140, -75, -90])
UPPER = np.radians([60, 25, 140, 7, -7, 140, 7, -7])
LIMITS = Limits(QT_JOINT_NAMES, LOWER, UPPER, np.full(8, 1.0), np.full(8, 2.5))


def wave(seconds: float = 3.0, amp: float = 0.3) -> JointPath:
    t = np.linspace(0, seconds, int(30 * seconds) + 1)
    q = home() + amp * np.outer(np.sin(np.pi * t / seconds) ** 2, [0.2, 0.1, 1, 0.5, -0.5, -1, 0.5, -0.5])
    return time_motion(JointPath(QT_JOINT_NAMES, t, q, source="wave"), policy="demonstrated", limits=LIMITS)


@pytest.fixture(scope="module")
def m() -> JointPath:
    return wave()


def ok(x: JointPath) -> bool:
    return x.is_timed and verify_motion(x, LIMITS).ok


def test_trim_keeps_the_cut_and_rests_at_its_ends(m: JointPath) -> None:
    part = trim(m, 1.0, 2.0, limits=LIMITS)
    assert ok(part) and part.duration_s >= 1.0 - 1e-9
    i = np.argmin(np.abs(m.times - 1.0))
    np.testing.assert_allclose(part.positions[0], m.positions[i], atol=1e-3)
    assert part.diagnostics["authoring"][-1] == {"op": "trim", "start_s": 1.0, "end_s": 2.0}
    with pytest.raises(InputError, match="inside"):
        trim(m, 2.0, 1.0, limits=LIMITS)


def test_segment_covers_the_motion(m: JointPath) -> None:
    parts = segment(m, [1.0, 2.0], limits=LIMITS)
    assert len(parts) == 3 and all(ok(p) for p in parts)
    np.testing.assert_allclose(parts[0].positions[-1], parts[1].positions[0], atol=1e-9)


def test_join_adds_a_safe_transition(m: JointPath) -> None:
    other = time_motion(JointPath(QT_JOINT_NAMES, [0.0, 1.0], np.vstack([home() + 0.2, home() + 0.3])),
                        limits=LIMITS)
    both = join(m, other, limits=LIMITS)
    assert ok(both)
    assert both.duration_s > m.duration_s + other.duration_s
    np.testing.assert_allclose(both.positions[0], m.positions[0])
    np.testing.assert_allclose(both.positions[-1], other.positions[-1])


def test_loop(m: JointPath) -> None:
    three = loop(m, 3, limits=LIMITS)
    assert ok(three) and three.duration_s >= 3 * m.duration_s - 1e-9
    assert three.diagnostics["authoring"][-1] == {"op": "loop", "repeats": 3}


def test_speed_scale_slower_is_exact_and_faster_is_limited(m: JointPath) -> None:
    slow = speed_scale(m, 0.5, limits=LIMITS)
    assert ok(slow) and slow.duration_s == pytest.approx(2 * m.duration_s, rel=0.02)
    fast = speed_scale(m, 10.0, limits=LIMITS)  # far beyond the servos: slowed, never over the limits
    assert ok(fast)
    assert fast.duration_s >= m.duration_s / 10
    assert fast.diagnostics["authoring"][-1]["achieved_factor"] < 10


def test_mirror_known_answer_and_involution(m: JointPath) -> None:
    mm = mirror(m, limits=LIMITS)
    assert ok(mm)
    # home (arms down) is symmetric: right pitch -1.57 <-> left pitch +1.57
    np.testing.assert_allclose(mirror(mirror(m, limits=LIMITS), limits=LIMITS).positions, m.positions)
    i = QT_JOINT_NAMES.index
    np.testing.assert_allclose(mm.positions[:, i("RightShoulderPitch")], -m.positions[:, i("LeftShoulderPitch")])
    np.testing.assert_allclose(mm.positions[:, i("LeftElbowRoll")], m.positions[:, i("RightElbowRoll")])
    np.testing.assert_allclose(mm.positions[:, i("HeadYaw")], -m.positions[:, i("HeadYaw")])


def test_untimed_is_refused() -> None:
    with pytest.raises(InputError, match="timed"):
        mirror(JointPath(QT_JOINT_NAMES, [0, 1], np.zeros((2, 8))), limits=LIMITS)
