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
    with pytest.raises(InputError, match="shape"):
        load(write(tmp_path, "d.skel.json", '{"format": "retarget.skeleton", "version": 1, '
                   '"joint_names": ["head"], "times": [0], "positions": [[1, 2, 3]], '
                   '"valid": [[true]], "confidence": [[1]]}'))
