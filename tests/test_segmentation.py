"""Segmentation: synthetic moves with known pauses, label files, MSRC-12 agreement.

Frame tolerance of boundaries (``TOL``): a move here is an out-and-back arm swing
whose speed profile is ``|sin(2 pi u)|`` (u = fraction of the move). Its start is
detected where the smoothed energy passes the "on" level (25 % of the peak:
u = 0.04, i.e. 0.06 s into a 1.5 s move), then padded 0.1 s earlier; the Gaussian
smoothing (sigma = 0.1 s) moves crossings by at most about one sigma. So a boundary is
off by at most pad + sigma + 0.04 · duration ≈ 0.1 + 0.1 + 0.08 = 0.28 s → 9 frames
at 30 Hz. Real segmentations cannot be more exact than that anyway: where a human
move "starts" is itself uncertain by a few frames.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.errors import InputError, UnknownNameError
from retarget.skeleton.demonstration import Demonstration, Segment
from retarget.skeleton.segmentation import (
    SegmentationOptions,
    match_points,
    motion_energy,
    segment,
    split,
    thresholds,
)

SHARED = Path(os.environ.get("RETARGET_SHARED", Path(__file__).resolve().parents[2] / "shared"))
DATA = SHARED / "data"
FPS = 30.0
TOL = 9  # frames, see the module docstring

NAMES = ("head", "collar", "torso", "pelvis", "right_shoulder", "right_elbow", "right_wrist", "right_hand",
         "left_shoulder", "left_elbow", "left_wrist", "left_hand")


def swing_demo(moves: list[tuple[float, float, float]], total_s: float, *, jitter: float = 0.002,
               seed: int = 0, drift: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Demonstration:
    """Right-arm swings; ``moves`` = [(start_s, duration_s, hold_s)], the hold at the apex.

    Rest pose: arms hanging. Each move raises the arm forward by 1.4 rad and back with a
    sin² profile (zero speed at both ends), optionally holding at the top.
    """
    n = int(round(total_s * FPS))
    t = np.arange(n) / FPS
    theta = np.zeros(n)
    for start, dur, hold in moves:
        up = (t >= start) & (t < start + dur / 2)
        theta[up] = 1.4 * np.sin(np.pi * (t[up] - start) / dur) ** 2
        top = (t >= start + dur / 2) & (t < start + dur / 2 + hold)
        theta[top] = 1.4
        down = (t >= start + dur / 2 + hold) & (t < start + dur + hold)
        theta[down] = 1.4 * np.sin(np.pi * (t[down] - start - hold) / dur) ** 2
    body = {"head": (0, 0, 1.65), "collar": (0, 0, 1.45), "torso": (0, 0, 1.2), "pelvis": (0, 0, 1.0),
            "right_shoulder": (0, -0.18, 1.45), "left_shoulder": (0, 0.18, 1.45)}
    pos = np.zeros((n, len(NAMES), 3))
    for name, p in body.items():
        pos[:, NAMES.index(name)] = p
    for side, ang in (("right", theta), ("left", np.zeros(n))):
        d = np.stack([np.sin(ang), np.zeros(n), -np.cos(ang)], -1)
        sh = pos[:, NAMES.index(f"{side}_shoulder")]
        pos[:, NAMES.index(f"{side}_elbow")] = sh + 0.28 * d
        pos[:, NAMES.index(f"{side}_wrist")] = sh + 0.53 * d
        pos[:, NAMES.index(f"{side}_hand")] = sh + 0.61 * d
    pos += np.asarray(drift)[None, None, :] * t[:, None, None]
    pos += np.random.default_rng(seed).normal(0, jitter, pos.shape)
    return Demonstration(positions=pos, joint_names=NAMES, times=t, valid=np.ones((n, len(NAMES)), bool),
                         confidence=np.ones((n, len(NAMES))), source="swings.csv")


def frames(s: float) -> int:
    return int(round(s * FPS))


def assert_segments_match(segs, moves, tol=TOL):
    assert len(segs) == len(moves), segs
    for seg, (start, dur, hold) in zip(segs, moves):
        assert abs(seg.start - frames(start)) <= tol, (seg, start)
        assert abs(seg.stop - frames(start + dur + hold)) <= tol, (seg, start + dur + hold)


# ----------------------------------------------------------------- auto
def test_known_pauses_give_known_segments():
    moves = [(1.0, 1.5, 0.0), (3.5, 1.2, 0.0), (5.7, 1.5, 0.0), (8.2, 1.0, 0.0)]
    out = segment(swing_demo(moves, 10.0))
    assert_segments_match(out.segments, moves)
    assert [s.label for s in out.segments] == ["move/0", "move/1", "move/2", "move/3"]
    starts = [s.start for s in out.segments]
    assert starts == sorted(starts) and all(a.stop <= b.start for a, b in zip(out.segments, out.segments[1:]))


def test_hold_at_the_apex_stays_inside_one_move_unless_splitting_at_every_pause():
    moves = [(1.0, 1.4, 1.0), (4.5, 1.4, 1.0)]
    demo = swing_demo(moves, 8.0)
    assert_segments_match(segment(demo).segments, moves)
    strokes = segment(demo, options=SegmentationOptions(split_at="pauses")).segments
    assert len(strokes) == 4  # up, down, up, down
    assert abs(strokes[0].stop - frames(1.7)) <= TOL and abs(strokes[1].start - frames(2.7)) <= TOL


def test_still_or_jittering_performer_has_no_segments():
    assert segment(swing_demo([], 5.0, jitter=0.0)).segments == ()
    for seed in range(3):
        assert segment(swing_demo([], 5.0, jitter=0.006, seed=seed)).segments == ()


def test_walking_is_not_a_move_in_the_body_reference():
    demo = swing_demo([(2.0, 1.5, 0.0)], 6.0, drift=(0.6, 0.0, 0.0))  # walking forward at 0.6 m/s
    assert len(segment(demo).segments) == 1
    world = SegmentationOptions(reference="world")
    assert np.median(motion_energy(demo, world)) > 0.5 > np.median(motion_energy(demo))


def test_energy_is_the_mean_speed_relative_to_the_trunk():
    demo = swing_demo([(1.0, 2.0, 0.0)], 4.0, jitter=0.0)
    raw = SegmentationOptions(smooth_s=0.0)
    e = motion_energy(demo, raw)
    trunk = demo.positions[:, [NAMES.index(j) for j in ("pelvis", "torso", "collar", "right_shoulder",
                                                          "left_shoulder")]].mean(axis=1)
    speeds = [np.linalg.norm(np.gradient(demo.joint(j) - trunk, demo.times, axis=0), axis=-1)
              for j in ("right_elbow", "right_wrist", "right_hand", "left_elbow", "left_wrist", "left_hand", "head")]
    expected = np.mean(speeds, axis=0)
    np.testing.assert_allclose(e[1:-1], expected[1:-1], atol=1e-12)
    # Peak: the hand on a 0.61 m radius at 1.4 pi / 2 s peak angular speed, averaged over 7 joints.
    assert e.max() == pytest.approx((0.28 + 0.53 + 0.61) * 1.4 * np.pi / 2.0 / 7, rel=1e-2)
    # A walking performer has the same energy in the body reference.
    walking = swing_demo([(1.0, 2.0, 0.0)], 4.0, jitter=0.0, drift=(0.6, 0.2, 0.0))
    np.testing.assert_allclose(motion_energy(walking, raw), e, atol=1e-9)
    on, off = thresholds(e)
    assert on > off > 0 and on >= np.percentile(e, 10) + SegmentationOptions().min_on_speed


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(0.8, 2.0), st.floats(0.7, 2.0)), min_size=1, max_size=5),
       st.integers(0, 1000))
def test_property_random_moves_and_pauses_are_found(spec, seed):
    moves, t = [], 1.0
    for dur, pause in spec:
        moves.append((t, dur, 0.0))
        t += dur + pause
    out = segment(swing_demo(moves, t + 0.5, seed=seed))
    assert_segments_match(out.segments, moves)


# ----------------------------------------------------------------- labels
def test_labels_give_one_segment_per_action_point_around_the_motion():
    moves = [(1.0, 1.5, 0.0), (3.5, 1.2, 0.0), (5.7, 1.5, 0.0)]
    demo = swing_demo(moves, 8.0)
    apex = [(frames(s + d / 2), f"G{i}") for i, (s, d, _) in enumerate(moves)]
    out = segment(demo.replace(metadata={"action_points": apex}), "labels")
    assert [s.label for s in out.segments] == ["G0", "G1", "G2"]
    assert_segments_match(out.segments, moves)
    for s, (f, _) in zip(out.segments, apex):
        assert s.start <= f < s.stop
    # Windows are bounded by the midpoints between action points.
    mids = [(a[0] + b[0] + 1) // 2 for a, b in zip(apex, apex[1:])]
    for s, m in zip(out.segments, mids):
        assert s.stop <= m
    for s, m in zip(out.segments[1:], mids):
        assert s.start >= m


def test_label_without_motion_takes_its_whole_window_and_errors_are_clear():
    demo = swing_demo([], 4.0, jitter=0.0)
    out = segment(demo.replace(metadata={"action_points": [(30, "a"), (90, "b")]}), "labels")
    assert out.segments == (Segment("a", 0, 60), Segment("b", 60, 120))
    with pytest.raises(InputError, match="no action points"):
        segment(demo, "labels")
    with pytest.raises(InputError, match="frame 500"):
        segment(demo.replace(metadata={"action_points": [(500, "x")]}), "labels")
    with pytest.raises(UnknownNameError, match="auto, labels"):
        segment(demo, "magic")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="key poses"):
        segment(demo.replace(kind="key_poses"))


# ----------------------------------------------------------------- split, agreement
def test_split_returns_one_demonstration_per_segment():
    moves = [(1.0, 1.5, 0.0), (3.5, 1.2, 0.0)]
    demo = segment(swing_demo(moves, 6.0))
    pieces = split(demo)
    assert len(pieces) == 2
    for piece, s in zip(pieces, demo.segments):
        assert piece.n_frames == s.stop - s.start and piece.times[0] == 0.0
        np.testing.assert_array_equal(piece.positions, demo.positions[s.start:s.stop])
        assert piece.metadata["segment"] == s.label and piece.metadata["source_span"] == (s.start, s.stop)
        assert piece.segments == ()
    with pytest.raises(InputError, match="no segments"):
        split(swing_demo([], 2.0))


def test_match_points_is_one_to_one():
    segs = [Segment("a", 0, 10), Segment("b", 20, 30), Segment("c", 40, 50)]
    agr = match_points(segs, [5, 8, 25, 60], tolerance=2)
    assert agr.matched == ((0, 0), (1, 2))  # 8 cannot reuse segment a; 60 is too far from c
    assert agr.precision == pytest.approx(2 / 3) and agr.recall == pytest.approx(0.5)
    assert match_points(segs, [51], tolerance=2).matched == ((2, 0),)
    assert match_points([], []).f1 == 1.0


# ----------------------------------------------------------------- MSRC-12
def _msrc12():
    try:
        from retarget.skeleton.readers import load
    except ImportError:
        return []
    return [(p, load) for p in sorted((DATA / "msrc12").glob("*.csv"))]


@pytest.mark.shared
@pytest.mark.slow
@pytest.mark.skipif(not (DATA / "msrc12").exists() or not _msrc12(), reason="needs shared data and readers")
def test_msrc12_auto_segmentation_agrees_with_the_tagstreams():
    """~10 annotated instances per file; one action point fires inside each instance."""
    from retarget.skeleton.cleaning import clean

    n_seg = n_pts = n_match = 0
    label_inside = label_total = 0
    for path, load in _msrc12():
        demo = clean(load(path))
        points = [f for f, _ in demo.metadata["action_points"]]
        auto = segment(demo)
        agr = match_points(auto.segments, points, tolerance=int(0.5 * demo.fps))
        n_seg, n_pts, n_match = n_seg + agr.n_segments, n_pts + agr.n_points, n_match + len(agr.matched)
        assert abs(agr.n_segments - agr.n_points) <= 5, (path.name, agr)
        labelled = segment(demo, "labels")
        assert len(labelled.segments) == len(points)
        label_total += len(points)
        label_inside += sum(s.start <= f < s.stop for s, f in zip(labelled.segments, sorted(points)))
    precision, recall = n_match / n_seg, n_match / n_pts
    # Measured: 114 segments for 120 instances, precision 0.94, recall 0.89.
    assert precision >= 0.85 and recall >= 0.80, (precision, recall)
    assert label_inside == label_total


def raise_wave_lower(seed: int = 0) -> Demonstration:
    """Right arm raised sideways-forward in 0.8 s, a 3 s wave of the hand (wrist and hand
    swing +-4 cm at 1.5 Hz while the elbow holds still: too little for the mean speed of all
    energy joints to pass its "on" level), lowered in 0.8 s."""
    demo = swing_demo([(1.0, 1.6, 3.0)], 7.0, seed=seed)
    t = demo.times
    wave = (t >= 1.8) & (t < 4.8)
    pos = demo.positions.copy()
    sway = np.where(wave, 0.04 * np.sin(2 * np.pi * 1.5 * (t - 1.8)), 0.0)
    for j, gain in (("right_wrist", 0.8), ("right_hand", 1.0)):
        pos[:, NAMES.index(j), 1] += gain * sway
    return demo.replace(positions=pos)


def test_raise_wave_lower_finds_the_wave_between_raise_and_lower():
    demo = raise_wave_lower()
    strokes = segment(demo, options=SegmentationOptions(split_at="pauses")).segments
    assert len(strokes) == 3, strokes  # raise, wave, lower
    raise_, wave, lower = strokes
    assert abs(wave.start - frames(1.8)) <= TOL and abs(wave.stop - frames(4.8)) <= TOL
    assert raise_.stop <= wave.start and wave.stop <= lower.start
    # at the move level (split at rest) it is still one move, wave included
    (move,) = segment(demo).segments
    assert move.start <= frames(1.0) + TOL and move.stop >= frames(5.6) - TOL
