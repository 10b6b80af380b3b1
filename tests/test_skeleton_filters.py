"""retarget.skeleton.filters: the causal One Euro filter on skeleton positions (known answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.errors import InputError
from retarget.skeleton.filters import OneEuroFilter, OneEuroParams, smoothing_factor

DT = 1.0 / 30.0


def test_constant_input_passes_unchanged() -> None:
    f = OneEuroFilter()
    x = np.array([[0.1, 0.2, 1.3], [-0.4, 0.0, 1.0]])
    for k in range(20):
        np.testing.assert_array_equal(f(x, k * DT), x)


def test_step_at_rest_follows_the_first_order_law() -> None:
    """beta = 0: a plain low-pass; after k frames a unit step has risen 1 - (1 - a)^k, a = 1 / (1 + tau / dt)."""
    f = OneEuroFilter(OneEuroParams(min_cutoff_hz=2.0, beta_per_m=0.0))
    f(np.zeros((1, 3)), 0.0)
    a = 1.0 / (1.0 + 1.0 / (2 * math.pi * 2.0) / DT)
    assert smoothing_factor(2.0, DT) == pytest.approx(a)
    for k in range(1, 15):
        out = f(np.ones((1, 3)), k * DT)
        np.testing.assert_allclose(out, 1 - (1 - a) ** k, rtol=1e-12)


def test_ramp_lag_is_the_time_constant_without_beta_and_shrinks_with_beta() -> None:
    """Discrete first-order low-pass on a ramp of speed v: steady-state lag v * tau exactly (tau = 1 / (2 pi fc))."""
    v, fc = 0.5, 1.0
    t = np.arange(300) * DT
    frames = np.zeros((t.size, 1, 3))
    frames[:, 0, 0] = v * t
    plain = OneEuroFilter(OneEuroParams(min_cutoff_hz=fc, beta_per_m=0.0)).run(frames, t)
    lag_m = frames[-1, 0, 0] - plain[-1, 0, 0]
    assert lag_m == pytest.approx(v / (2 * math.pi * fc), rel=1e-6)
    beta = 20.0
    fast = OneEuroFilter(OneEuroParams(min_cutoff_hz=fc, beta_per_m=beta)).run(frames, t)
    # The speed is estimated against the previous output, so it converges to v + L / dt for a lag L,
    # and L = v / (2 pi (fc + beta (v + L / dt))): a quadratic in L.
    qa, qb, qc = 2 * math.pi * beta / DT, 2 * math.pi * (fc + beta * v), -v
    lag = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    assert frames[-1, 0, 0] - fast[-1, 0, 0] == pytest.approx(lag, rel=1e-6)
    assert lag < 0.1 * lag_m


def test_jitter_at_rest_shrinks_as_the_first_order_noise_gain() -> None:
    """White noise sigma on a still point, beta = 0: output std = sigma sqrt(a / (2 - a))."""
    rng = np.random.default_rng(3)
    n, sigma = 20000, 0.01
    t = np.arange(n) * DT
    frames = rng.normal(0.0, sigma, (n, 1, 3))
    out = OneEuroFilter(OneEuroParams(min_cutoff_hz=1.0, beta_per_m=0.0)).run(frames, t)
    a = smoothing_factor(1.0, DT)
    assert np.std(out[100:]) == pytest.approx(sigma * math.sqrt(a / (2 - a)), rel=0.05)


def test_missing_joints_stay_missing_and_long_gaps_restart() -> None:
    f = OneEuroFilter(OneEuroParams(min_cutoff_hz=1.0, beta_per_m=0.0, max_gap_s=0.5))
    x = np.zeros((2, 3))
    f(x, 0.0)
    gone = x.copy()
    gone[1] = np.nan
    out = f(gone, DT)
    assert np.isnan(out[1]).all() and np.isfinite(out[0]).all()
    back = np.ones((2, 3))
    out = f(back, 2 * DT)  # joint 1 back after 67 ms: smoothed, not reset
    assert 0 < out[1, 0] < 1
    for k in range(3, 40):
        out = f(np.where(np.arange(2)[:, None] == 1, np.nan, np.full((2, 3), 5.0)), k * DT)
    out = f(np.full((2, 3), 5.0), 40 * DT)  # joint 1 back after > 0.5 s: restarts at the raw value
    assert out[1, 0] == 5.0 and out[0, 0] < 5.0
    # a joint missing in the very first frame starts at its first valid value
    g = OneEuroFilter()
    g(np.array([[0.0, 0, 0], [np.nan] * 3]), 0.0)
    np.testing.assert_array_equal(g(np.array([[0.0, 0, 0], [1.0, 2, 3]]), DT)[1], [1.0, 2, 3])


def test_repeated_time_changes_nothing() -> None:
    f = OneEuroFilter()
    f(np.zeros((1, 3)), 0.0)
    first = f(np.ones((1, 3)), DT)
    np.testing.assert_array_equal(f(np.full((1, 3), 9.0), DT), first)
    np.testing.assert_array_equal(f(np.full((1, 3), 9.0), 0.5 * DT), first)


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 30), st.integers(0, 2**31 - 1))
def test_causal_output_never_depends_on_later_frames(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    frames = rng.normal(0, 0.3, (31, 4, 3))
    frames[rng.random((31, 4)) < 0.1] = np.nan
    t = np.cumsum(rng.uniform(0.01, 0.07, 31))
    a = OneEuroFilter().run(frames, t)
    other = frames.copy()
    other[k:] = rng.normal(0, 0.3, other[k:].shape)
    b = OneEuroFilter().run(other, t)
    np.testing.assert_array_equal(a[:k], b[:k])
    np.testing.assert_array_equal(np.isnan(a), np.isnan(frames))


def test_bad_parameters_and_frames_are_clear_errors() -> None:
    with pytest.raises(InputError, match="min_cutoff_hz"):
        OneEuroParams(min_cutoff_hz=0.0)
    with pytest.raises(InputError, match="beta_per_m"):
        OneEuroParams(beta_per_m=-1.0)
    with pytest.raises(InputError, match="joints, 3"):
        OneEuroFilter()(np.zeros(3), 0.0)
    with pytest.raises(InputError, match="finite"):
        OneEuroFilter()(np.zeros((1, 3)), float("nan"))
