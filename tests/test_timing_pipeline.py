"""Issue 13: the demonstrated policy, long inputs, batch playback, planned transitions,
key poses, the typed timing record and the pipeline behind the commands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import Limits, time_motion, verify_motion
from retarget.robot import stock_robot

LIMITS = Limits(QT_JOINT_NAMES, np.full(8, -2.5), np.full(8, 2.5), np.full(8, 1.0), np.full(8, 2.0))


def performer(n: int = 240, fps: float = 30.0, fast: tuple[int, int] | None = None, seed: int = 0) -> JointPath:
    """A smooth gesture well within the limits except (``fast``) a stretch 4x quicker."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    phase = rng.uniform(0, 2 * np.pi, 8)
    q = 0.25 * np.sin(2 * np.pi * 0.3 * t[:, None] + phase) * np.hanning(n)[:, None]
    if fast is not None:  # the same shape, performed 4x faster in frames fast[0]..fast[1]
        a, b = fast
        q[a:b] += 0.5 * np.sin(np.linspace(0, 4 * np.pi, b - a))[:, None] * (np.arange(8) % 2)
    return JointPath(QT_JOINT_NAMES, t, q, method="linear", source="perf.csv")


def test_demonstrated_keeps_the_performers_timing_where_the_servos_follow() -> None:
    slow = performer()
    timed = time_motion(slow, policy="demonstrated", limits=LIMITS, smooth_sigma=0.0)
    assert verify_motion(timed, LIMITS).ok
    # well within the limits: the performer's duration (+ starting and stopping at rest)
    assert slow.duration_s <= timed.duration_s <= 1.05 * slow.duration_s


def test_demonstrated_is_slowed_only_where_needed_and_bounded_by_human_plus_optimal() -> None:
    from retarget.motion.timed import timing_of

    path = performer(fast=(100, 140))
    demo = time_motion(path, policy="demonstrated", limits=LIMITS, smooth_sigma=0.0)
    opt = time_motion(path, policy="optimal", limits=LIMITS, smooth_sigma=0.0)
    assert verify_motion(demo, LIMITS).ok
    assert path.duration_s <= demo.duration_s <= path.duration_s + opt.duration_s
    rec = timing_of(demo)
    wt, src = np.asarray(rec.waypoint_times), np.asarray(rec.clock_source)
    step = np.diff(wt) / np.diff(src)  # robot seconds per performer second, per frame
    assert np.all(step >= 1 - 1e-6)  # never faster than the performer
    # the quick stretch is slowed; far from it the performer's pace is kept (not a uniform stretch)
    assert np.median(step[105:135]) > 1.5
    assert np.median(step[20:60]) < 1.05 and np.median(step[190:230]) < 1.05
    assert rec.binding is not None and rec.binding.limit in ("velocity", "acceleration")


def test_four_passes_time_to_four_times_one_pass() -> None:
    one = performer(n=180, seed=2)
    q = np.vstack([one.positions, one.positions[-2::-1]])  # there and back: passes join smoothly
    t = np.arange(q.shape[0]) / 30.0
    single = JointPath(QT_JOINT_NAMES, t, q)
    idx = np.arange(4 * (q.shape[0] - 1) + 1) % (q.shape[0] - 1)
    looped = JointPath(QT_JOINT_NAMES, np.arange(idx.size) / 30.0, q[idx])
    d1 = time_motion(single, limits=LIMITS).duration_s
    d4 = time_motion(looped, limits=LIMITS)
    assert verify_motion(d4, LIMITS).ok
    assert 3.6 * d1 <= d4.duration_s <= 1.15 * 4 * d1


def test_long_input_beyond_the_old_grid_cap_keeps_its_detail() -> None:
    """3,000 noisy frames (9,000 gridpoints: more than the old cap of 6,000, which fell back
    to a uniform grid and a 37x acceleration overshoot before a stretch)."""
    rng = np.random.default_rng(4)
    n = 3000
    q = np.cumsum(rng.normal(0, 0.004, (n, 8)), axis=0)
    path = JointPath(QT_JOINT_NAMES, np.arange(n) / 30.0, np.clip(q, -2, 2))
    timed = time_motion(path, limits=LIMITS)
    from retarget.motion.timed import timing_of

    rec = timing_of(timed)
    assert rec.method == "toppra" and verify_motion(timed, LIMITS).ok
    assert not any("uniform" in line for line in rec.report)


