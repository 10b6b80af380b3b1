"""Readers: known answers, handedness on real data, bad input, round trips, detection."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import DATA, PAPER_DATA, requires_shared
from retarget.errors import InputError, UnknownNameError
from retarget.skeleton.demonstration import CANONICAL_JOINTS, Demonstration, Repair, Segment
from retarget.skeleton.readers import FORMATS, detect_format, load, save_canonical
from retarget.skeleton.readers import kinect_v2

HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ----------------------------------------------------------------- Kinect v2
def kinect_v2_line(t: int, xyz: np.ndarray, state: np.ndarray) -> str:
    cells = [str(t)]
    for (x, y, z), s in zip(xyz, state):
        cells += [repr(float(x)), repr(float(y)), repr(float(z)), str(int(s))]
    return ",".join(cells) + ",\n"


def test_kinect_v2_known_answer_axes_and_names(tmp_path) -> None:
    xyz = np.zeros((25, 3))
    xyz[:, 2] = 2.5
    i = kinect_v2.KINECT_V2_JOINTS.index("HandRight")
    xyz[i] = (0.3, 0.6, 2.2)  # subject's right (+x), up, closer to the sensor
    state = np.full(25, 2)
    state[kinect_v2.KINECT_V2_JOINTS.index("ElbowLeft")] = 1
    p = write(tmp_path, "k.csv", kinect_v2_line(1000, xyz, state) + kinect_v2_line(334333, xyz, state))
    demo = load(p)
    assert demo.format == "kinect_v2" and demo.frame == "performer"
    np.testing.assert_allclose(demo.times, [0.0, 0.0333333])
    # performer frame: forward = -z, left = -x, up = +y
    np.testing.assert_allclose(demo.joint("right_hand")[0], (-2.2, -0.3, 0.6))
    assert not demo.valid[0, demo.index("left_elbow")]
    assert demo.confidence[0, demo.index("left_elbow")] == 0.5
    assert demo.valid[0, demo.index("right_hand")]
    assert set(demo.joint_names) <= set(CANONICAL_JOINTS)
    assert demo.metadata["source_joints"]["collar"] == "SpineShoulder"


def test_kinect_v2_sample_right_hand_raised_on_performer_right(sample_path) -> None:
    demo = load(sample_path)
    assert demo.format == "kinect_v2" and demo.n_frames == 154
    assert 29 < demo.fps < 31
    head = demo.joint("head")
    rh, lh = demo.joint("right_hand"), demo.joint("left_hand")
    assert rh[:, 2].max() > head[:, 2].max()  # right hand above the head
    assert lh[:, 2].max() < demo.joint("right_shoulder")[:, 2].min()  # left arm stays down
    up = rh[:, 2] > head[:, 2]
    # the raised hand waves side to side, mostly on the performer's right (-y)
    assert np.median(rh[up, 1] - demo.joint("collar")[up, 1]) < -0.1
    assert np.all(demo.joint("left_shoulder")[:, 1] > demo.joint("right_shoulder")[:, 1])
    assert np.median(demo.joint("head")[:, 0]) < 0  # performer in front of the sensor, facing it


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda ln: ln.replace(",2,", ",abc,", 1), "not a number"),
        (lambda ln: ln.replace(",2,", ",nan,", 1), "nan"),
        (lambda ln: ln.rsplit(",", 3)[0] + ",\n", "expected 101"),
        (lambda ln: ln.replace(",2,", ",7,", 1), "tracking state"),
    ],
)
def test_kinect_v2_bad_cells_name_line_and_joint(sample_path, tmp_path, mutate, match) -> None:
    lines = sample_path.read_text().splitlines(keepends=True)
    lines[3] = mutate(lines[3])
    p = write(tmp_path, "bad.csv", "".join(lines))
    with pytest.raises(InputError, match=match) as err:
        load(p, format="kinect_v2")
    assert err.value.line == 4 and err.value.file == str(p)
    if "expected" not in match:
        assert err.value.joint is not None


def test_kinect_v2_truncated_last_line(sample_path, tmp_path) -> None:
    text = sample_path.read_text()
    p = write(tmp_path, "cut.csv", text[: len(text) - 200])
    with pytest.raises(InputError, match="line 154"):
        load(p, format="kinect_v2")


def test_kinect_v2_time_going_backwards(sample_path, tmp_path) -> None:
    lines = sample_path.read_text().splitlines(keepends=True)
    lines[5], lines[6] = lines[6], lines[5]
    with pytest.raises(InputError, match="backwards"):
        load(write(tmp_path, "b.csv", "".join(lines)), format="kinect_v2")


def test_empty_file_and_unknown_format(tmp_path) -> None:
    p = write(tmp_path, "e.csv", "  \n")
    with pytest.raises(InputError, match="empty"):
        load(p)
    with pytest.raises(InputError, match="empty"):
        load(p, format="kinect_v2")
    with pytest.raises(UnknownNameError) as err:
        load(p, format="kinect_v9")
    for name in FORMATS:
        assert name in str(err.value)
    with pytest.raises(InputError, match="unrecognised"):
        load(write(tmp_path, "x.csv", "hello world\n"))
    with pytest.raises(InputError, match="cannot read"):
        load(tmp_path / "missing.csv", format="kinect_v2")


@HYP
@given(st.data())
def test_kinect_v2_random_valid_round_trip(tmp_path, data) -> None:
    n = data.draw(st.integers(1, 5))
    xyz = data.draw(st.lists(st.lists(st.tuples(*[st.floats(-3, 3, width=32)] * 3), min_size=25,
                                      max_size=25), min_size=n, max_size=n))
    state = np.array(data.draw(st.lists(st.lists(st.sampled_from([0, 1, 2]), min_size=25, max_size=25),
                                        min_size=n, max_size=n)))
    xyz = np.array(xyz)
    steps = data.draw(st.lists(st.integers(0, 10**6), min_size=n, max_size=n))
    ticks = np.cumsum(steps)
    p = tmp_path / "r.csv"
    p.write_text("".join(kinect_v2_line(int(t), xyz[f], state[f]) for f, t in enumerate(ticks)))
    if n > 1 and not any(steps[1:]):  # a recording with no duration is refused (docs/safety.md)
        with pytest.raises(InputError, match="timestamps are equal"):
            load(p)
        return
    demo = load(p)
    assert demo.format == "kinect_v2"
    np.testing.assert_allclose(demo.times, (ticks - ticks[0]) / 1e7)
    for name in ("HandRight", "ShoulderLeft"):
        j = kinect_v2.KINECT_V2_JOINTS.index(name)
        canon = kinect_v2.KINECT_V2_TO_CANONICAL[name]
        x, y, z = xyz[:, j].T
        np.testing.assert_array_equal(demo.joint(canon), np.stack([-z, -x, y], axis=1))
        untracked = np.all(xyz[:, j] == 0, axis=1)
        np.testing.assert_array_equal(demo.valid[:, demo.index(canon)], (state[:, j] == 2) & ~untracked)
    back = load(save_canonical(demo, tmp_path / "r.skel.json"))
    assert_same(back, demo)


# ----------------------------------------------------------------- garbage never escapes as anything else
printable = st.text(alphabet=st.sampled_from(list("0123456789.,-+eE nan\t\n[];:xyzJOINT_HIERARCHY{}\"")), max_size=400)


@HYP
@given(text=printable, fmt=st.sampled_from([None, *FORMATS]))
def test_random_garbage_only_raises_input_error(tmp_path, text, fmt) -> None:
    p = tmp_path / "g.dat"
    p.write_text(text)
    try:
        demo = load(p, format=fmt)
    except InputError:
        return
    assert isinstance(demo, Demonstration) and demo.n_frames > 0
    assert np.isfinite(demo.positions).all()


@HYP
@given(cut=st.integers(1, 5000), fmt=st.sampled_from([None, "kinect_v2"]))
def test_truncated_sample_only_raises_input_error(sample_path, tmp_path, cut, fmt) -> None:
    p = tmp_path / "t.csv"
    p.write_bytes(sample_path.read_bytes()[:cut])
    try:
        demo = load(p, format=fmt)
    except InputError:
        return
    assert np.isfinite(demo.positions).all()


# ----------------------------------------------------------------- canonical format
def assert_same(a: Demonstration, b: Demonstration) -> None:
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.confidence, b.confidence)
    for f in ("joint_names", "source", "format", "frame", "kind", "labels", "segments", "repairs"):
        assert getattr(a, f) == getattr(b, f), f
    assert_meta_equal(a.metadata, b.metadata)


def assert_meta_equal(a, b) -> None:
    assert type(a) is type(b), (a, b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            assert_meta_equal(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_meta_equal(x, y)
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b)
    else:
        assert a == b


def test_canonical_round_trip_every_field(tmp_path, sample_path) -> None:
    demo = load(sample_path)
    pos = demo.positions.copy()
    pos[3, 2] = np.nan  # cleaning may leave NaN where a joint was dropped
    demo = demo.replace(
        positions=pos,
        frame="torso",
        kind="key_poses",
        labels=tuple(f"p{i}/x" for i in range(demo.n_frames)),
        segments=(Segment("wave", 3, 50), Segment("rest", 50, 154)),
        repairs=(Repair(3, "torso", "nan", "interpolated"), Repair(7, None, "untracked", "dropped")),
        metadata={
            "action_points": [(12, "G1  lift"), (40, "G1  lift")],
            "participant": np.array([16, 2, 16]),
            "action": np.array(["teacup", "spoon", "x"]),
            "scale": np.float32(0.5),
            "flags": (True, None, -0.0, float("inf"), float("nan")),
            "nested": {"a": [1, 2.5, {"b": np.zeros((2, 0))}]},
            3: "int key",
            "__weird": 1,
        },
    )
    for name in ("d.skel.json", "d.skel.json.gz"):
        path = save_canonical(demo, tmp_path / name)
        assert detect_format(path) == "canonical"
        assert_same(load(path), demo)
    text = (tmp_path / "d.skel.json").read_text()
    assert "NaN" not in text and "Infinity" not in text  # strict JSON


def test_canonical_bad_content(tmp_path) -> None:
    with pytest.raises(InputError, match="invalid JSON"):
        load(write(tmp_path, "a.skel.json", '{"format": "retarget.skeleton", '), format="canonical")
    with pytest.raises(InputError, match="not a retarget.skeleton"):
        load(write(tmp_path, "b.skel.json", "[1, 2]"), format="canonical")
    with pytest.raises(InputError, match="missing field"):
        load(write(tmp_path, "c.skel.json", '{"format": "retarget.skeleton", "version": 1}'))
    with pytest.raises(InputError, match="frame 'camera' is not one of performer, torso"):
        load(write(tmp_path, "e.skel.json", '{"format": "retarget.skeleton", "version": 1, "frame": "camera", '
                   '"joint_names": [], "times": [], "positions": [], "valid": [], "confidence": []}'))
    with pytest.raises(InputError, match="no frames"):
        load(write(tmp_path, "f.skel.json", '{"format": "retarget.skeleton", "version": 1, '
                   '"joint_names": ["head"], "times": [], "positions": [], "valid": [], "confidence": []}'))
    with pytest.raises(InputError, match="shape"):
        load(write(tmp_path, "d.skel.json", '{"format": "retarget.skeleton", "version": 1, '
                   '"joint_names": ["head"], "times": [0], "positions": [[1, 2, 3]], '
                   '"valid": [[true]], "confidence": [[1]]}'))


# ----------------------------------------------------------------- writers for synthetic files
from retarget.skeleton.readers import bvh, msr_action3d, msrc12, nuitrack  # noqa: E402


def msr_text(xyzc: np.ndarray) -> str:
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in xyzc.reshape(-1, 4))


def msrc12_text(t_us: np.ndarray, xyzw: np.ndarray) -> str:
    return "".join(str(int(t)) + " " + " ".join(repr(float(v)) for v in f.ravel()) + "\n"
                   for t, f in zip(t_us, xyzw))


# ----------------------------------------------------------------- MSR Action3D
def test_msr_action3d_known_answer_and_validity(tmp_path) -> None:
    xyzc = np.zeros((3, 20, 4))
    xyzc[:2, :, :3] = np.random.default_rng(0).uniform(-1, 3, (2, 20, 3))
    xyzc[:2, :, 3] = 1.0
    hr = msr_action3d.MSR_JOINTS.index("HandRight")
    xyzc[0, hr] = (0.4, 0.5, 2.0, 0.25)
    xyzc[1, msr_action3d.MSR_JOINTS.index("Spine"), 3] = 0.0  # inferred
    demo = load(write(tmp_path, "a01_s02_e03_skeleton3D.txt", msr_text(xyzc)))
    assert demo.format == "msr_action3d"
    np.testing.assert_allclose(demo.times, [0, 1 / 15, 2 / 15])
    np.testing.assert_allclose(demo.joint("right_hand")[0], (-2.0, -0.4, 0.5))
    assert demo.confidence[0, demo.index("right_hand")] == 0.25
    assert not demo.valid[1, demo.index("torso")] and demo.valid[0, demo.index("torso")]
    assert not demo.valid[2].any()  # all-zero frame = untracked
    assert demo.metadata["untracked_frames"] == [2]
    assert (demo.metadata["action"], demo.metadata["subject"], demo.metadata["repetition"]) == (1, 2, 3)


def test_msr_action3d_truncated_frame_names_frame_and_joint(tmp_path) -> None:
    xyzc = np.ones((2, 20, 4))
    text = msr_text(xyzc).splitlines(keepends=True)[:33]  # frame 1 stops after 13 joints
    with pytest.raises(InputError, match="not a multiple of 20") as err:
        load(write(tmp_path, "a.txt", "".join(text)), format="msr_action3d")
    assert err.value.frame == 1 and err.value.joint == msr_action3d.MSR_JOINTS[13]
    assert err.value.line == 33


def test_msr_action3d_bad_cells(tmp_path) -> None:
    lines = msr_text(np.ones((2, 20, 4))).splitlines(keepends=True)
    bad = list(lines)
    bad[24] = "1 2 3\n"
    with pytest.raises(InputError, match="expected 4") as err:
        load(write(tmp_path, "a.txt", "".join(bad)), format="msr_action3d")
    assert (err.value.line, err.value.frame, err.value.joint) == (25, 1, msr_action3d.MSR_JOINTS[4])
    bad = list(lines)
    bad[21] = "1 nan 3 1\n"
    with pytest.raises(InputError, match="y is nan") as err:
        load(write(tmp_path, "b.txt", "".join(bad)), format="msr_action3d")
    assert (err.value.line, err.value.frame, err.value.joint) == (22, 1, "ShoulderRight")
    bad = list(lines)
    bad[0] = "1 2 3 1.5\n"
    with pytest.raises(InputError, match="confidence"):
        load(write(tmp_path, "c.txt", "".join(bad)), format="msr_action3d")


@requires_shared
def test_msr_action3d_high_arm_wave_uses_right_arm() -> None:
    files = sorted((DATA / "msr_action3d").glob("a01_*.txt"))
    right = 0
    for path in files:
        demo = load(path)
        rh, lh = demo.joint("right_hand"), demo.joint("left_hand")
        top = np.argmax(rh[:, 2])
        right += (np.ptp(rh[:, 2]) > 2 * np.ptp(lh[:, 2])  # the right arm does the moving
                  and rh[top, 2] > demo.joint("right_shoulder")[top, 2]
                  and rh[top, 1] < demo.joint("left_shoulder")[top, 1])
        width = np.median(demo.joint("left_shoulder")[:, 1] - demo.joint("right_shoulder")[:, 1])
        # a01_s02_e02 is the one file of 387 whose skeleton is turned away from the sensor
        # (torso forward axis ~100 deg off) and whose left-labelled hand does the waving
        assert (width < 0) if path.name == "a01_s02_e02_skeleton3D.txt" else (width > 0.2), path.name
    # 16 of 18: s02_e02/e03 are tracker glitches in which the left hand also flies up
    assert len(files) == 18 and right >= 16


# ----------------------------------------------------------------- MSRC-12
def test_msrc12_known_answer_and_tagstream(tmp_path) -> None:
    n = 6
    t_us = 1_000_000 + 33_333 * np.arange(n)
    xyzw = np.zeros((n, 20, 4))
    xyzw[2:, :, :3] = np.random.default_rng(1).uniform(-1, 3, (n - 2, 20, 3))
    xyzw[2:, :, 3] = 1.0
    hr = msrc12.KINECT_V1_JOINTS.index("HandRight")
    xyzw[3, hr, :3] = (0.3, 0.2, 2.5)
    csv_path = write(tmp_path, "P1_1_3_p19.csv", msrc12_text(t_us, xyzw))
    # a tick whose time is 10 µs after frame 4
    tick = float(((t_us[4] + 10) * 49875 - 49875 / 2) / 1000)
    write(tmp_path, "P1_1_3_p19.tagstream", f"XQPCTick;Tag\r\n{tick!r};G3  Push right\r\n")
    demo = load(csv_path)
    assert demo.format == "msrc12"
    np.testing.assert_allclose(demo.times, np.arange(n) * 0.033333)
    np.testing.assert_allclose(demo.joint("right_hand")[3], (-2.5, -0.3, 0.2))
    assert not demo.valid[:2].any() and demo.valid[2:].all()
    assert demo.metadata["action_points"] == [(4, "G3  Push right")]
    assert demo.metadata["gesture"] == 3 and demo.metadata["participant"] == 19
    assert msrc12.tick_to_us(tick) == pytest.approx(t_us[4] + 10)


def test_msrc12_bad_tagstream(tmp_path) -> None:
    xyzw = np.ones((2, 20, 4))
    csv_path = write(tmp_path, "x.csv", msrc12_text(np.array([0, 33333]), xyzw))
    write(tmp_path, "x.tagstream", "XQPCTick;Tag\n123abc;G1\n")
    with pytest.raises(InputError, match="XQPCTick") as err:
        load(csv_path)
    assert err.value.line == 2 and err.value.file.endswith("x.tagstream")
    with pytest.raises(InputError, match="annotation file"):
        load(tmp_path / "x.tagstream")


@requires_shared
def test_msrc12_push_right_moves_right_hand_to_performer_right() -> None:
    from retarget.skeleton.body_frame import to_torso_frame

    demo = load(DATA / "msrc12" / "P1_1_3_p19.csv")
    assert len(demo.metadata["action_points"]) == 12
    tracked = np.flatnonzero(demo.valid.all(axis=1))
    torso = to_torso_frame(demo.select_frames(tracked))
    rh, lh = torso.joint("right_hand"), torso.joint("left_hand")
    assert rh.std(axis=0).sum() > 5 * lh.std(axis=0).sum()  # only the right hand works
    assert rh[:, 1].min() < -0.6  # pushes out to the performer's right (-y)
    assert lh[:, 1].min() > 0.0  # left hand stays on the left


# ----------------------------------------------------------------- BVH
BVH_TEMPLATE = """HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {{
    OFFSET 0 30 0
    CHANNELS 3 {order}
    JOINT Neck
    {{
      OFFSET 0 20 0
      CHANNELS 0
      JOINT Head
      {{
        OFFSET 0 10 0
        CHANNELS 0
        End Site
        {{
          OFFSET 0 10 0
        }}
      }}
    }}
{arms}
  }}
}}
MOTION
Frames: {n}
Frame Time: 0.04
{motion}"""

ARM = """    JOINT {side}Arm
    {{
      OFFSET {sx} 20 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {side}ForeArm
      {{
        OFFSET {sx} 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT {side}Hand
        {{
          OFFSET {sx} 0 0
          CHANNELS 0
          End Site
          {{
            OFFSET {ex} 0 0
          }}
        }}
      }}
    }}"""


def bvh_text(motion: np.ndarray, order: str = "Zrotation Xrotation Yrotation") -> str:
    arms = "\n".join(ARM.format(side=s, sx=sx, ex=sx / 2) for s, sx in (("Left", 15), ("Right", -15)))
    lines = "\n".join(" ".join(repr(float(v)) for v in row) for row in motion)
    return BVH_TEMPLATE.format(order=order, arms=arms, n=len(motion), motion=lines + "\n")


def test_bvh_known_answer_forward_kinematics(tmp_path) -> None:
    from scipy.spatial.transform import Rotation

    # hips at (10, 90, 5) cm turned 90 deg about +Y (Y up): +Z (forward) -> +X
    motion = np.zeros((2, 21))
    motion[:, :3] = (10, 90, 5)
    motion[1, 5] = 90.0  # Hips Yrotation
    motion[1, 6:9] = (0.0, 30.0, 0.0)  # Chest, channels in order Y X Z below
    demo = load(write(tmp_path, "a.bvh", bvh_text(motion, order="Yrotation Xrotation Zrotation")))
    assert demo.format == "bvh" and demo.fps == pytest.approx(25)
    assert set(("left_hand", "right_hand", "head", "neck", "collar", "torso")) <= set(demo.joint_names)
    src = demo.metadata["source_joints"]
    assert (src["collar"], src["neck"], src["head"]) == ("Neck", "Head", "Head_end")
    to_perf = bvh.BVH_TO_PERFORMER
    hips = np.array([10, 90, 5.0])
    # frame 0, zero rotations: the Neck joint (neck base = collar) at hips + (0, 50, 0)
    np.testing.assert_allclose(demo.joint("collar")[0], to_perf @ (hips + (0, 50, 0)) / 100, atol=1e-12)
    np.testing.assert_allclose(demo.joint("left_hand")[0], to_perf @ (hips + (52.5, 50, 0)) / 100, atol=1e-12)
    # frame 1: R_hips = Ry(90); R_chest = Ry(0) Rx(30) Rz(0) in channel order
    r_h = Rotation.from_euler("ZXY", [0, 0, 90], degrees=True).as_matrix()
    r_c = r_h @ Rotation.from_euler("YXZ", [0, 30, 0], degrees=True).as_matrix()
    chest = hips + r_h @ (0, 30, 0)
    expect_lw = chest + r_c @ (15 + 15 + 15, 20, 0)
    np.testing.assert_allclose(demo.joint("left_wrist")[1], to_perf @ expect_lw / 100, atol=1e-12)
    np.testing.assert_allclose(demo.joint("neck")[1], to_perf @ (chest + r_c @ (0, 30, 0)) / 100, atol=1e-12)
    np.testing.assert_allclose(demo.joint("head")[1], to_perf @ (chest + r_c @ (0, 40, 0)) / 100, atol=1e-12)
    # left is +X in BVH = performer +y
    assert demo.joint("left_shoulder")[0, 1] > demo.joint("right_shoulder")[0, 1]


def test_bvh_head_centre_follows_head_rotation_when_end_site_is_zero(tmp_path) -> None:
    from scipy.spatial.transform import Rotation

    text = bvh_text(np.zeros((2, 21))).replace("        End Site\n        {\n          OFFSET 0 10 0", "        End Site\n        {\n          OFFSET 0 0 0")
    text = text.replace("      JOINT Head\n      {\n        OFFSET 0 10 0\n        CHANNELS 0",
                        "      JOINT Head\n      {\n        OFFSET 0 10 0\n        CHANNELS 1 Xrotation")
    lines = text.splitlines()
    frames = [i for i, ln in enumerate(lines) if ln.startswith("0.0 ")]
    lines[frames[1]] = " ".join(["0.0"] * 9 + ["90.0"] + ["0.0"] * 12)  # nod the head 90 deg about X
    lines[frames[0]] = " ".join(["0.0"] * 22)
    demo = load(write(tmp_path, "h.bvh", "\n".join(lines) + "\n"))
    assert demo.metadata["source_joints"]["head"] == "Head_centre"
    neck = demo.joint("neck")  # the Head joint
    r = Rotation.from_euler("X", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(demo.joint("head")[0] - neck[0], bvh.BVH_TO_PERFORMER @ (0, 8, 0) / 100, atol=1e-12)
    np.testing.assert_allclose(demo.joint("head")[1] - neck[1], bvh.BVH_TO_PERFORMER @ r @ (0, 8, 0) / 100, atol=1e-12)


def test_bvh_rotation_composition_matches_intrinsic_euler() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(2)
    angles = rng.uniform(-180, 180, (5, 3))
    joint = bvh.BvhJoint("J", -1, np.zeros(3), ["zrotation", "xrotation", "yrotation"])
    child = bvh.BvhJoint("C", 0, np.array([1.0, 2.0, 3.0]))
    pos = bvh.forward_kinematics([joint, child], angles)
    r = Rotation.from_euler("ZXY", angles, degrees=True).as_matrix()  # = Rz @ Rx @ Ry
    np.testing.assert_allclose(pos[:, 1], r @ np.array([1.0, 2.0, 3.0]), atol=1e-12)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace("Frames: 2", "Frames: 3"), "header says 3 frames"),
        (lambda s: s.replace("HIERARCHY", "HIERARCHX"), "HIERARCHY|unrecognised"),
        (lambda s: s.rsplit("\n", 2)[0] + "\n1 2\n", "expected 21 channel values"),
        (lambda s: s.replace("CHANNELS 3 Z", "CHANNELS 3 Q", 1), "valid channels"),
        (lambda s: s.replace("MOTION", ""), "MOTION|unexpected"),
        (lambda s: s.replace("OFFSET 0 30 0", "OFFSET 0 x 0"), "not numeric"),
        (lambda s: s[: s.index("MOTION")], "no MOTION"),
    ],
)
def test_bvh_bad_input(tmp_path, edit, match) -> None:
    good = bvh_text(np.zeros((2, 21)))
    with pytest.raises(InputError, match=match) as err:
        load(write(tmp_path, "b.bvh", edit(good)))
    assert err.value.file is not None and err.value.line is not None


def test_bvh_nan_names_joint_and_channel(tmp_path) -> None:
    motion = np.zeros((2, 21))
    motion[0, 7] = 12345.0  # Chest, second channel (Xrotation)
    text = bvh_text(motion).replace("12345.0", "nan")
    with pytest.raises(InputError, match="xrotation is nan") as err:
        load(write(tmp_path, "n.bvh", text))
    assert err.value.joint == "Chest" and err.value.frame == 0


def test_nuitrack_csv_without_arm_columns_is_rejected(tmp_path) -> None:
    header = ",".join(c for c in NUITRACK_CSV_HEADER.split(",") if "LEFT_ELBOW" not in c)
    row = ",".join(["1", "S", "1"] + ["0.5"] * (len(header.split(",")) - 3))
    with pytest.raises(InputError, match="no left_elbow") as err:
        load(write(tmp_path, "n.csv", header + "\n" + row + "\n"))
    assert err.value.joint == "left_elbow"


def test_skeleton_without_arms_is_rejected(tmp_path) -> None:
    text = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n" \
           " JOINT Head\n {\n  OFFSET 0 60 0\n  CHANNELS 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n"
    with pytest.raises(InputError, match="no right_shoulder") as err:
        load(write(tmp_path, "noarms.bvh", text))
    assert err.value.joint == "right_shoulder"


@requires_shared
@pytest.mark.parametrize("content, side", [("wave-right-hand", "right"), ("raise-up-right-hand", "right"),
                                           ("wave-left-hand", "left"), ("raise-up-left-hand", "left")])
def test_bvh_only_the_named_hand_rises(content, side) -> None:
    from retarget.skeleton.body_frame import to_torso_frame

    other = "left" if side == "right" else "right"
    for path in sorted((DATA / "bandai_namco_bvh").glob(f"dataset-2_{content}_*.bvh")):
        demo = load(path)
        rise = np.ptp(demo.joint(f"{side}_wrist")[:, 2])
        assert rise > 0.3 and rise > 2 * np.ptp(demo.joint(f"{other}_wrist")[:, 2]), path.name
        assert demo.joint(f"{other}_wrist")[:, 2].max() < demo.joint(f"{other}_shoulder")[:, 2].max()
        # chirality: with y = right->left shoulder and z = up, x = y x z must be where the
        # actor faces, i.e. the toes are in front of the ankles (fails if L/R were swapped)
        torso = to_torso_frame(demo)
        for foot in ("left", "right"):
            assert np.median(torso.joint(f"{foot}_foot")[:, 0] - torso.joint(f"{foot}_ankle")[:, 0]) > 0.05
        assert 29.9 < demo.fps < 30.1
        assert 1.2 < np.median(demo.joint("head")[:, 2]) < 2.0  # metres (skull base), standing actor


# ----------------------------------------------------------------- Nuitrack (paper CSV, recorder, ROS helper)
@requires_shared
def test_paper_key_poses_load_with_labels_and_metadata() -> None:
    demo = load(PAPER_DATA / "combined_actions_filtered.csv")
    assert demo.format == "nuitrack_paper" and demo.kind == "key_poses" and demo.n_frames == 257
    assert demo.labels[0] == "p16/teacup"
    assert demo.metadata["participant"][0] == 16 and demo.metadata["action"][0] == "teacup"
    assert demo.metadata["timestamp_ns"][0] == pytest.approx(1.64986450074555e18)
    # first row: JOINT_LEFT_SHOULDER [2.13024536 -0.28706671 0.24106433] -> (-x, -y, z)
    np.testing.assert_allclose(demo.joint("left_shoulder")[0], (-2.13024536, 0.28706671, 0.24106433))
    np.testing.assert_array_equal(demo.joint("collar"), demo.joint("left_collar"))
    small = load(PAPER_DATA / "human_pose.csv")
    assert small.n_frames == 109 and set(small.metadata["participant"]) == {2, 10, 12, 13, 16, 17, 18, 19}


def _mirror_details() -> dict[str, dict[str, set[int]]]:
    out: dict[str, dict[str, set[int]]] = {}
    action = None
    for line in (PAPER_DATA / "actions_mirror_details.txt").read_text().splitlines():
        s = line.split("#")[0].strip()
        if s and ":" not in s and " " not in s:
            action = s
        elif action and s.startswith(("blue users", "green users")):
            users = {int(u) for u in s.split("[")[1].split("]")[0].split(",")}
            out.setdefault(action, {})["left" if s.startswith("blue") else "right"] = users
    return out


@requires_shared
def test_paper_key_poses_raised_arm_matches_authors_notes() -> None:
    from retarget.skeleton.body_frame import to_torso_frame

    demo = to_torso_frame(load(PAPER_DATA / "combined_actions_filtered.csv"))
    details = _mirror_details()
    assert set(details) == {"teacup", "teapot", "knife"}
    for action, sides in details.items():
        rows = demo.metadata["action"] == action
        part = demo.metadata["participant"][rows]
        dz = demo.joint("right_hand")[rows, 2] - demo.joint("left_hand")[rows, 2]
        for side, users in sides.items():
            for p in users & set(part):
                d = dz[part == p][0]
                assert (d > 0.05) if side == "right" else (d < -0.05), (action, p, side, d)
    for action, side in (("salt_shaker_right", 1), ("salt_shaker_left", -1)):
        rows = demo.metadata["action"] == action
        dz = side * (demo.joint("right_hand")[rows, 2] - demo.joint("left_hand")[rows, 2])
        assert np.mean(dz > 0.05) > 0.9, action


@requires_shared
def test_paper_robot_angles_file_is_not_a_skeleton() -> None:
    for name in ("robot_angles_qt.csv", "GMR_150_spoon.csv"):
        with pytest.raises(InputError):
            load(PAPER_DATA / name)


def test_paper_csv_bad_cells(tmp_path) -> None:
    header = ",participant_id,frame_id,timestamp,action," + ",".join(nuitrack.NUITRACK_TO_CANONICAL) + "\n"
    cells = ['"[ 1. 2. 3.]"'] * len(nuitrack.NUITRACK_TO_CANONICAL)
    good = '0,7,12,"1,5E+018",teacup,' + ",".join(cells) + "\n"
    demo = load(write(tmp_path, "ok.csv", header + good + good))
    assert demo.labels == ("p7/teacup", "p7/teacup")
    bad = good.replace('"[ 1. 2. 3.]"', '"[ 1. 2.]"', 3)
    with pytest.raises(InputError, match="3 numbers") as err:
        load(write(tmp_path, "bad.csv", header + good + bad))
    assert err.value.line == 3 and err.value.joint == "JOINT_HEAD"
    with pytest.raises(InputError, match="not a number"):
        load(write(tmp_path, "bad2.csv", header + good.replace("3.]", "x]", 1)))
    with pytest.raises(InputError, match="columns"):
        load(write(tmp_path, "bad3.csv", header + good.rsplit(",", 1)[0] + "\n"))


NUITRACK_CSV_HEADER = "timestamp,serial,id," + ",".join(
    f"{j}.{a}" for j in nuitrack.NUITRACK_TO_CANONICAL if "FOOT" not in j for a in ("x", "y", "z"))


def nuitrack_csv_row(t: int, user: int, p: dict[str, tuple[float, float, float]]) -> str:
    cells = [str(t), "AS3M323001D", str(user)]
    for j in nuitrack.NUITRACK_TO_CANONICAL:
        if "FOOT" in j:
            continue
        xyz = p.get(j)  # None = not tracked in this frame: empty cells
        cells += ["", "", ""] if xyz is None else [repr(float(v)) for v in xyz]
    return ",".join(cells)


def test_nuitrack_csv_recorder_sample_handedness(tmp_path) -> None:
    # numbers from the CSV Recorder sample: a user facing the sensor
    base = {j: (0.0, 0.5, 3.3) for j in nuitrack.NUITRACK_TO_CANONICAL}
    base["JOINT_LEFT_SHOULDER"] = (-0.0546909, 0.692625, 3.29895)
    base["JOINT_RIGHT_SHOULDER"] = (-0.377219, 0.707108, 3.32351)
    base["JOINT_HEAD"] = (-0.223263, 0.910348, 3.2771)
    base["JOINT_WAIST"] = (-0.232471, 0.264446, 3.3839)
    f1 = dict(base, JOINT_LEFT_ELBOW=None)
    text = "\n".join([NUITRACK_CSV_HEADER, nuitrack_csv_row(1715151474879921, 1, base),
                      nuitrack_csv_row(1715151474913237, 1, f1),
                      nuitrack_csv_row(1715151474913237, 2, base)]) + "\n"
    demo = load(write(tmp_path, "SkeletonData.csv", text))
    assert demo.format == "nuitrack_csv" and demo.n_frames == 2 and demo.metadata["user"] == "1"
    np.testing.assert_allclose(demo.times, [0, 0.033316])
    ls, rs = demo.joint("left_shoulder")[0], demo.joint("right_shoulder")[0]
    np.testing.assert_allclose(ls, (-3.29895, -0.0546909, 0.692625))
    assert ls[1] > rs[1]  # the performer's left shoulder is on the performer's left
    assert demo.joint("head")[0, 2] > demo.joint("pelvis")[0, 2]
    assert not demo.valid[1, demo.index("left_elbow")] and demo.valid[0, demo.index("left_elbow")]
    assert load(write(tmp_path, "u2.csv", text), format="nuitrack_csv").n_frames == 2
    from retarget.skeleton.readers.nuitrack_csv import read as read_nuitrack_csv

    assert read_nuitrack_csv(tmp_path / "u2.csv", user="2").n_frames == 1


def test_nuitrack_joint_array_helper() -> None:
    types = [1, 6, 12, 4]
    real_mm = np.array([[-223.263, 910.348, 3277.1], [-54.6909, 692.625, 3298.95],
                        [-377.219, 707.108, 3323.51], [-232.471, 264.446, 3383.9]])
    p = nuitrack.nuitrack_joint_array_to_performer(types, real_mm)
    np.testing.assert_allclose(p[1], (-3.29895, -0.0546909, 0.692625))
    assert p[1, 1] > p[2, 1] and p[0, 2] > p[3, 2]
    assert nuitrack.nuitrack_canonical_names(types) == ("head", "left_shoulder", "right_shoulder", "pelvis")
    with pytest.raises(InputError, match="unknown Nuitrack joint type 99"):
        nuitrack.nuitrack_joint_array_to_performer([99], np.zeros((1, 3)))
    with pytest.raises(InputError, match="must be"):
        nuitrack.nuitrack_joint_array_to_performer([1, 2], np.zeros((1, 3)))
    with pytest.raises(InputError, match="non-finite") as err:
        nuitrack.nuitrack_joint_array_to_performer([1, 2], np.array([[0, 0, 0], [0, np.nan, 0]]))
    assert err.value.joint == "JOINT_NECK"
    # the recorder and the paper axes agree: paper = (z, -x, y) of raw
    raw = real_mm * 1e-3
    paper = np.stack([raw[:, 2], -raw[:, 0], raw[:, 1]], axis=1)
    np.testing.assert_allclose(paper @ nuitrack.NUITRACK_ROBOT_AXES_TO_PERFORMER.T, p)


# ----------------------------------------------------------------- random valid data round trips, every format
def _random_file(fmt: str, rng: np.random.Generator, n: int, tmp_path: Path):
    """Write a random valid file; return (path, {canonical: expected (n, 3) performer positions})."""
    if fmt == "msr_action3d":
        a = rng.uniform(-3, 3, (n, 20, 4)); a[..., 3] = rng.uniform(0.01, 1, (n, 20))
        x, y, z = a[:, 12, :3].T
        return write(tmp_path, "r.txt", msr_text(a)), {"right_hand": np.stack([-z, -x, y], 1)}
    if fmt == "msrc12":
        a = rng.uniform(-3, 3, (n, 20, 4)); a[..., 3] = 1.0
        x, y, z = a[:, 7, :3].T
        return (write(tmp_path, "r.csv", msrc12_text(np.arange(n) * 33333, a)),
                {"left_hand": np.stack([-z, -x, y], 1)})
    if fmt == "bvh":
        m = rng.uniform(-180, 180, (n, 21)); m[:, :3] = rng.uniform(-100, 100, (n, 3))
        return write(tmp_path, "r.bvh", bvh_text(m)), {"pelvis": m[:, [2, 0, 1]] / 100}
    if fmt == "nuitrack_csv":
        p = {j: tuple(rng.uniform(-3, 3, 3)) for j in nuitrack.NUITRACK_TO_CANONICAL}
        rows = [nuitrack_csv_row(1000 + 33000 * i, 1, p) for i in range(n)]
        x, y, z = p["JOINT_RIGHT_ELBOW"]
        return (write(tmp_path, "r.csv", "\n".join([NUITRACK_CSV_HEADER, *rows]) + "\n"),
                {"right_elbow": np.tile((-z, x, y), (n, 1))})
    if fmt == "nuitrack_paper":
        names = ["JOINT_NONE", *nuitrack.NUITRACK_TO_CANONICAL]
        header = ",participant_id,frame_id,timestamp,action," + ",".join(names)
        xyz = rng.uniform(-3, 3, (n, len(names), 3))
        rows = [f'{i},{i + 1},{7 * i},"1,{i}E+018",act{i},' + ",".join(
            '"[' + " ".join(f"{v:.8e}" for v in p) + ']"' for p in xyz[i]) for i in range(n)]
        x, y, z = xyz[:, names.index("JOINT_LEFT_WRIST")].T
        return (write(tmp_path, "r.csv", "\n".join([header, *rows]) + "\n"),
                {"left_wrist": np.stack([-np.array([float(f"{v:.8e}") for v in x]),
                                         -np.array([float(f"{v:.8e}") for v in y]),
                                         np.array([float(f"{v:.8e}") for v in z])], 1)})
    raise AssertionError(fmt)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(["msr_action3d", "msrc12", "bvh", "nuitrack_csv", "nuitrack_paper"]), seed=st.integers(0, 2**32 - 1),
       n=st.integers(1, 6))
def test_random_valid_files_load_and_round_trip(tmp_path, fmt, seed, n) -> None:
    path, expected = _random_file(fmt, np.random.default_rng(seed), n, tmp_path)
    demo = load(path)
    assert demo.format == fmt and demo.n_frames == n
    for joint, value in expected.items():
        np.testing.assert_allclose(demo.joint(joint), value, atol=1e-12)
    assert_same(load(save_canonical(demo, tmp_path / "r.skel.json")), demo)


# ----------------------------------------------------------------- every shared recording
@requires_shared
@pytest.mark.slow
def test_every_shared_recording_loads() -> None:
    """All 441 recordings load; and in every one the chirality is right: in the torso frame
    (y toward the LEFT-labelled shoulder, z up the spine, x = y x z) the toes are in front of
    the ankles. Swapping left and right labels, or a reflected axis conversion, flips x."""
    from retarget.skeleton.body_frame import to_torso_frame

    files = sorted(p for p in DATA.glob("*/*") if p.suffix not in (".md", ".tagstream"))
    assert len(files) == 441
    frames = 0
    expected_format = {"msr_action3d": "msr_action3d", "msrc12": "msrc12",
                       "laban_kinect_v2": "kinect_v2", "bandai_namco_bvh": "bvh"}
    for path in files:
        demo = load(path)
        assert demo.format == expected_format[path.parent.name], path
        assert demo.n_frames > 0 and np.isfinite(demo.positions).all(), path
        assert np.all(np.diff(demo.times) >= 0) and demo.times[0] == 0
        frames += demo.n_frames
        shoulders = [demo.index("left_shoulder"), demo.index("right_shoulder")]
        torso = to_torso_frame(demo.select_frames(np.flatnonzero(demo.valid[:, shoulders].all(axis=1))))
        toes_ahead = np.r_[torso.joint("left_foot")[:, 0] - torso.joint("left_ankle")[:, 0],
                           torso.joint("right_foot")[:, 0] - torso.joint("right_ankle")[:, 0]]
        assert np.median(toes_ahead) > 0.0, path
    assert frames == 15809 + 14207 + 1421 + 6618  # the counts in FORMATS.md
    for name in ("combined_actions_filtered.csv", "human_pose.csv"):
        assert load(PAPER_DATA / name).kind == "key_poses"


def test_split_rows_counts_cells_and_locates_the_bad_line(tmp_path) -> None:
    """The shared row splitter of the Kinect v2, MSRC-12 and MSR Action3D readers."""
    from retarget.skeleton.readers._common import split_rows

    f = tmp_path / "rows.txt"
    f.write_text("1 2 3\n\n4 5 6\n7 8\n")
    with pytest.raises(InputError, match="expected 3 numbers, got 2") as err:
        split_rows(f, 3, what="numbers")
    assert (err.value.line, err.value.frame) == (4, 2)  # blank line 2 skipped, third row
    with pytest.raises(InputError) as err:
        split_rows(f, 3, what="numbers", locate=lambda k: {"frame": k // 2, "joint": "ab"[k % 2]})
    assert (err.value.frame, err.value.joint) == (1, "a")
    f.write_text("1,2,3,\n\n4,5,6\n")
    rows, lines = split_rows(f, 3, what="values", split=lambda t: [c for c in t.strip().split(",") if c])
    assert [[float(c) for c in r] for r in rows] == [[1, 2, 3], [4, 5, 6]] and lines == [1, 3]
    np.testing.assert_array_equal(rows.array(), [[1, 2, 3], [4, 5, 6]])  # parsed while read: 8 bytes a value


def test_msrc12_line_with_missing_values_is_located(tmp_path) -> None:
    from retarget.skeleton.readers import load

    f = tmp_path / "P1_1_1_p01.csv"
    good = " ".join(["0"] + ["0.1 0.2 2.0 1"] * 20)
    f.write_text(f"{good}\n{good}\n1 2 3\n")
    with pytest.raises(InputError, match="expected 81 space-separated values") as err:
        load(f, format="msrc12")
    assert (err.value.line, err.value.frame) == (3, 2)
