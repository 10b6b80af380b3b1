"""Issue 24, the mapping half: no needless steps at singular poses, a head that turns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from retarget.robot import stock_robot
from tests.conftest import DATA, requires_shared


def _rz(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((yaw.size, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def _recording(name: str, max_frames: int = 600):
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = clean(load(DATA / name))
    return demo.select_frames(slice(0, min(max_frames, demo.n_frames)))


# ----------------------------------------------------------------------------- the metric


def test_needless_steps_flags_a_spin_the_links_do_not_make(model, collision):
    """A 40 deg pitch jump the performer's links did not make is needless; the robot path the
    skeleton was drawn from has none."""
    from retarget.mapping.optimised.synthetic import demonstration_from_robot, random_joint_path
    from retarget.metrics.faithfulness import needless_steps
    from retarget.motion.path import JointPath

    Q = random_joint_path(model, collision, 30, seed=4, speed=0.3)
    demo = demonstration_from_robot(model, Q)
    path = JointPath(joint_names=tuple(model.joint_names), times=demo.times, positions=Q, method="test")
    assert needless_steps(demo, path, model=model) == []
    j = list(model.joint_names).index("RightShoulderPitch")
    Q2 = Q.copy()
    Q2[15:, j] += math.radians(40.0) * (1 if Q[15, j] < 0 else -1)
    found = needless_steps(demo, JointPath(joint_names=tuple(model.joint_names), times=demo.times,
                                           positions=Q2, method="test"), model=model)
    assert [(d["frame"], d["joint"]) for d in found] == [(15, "RightShoulderPitch")]
    assert found[0]["joint_step_deg"] == pytest.approx(40.0, abs=2.0)  # + the path's own step


def _singular_hold(n: int = 60, seed: int = 0):
    """Right arm straight out sideways (along the shoulder line: the pitch only spins it),
    held still with 2 cm-scale tracker jitter in its directions; left arm down."""
    from retarget.skeleton.canonical_poses import skeleton_from_directions

    rng = np.random.default_rng(seed)
    right = np.array([0.0, -1.0, 0.0]) + rng.normal(0.0, 0.06, (n, 3))
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    fore = np.array([0.0, -1.0, 0.0]) + rng.normal(0.0, 0.06, (n, 3))
    fore /= np.linalg.norm(fore, axis=1, keepdims=True)
    left = np.tile([0.05, 0.2, -1.0], (n, 1))
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    return skeleton_from_directions(np.stack([right, fore, left, left], axis=1))


@pytest.mark.parametrize("fps", [30.0, 7.5])
def test_no_needless_step_where_the_arm_is_held_along_the_shoulder_line(model, collision, fps):
    from retarget.mapping.arm_seed import optimiser_start
    from retarget.mapping.links import prepare
    from retarget.mapping.optimised import retarget_optimised
    from retarget.metrics.faithfulness import needless_steps
    from retarget.motion.path import JointPath

    demo = _singular_hold()
    demo = demo.replace(times=np.arange(demo.n_frames) / fps)
    q, _seed = optimiser_start(prepare(demo), model)
    seed = JointPath(joint_names=tuple(model.joint_names), times=demo.times, positions=q, method="seed")
    assert needless_steps(demo, seed, model=model) == []
    for mode in ("trajectory", "streaming"):
        path = retarget_optimised(stock_robot("v1"), demo, mode=mode, model=model, collision=collision)
        assert needless_steps(demo, path, model=model) == [], mode


def test_continuity_bounds_follow_the_performers_link_turn(model):
    from retarget.mapping.arm_seed import (LINK_TURN_STEP_FACTOR, MAX_PITCH_STEP_RAD, MIN_ARM_STEP_RAD,
                                           continuity_bounds)
    from retarget.mapping.links import prepare
    from retarget.skeleton.canonical_poses import skeleton_from_directions

    n = 5
    a = np.radians([0.0, 0.0, 6.0, 20.0, 60.0]).cumsum()  # right upper arm turns 0, 6, 14, 40 deg
    right = np.stack([np.sin(a), -np.cos(a), np.zeros(n)], axis=1)
    left = np.tile([0.0, 0.0, -1.0], (n, 1))
    demo = prepare(skeleton_from_directions(np.stack([right, right, left, left], axis=1)))
    b = continuity_bounds(demo, model)
    j = list(model.joint_names).index("RightShoulderRoll")
    turn = np.radians([0.0, 6.0, 20.0, 60.0])
    expected = np.minimum(np.maximum(LINK_TURN_STEP_FACTOR * turn, MIN_ARM_STEP_RAD), 12.0 / 30.0)
    np.testing.assert_allclose(b[1:, j], expected, atol=1e-6)
    assert np.all(b[:, list(model.joint_names).index("HeadYaw")] == MAX_PITCH_STEP_RAD)


@pytest.mark.parametrize("untracked", [False, True])
def test_continuity_bounds_from_given_directions_equal_their_own(model, collision, untracked):
    """Given the problem's link directions (ALL_LINKS), the bounds are the ones computed from
    the positions as recorded: the same directions where every joint is tracked, ignored (the
    recorded positions read again) where one is not."""
    from retarget.mapping.arm_seed import continuity_bounds
    from retarget.mapping.links import ALL_LINKS, human_directions, prepare
    from retarget.mapping.optimised.synthetic import demonstration_from_robot, random_joint_path

    Q = random_joint_path(model, collision, 40, seed=2, speed=5.0)  # fast: bounds above the 10 deg floor
    demo = prepare(demonstration_from_robot(model, Q))
    if untracked:
        valid = demo.valid.copy()
        valid[10:14, demo.index("right_elbow")] = False
        demo = demo.replace(valid=valid)
    given = human_directions(demo, ALL_LINKS)
    np.testing.assert_array_equal(continuity_bounds(demo, model, given), continuity_bounds(demo, model))
    if untracked:  # the untracked elbow's NaN directions (turn 0 there) would have lowered them
        wrong = continuity_bounds(demo.replace(valid=np.ones_like(demo.valid)), model, given)
        assert not np.array_equal(wrong, continuity_bounds(demo, model))


# ----------------------------------------------------------------------------- head yaw


def _turning_head(n: int = 90, fps: float = 30.0):
    """Arms down, the head turned by a known yaw: 0 -> +30 deg (the performer's left) -> 0."""
    from retarget.skeleton.canonical_poses import skeleton_from_directions

    down = np.tile([0.05, 0.0, -1.0], (n, 1))
    demo = skeleton_from_directions(np.stack([down, down, down, down], axis=1), fps=fps)
    yaw = np.radians(30.0) * np.sin(np.linspace(0.0, np.pi, n))  # peak 0.53 rad/s: under 45 deg/s
    return demo.replace(head_rotation=_rz(yaw)), yaw


def test_head_yaw_known_answer_from_orientation(model):
    from retarget.mapping.head import head_yaw, model_head_yaw
    from retarget.mapping.links import prepare

    demo, yaw = _turning_head()
    got = model_head_yaw(prepare(demo), model)
    assert got.source == "orientation"
    np.testing.assert_allclose(got.yaw_rad, yaw, atol=1e-9)
    # mirrored, the robot turns the other way
    np.testing.assert_allclose(model_head_yaw(prepare(demo, mirror=True), model).yaw_rad, -yaw, atol=1e-9)
    # within HeadYaw's range and speed
    capped = head_yaw(prepare(demo), lower=-0.2, upper=0.2, velocity_rad_s=0.3)
    assert capped.yaw_rad.max() <= 0.2 + 1e-12
    assert np.max(np.abs(np.diff(capped.yaw_rad))) <= 0.3 / 30.0 + 1e-12


def test_head_yaw_known_answer_from_the_head_position(model):
    """Without orientation, the head point's offset forward of the neck, turned by the yaw."""
    from retarget.mapping.head import model_head_yaw
    from retarget.mapping.links import prepare

    demo, yaw = _turning_head(n=120)
    demo = demo.replace(head_rotation=None)
    torso = prepare(demo)
    h, n = torso.index("head"), torso.index("neck")
    pos = torso.positions.copy()
    up = pos[:, h] - pos[:, n]
    pos[:, h] = pos[:, n] + np.stack([0.06 * np.cos(yaw), 0.06 * np.sin(yaw), up[:, 2]], axis=1)
    got = model_head_yaw(torso.replace(positions=pos), model)
    assert got.source == "position"
    # the recording's median offset is the performer's ahead (here 0 for ~1/4 of the frames,
    # the median yaw ~ 0.4 of the peak off): the turn, not the absolute angle, is what follows
    turn = got.yaw_rad - np.median(got.yaw_rad)
    np.testing.assert_allclose(turn - turn[0], yaw - yaw[0], atol=np.radians(3.0))


def test_paper_presets_keep_head_yaw_at_zero_and_calibrated_follows(model):
    from retarget.mapping.linear import retarget_linear

    demo, yaw = _turning_head()
    for preset in ("paper", "code"):
        assert np.all(retarget_linear(stock_robot("v1"), demo, preset=preset, model=model).positions[:, 0] == 0.0)
    cal = retarget_linear(stock_robot("v1"), demo, preset="calibrated", model=model)
    assert cal.diagnostics["head_yaw_source"] == "orientation"
    np.testing.assert_allclose(cal.positions[:, 0], yaw, atol=1e-6)


def test_optimiser_head_follows_the_performers_yaw(model, collision):
    from retarget.mapping.optimised import retarget_optimised

    demo, yaw = _turning_head()
    for mode in ("trajectory", "streaming"):
        q = retarget_optimised(stock_robot("v1"), demo, mode=mode, model=model, collision=collision).positions[:, 0]
        assert np.max(np.abs(q - yaw)) < np.radians(2.0), mode


@requires_shared
@pytest.mark.shared
def test_head_yaw_follows_a_bvh_performer(model):
    """Bandai Namco BVH punch: the head turns ~10-55 deg (at up to ~340 deg/s); HeadYaw follows
    the head joint's yaw relative to the torso (computed here from the raw rotation and the
    torso frame) as fast as HeadYaw's velocity limit lets it."""
    from retarget.mapping.linear import retarget_linear
    from retarget.skeleton.body_frame import torso_rotation

    demo = _recording("bandai_namco_bvh/dataset-1_punch_normal_001.bvh")
    assert demo.head_rotation is not None
    face = np.einsum("tji,tj->ti", torso_rotation(demo), demo.head_rotation[:, :, 0])
    expected = np.unwrap(np.arctan2(face[:, 1], face[:, 0]))
    lim = list(model.joint_names).index("HeadYaw")
    expected = np.clip(expected, model.lower[lim], model.upper[lim])
    v = model.limits.velocity[lim]
    for k in range(1, expected.size):  # the servo's speed
        step = v * (demo.times[k] - demo.times[k - 1])
        expected[k] = np.clip(expected[k], expected[k - 1] - step, expected[k - 1] + step)
    got = retarget_linear(stock_robot("v1"), demo, model=model).positions[:, 0]
    assert np.degrees(np.ptp(got)) > 10.0  # it does turn
    assert np.percentile(np.abs(np.degrees(got - expected)), 95) < 2.0
    up = np.einsum("tji,tj->ti", torso_rotation(demo), demo.head_rotation[:, :, 2])
    assert np.median(up[:, 2]) > 0.9  # the reader's face axes: up is up


_WERE_NEEDLESS = ("msrc12/P1_1_5_p19.csv", "msrc12/P1_1_4_p19.csv",
                  "bandai_namco_bvh/dataset-1_dance-short_normal_001.bvh",
                  "bandai_namco_bvh/dataset-2_wave-both-hands_masculine_001.bvh")


@requires_shared
@pytest.mark.shared
@pytest.mark.parametrize("name", _WERE_NEEDLESS)
def test_no_needless_steps_on_recordings_that_had_them(name, model, collision):
    from retarget.mapping.optimised import retarget_optimised
    from retarget.metrics.faithfulness import needless_steps

    demo = _recording(name)
    for mode in ("trajectory", "streaming"):
        path = retarget_optimised(stock_robot("v1"), demo, mode=mode, model=model, collision=collision)
        assert needless_steps(demo, path, model=model) == [], mode
