"""Demonstrated timing keeps the performer's tempo; optimal is the shortest (issue 24).

Known answers on synthetic paths (a path within the limits is timed on the performer's clock;
one segment too fast is slowed there only), the duration bounds T_human <= T_demonstrated <=
T_human + T_optimal and T_optimal <= T_demonstrated on noisy paths with jittered clocks, and the
same on one recording of every shared format (``shared``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.timing import performer_clock, time_parameterise, verify_samples

#: three joints, generous limits (rad/s, rad/s^2)
VMAX = np.array([1.0, 1.2, 0.8])
AMAX = np.array([3.0, 3.0, 2.5])


def _rest_to_rest(t: np.ndarray, T: float, amplitude: np.ndarray) -> np.ndarray:
    """``A (u - sin(2 pi u) / (2 pi))``, u = t / T: starts and ends at rest; peak speed 2A/T,
    peak acceleration 2 pi A / T^2."""
    u = (t / T)[:, None]
    return amplitude[None, :] * (u - np.sin(2 * np.pi * u) / (2 * np.pi))


def _checked(tp, lower=None, upper=None) -> None:
    times, q = tp.dense()
    chk = verify_samples(times, q, tp.velocity_limits, tp.acceleration_limits, lower, upper)
    assert chk.ok, chk


def test_within_the_limits_the_robot_moves_on_the_performers_clock() -> None:
    T = 4.0
    t = np.arange(0.0, T + 1e-9, 1 / 30)
    amplitude = np.array([0.8, -1.0, 0.6])  # peak speeds 0.4, 0.5, 0.3 rad/s; accelerations <= 0.4 rad/s^2
    q = _rest_to_rest(t, T, amplitude)
    tp = time_parameterise(q, VMAX, AMAX, policy="demonstrated", demo_times=t)
    # every frame interval is the performer's; starting and ending at rest (ds/dt = 0 at the first
    # and last gridpoint, half a frame in) costs half a frame at each end, nothing else
    frame = 1 / 30
    assert np.max(np.abs(np.diff(tp.waypoint_times)[1:-1] - frame)) < 1e-6
    assert tp.duration == pytest.approx(T + frame, abs=1e-6)
    assert tp.summary["T_human"] == pytest.approx(T)
    _checked(tp)


def test_one_segment_too_fast_is_slowed_there_only() -> None:
    """The performer flicks joint 0 by 0.6 rad in 0.3 s (2 rad/s, twice its limit) in the middle
    of a slow 6 s motion: the robot is late only from shortly before the flick, and keeps the
    performer's frame intervals before and after it."""
    t = np.arange(0.0, 6.0 + 1e-9, 1 / 30)
    q = _rest_to_rest(t, 6.0, np.array([0.5, 0.7, -0.4]))
    flick = np.clip((t - 3.0) / 0.3, 0.0, 1.0)
    q[:, 0] += 0.6 * (flick - np.sin(2 * np.pi * flick) / (2 * np.pi))
    tp = time_parameterise(q, VMAX, AMAX, policy="demonstrated", demo_times=t)
    late = tp.waypoint_times - t
    before, after = (t > 0.1) & (t < 2.5), (t > 3.8) & (t < t[-1] - 0.05)
    # on the clock (late by the half frame of the start at rest) up to half a second before the flick
    assert np.max(np.abs(late[before] - 1 / 60)) < 1e-6
    # after it: the performer's frame intervals again, late by a constant
    assert np.max(np.abs(np.diff(late[after]))) < 2e-3
    delay = float(late[after][0]) - 1 / 60
    assert 0.1 < delay < 1.0  # slowed: the flick at the limit takes >= 0.6 s instead of 0.3 s
    assert tp.duration == pytest.approx(6.0 + delay + 2 / 60, abs=1e-3)
    _checked(tp)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_duration_bounds_on_noisy_paths_with_jittered_clocks(seed: int) -> None:
    """Tracking noise on the positions and frames delivered 33 or 43 ms apart (as MSRC-12's):
    T_human <= T_demonstrated <= T_human + T_optimal and T_optimal <= T_demonstrated."""
    rng = np.random.default_rng(seed)
    n = 240
    t = np.cumsum(np.r_[0.0, rng.choice([0.033, 0.043], size=n - 1, p=[0.7, 0.3])])
    base = _rest_to_rest(t, float(t[-1]), rng.uniform(-1.5, 1.5, size=3))
    q = base + 0.01 * rng.standard_normal(base.shape)
    q[0], q[-1] = base[0], base[-1]
    opt = time_parameterise(q, VMAX, AMAX, policy="optimal", demo_times=t)
    dem = time_parameterise(q, VMAX, AMAX, policy="demonstrated", demo_times=t)
    t_h = float(t[-1])
    assert t_h - 1e-9 <= dem.duration <= t_h + opt.duration + 1e-9
    assert opt.duration <= dem.duration + 1e-9
    # the optimal timing is verified only when the bound needs it; else a lower bound of it is enough
    if "T_optimal" in dem.summary:
        assert dem.summary["T_optimal"] == pytest.approx(opt.duration)
    else:
        assert dem.summary["T_optimal_at_least"] <= opt.duration + 1e-9
    _checked(opt)
    _checked(dem)


