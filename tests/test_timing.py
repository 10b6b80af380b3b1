"""Timing: limits hold on dense samples, policies, degenerate paths, file round trip, transitions."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retarget.errors import RetargetError
from retarget.motion import JointPath
from retarget.robot import QT_JOINT_NAMES
from retarget.timing import Limits, home, time_motion, transition, verify_motion, with_transitions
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


# ----------------------------------------------------------------- retarget.timing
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
    import retarget.timing as rt
    from retarget.cli.main import main

    monkeypatch.setattr(rt, "robot_limits", lambda variant="v1": LIMITS)
    rng = np.random.default_rng(7)
    src = motion(random_path(rng, 50)).save(tmp_path / "m.json")
    out = tmp_path / "timed.json"
    assert main(["time", str(src), "--policy", "demonstrated", "--out", str(out), "--json",
                 "--no-collision-check"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] and result["duration_s"] >= result["source_duration_s"] - 1e-9
    assert JointPath.load(out).is_timed
    start = ",".join(["0", "0", "-90", "-60", "-35", "90", "-60", "-35"])
    assert main(["time", str(src), "--out", str(out), "--transitions", "--start", start,
                 "--no-collision-check"]) == 0
    full = JointPath.load(out)
    np.testing.assert_allclose(np.degrees(full.positions[0]), [float(x) for x in start.split(",")], atol=1e-9)
    np.testing.assert_allclose(full.positions[-1], home(), atol=1e-9)
    capsys.readouterr()
    assert main(["time", str(src), "--out", str(out), "--transitions", "--start", "1,2"]) == 2
    assert "needs 8 angles" in capsys.readouterr().err
    assert main(["time", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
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
    minutes), linear mapping with the real v1 servo limits, both policies."""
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
            path = retarget_linear(clean(load(f)))
        except Exception as exc:  # noqa: BLE001 - readers for some formats may not exist yet
            if isinstance(exc, (RetargetError, NotImplementedError)):
                continue
            raise
        for policy in ("optimal", "demonstrated"):
            timed = time_motion(path, policy=policy)
            chk = verify_motion(timed)
            assert chk.ok, (f, policy, chk)
            if policy == "demonstrated":
                assert timed.duration_s >= path.duration_s - 1e-6
        checked += 1
    assert checked >= 20