def test_batch_playback_equals_sample_by_sample_distances() -> None:
    from retarget.checks.playback import check_playback

    cm = stock_robot("v1").collision_model

    class OneByOne:  # only distances(q): the per-sample path
        model = cm.model

        def distances(self, q):
            return cm.distances(q)

    rng = np.random.default_rng(0)
    q = np.asarray(stock_robot("v1").home.copy(), float) + rng.normal(0, 0.4, (40, 8))
    m = JointPath(QT_JOINT_NAMES, np.linspace(0, 1, 40), q)
    a, b = check_playback(m, cm), check_playback(m, OneByOne())
    np.testing.assert_allclose(a.clearance_m, b.clearance_m, atol=1e-12)
    np.testing.assert_allclose(a.distance_m, b.distance_m, atol=1e-12)
    assert a.collision_samples == b.collision_samples and a.min_clearance_pair == b.min_clearance_pair


def test_bracketed_report_is_joined_not_rechecked_and_equals_a_full_check() -> None:
    from retarget.motion.pipeline import time_pipeline
    from retarget.checks.playback import check_playback

    cm = stock_robot("v1").collision_model
    h = np.asarray(stock_robot("v1").home.copy(), float)
    q = np.vstack([h + 0.1, h + np.array([0, 0, 0.5, 0.2, 0, 0, 0, 0]), h + 0.1])
    res = time_pipeline(JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0, 2.0]), q), collision_model=cm,
                        transitions=True, limits=stock_robot("v1").limits)
    full = check_playback(res.motion, cm)
    assert res.playback.times.size == full.times.size
    np.testing.assert_allclose(res.playback.times, full.times, atol=1e-9)
    np.testing.assert_allclose(res.playback.clearance_m, full.clearance_m, atol=1e-9)
    assert res.motion.diagnostics["playback"]["collision_samples"] == full.collision_samples
    assert [p.kind for p in res.record.parts] == ["transition", "motion", "transition"]


# a pair of collision-free poses whose straight move and route through home both collide
# (found by a seeded random search over the limits under the body fitted to the real robot's
# rest poses, robots/qtrobot_urdf/fit_collision_geometry.py; degrees, QT_JOINT_NAMES order)
BLOCKED_FROM = np.radians([-27.9, 13.5, -15.5, -46.9, -86.5, -67.2, -33.8, -7.8])
BLOCKED_TO = np.radians([41.2, 10.7, 134.7, -58.7, -64.9, 28.4, -6.0, -84.9])


def test_transition_plans_round_a_blocked_straight_move() -> None:
    from retarget.execution.tracking import execute_timed
    from retarget.checks.playback import check_playback
    from retarget.motion.transitions import plan_transition

    cm = stock_robot("v1").collision_model
    straight = time_motion(JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0]), np.vstack([BLOCKED_FROM, BLOCKED_TO])),
                           smooth_sigma=0.0, limits=stock_robot("v1").limits)
    assert check_playback(straight, cm).collides
    move, rep = plan_transition(BLOCKED_FROM, BLOCKED_TO, collision_model=cm, limits=stock_robot("v1").limits)
    assert move.diagnostics["transition"]["via"] not in (None, "home")
    np.testing.assert_allclose(move.positions[0], BLOCKED_FROM, atol=1e-9)
    np.testing.assert_allclose(move.positions[-1], BLOCKED_TO, atol=1e-9)
    assert rep.collision_samples == 0 and check_playback(move, cm).collision_samples == 0
    assert verify_motion(move, stock_robot("v1").limits).ok
    assert execute_timed(move, collision_model=cm, limits=stock_robot("v1").limits).collision_samples == 0


def test_no_route_names_the_blocking_pair(monkeypatch: pytest.MonkeyPatch) -> None:
    from retarget.motion import transitions
    from retarget.errors import VerificationError
    from retarget.robot import stock_robot

    monkeypatch.setattr(transitions, "_routes", lambda *a, **k: iter(()))
    with pytest.raises(VerificationError, match=r"no collision-free transition .* \(\w+ / \w+ at t="):
        transitions.plan_transition(BLOCKED_FROM, BLOCKED_TO, collision_model=stock_robot("v1").collision_model, limits=stock_robot("v1").limits)


def test_key_poses_are_timed_as_poses_with_holds() -> None:
    from retarget.motion.timed import timing_of
    from retarget.motion.transitions import time_key_poses

    h = np.asarray(stock_robot("v1").home.copy(), float)
    poses = np.vstack([h + np.r_[0, 0, 0.6, 0, 0, 0, 0, 0], h + np.r_[0, 0, 0, 0, 0, -0.6, 0, 0],
                       h + np.r_[0.3, 0, 0.3, 0, 0, -0.3, 0, 0]])
    kp = JointPath(QT_JOINT_NAMES, np.arange(3.0), poses, method="linear")
    timed, _ = time_key_poses(kp, hold_s=0.5, limits=stock_robot("v1").limits)
    rec = timing_of(timed)
    assert rec.policy == "key-poses" and verify_motion(timed, stock_robot("v1").limits).ok
    assert [p.kind for p in rec.parts] == ["transition", "hold"] * 3 + ["transition"]
    for k, t in enumerate(rec.waypoint_times):  # each pose reached, then held still for 0.5 s
        held = (timed.times >= t - 1e-9) & (timed.times <= t + 0.5 + 1e-9)
        np.testing.assert_allclose(timed.positions[held], np.repeat(poses[k][None], held.sum(), 0), atol=1e-9)
    np.testing.assert_allclose(timed.positions[[0, -1]], [h, h], atol=1e-9)