def test_a_performer_beyond_the_limits_everywhere_still_gets_the_bound() -> None:
    """Speed modulated at 3 Hz (accelerations 8x the limit) along a straight line: following the
    performer's speed would crawl at every slow instant (about 20 s); the bound is relaxed just
    enough to stay within T_human + T_optimal, and the report says so."""
    t = np.arange(0.0, 4.0 + 1e-9, 1 / 30)
    v = 0.5 + 0.45 * np.sin(2 * np.pi * 3 * t)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    q = np.column_stack([x, 0.3 * x])
    vmax, amax = np.array([10.0, 10.0]), np.array([1.0, 1.0])
    opt = time_parameterise(q, vmax, amax, demo_times=t)
    dem = time_parameterise(q, vmax, amax, policy="demonstrated", demo_times=t)
    assert opt.duration == pytest.approx(2 * np.sqrt(x[-1] / 1.0), rel=0.02)  # bang-bang over the line
    assert t[-1] <= dem.duration <= t[-1] + opt.duration
    assert "relaxed" in dem.summary["how"] and any("relaxed" in line for line in dem.report)
    assert np.all(np.diff(dem.waypoint_times) >= 0)
    _checked(dem)


def test_optimal_takes_the_fastest_parameterisation_and_says_so() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 3.0, 1 / 15)
    q = _rest_to_rest(t, float(t[-1]), np.array([1.0, -0.5, 0.8])) + 0.02 * rng.standard_normal((t.size, 3))
    with_clock = time_parameterise(q, VMAX, AMAX, demo_times=t)
    without = time_parameterise(q, VMAX, AMAX)
    cands, bounds = with_clock.summary["candidates"], with_clock.summary["lower_bounds"]
    # every parameterisation is verified, or skipped because its law before repairs is already slower
    assert set(cands) | set(bounds) == {"chord", "centripetal", "clock"}
    assert set(without.summary["candidates"]) | set(without.summary["lower_bounds"]) == {"chord", "centripetal"}
    assert with_clock.duration == pytest.approx(min(cands.values()))
    assert all(b >= with_clock.duration for b in bounds.values())
    assert with_clock.duration <= without.duration + 1e-9
    assert any(line.startswith(f"path parameter: {with_clock.summary['parameter']}") for line in with_clock.report)


def test_performer_clock_removes_delivery_jitter_and_keeps_the_duration() -> None:
    rng = np.random.default_rng(1)
    t = np.cumsum(np.r_[0.0, rng.choice([0.033, 0.043], size=299)])
    clock = performer_clock(t)
    assert clock[0] == 0.0 and clock[-1] == pytest.approx(t[-1] - t[0]) and np.all(np.diff(clock) > 0)
    assert np.std(np.diff(clock)) < 0.4 * np.std(np.diff(t))
    assert performer_clock(np.zeros(5)) is None and performer_clock(np.array([0.0, 1.0, 0.5])) is None
    # a held pose has no speed to keep: the demonstrated timing holds it for the performer's time
    still = time_parameterise(np.zeros((10, 3)), VMAX, AMAX, policy="demonstrated", demo_times=np.arange(10) * 0.1)
    assert still.duration == pytest.approx(0.9) and still.method == "stationary"


