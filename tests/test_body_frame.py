"""Torso frame and mirroring: known answers on hand-built skeletons and on the sample."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.errors import DegenerateSkeletonError
from retarget.skeleton.body_frame import mirror, to_torso_frame, torso_origin_and_rotation, torso_rotation
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers import load

# A performer standing square, right arm forward, left arm straight out to the side.
# Torso-frame coordinates (x forward, y left, z up), metres, origin at the collar.
POSE = {
    "head": (0.0, 0.0, 0.25),
    "neck": (0.0, 0.0, 0.1),
    "collar": (0.0, 0.0, 0.0),
    "torso": (0.0, 0.0, -0.25),
    "pelvis": (0.0, 0.0, -0.5),
    "right_shoulder": (0.0, -0.18, 0.0),
    "right_elbow": (0.3, -0.18, 0.0),
    "right_wrist": (0.55, -0.18, 0.0),
    "left_shoulder": (0.0, 0.18, 0.0),
    "left_elbow": (0.0, 0.48, 0.0),
    "left_wrist": (0.0, 0.73, 0.0),
}
NAMES = tuple(POSE)
LOCAL = np.array([POSE[n] for n in NAMES])


def make_demo(positions: np.ndarray, names: tuple[str, ...] = NAMES) -> Demonstration:
    t = positions.shape[0]
    return Demonstration(positions=positions, joint_names=names, times=np.arange(t) / 30.0,
                         valid=np.ones((t, len(names)), bool), confidence=np.ones((t, len(names))))


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_square_performer_is_identity() -> None:
    demo = make_demo(LOCAL[None] + np.array([2.0, -1.0, 1.4]))
    out = to_torso_frame(demo)
    assert out.frame == "torso"
    np.testing.assert_allclose(out.positions[0], LOCAL, atol=1e-12)
    np.testing.assert_allclose(torso_rotation(demo)[0], np.eye(3), atol=1e-12)


vec = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=60, deadline=None)
@given(axis=vec, angle=st.floats(-np.pi, np.pi), shift=st.tuples(*[st.floats(-5, 5)] * 3))
def test_rigid_motion_gives_identical_torso_coordinates(axis, angle, shift) -> None:
    r = rotation(np.array(axis), angle)
    world = LOCAL @ r.T + np.array(shift)
    out = to_torso_frame(make_demo(world[None]))
    np.testing.assert_allclose(out.positions[0], LOCAL, atol=1e-9)
    np.testing.assert_allclose(torso_rotation(make_demo(world[None]))[0], r, atol=1e-9)


def test_rotation_is_proper_orthonormal_on_real_data(sample_path) -> None:
    r = torso_rotation(load(sample_path))
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)


def test_shoulders_not_orthogonal_to_spine_are_orthogonalised() -> None:
    local = LOCAL.copy()
    local[NAMES.index("left_shoulder"), 2] += 0.05  # shrugging left shoulder
    _, r = torso_origin_and_rotation(make_demo(local[None]))
    np.testing.assert_allclose(r[0][:, 2], [0, 0, 1], atol=1e-12)  # spine still defines z
    np.testing.assert_allclose(r[0][:, 1], [0, 1, 0], atol=1e-12)


def test_fallbacks_without_collar_and_spine() -> None:
    keep = tuple(n for n in NAMES if n not in ("collar", "torso", "pelvis"))
    local = np.array([POSE[n] for n in keep]) + np.array([0.0, 0.0, 0.3])
    out = to_torso_frame(make_demo(local[None], keep))
    # origin = shoulder midpoint, z = world up
    np.testing.assert_allclose(out.positions[0], local - np.array([0, 0, 0.3]), atol=1e-12)


def test_invalid_collar_falls_back_to_shoulder_midpoint() -> None:
    p = LOCAL.copy()
    p[NAMES.index("collar")] = (9.0, 9.0, 9.0)  # garbage where the tracker lost it
    demo = make_demo(p[None])
    valid = demo.valid.copy()
    valid[0, NAMES.index("collar")] = False
    valid[0, NAMES.index("pelvis")] = False
    valid[0, NAMES.index("torso")] = False
    out = to_torso_frame(demo.replace(valid=valid))
    i = NAMES.index("right_wrist")
    np.testing.assert_allclose(out.positions[0, i], LOCAL[i], atol=1e-12)


def test_degenerate_shoulders_raise_naming_frame() -> None:
    p = np.repeat(LOCAL[None], 3, axis=0)
    p[2, NAMES.index("left_shoulder")] = p[2, NAMES.index("right_shoulder")]
    with pytest.raises(DegenerateSkeletonError, match="frame 2"):
        to_torso_frame(make_demo(p))


def test_untracked_all_zero_frames_do_not_raise() -> None:
    p = np.repeat(LOCAL[None], 2, axis=0)
    p[1] = 0.0
    demo = make_demo(p)
    valid = demo.valid.copy()
    valid[1] = False
    out = to_torso_frame(demo.replace(valid=valid))
    assert not out.valid[1].any()
    np.testing.assert_allclose(out.positions[0], LOCAL, atol=1e-12)


def test_mirror_twice_is_identity(sample_path) -> None:
    demo = load(sample_path)
    back = mirror(mirror(demo))
    np.testing.assert_array_equal(back.positions, demo.positions)
    np.testing.assert_array_equal(back.valid, demo.valid)
    np.testing.assert_array_equal(back.confidence, demo.confidence)
    assert back.joint_names == demo.joint_names
    assert mirror(demo).metadata["mirrored"] is True and back.metadata["mirrored"] is False


def test_mirror_moves_right_arm_motion_to_left_arm(sample_path) -> None:
    torso = to_torso_frame(load(sample_path))
    mirrored = mirror(torso)
    # in the recording the right hand goes above the head; after mirroring the left one does
    head_z = torso.joint("head")[:, 2]
    assert (torso.joint("right_hand")[:, 2] > head_z).any()
    assert not (torso.joint("left_hand")[:, 2] > head_z).any()
    assert (mirrored.joint("left_hand")[:, 2] > head_z).any()
    assert not (mirrored.joint("right_hand")[:, 2] > head_z).any()
    # the mirrored left hand is on the left (+y) side, where the original right hand was at -y
    np.testing.assert_allclose(mirrored.joint("left_hand")[:, 1], -torso.joint("right_hand")[:, 1])
    assert np.median(mirrored.joint("left_hand")[:, 1]) > 0


def test_mirror_commutes_with_torso_frame() -> None:
    r = rotation(np.array([0.3, 0.1, 1.0]), 0.7)
    world = LOCAL @ r.T + np.array([1.0, 2.0, 0.5])
    demo = make_demo(world[None])
    a = to_torso_frame(mirror(demo))  # mirror in the sensor frame, then build the torso frame
    b = mirror(to_torso_frame(demo))
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-12)
    # mirrored pose: the LEFT arm now points forward
    i = NAMES.index("left_wrist")
    np.testing.assert_allclose(b.positions[0, i], [0.55, 0.18, 0.0], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 5))
def test_random_poses_are_invariant_to_rigid_motion(seed, n) -> None:
    rng = np.random.default_rng(seed)
    local = rng.normal(0, 0.3, (n, len(NAMES), 3))
    local[:, NAMES.index("left_shoulder")] += (0, 0.4, 0)  # keep the shoulders apart
    local[:, NAMES.index("pelvis")] += (0, 0, -0.6)  # and the spine long
    q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    r = q * np.sign(np.linalg.det(q))  # a proper rotation
    a = to_torso_frame(make_demo(local))
    b = to_torso_frame(make_demo(local @ r.T + rng.normal(0, 3, 3)))
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)
    # the collar is the origin; the left shoulder is to the left of the right one, at equal x
    np.testing.assert_allclose(a.joint("collar"), 0, atol=1e-12)
    across = a.joint("left_shoulder") - a.joint("right_shoulder")
    assert np.all(across[:, 1] > 0)
    np.testing.assert_allclose(across[:, 0], 0, atol=1e-9)
    np.testing.assert_allclose(a.joint("pelvis")[:, :2], 0, atol=1e-9)  # spine along -z
    assert np.all(a.joint("pelvis")[:, 2] < 0)