def test_timing_record_round_trips_and_old_files_load(tmp_path: Path) -> None:
    from retarget.motion.timed import RECORD_VERSION, timing_of

    timed = time_motion(performer(n=60), limits=LIMITS)
    timed.save(tmp_path / "t.json")
    back = JointPath.load(tmp_path / "t.json")
    rec, rec2 = timing_of(timed), timing_of(back)
    assert back.diagnostics["timing"]["version"] == RECORD_VERSION
    assert rec2.waypoint_times == pytest.approx(rec.waypoint_times) and rec2.policy == "optimal"
    assert rec2.source_time(np.asarray(rec.waypoint_times)) == pytest.approx(rec.clock_source)
    # a file written before (version 1: plain keys, parts at the top of diagnostics)
    old = back.replace(diagnostics={
        "parts": [{"source": "", "method": "transition", "duration_s": 1.0},
                  {"source": "a.csv", "method": "timed", "duration_s": 2.0}],
        "timing": {"policy": "demonstrated", "method": "toppra", "dt": 0.005, "smooth_sigma": 1.0,
                   "transition_routes": [None], "rejected_smoothing": [], "robot_profile": {"variant": "v1"}}})
    r = timing_of(old)
    assert r.policy == "demonstrated" and r.smooth_sigma == 1.0 and r.extra["robot_profile"] == {"variant": "v1"}
    assert [(p.kind, p.route) for p in r.parts] == [("transition", "straight"), ("motion", None)]


def test_view_compare_plays_on_the_performers_clock() -> None:
    from retarget.motion.timed import on_clock_of, timing_of

    untimed = performer(n=90, fast=(30, 60))
    timed = time_motion(untimed, policy="demonstrated", limits=LIMITS, smooth_sigma=0.0)
    aligned = on_clock_of(timed, untimed)
    rec = timing_of(timed)
    np.testing.assert_allclose(aligned.times, rec.waypoint_times, atol=1e-9)
    # at the instant the timed motion reaches frame k, the aligned one shows frame k
    for k in (10, 45, 80):
        at = [np.interp(aligned.times[k], timed.times, timed.positions[:, j]) for j in range(8)]
        np.testing.assert_allclose(at, aligned.positions[k], atol=1e-4)  # 5 ms samples, linear between


def test_cli_refuses_start_without_transitions_and_negative_smoothing(tmp_path: Path, capsys) -> None:
    from retarget.cli.main import main

    src = tmp_path / "m.json"
    performer(n=40).save(src)
    out = str(tmp_path / "t.json")
    assert main(["time", str(src), "--out", out, "--start", "home", "--no-collision-check"]) == 2
    assert "--transitions" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:  # refused while parsing, one line naming the flag
        main(["time", str(src), "--out", out, "--smooth", "-1", "--no-collision-check"])
    assert stop.value.code == 2
    assert "--smooth" in capsys.readouterr().err
    assert main(["time", str(src), "--out", out, "--no-collision-check"]) == 0
    text = capsys.readouterr().out
    assert "slower than the performer" in text and ("binding:" in text or "no limit binds" in text)


def test_limit_check_describes_what_exceeds_in_words() -> None:
    from solvers.timing import TimingCheck

    bad = TimingCheck(1.5, 0.5, np.radians(57.0), 2, 4, 100)
    text = bad.describe(QT_JOINT_NAMES)
    assert "velocity 1.5x its limit (RightShoulderPitch)" in text and "57.0 deg outside" in text
    assert "acceleration" not in text and TimingCheck(0.9, 0.9, 0.0, 0, 0, 3).describe() == "within the limits"


def test_library_refusal_names_the_position_excursion(tmp_path: Path) -> None:
    from retarget.errors import VerificationError
    from retarget.library import Library

    m = time_motion(performer(n=30), limits=LIMITS)
    q = m.positions.copy()
    q[:, 3] += np.radians(60.0)  # RightShoulderRoll far outside QTrobot's range, and jumping there
    q[0, 3] = m.positions[0, 3]
    with pytest.raises(VerificationError, match=r"deg outside the joint limits"):
        Library(tmp_path / "lib").add(stock_robot(), "x", m.replace(positions=q))