def test_a_straight_move_is_the_exact_trapezoid() -> None:
    q = np.array([[0.0, 0.0, 0.0], [1.5, -0.3, 0.2]])
    tp = time_parameterise(q, VMAX, AMAX)
    # joint 0 binds: 1.5 rad at 1 rad/s with 3 rad/s^2 ramps -> 1.5 + 1/3 s, planned 0.2 % below the limits
    assert tp.method == "straight-line optimum"
    assert tp.duration == pytest.approx((1.5 / 1.0 + 1.0 / 3.0) / (1 - 2e-3), rel=2e-3)
    _checked(tp)


# ----------------------------------------------------------------- shared recordings
def _one_of_each_format(data: Path) -> list[Path]:
    picks = []
    for folder, pattern in [("msrc12", "*.csv"), ("msr_action3d", "*skeleton3D.txt"),
                            ("laban_kinect_v2", "Ges*.csv"), ("bandai_namco_bvh", "*.bvh")]:
        files = sorted((data / folder).glob(pattern))
        if files:
            picks.append(files[len(files) // 3])
    return picks


@pytest.mark.shared
def test_demonstrated_and_optimal_on_one_recording_of_each_shared_format(shared_dir: Path) -> None:
    from retarget.mapping import get_method
    from retarget.motion.timing import time_motion, verify_motion
    from retarget.robot import stock_robot
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    robot = stock_robot("v1")
    files = _one_of_each_format(shared_dir / "data")
    assert len(files) == 4
    for f in files:
        path = get_method("linear")(robot, clean(load(f)))
        opt = time_motion(path, policy="optimal", limits=robot.limits)
        dem = time_motion(path, policy="demonstrated", limits=robot.limits)
        t_h = path.duration_s
        assert t_h - 1e-6 <= dem.duration_s <= t_h + opt.duration_s + 1e-6, (f.name, t_h, opt.duration_s,
                                                                                dem.duration_s)
        assert opt.duration_s <= dem.duration_s + 1e-6, f.name
        assert verify_motion(opt, robot.limits).ok and verify_motion(dem, robot.limits).ok


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.parametrize("folder, pattern", [("msrc12", "*.csv"), ("msr_action3d", "*skeleton3D.txt"),
                                             ("laban_kinect_v2", "*.csv"), ("bandai_namco_bvh", "*.bvh")])
def test_tempo_contract_on_every_shared_recording(shared_dir: Path, folder: str, pattern: str) -> None:
    """Every recording of ../shared (linear mapping, v1 limits): the tempo contract and the dense check."""
    from retarget.errors import RetargetError
    from retarget.mapping import get_method
    from retarget.motion.timing import time_motion, verify_motion
    from retarget.robot import stock_robot
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    robot = stock_robot("v1")
    failures, checked = [], 0
    for f in sorted((shared_dir / "data" / folder).glob(pattern)):
        try:
            path = get_method("linear")(robot, clean(load(f)))
        except RetargetError:  # unreadable or empty recordings are the readers' tests' business
            continue
        opt = time_motion(path, policy="optimal", limits=robot.limits)
        dem = time_motion(path, policy="demonstrated", limits=robot.limits)
        t_h, t_opt, t_dem = path.duration_s, opt.duration_s, dem.duration_s
        if not (t_h - 1e-6 <= t_dem <= t_h + t_opt + 1e-6 and t_opt <= t_dem + 1e-6):
            failures.append((f.name, round(t_h, 3), round(t_opt, 3), round(t_dem, 3)))
        assert verify_motion(opt, robot.limits).ok and verify_motion(dem, robot.limits).ok, f.name
        checked += 1
    assert checked > 0 and not failures, failures
