"""Cleaning: known-answer tests on hand-built skeletons, properties, real recordings."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from retarget.errors import InputError
from retarget.skeleton.cleaning import CleaningOptions, clean, detect_units, summarise
from retarget.skeleton.demonstration import CANONICAL_JOINTS, REQUIRED_ARM_JOINTS, Demonstration, Repair, Segment

SHARED = Path(os.environ.get("RETARGET_SHARED", Path(__file__).resolve().parents[2] / "shared"))
DATA = SHARED / "data"

UPPER_ARM, FOREARM, HAND = 0.28, 0.25, 0.08
REST = {
    "pelvis": (0, 0, 1.0), "torso": (0, 0, 1.2), "collar": (0, 0, 1.45), "neck": (0, 0, 1.5),
    "head": (0, 0, 1.65), "right_collar": (0, -0.05, 1.45), "left_collar": (0, 0.05, 1.45),
    "right_shoulder": (0, -0.18, 1.45), "left_shoulder": (0, 0.18, 1.45),
    "right_hip": (0, -0.1, 1.0), "left_hip": (0, 0.1, 1.0), "right_knee": (0, -0.1, 0.55),
    "left_knee": (0, 0.1, 0.55), "right_ankle": (0, -0.1, 0.1), "left_ankle": (0, 0.1, 0.1),
    "right_foot": (0.1, -0.1, 0.05), "left_foot": (0.1, 0.1, 0.05),
}


def _dir(angle: np.ndarray) -> np.ndarray:
    """Unit vectors in the sagittal plane: 0 = down, pi/2 = forward."""
    return np.stack([np.sin(angle), np.zeros_like(angle), -np.cos(angle)], axis=-1)


def make_demo(n: int = 150, fps: float = 30.0, *, amplitude: float = 0.8, freq: float = 0.5,
              phase: float = 0.0, jitter: float = 0.002, seed: int = 0, scale: float = 1.0,
              kind: str = "motion") -> Demonstration:
    """A standing performer swinging both arms smoothly (all canonical joints, metres)."""
    t = np.arange(n) / fps
    pos = np.zeros((n, len(CANONICAL_JOINTS), 3))
    sway = np.stack([0.02 * np.sin(0.5 * t), 0.01 * np.cos(0.3 * t), np.zeros(n)], -1)
    for name, p in REST.items():
        pos[:, CANONICAL_JOINTS.index(name)] = np.asarray(p, float) + sway
    for side, ph, amp in (("right", phase, amplitude), ("left", phase + 1.3, 0.5 * amplitude)):
        sh = pos[:, CANONICAL_JOINTS.index(f"{side}_shoulder")]
        theta = 0.6 + amp * np.sin(2 * np.pi * freq * t + ph)
        elbow_bend = 0.4 + 0.3 * np.sin(2 * np.pi * freq * t + ph + 0.5)
        el = sh + UPPER_ARM * _dir(theta)
        wr = el + FOREARM * _dir(theta + elbow_bend)
        ha = wr + HAND * _dir(theta + elbow_bend)
        for nm, p in (("elbow", el), ("wrist", wr), ("hand", ha)):
            pos[:, CANONICAL_JOINTS.index(f"{side}_{nm}")] = p
    pos += np.random.default_rng(seed).normal(0.0, jitter, pos.shape)
    return Demonstration(
        positions=pos * scale, joint_names=CANONICAL_JOINTS, times=t,
        valid=np.ones((n, len(CANONICAL_JOINTS)), bool),
        confidence=np.ones((n, len(CANONICAL_JOINTS))), source="synthetic.csv", kind=kind,
    )


def with_positions(demo: Demonstration, pos: np.ndarray, **kw) -> Demonstration:
    return demo.replace(positions=pos, **kw)


def repaired(demo: Demonstration, frame: int, joint: str | None = None) -> list[Repair]:
    """Repairs at ``frame`` that cover ``joint`` (frame-level repairs cover every joint)."""
    return [r for r in demo.repairs if r.frame == frame and (r.joint is None or joint is None or r.joint == joint)]


J = CANONICAL_JOINTS.index


# ----------------------------------------------------------------- clean data
def test_clean_data_is_unchanged_and_idempotent():
    demo = make_demo()
    out = clean(demo)
    assert out.repairs == ()
    np.testing.assert_array_equal(out.positions, demo.positions)
    np.testing.assert_array_equal(out.times, demo.times)
    again = clean(out)
    assert again.repairs == ()
    np.testing.assert_array_equal(again.positions, out.positions)


def test_raw_arrays_are_never_modified():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[10:13, J("right_wrist")] = np.nan
    pos[0:5] = 0.0
    pos[60, J("left_elbow")] += 0.5
    raw = with_positions(demo, pos)
    before = [raw.positions.copy(), raw.times.copy(), raw.valid.copy(), raw.confidence.copy()]
    out = clean(raw)
    for a, b in zip(before, [raw.positions, raw.times, raw.valid, raw.confidence]):
        np.testing.assert_array_equal(a, b)
    assert out.repairs and raw.repairs == ()
    assert not np.shares_memory(out.positions, raw.positions)


# ----------------------------------------------------------------- untracked
def test_short_nan_gap_is_interpolated_linearly_in_time_relative_to_the_parent():
    demo = make_demo()
    pos = demo.positions.copy()
    j, parent = J("right_wrist"), J("right_elbow")
    pos[50:53, j] = np.nan
    out = clean(with_positions(demo, pos))
    assert out.n_frames == demo.n_frames
    assert [(r.frame, r.joint, r.reason, r.action) for r in out.repairs] == [
        (f, "right_wrist", "nan", "interpolated") for f in (50, 51, 52)]
    t = demo.times
    offset = demo.positions[:, j] - demo.positions[:, parent]
    for k in range(3):
        expected = demo.positions[50:53, parent, k] + np.interp(t[50:53], t[[49, 53]], offset[[49, 53], k])
        np.testing.assert_allclose(out.positions[50:53, j, k], expected, atol=1e-12)
    # The forearm keeps its length to within the chord of a 0.13 s rotation.
    forearm = np.linalg.norm(out.positions[50:53, j] - out.positions[50:53, parent], axis=-1)
    np.testing.assert_allclose(forearm, 0.25, atol=0.01)
    # Other joints in those frames untouched.
    mask = np.ones(len(CANONICAL_JOINTS), bool)
    mask[j] = False
    np.testing.assert_array_equal(out.positions[50:53, mask], demo.positions[50:53, mask])


def test_whole_frame_gap_root_is_interpolated_linearly_in_time():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[50:53] = np.nan
    out = clean(with_positions(demo, pos))
    t, root = demo.times, J("pelvis")
    for k in range(3):
        expected = np.interp(t[50:53], t[[49, 53]], demo.positions[[49, 53], root, k])
        np.testing.assert_allclose(out.positions[50:53, root, k], expected, atol=1e-12)


def test_leading_and_trailing_zero_frames_are_dropped_and_indices_remapped():
    demo = make_demo(n=100)
    pos = demo.positions.copy()
    pos[:20] = 0.0
    pos[-5:] = 0.0
    raw = with_positions(demo, pos, metadata={"action_points": [(10, "a"), (30, "b"), (60, "c")]},
                         segments=(Segment("s", 25, 50),))
    out = clean(raw)
    assert out.n_frames == 75
    assert out.times[0] == 0.0
    np.testing.assert_allclose(out.times, demo.times[20:95] - demo.times[20])
    np.testing.assert_array_equal(out.positions, demo.positions[20:95])
    assert out.metadata["source_frames"] == tuple(range(20, 95))
    assert out.metadata["action_points"] == [(10, "b"), (40, "c")]  # "a" was in dropped frames
    assert out.segments == (Segment("s", 5, 30),)
    assert {r.frame for r in out.repairs} == set(range(20)) | set(range(95, 100))
    assert all(r.joint is None and r.reason == "untracked" and r.action == "dropped" for r in out.repairs)


def test_short_interior_zero_frames_are_interpolated_as_whole_frames():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[70:72] = 0.0
    out = clean(with_positions(demo, pos))
    assert [(r.frame, r.joint, r.reason, r.action) for r in out.repairs] == [
        (70, None, "untracked", "interpolated"), (71, None, "untracked", "interpolated")]
    assert np.all(np.isfinite(out.positions)) and np.all(out.positions[70:72, J("head"), 2] > 1.5)


def test_long_gap_of_an_arm_joint_drops_frames_and_keeps_true_times():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[60:90, J("left_elbow")] = np.nan  # 1 s > max_gap_s
    out = clean(with_positions(demo, pos))
    assert out.n_frames == demo.n_frames - 30
    dt = np.diff(out.times)
    assert dt.max() == pytest.approx(31 / 30)  # the gap is still in the timestamps
    assert {r.frame for r in out.repairs if r.action == "dropped"} == set(range(60, 90))
    np.testing.assert_array_equal(out.positions[60], demo.positions[90])


def test_long_gap_of_a_leg_joint_is_interpolated_and_edge_gap_held():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[60:100, J("right_knee")] = np.nan
    pos[:30, J("left_foot")] = 0.0
    out = clean(with_positions(demo, pos))
    assert out.n_frames == demo.n_frames
    acts = {(r.joint, r.action) for r in out.repairs}
    assert acts == {("right_knee", "interpolated"), ("left_foot", "held")}
    ankle, foot = J("left_ankle"), J("left_foot")
    np.testing.assert_allclose(out.positions[:30, foot] - out.positions[:30, ankle],
                               np.repeat(demo.positions[30:31, foot] - demo.positions[30:31, ankle], 30, axis=0))


def test_low_confidence_samples_are_replaced_only_when_the_joint_is_mostly_reliable():
    demo = make_demo()
    conf = demo.confidence.copy()
    conf[40:43, J("right_elbow")] = 0.1
    conf[:, J("torso")] = 0.0  # a tracker that always infers the spine
    conf[::3, J("torso")] = 1.0
    out = clean(demo.replace(confidence=conf))
    assert {(r.frame, r.joint, r.reason, r.action) for r in out.repairs} == {
        (f, "right_elbow", "low_confidence", "interpolated") for f in (40, 41, 42)}
    np.testing.assert_array_equal(out.positions[:, J("torso")], demo.positions[:, J("torso")])
    assert np.all(out.confidence[40:43, J("right_elbow")] >= CleaningOptions().min_confidence)


def test_invalid_flag_counts_as_inferred_unless_disabled():
    demo = make_demo()
    valid = demo.valid.copy()
    valid[80, J("left_wrist")] = False
    assert [r.reason for r in clean(demo.replace(valid=valid)).repairs] == ["invalid"]
    assert clean(demo.replace(valid=valid), options=CleaningOptions(use_valid=False)).repairs == ()


def test_torso_frame_origin_joint_is_not_untracked():
    demo = make_demo()
    pos = demo.positions - demo.positions[:, J("collar"):J("collar") + 1]  # collar at the origin
    pos[0] = 0.0
    out = clean(demo.replace(positions=pos, frame="torso"))
    assert out.joint_names == CANONICAL_JOINTS
    assert out.repairs == (Repair(0, None, "untracked", "dropped"),)


def test_never_tracked_leg_joint_is_removed():
    demo = make_demo()
    pos = demo.positions.copy()
    pos[:, J("right_foot")] = np.nan
    out = clean(with_positions(demo, pos))
    assert "right_foot" not in out.joint_names and len(out.joint_names) == len(CANONICAL_JOINTS) - 1
    assert out.repairs == (Repair(-1, "right_foot", "nan", "removed"),)
    assert summarise(out.repairs)["frames"] == []


# ----------------------------------------------------------------- jumps
def test_spike_of_a_wrist_is_detected_and_repaired_close_to_truth():
    demo = make_demo()
    pos = demo.positions.copy()
    j = J("right_wrist")
    pos[75:77, j] += (0.0, 0.3, -0.2)  # two-frame occlusion glitch, 36 cm
    out = clean(with_positions(demo, pos))
    jumps = {(r.frame, r.joint) for r in out.repairs if r.reason == "jump"}
    assert jumps == {(75, "right_wrist"), (76, "right_wrist")}
    err = np.linalg.norm(out.positions[75:77, j] - demo.positions[75:77, j], axis=-1)
    assert err.max() < 0.02  # linear interpolation of a 0.5 Hz swing over 0.1 s


def test_hand_snapping_onto_the_body_for_a_while_is_found_by_bone_length():
    demo = make_demo(amplitude=0.2, freq=0.2)
    pos = demo.positions.copy()
    j = J("left_hand")
    pos[40:52, j] = pos[40:52, J("torso")] + (0.1, 0.0, 0.0)  # 12 frames, longer than the median window
    out = clean(with_positions(demo, pos))
    jumps = {r.frame for r in out.repairs if r.reason == "jump" and r.joint == "left_hand"}
    assert set(range(40, 52)) <= jumps
    assert {r.joint for r in out.repairs} == {"left_hand"}


def test_fast_real_motion_is_not_a_jump():
    """A throw: the hand covers ~1.2 m in 0.3 s (peak ~6 m/s), the whole arm moving with it."""
    demo = make_demo(n=120, amplitude=1.4, freq=1.5, jitter=0.003)
    speed = np.linalg.norm(np.gradient(demo.joint("right_hand"), demo.times, axis=0), axis=-1)
    assert speed.max() > 5.0
    assert clean(demo).repairs == ()


def test_whole_body_translation_is_not_a_jump():
    demo = make_demo()
    pos = demo.positions + np.linspace(0, 1.5, demo.n_frames)[:, None, None] * np.array([1.0, 0, 0])
    assert clean(with_positions(demo, pos)).repairs == ()


# ----------------------------------------------------------------- units
@pytest.mark.parametrize("scale, factor", [(1000.0, 0.001), (100.0, 0.01)])
def test_wrong_units_are_scaled_and_reported(scale, factor):
    demo = make_demo()
    out = clean(make_demo(scale=scale))
    assert out.repairs == (Repair(-1, None, "units", f"scaled x{factor:g}"),)
    np.testing.assert_allclose(out.positions, demo.positions, atol=1e-9)
    assert summarise(out.repairs)["whole_recording"] == [f"units: scaled x{factor:g}"]


def test_units_option_overrides_detection_and_detect_units_reports_width():
    demo = make_demo()
    out = clean(demo, options=CleaningOptions(units="cm"))
    np.testing.assert_allclose(out.positions, demo.positions * 0.01)
    good = np.ones(demo.valid.shape, bool)
    scale, width = detect_units(demo.positions, demo.joint_names, good)
    assert scale == 1.0 and width == pytest.approx(0.36, abs=0.01)
    with pytest.raises(ValueError, match="units"):
        CleaningOptions(units="inch")  # type: ignore[arg-type]


# ----------------------------------------------------------------- errors
def test_missing_arm_joint_names_file_and_joint():
    demo = make_demo()
    keep = [i for i, n in enumerate(CANONICAL_JOINTS) if n != "left_elbow"]
    cut = demo.replace(positions=demo.positions[:, keep], joint_names=tuple(CANONICAL_JOINTS[i] for i in keep),
                       valid=demo.valid[:, keep], confidence=demo.confidence[:, keep])
    with pytest.raises(InputError, match="synthetic.csv.*left_elbow") as exc:
        clean(cut)
    assert exc.value.joint == "left_elbow" and exc.value.file == "synthetic.csv"


@pytest.mark.parametrize("joint", REQUIRED_ARM_JOINTS)
def test_arm_joint_never_tracked_is_an_input_error(joint):
    demo = make_demo(n=40)
    pos = demo.positions.copy()
    pos[:, J(joint)] = np.nan
    with pytest.raises(InputError, match=joint):
        clean(with_positions(demo, pos))


def test_all_frames_untracked_or_no_frames_is_an_input_error():
    demo = make_demo(n=40)
    pos = demo.positions.copy()
    pos[20:, J("right_wrist")] = 0.0  # the right wrist is lost after 20 frames,
    pos[:20, J("left_elbow")] = np.nan  # the left elbow found only then
    with pytest.raises(InputError, match="no usable frame.*") as exc:
        clean(with_positions(demo, pos))
    assert exc.value.joint in ("left_elbow", "right_wrist")
    empty = demo.select_frames(slice(0, 0))
    with pytest.raises(InputError, match="zero frames"):
        clean(empty)


def test_key_poses_drop_bad_poses_without_interpolating():
    demo = make_demo(n=12, kind="key_poses")
    pos = demo.positions.copy()
    pos[4, J("head")] = np.nan
    pos[7, J("right_wrist")] += 0.5  # independent poses: no "jump" between them
    out = clean(with_positions(demo, pos))
    assert out.n_frames == 11
    assert out.repairs == (Repair(4, "head", "nan", "dropped"),)


def test_summarise_counts():
    reps = [Repair(3, "right_wrist", "jump", "interpolated"), Repair(4, "right_wrist", "jump", "interpolated"),
            Repair(0, None, "untracked", "dropped"), Repair(-1, None, "units", "scaled x0.01")]
    s = summarise(reps)
    assert s["total"] == 4
    assert s["by_reason"] == {"jump": 2, "untracked": 1, "units": 1}
    assert s["by_joint"] == {"right_wrist": 2, "(frame)": 2}
    assert s["frames"] == [0, 3, 4] and s["dropped_frames"] == [0]


# ----------------------------------------------------------------- properties
corruption = st.tuples(st.sampled_from(["nan", "zero_frame", "jump", "low_conf"]),
                       st.integers(0, 59), st.sampled_from(REQUIRED_ARM_JOINTS + ("head", "right_hand")))


@st.composite
def corrupted_demos(draw):
    seed = draw(st.integers(0, 10_000))
    demo = make_demo(n=60, amplitude=draw(st.floats(0.1, 1.0)), freq=draw(st.floats(0.2, 1.0)),
                     phase=draw(st.floats(0, 6.3)), seed=seed)
    events = draw(st.lists(corruption, max_size=5, unique_by=lambda e: (e[1], e[2])))
    note(f"demo seed={seed} amplitude/freq/phase as drawn, events={events}")
    pos, conf = demo.positions.copy(), demo.confidence.copy()
    rng = np.random.default_rng(seed)
    injected = set()
    for kind, f, joint in events:
        j = J(joint)
        if kind == "nan":
            pos[f, j, rng.integers(3)] = np.nan
        elif kind == "zero_frame":
            pos[f] = 0.0
        elif kind == "low_conf":
            conf[f, j] = 0.05
        else:
            d = rng.normal(size=3)
            pos[f, j] += 0.4 * d / np.linalg.norm(d)  # 40 cm, more than any bone here
        injected.add((f, None if kind == "zero_frame" else joint))
    return demo, demo.replace(positions=pos, confidence=conf), injected


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(corrupted_demos())
def test_property_cleaning_finds_injections_never_returns_nan_keeps_untouched_frames(case):
    truth, raw, injected = case
    out = clean(raw)
    assert np.all(np.isfinite(out.positions))
    # Every injected corruption is reported.
    for f, joint in injected:
        assert repaired(out, f, joint), f"injected {joint} at frame {f} not found: {out.repairs}"
    # Jumps are reported only where injected (no false positive on smooth motion).
    hits = {(f, j) for f, j in injected}
    for r in out.repairs:
        if r.reason == "jump":
            assert (r.frame, r.joint) in hits
    # Frames nobody touched come out exactly as they went in.
    touched = {r.frame for r in out.repairs}
    src = out.metadata.get("source_frames", tuple(range(raw.n_frames)))
    for k, f in enumerate(src):
        if f not in touched:
            np.testing.assert_array_equal(out.positions[k], raw.positions[f])
    # A second pass over cleaned data changes nothing.
    again = clean(out)
    assert again.repairs == out.repairs
    np.testing.assert_array_equal(again.positions, out.positions)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.1, 1.3), st.floats(0.1, 1.2), st.sampled_from([15.0, 30.0]))
def test_property_clean_data_has_no_repairs(seed, amplitude, freq, fps):
    demo = make_demo(n=90, fps=fps, amplitude=amplitude, freq=freq, seed=seed)
    out = clean(demo)
    assert out.repairs == ()
    np.testing.assert_array_equal(out.positions, demo.positions)


# ----------------------------------------------------------------- real data
def _reader():
    try:
        from retarget.skeleton.readers import load
    except ImportError:
        return None
    return load


@pytest.mark.shared
@pytest.mark.skipif(not (DATA / "msrc12").exists() or _reader() is None, reason="needs shared data and readers")
def test_msrc12_leading_zero_frames_are_dropped_and_result_is_finite():
    load = _reader()
    for csv in sorted((DATA / "msrc12").glob("*.csv"))[:4]:
        raw = load(csv)
        out = clean(raw)
        assert np.all(np.isfinite(out.positions))
        zero_frames = int(np.sum(np.all(raw.positions == 0, axis=(1, 2))))
        dropped = summarise(out.repairs)["dropped_frames"]
        assert len(dropped) >= zero_frames
        assert out.n_frames >= raw.n_frames - 2 * zero_frames - 30


@pytest.mark.shared
@pytest.mark.skipif(_reader() is None or not DATA.exists(), reason="needs shared data and readers")
@pytest.mark.parametrize("folder, pattern", [("msr_action3d", "a0[12]_s0[12]_*.txt"), ("laban_kinect_v2", "Ges*.csv"),
                                             ("bandai_namco_bvh", "*.bvh")])
def test_real_recordings_clean_to_finite_data_and_clean_mocap_needs_no_repair(folder, pattern):
    load = _reader()
    files = sorted((DATA / folder).glob(pattern))[:8]
    if not files:
        pytest.skip(f"no {folder} files")
    for path in files:
        out = clean(load(path))
        assert np.all(np.isfinite(out.positions)) and out.n_frames > 0
        if folder == "bandai_namco_bvh":  # optical mocap: nothing to repair
            assert out.repairs == (), (path.name, out.repairs[:5])


@pytest.mark.shared
@pytest.mark.skipif(_reader() is None or not (DATA / "bandai_namco_bvh").exists(), reason="needs shared data")
def test_spikes_injected_into_mocap_are_found():
    """Measured over all 35 files: recall 0.97 for 0.3 m spikes, 0.998 for 0.5 m."""
    load = _reader()
    rng = np.random.default_rng(7)
    found = total = extra = 0
    for path in sorted((DATA / "bandai_namco_bvh").glob("*.bvh"))[::5]:
        demo = load(path)
        pos = demo.positions.copy()
        injected = set()
        for _ in range(6):
            j = demo.index(str(rng.choice(["right_elbow", "right_wrist", "left_elbow", "left_wrist", "head"])))
            t0, length = int(rng.integers(5, demo.n_frames - 8)), int(rng.integers(1, 4))
            v = rng.normal(size=3)
            pos[t0:t0 + length, j] += 0.4 * v / np.linalg.norm(v)
            injected |= {(t, demo.joint_names[j]) for t in range(t0, t0 + length)}
        hits = {(r.frame, r.joint) for r in clean(demo.replace(positions=pos)).repairs if r.reason == "jump"}
        found, total, extra = found + len(hits & injected), total + len(injected), extra + len(hits - injected)
    assert found / total >= 0.95 and extra <= 2, (found, total, extra)


@pytest.mark.parametrize("joint", ["left_elbow", "right_elbow"])
def test_two_glitches_at_the_first_frames_are_blamed_on_their_joint(joint):
    """Glitches at frames 0 and 2 of one joint: the trend window at frame 0 keeps its full size
    (shifted inwards), so its medians are not the glitches' and the glitching joint, not its
    neighbour, is reported (a window cut to one side blamed the wrist and kept the bad elbow)."""
    demo = make_demo(n=60, amplitude=0.1, freq=0.2, phase=0.0, seed=0)
    pos, rng = demo.positions.copy(), np.random.default_rng(0)
    for f in (0, 2):
        d = rng.normal(size=3)
        pos[f, J(joint)] += 0.4 * d / np.linalg.norm(d)
    out = clean(demo.replace(positions=pos))
    assert {(r.frame, r.joint) for r in out.repairs if r.reason == "jump"} == {(0, joint), (2, joint)}


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 9), st.integers(1, 7), st.integers(0, 3), st.floats(0.0, 1.0), st.integers(0, 2 ** 31))
def test_vectorised_nanmedians_equal_numpys_bit_for_bit(rows, width, extra, nan_fraction, seed):
    """The jump detector's medians (over the last axis, and over the first) give
    ``np.nanmedian``'s values exactly: odd and even counts, NaN anywhere, all-NaN rows, ties;
    and the NaN-free shortcut the same as the general path."""
    import warnings

    from retarget.skeleton.jumps import _nanmedian_first, _nanmedian_last

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(rows, extra + 1, width))
    a[rng.random(a.shape) < 0.3] = 0.5  # ties
    a[rng.random(a.shape) < nan_fraction] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy warns on all-NaN slices
        want_last = np.nanmedian(a, axis=-1)
        want_first = np.nanmedian(a, axis=0)
    np.testing.assert_array_equal(_nanmedian_last(a), want_last)
    np.testing.assert_array_equal(_nanmedian_first(a), want_first)
    full = np.nan_to_num(a)
    np.testing.assert_array_equal(_nanmedian_last(full), np.median(full, axis=-1))
