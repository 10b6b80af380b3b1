"""Timing: limits hold on dense samples, policies, degenerate paths, file round trip, transitions."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retarget.errors import RetargetError, VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import Limits, home, time_motion, verify_motion
from retarget.motion.transitions import transition, with_transitions
from solvers import timing as st_timing
from solvers.errors import TimingError
from solvers.timing import TimingOptions, time_parameterise, verify_samples, verify_timed

SHARED = Path(os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[2] / "shared")

V = np.array([1.5, 1.0, 2.0, 2.0, 2.5, 2.0, 2.0, 2.5])
A = np.array([6.0, 4.0, 8.0, 8.0, 10.0, 8.0, 8.0, 10.0])
LOWER = np.radians([-60, -15, -140, -75, -90, -140, -75, -90])
UPPER = np.radians([60, 25, 140, 7, -7, 140, 7, -7])
LIMITS = Limits(QT_JOINT_NAMES, LOWER, UPPER, V, A)


def random_path(rng: np.random.Generator, n: int, step: float = 0.03) -> np.ndarray:
    mid = 0.5 * (LOWER + UPPER)
    q = mid + np.cumsum(rng.normal(0.0, step, (n, 8)), axis=0)
    return np.clip(q, LOWER, UPPER)


def motion(q: np.ndarray, fps: float = 30.0) -> JointPath:
    return JointPath(QT_JOINT_NAMES, np.arange(len(q)) / fps, q, method="linear", source="test")


# ----------------------------------------------------------------- solvers.timing
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(2, 60), policy=st.sampled_from(["optimal", "demonstrated"]))
def test_limits_hold_on_random_paths(seed: int, n: int, policy: str) -> None:
    rng = np.random.default_rng(seed)
    q = random_path(rng, n)
    t = np.arange(n) / 30.0
    timed = time_parameterise(q, V, A, policy=policy, demo_times=t, lower=LOWER, upper=UPPER)
    check = verify_timed(timed, LOWER, UPPER)
    assert check.ok, (check, timed.report)
    assert check == timed.check
    # the trajectory passes through every waypoint at its waypoint time, and ends at rest
    qs, qd, _ = timed.sample(timed.waypoint_times)
    np.testing.assert_allclose(qs, q, atol=1e-6)
    np.testing.assert_allclose(timed.sample(0.0)[1], 0.0, atol=1e-9)
    np.testing.assert_allclose(timed.sample(timed.duration)[1], 0.0, atol=1e-6)


def test_optimal_uses_the_limit() -> None:
    """Time-optimal: some joint reaches (nearly) its velocity or acceleration limit."""
    q = np.linspace(LOWER + 0.1, UPPER - 0.1, 40)
    timed = time_parameterise(q, V, A)
    assert max(timed.check.max_velocity_ratio, timed.check.max_acceleration_ratio) > 0.95
    assert timed.check.ok


def test_demonstrated_never_speeds_up() -> None:
    rng = np.random.default_rng(3)
    q = random_path(rng, 120, step=0.08)  # too fast for the servos in places
    t = np.cumsum(rng.uniform(0.01, 0.06, 120))
    timed = time_parameterise(q, V, A, policy="demonstrated", demo_times=t)
    assert np.all(np.diff(timed.waypoint_times) >= np.diff(t) - 1e-9)
    assert timed.duration > t[-1] - t[0]
    assert timed.check.ok


def test_demonstrated_keeps_slow_timing() -> None:
    """A slow demonstration that starts and ends at rest keeps its timing (within 1 %)."""
    t = np.linspace(0.0, 4.0, 121)
    shape = 0.5 * (1 - np.cos(np.pi * t / 4.0))
    q = (0.5 * (LOWER + UPPER))[None, :] + 0.3 * shape[:, None]
    timed = time_parameterise(q, V, A, policy="demonstrated", demo_times=t)
    assert timed.duration == pytest.approx(4.0, rel=0.01)
    np.testing.assert_allclose(timed.waypoint_times, t, atol=0.04)


def test_zero_motion_and_two_point_paths() -> None:
    q0 = 0.5 * (LOWER + UPPER)
    still = time_parameterise(np.repeat(q0[None], 10, axis=0), V, A)
    assert still.duration == 0.0 and still.method == "stationary" and still.check.ok
    assert any("no motion" in r for r in still.report)
    held = time_parameterise(np.repeat(q0[None], 10, axis=0), V, A, policy="demonstrated",
                             demo_times=np.arange(10) / 10)
    assert held.duration == pytest.approx(0.9)
    np.testing.assert_allclose(held.dense()[1], q0[None].repeat(len(held.dense()[0]), 0))
    two = time_parameterise(np.vstack([q0, q0 + 0.5]), V, A)
    assert two.check.ok and two.duration > 0
    # rest-to-rest bang-bang lower bound on one joint: T >= 2 sqrt(d / a)
    assert two.duration >= 2 * np.sqrt(0.5 / A.min()) * 0.999
    single = time_parameterise(q0[None], V, A)
    assert single.duration == 0.0


def test_repeated_waypoints_are_merged_and_reported() -> None:
    rng = np.random.default_rng(1)
    q = np.repeat(random_path(rng, 20), 3, axis=0)
    timed = time_parameterise(q, V, A)
    assert any("merged 40" in r for r in timed.report)
    assert timed.waypoint_times.shape == (60,)
    assert np.all(np.diff(timed.waypoint_times) >= 0)


def test_smoothing_is_reported_and_bounded() -> None:
    rng = np.random.default_rng(2)
    q = random_path(rng, 80, step=0.0) + rng.normal(0, 0.01, (80, 8))
    rough = time_parameterise(q, V, A)
    smooth = time_parameterise(q, V, A, options=TimingOptions(smooth_sigma=1.5))
    assert any("smoothed" in r for r in smooth.report)
    assert smooth.duration < rough.duration
    assert smooth.check.ok


def test_fallback_when_toppra_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(st_timing, "_toppra_law", lambda *a, **k: None)
    rng = np.random.default_rng(4)
    q = random_path(rng, 30)
    timed = time_parameterise(q, V, A, policy="demonstrated", demo_times=np.arange(30) / 30)
    assert timed.method == "uniform-fallback" and timed.check.ok
    assert sum("not controllable" in r for r in timed.report) == 2
    assert np.all(np.diff(timed.waypoint_times) >= np.diff(np.arange(30) / 30) - 1e-9)


def test_bad_input_is_a_clear_error() -> None:
    q = np.zeros((5, 8))
    q[2, 3] = np.nan
    with pytest.raises(TimingError, match="index 2, joint column 3"):
        time_parameterise(q, V, A)
    with pytest.raises(TimingError, match="> 0"):
        time_parameterise(np.zeros((5, 8)), -V, A)
    with pytest.raises(TimingError, match="valid: optimal, demonstrated"):
        time_parameterise(np.zeros((5, 8)), V, A, policy="fast")  # type: ignore[arg-type]
    with pytest.raises(TimingError, match="demo_times"):
        time_parameterise(np.zeros((5, 8)), V, A, policy="demonstrated")
    with pytest.raises(TimingError, match="outside the position limits"):
        time_parameterise(np.full((5, 8), 10.0), V, A, lower=LOWER, upper=UPPER)


def test_verify_samples_known_answer() -> None:
    """q = t^2 / 2 * a: divided differences give exactly v = a t_mid and acceleration a."""
    t = np.linspace(0, 1, 101)
    q = np.outer(0.5 * t**2, np.ones(8)) * 3.0
    chk = verify_samples(t, q, np.full(8, 3.0), np.full(8, 3.0))
    assert chk.max_acceleration_ratio == pytest.approx(1.0, abs=1e-9)
    assert chk.max_velocity_ratio == pytest.approx(0.995, abs=1e-9)
    bad = verify_samples(t, q, np.full(8, 3.0), np.full(8, 2.9))
    assert not bad.ok


# ----------------------------------------------------------------- retarget.motion.timing
def test_timed_file_reverifies_to_the_same_numbers(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    timed = time_motion(motion(random_path(rng, 90)), limits=LIMITS)
    assert timed.is_timed and timed.method == "timed"
    stored = timed.diagnostics["timing"]["check"]
    out = timed.save(tmp_path / "timed.json")
    again = verify_motion(JointPath.load(out), LIMITS)
    assert again.as_dict() == stored
    assert json.loads(out.read_text())["velocity_limits"] == V.tolist()
    assert np.allclose(np.diff(timed.times), timed.diagnostics["timing"]["dt"])


def test_motion_resting_on_a_joint_limit_stays_inside() -> None:
    q = np.tile(0.5 * (LOWER + UPPER), (60, 1))
    q[10:40, 4] = UPPER[4]
    q[20:30, 4] = UPPER[4]  # flat at the limit
    q[:, 3] = np.linspace(LOWER[3], UPPER[3], 60)
    timed = time_motion(motion(q), limits=LIMITS)
    assert timed.positions[:, 4].max() <= UPPER[4] + 1e-12
    assert timed.positions[:, 3].min() >= LOWER[3] - 1e-12


def test_transitions_start_and_end_at_home() -> None:
    rng = np.random.default_rng(6)
    timed = time_motion(motion(random_path(rng, 40)), limits=LIMITS)
    full = with_transitions(timed, limits=LIMITS)
    q_home = home()
    np.testing.assert_allclose(full.positions[0], q_home, atol=1e-9)
    np.testing.assert_allclose(full.positions[-1], q_home, atol=1e-9)
    assert full.duration_s > timed.duration_s
    assert verify_motion(full, LIMITS).ok
    start = q_home + 0.1
    moved = with_transitions(timed, start=start, end=False, limits=LIMITS)
    np.testing.assert_allclose(moved.positions[0], start)
    np.testing.assert_allclose(moved.positions[-1], timed.positions[-1])


def test_transition_is_within_reduced_limits() -> None:
    tr = transition(home(), home() + 0.3, limits=LIMITS, speed_fraction=0.5)
    chk = verify_samples(tr.times, tr.positions, V * 0.5, A * 0.5)
    assert chk.ok
    assert tr.method == "transition"


def test_cli_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from retarget.cli.main import main

    rng = np.random.default_rng(7)
    src = motion(random_path(rng, 50)).save(tmp_path / "m.json")
    out = tmp_path / "timed.json"
    assert main(["time", str(src), "--policy", "demonstrated", "--out", str(out), "--overwrite", "--json",
                 "--no-collision-check"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] and result["duration_s"] >= result["source_duration_s"] - 1e-9
    assert JointPath.load(out).is_timed
    start = ",".join(["0", "0", "-90", "-60", "-35", "90", "-60", "-35"])
    assert main(["time", str(src), "--out", str(out), "--overwrite", "--transitions", "--start", start,
                 "--no-collision-check"]) == 0
    full = JointPath.load(out)
    np.testing.assert_allclose(np.degrees(full.positions[0]), [float(x) for x in start.split(",")], atol=1e-9)
    np.testing.assert_allclose(full.positions[-1], home(), atol=1e-9)
    capsys.readouterr()
    assert main(["time", str(src), "--out", str(out), "--overwrite", "--transitions", "--start", "1,2"]) == 2
    assert "needs 8 angles" in capsys.readouterr().err
    assert main(["time", str(tmp_path / "missing.json"), "--out", str(out), "--overwrite"]) == 2
    assert "cannot read motion file" in capsys.readouterr().err


# ----------------------------------------------------------------- shared recordings
def _shared_files() -> list[Path]:
    data = SHARED / "data"
    picks: list[Path] = []
    for folder, pattern, k in [("laban_kinect_v2", "Ges*.csv", 6), ("msr_action3d", "*skeleton3D.txt", 12),
                               ("bandai_namco_bvh", "*.bvh", 8), ("msrc12", "*.csv", 2)]:
        files = sorted((data / folder).glob(pattern))
        picks += files[:: max(1, len(files) // k)][:k]  # spread over the folder
    return picks


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED / "data").exists(), reason="shared data not found")
def test_limits_hold_on_shared_recordings() -> None:
    """Subsample of ../shared/data (28 files spread over the 4 datasets; all 457 would take
    minutes), linear mapping with the real v1 servo limits, both policies: each verified, and
    T_human <= T_demonstrated <= T_human + T_optimal, T_optimal <= T_demonstrated."""
    try:
        from retarget.mapping import get_method
        from retarget.skeleton.cleaning import clean
        from retarget.skeleton.readers import load

        retarget_linear = get_method("linear")
    except (ImportError, AttributeError) as exc:  # pragma: no cover - until the mapping lands
        pytest.skip(f"linear mapping not available: {exc}")
    checked = 0
    for f in _shared_files():
        try:
            path = retarget_linear(stock_robot("v1"), clean(load(f)))
        except Exception as exc:  # noqa: BLE001 - readers for some formats may not exist yet
            if isinstance(exc, (RetargetError, NotImplementedError)):
                continue
            raise
        durations = {}
        for policy in ("optimal", "demonstrated"):
            timed = time_motion(path, policy=policy, limits=stock_robot("v1").limits)
            chk = verify_motion(timed, stock_robot("v1").limits)
            assert chk.ok, (f, policy, chk)
            durations[policy] = timed.duration_s
        # the tempo contract (docs/timing.md): T_human <= T_dem <= T_human + T_opt, optimal the shortest
        t_h, t_opt, t_dem = path.duration_s, durations["optimal"], durations["demonstrated"]
        assert t_h - 1e-6 <= t_dem <= t_h + t_opt + 1e-6, (f.name, t_h, t_opt, t_dem)
        assert t_opt <= t_dem + 1e-6, (f.name, t_opt, t_dem)
        checked += 1
    assert checked >= 20


# ----------------------------------------------------------------- position limits, exactly
def test_cubic_range_known_answer_and_against_dense_sampling() -> None:
    """q(s) = s^3 - s on [0, 2]: min -2/(3 sqrt 3) at 1/sqrt 3, max 6 at the end; and a
    random spline on very uneven knots agrees with 2000 samples per segment."""
    from scipy.interpolate import CubicSpline, PPoly

    pp = PPoly(np.array([[1.0], [0.0], [-1.0], [0.0]])[:, :, None], np.array([0.0, 2.0]))
    lo, hi = st_timing.cubic_range(pp.x, pp.c)
    assert lo[0] == pytest.approx(-2 / (3 * np.sqrt(3)), abs=1e-15) and hi[0] == pytest.approx(6.0)
    rng = np.random.default_rng(11)
    x = np.cumsum(10.0 ** rng.uniform(-4, 0, 30))
    y = rng.normal(size=(30, 3))
    sp = CubicSpline(x, y, bc_type="natural")
    lo, hi = st_timing.cubic_range(sp.x, sp.c)
    ss = np.concatenate([np.linspace(a, b, 2000) for a, b in zip(x[:-1], x[1:])])
    np.testing.assert_allclose(lo, sp(ss).min(axis=0), rtol=1e-6)
    np.testing.assert_allclose(hi, sp(ss).max(axis=0), rtol=1e-6)
    assert np.all(lo <= sp(ss).min(axis=0) + 1e-15) and np.all(hi >= sp(ss).max(axis=0) - 1e-15)


def path_resting_on_a_limit_while_nearly_still() -> np.ndarray:
    """Joint 3 comes down steeply onto its lower limit and rests there while the whole path
    nearly stops (1 mrad steps of joint 0): the spline dips below the limit inside those
    short segments, where uniform samples in s do not look (the optimised retargeting's
    HeadPitch / RightShoulderRoll on their limits)."""
    q = np.tile(0.5 * (LOWER + UPPER), (40, 1))
    q[:, 0] = np.concatenate([np.linspace(-0.9, 0.0, 15), np.arange(1, 11) * 1e-3, np.linspace(0.011, 0.9, 15)])
    q[:, 3] = LOWER[3] + np.concatenate([np.linspace(0.5, 0.1, 15), np.zeros(10), np.linspace(0.0, 0.5, 15)])
    return q


def test_spline_excursion_in_short_segments_is_found_and_avoided() -> None:
    q = path_resting_on_a_limit_while_nearly_still()
    timed = time_parameterise(q, V, A, lower=LOWER, upper=UPPER)
    assert timed.check.ok and timed.check.position_violation == 0.0
    assert any("joint columns [3]" in r and "PCHIP" in r for r in timed.report), timed.report
    dense = timed.dense()[1]
    assert np.all(dense >= LOWER) and np.all(dense <= UPPER)
    # time_motion, at the default smoothing and without it
    for sigma in (2.0, 0.0):
        out = time_motion(motion(q), limits=LIMITS, smooth_sigma=sigma)
        assert np.all(out.positions >= LOWER) and np.all(out.positions <= UPPER)
        assert verify_motion(out, LIMITS).ok


def test_excursion_missed_by_the_spline_test_is_repaired_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    """If the spline test ever misses an excursion, the dense samples find it and the
    column is re-timed with PCHIP (which stays between its waypoints) instead of raising."""
    monkeypatch.setattr(st_timing, "_columns_leaving_limits", lambda path, lower, upper: np.zeros(path.dof, bool))
    timed = time_parameterise(path_resting_on_a_limit_while_nearly_still(), V, A, lower=LOWER, upper=UPPER)
    assert timed.check.ok
    assert any("dense samples left the position limits in joint columns [3]" in r for r in timed.report)


# ----------------------------------------------------------------- collisions (a stand-in model)
class _Pair(NamedTuple):
    a: str
    b: str
    margin: float


class _Distance(NamedTuple):
    pair: _Pair
    distance: float


class BoxObstacle:
    """Stand-in collision model: joints (j, k) must stay out of the box
    ``lo < (q_j, q_k) < hi``; distance = how far outside (negative inside), "metres"."""

    def __init__(self, lo, hi, joints=(0, 2), name=("Head", "RightForearm")) -> None:
        self.lo, self.hi, self.joints = np.asarray(lo, float), np.asarray(hi, float), joints
        self.pair = _Pair(*name, 0.0)
        self.calls = 0

    def distances(self, q):
        self.calls += 1
        x = np.asarray(q)[list(self.joints)]
        return [_Distance(self.pair, float(np.max(np.concatenate([self.lo - x, x - self.hi]))))]


def corner_path(step: float = 0.05) -> np.ndarray:
    """Joint 0 from 0 to 0.5, then joint 2 from 0 to 0.5: a right-angle corner at (0.5, 0)."""
    q = np.tile(0.5 * (LOWER + UPPER), (21, 1))
    q[:, 0] = np.r_[np.arange(0, 0.5, step), np.full(11, 0.5)]
    q[:, 2] = np.r_[np.zeros(10), np.arange(0, 0.5 + 1e-9, step)]
    return q


#: Inside the corner, 3 cm from both legs: smoothing (sigma 2) cuts the corner into it.
INSIDE_CORNER = BoxObstacle([-1.0, 0.03], [0.47, 1.0])


def test_smoothing_that_collides_is_reduced_and_reported() -> None:
    m = motion(corner_path())
    unchecked = time_motion(m, limits=LIMITS)
    from retarget.checks.playback import check_playback

    assert check_playback(unchecked, INSIDE_CORNER).collides  # the bug: sigma 2 cuts into the box
    assert not check_playback(m, INSIDE_CORNER).collides
    timed = time_motion(m, limits=LIMITS, collision_model=INSIDE_CORNER)
    tim = timed.diagnostics["timing"]
    assert not check_playback(timed, INSIDE_CORNER).collides
    assert tim["source_collides"] is False
    rejected = tim["rejected_smoothing"]
    assert rejected[0]["smooth_sigma"] == 2.0 and not rejected[0].get("local")
    # smoothing is switched off only near the contact (the corner), else everywhere
    if tim["smooth_sigma"] == 2.0:
        (a, b), = tim["unsmoothed_frames"]
        assert a <= 10 < b  # around the corner at frame 10 (this short path: all of it)
        assert any("off near the violations only" in ln for ln in tim["report"])
    else:
        assert tim["smooth_sigma"] == 0.0 and rejected[-1].get("local")
    assert all(r["first_contact_pair"] == ["Head", "RightForearm"] for r in rejected)
    assert sum("rejected" in ln for ln in tim["report"]) == len(rejected)
    assert timed.diagnostics["playback"]["collision_samples"] == 0
    assert verify_motion(timed, LIMITS).ok


def test_colliding_source_is_timed_once_and_said_so() -> None:
    box = BoxObstacle([0.2, -1.0], [0.3, 1.0])  # the first leg runs through it
    model = BoxObstacle(box.lo, box.hi)
    timed = time_motion(motion(corner_path()), limits=LIMITS, collision_model=model)
    tim = timed.diagnostics["timing"]
    assert tim["source_collides"] is True and tim["rejected_smoothing"] == [] and tim["smooth_sigma"] == 2.0
    assert any("itself comes inside a margin" in ln for ln in tim["report"])
    assert timed.diagnostics["playback"]["collision_samples"] > 0


def test_transitions_check_only_themselves() -> None:
    """A motion that starts and ends in collision gets its transitions (contact running on
    into the motion is the motion's); the playback reports the motion's contact."""
    rng = np.random.default_rng(6)
    timed = time_motion(motion(random_path(rng, 40)), limits=LIMITS)
    q0 = timed.positions[0]
    box = BoxObstacle(q0[[0, 2]] - 0.02, q0[[0, 2]] + 0.02)  # the motion's first pose is inside
    full = with_transitions(timed, limits=LIMITS, collision_model=box)
    assert full.diagnostics["timing"]["transition_routes"] == [None, None]
    from retarget.checks.playback import check_playback

    assert check_playback(full, box).collides


def test_colliding_transition_is_routed_through_home_or_refused() -> None:
    q_home = home()
    timed = time_motion(motion(np.linspace(q_home + 0.4, q_home + 0.5, 10)), limits=LIMITS)
    start = q_home + np.r_[0.9, 0, 0, 0, 0, 0, 0, 0]
    mid = 0.5 * (start + timed.positions[0])
    box = BoxObstacle(mid[[0, 2]] - 0.05, mid[[0, 2]] + 0.05)  # on the straight line start -> motion
    full = with_transitions(timed, start=start, end=False, limits=LIMITS, collision_model=box)
    assert full.diagnostics["timing"]["transition_routes"] == ["home"]
    np.testing.assert_allclose(full.positions[0], start)
    assert verify_motion(full, LIMITS).ok
    from retarget.checks.playback import check_playback

    assert not check_playback(full, box).collides
    assert np.min(np.abs(full.positions - q_home).max(axis=1)) < 1e-9  # it rests at home on the way
    # a box around home too: no route, a clear error naming the pair
    class Both(BoxObstacle):
        def distances(self, q):
            d = min(BoxObstacle.distances(self, q)[0].distance, BoxObstacle.distances(near_home, q)[0].distance)
            return [_Distance(self.pair, d)]

    near_home = BoxObstacle(0.5 * (start + q_home)[[0, 2]] - 0.1, 0.5 * (start + q_home)[[0, 2]] + 0.1)
    with pytest.raises(VerificationError, match="Head / RightForearm"):
        with_transitions(timed, start=start, end=False, limits=LIMITS, collision_model=Both(box.lo, box.hi))


def test_home_comes_from_the_robot_description() -> None:
    from retarget.robot import stock_robot

    np.testing.assert_array_equal(home(), stock_robot("v1").home.copy())
    names = ("LeftElbowRoll", "HeadYaw")
    np.testing.assert_array_equal(home(names), np.asarray(stock_robot("v1").home.copy())[[7, 0]])
    np.testing.assert_array_equal(stock_robot("v2").home, stock_robot("v1").home)  # one home for every profile


def test_cli_time_refuses_a_failing_motion_unless_forced(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The paper's linear mapping of the bundled wave drives the forearm through the head: ``time``
    refuses to write it (one verdict line), writes it marked failing with --force (one WARNING on
    stderr), and --no-collision-check keeps the smoothing and says the verdict was not judged."""
    from retarget.cli.main import main

    sample = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"
    src, out = tmp_path / "linear.json", tmp_path / "timed.json"
    assert main(["run", str(sample), "--out", str(src)]) == 0
    capsys.readouterr()
    assert main(["time", str(src), "--out", str(out)]) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "not written: UNSAFE" in err and "Head|RightForearm" in err and "--force" in err
    assert main(["time", str(src), "--out", str(out), "--force"]) == 1
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if "WARNING" in ln]
    assert len(warnings) == 1 and "marked failing" in warnings[0]
    written = JointPath.load(out)
    assert written.diagnostics["verdict"]["ok"] is False and written.diagnostics["timing"]["source_collides"]
    assert main(["time", str(src), "--out", str(out), "--overwrite", "--no-collision-check"]) == 0
    assert "NOT JUDGED" in capsys.readouterr().out
    assert JointPath.load(out).diagnostics["timing"]["smooth_sigma"] == 2.0
