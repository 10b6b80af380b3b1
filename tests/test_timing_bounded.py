"""Timing long motions in bounded memory (issue 26): the reachability solver works in blocks of
gridpoints, the dense checks in chunks of samples, and a motion file is written in pieces. Each
must give exactly what the whole-path computation gives; here the blocks are made small so a
clip of a few hundred frames spans many of them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import retarget.motion.path as motion_path
import solvers.timing as timing
import solvers.timing_check as timing_check
import solvers.topp as topp
from retarget.motion.path import JointPath
from retarget.motion.timing import time_motion, verify_motion
from retarget.robot import QT_JOINT_NAMES, stock_robot

ROBOT = stock_robot("v1")


def gesture(n: int = 600, seed: int = 4) -> JointPath:
    """A smooth, varied motion well inside the limits, 30 frames/s."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    lim = ROBOT.limits
    mid, half = 0.5 * (lim.lower + lim.upper), 0.3 * (lim.upper - lim.lower)
    q = mid + half * np.sin(2 * np.pi * rng.uniform(0.1, 0.5, 8) * t[:, None] + rng.uniform(0, 6, 8))
    return JointPath(QT_JOINT_NAMES, t, q, method="linear", source="gesture.csv")


@pytest.mark.parametrize("interpolate", [True, False])
@pytest.mark.parametrize("with_bound", [False, True])
def test_reachability_in_blocks_equals_one_block(monkeypatch, interpolate, with_bound) -> None:
    rng = np.random.default_rng(1)
    M = 500
    grid = np.cumsum(rng.uniform(0.01, 0.1, M))
    d1, d2 = rng.normal(size=(M, 8)), 3.0 * rng.normal(size=(M, 8))
    d1[::9, 2] = 0.0  # joints at rest on some gridpoints (their own branch of the rows)
    vmax, amax = rng.uniform(1, 3, 8), rng.uniform(2, 6, 8)
    bound = rng.uniform(0.5, 3.0, M) if with_bound else None
    whole = topp.reachability_sd(grid, d1, d2, vmax, amax, bound, interpolate=interpolate)
    assert whole.max() > 0  # a real law, not all at rest
    for block in (1, 7, 64):
        monkeypatch.setattr(topp, "BLOCK", block)
        np.testing.assert_array_equal(topp.reachability_sd(grid, d1, d2, vmax, amax, bound, interpolate=interpolate),
                                      whole)


@pytest.mark.parametrize("policy", ["optimal", "demonstrated"])
def test_timing_in_small_chunks_equals_timing_whole(monkeypatch, policy) -> None:
    path = gesture()
    whole = time_motion(path, policy=policy, limits=ROBOT.limits)
    monkeypatch.setattr(topp, "BLOCK", 97)  # ~20 blocks of the ~1800 gridpoints
    monkeypatch.setattr(timing_check, "CHECK_CHUNK", 1000)  # several chunks of the dense samples
    monkeypatch.setattr(timing, "CHECK_CHUNK", 1000)
    chunked = time_motion(path, policy=policy, limits=ROBOT.limits)
    assert whole.n_frames > 5 * 1000
    np.testing.assert_allclose(chunked.times, whole.times, rtol=0, atol=1e-12)
    np.testing.assert_allclose(chunked.positions, whole.positions, rtol=0, atol=1e-12)
    assert verify_motion(chunked, ROBOT.limits).ok


def test_motion_file_written_in_pieces_is_the_whole_text(monkeypatch, tmp_path) -> None:
    timed = time_motion(gesture(200), limits=ROBOT.limits)
    monkeypatch.setattr(motion_path, "JSON_CHUNK_ROWS", 100)  # many pieces
    out = timed.save(tmp_path / "timed.json")
    assert timed.n_frames > 10 * 100
    assert out.read_text() == json.dumps(timed.to_dict(), indent=1)
    back = JointPath.load(out)
    np.testing.assert_array_equal(back.positions, timed.positions)
    np.testing.assert_array_equal(back.times, timed.times)
    empty = JointPath(QT_JOINT_NAMES, np.zeros(0), np.zeros((0, 8)))
    assert _pieces_text(empty) == json.dumps(empty.to_dict(), indent=1)
    odd = timed.positions[:300].copy()
    odd[150, 3] = np.nan  # the encoder's own spelling for what float repr writes otherwise
    odd_path = timed.replace(times=timed.times[:300], positions=odd)
    assert _pieces_text(odd_path) == json.dumps(odd_path.to_dict(), indent=1)


def _pieces_text(m: JointPath) -> str:
    return "".join(motion_path._json_pieces(m))


def test_sample_check_in_chunks_equals_the_check_whole(monkeypatch) -> None:
    from solvers.timing_check import verify_samples

    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.002, 0.006, 3000))  # uneven steps: each difference has its own h
    q = np.cumsum(rng.normal(scale=2e-3, size=(3000, 8)), axis=0)
    lim = ROBOT.limits
    args = (t, q, lim.velocity, lim.acceleration, np.full(8, -0.05), np.full(8, 0.05))
    whole = verify_samples(*args)
    assert not whole.ok and whole.position_violation > 0  # something to find in some chunk
    for chunk in (2, 3, 64, 1000):
        monkeypatch.setattr(timing_check, "CHECK_CHUNK", chunk)
        assert verify_samples(*args) == whole


_json_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                          st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))
_json_values = st.recursive(_json_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.tuples(inner, inner),
    st.dictionaries(st.one_of(st.text(max_size=4), st.integers(-5, 5), st.booleans()), inner, max_size=4)),
    max_leaves=20)


@settings(max_examples=200, deadline=None)
@given(_json_values)
def test_indented_pieces_are_the_standard_encoders_text(value) -> None:
    """The motion writer's own indented encoder (whole containers of scalars in one piece) writes
    exactly what ``json.dumps(value, indent=1)`` writes, for any JSON-ready value."""
    assert "".join(motion_path._indent_pieces(value, 0)) == json.dumps(value, indent=1)
