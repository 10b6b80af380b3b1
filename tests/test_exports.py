"""Exports round-trip through our readers; colliding motions are refused."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from retarget.errors import InputError, UnknownNameError, VerificationError
from retarget.formats.exports import (COMMAND_TOPICS, FORMATS, command_stream, export, read_export, ros_trajectories)
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, QT_PARTS, stock_robot
from retarget.motion.timing import time_motion

ROBOT = stock_robot("v1")


@pytest.fixture(scope="module")
def timed() -> JointPath:
    from retarget.robot import stock_robot

    rng = np.random.default_rng(0)  # head and arm pitch about home: inside the stock limits, clear of the body
    lim = stock_robot("v1").limits
    walk = np.cumsum(rng.normal(0, 0.03, (40, 8)), axis=0) * [1, 1, 1, 0, 0, 1, 0, 0]
    q = np.clip(stock_robot("v1").home.copy() + walk, lim.lower + 0.05, lim.upper - 0.05)
    return time_motion(JointPath(QT_JOINT_NAMES, np.arange(40) / 30, q, source="x"), limits=stock_robot("v1").limits)


# qtrobot-gesture is verified against the robot's own limits: its round trip is in tests/test_gesture.py
@pytest.mark.parametrize("fmt", [f for f in FORMATS if f != "qtrobot-gesture"])
def test_round_trip(fmt: str, timed: JointPath, tmp_path: Path) -> None:
    out = export(ROBOT, timed, fmt, tmp_path / f"m.{fmt}").path
    back = read_export(stock_robot("v1"), out, fmt).reordered(QT_JOINT_NAMES)
    if fmt == "stream":  # resampled at 30 Hz: compare with the motion at the ticks
        ref = np.column_stack([np.interp(back.times, timed.times, timed.positions[:, j]) for j in range(8)])
        np.testing.assert_allclose(back.positions, ref, atol=1e-12)
        assert back.times[-1] == pytest.approx(timed.duration_s)
    else:
        np.testing.assert_allclose(back.times, timed.times, atol=1e-9)
        np.testing.assert_allclose(back.positions, timed.positions, atol=1e-12)


def test_csv_radians_and_header(timed: JointPath, tmp_path: Path) -> None:
    out = export(ROBOT, timed, "csv", tmp_path / "m.csv", units="rad").path
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["time_s"] + [f"{n}_rad" for n in QT_JOINT_NAMES]
    np.testing.assert_allclose(read_export(stock_robot("v1"), out, "csv").positions, timed.positions)
    with pytest.raises(UnknownNameError, match="valid: deg, rad"):
        export(ROBOT, timed, "csv", tmp_path / "x.csv", units="grad")


def test_ros_shape_and_joint_order(timed: JointPath) -> None:
    trajs = ros_trajectories(timed)
    assert list(trajs) == ["head", "right_arm", "left_arm"]
    assert trajs["right_arm"]["joint_names"] == ["RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll"]
    p0, pk = trajs["head"]["points"][0], trajs["head"]["points"][-1]
    assert p0["velocities"] == [0.0, 0.0] and pk["velocities"] == [0.0, 0.0]
    t = pk["time_from_start"]
    assert t["secs"] + 1e-9 * t["nsecs"] == pytest.approx(timed.duration_s, abs=1e-9)
    assert 0 <= t["nsecs"] < 1_000_000_000


def test_command_stream_degrees_and_topics(timed: JointPath) -> None:
    cs = command_stream(timed, rate_hz=20)
    assert np.allclose(np.diff(cs.times[:-1]), 0.05)
    t, msg = next(cs.messages())
    assert t == 0.0 and set(msg) == {"/qt_robot/head_position/command", "/qt_robot/right_arm_position/command",
                                     "/qt_robot/left_arm_position/command"}
    np.testing.assert_allclose(msg[COMMAND_TOPICS["left_arm"]],
                               np.degrees(timed.positions[0, [timed.index(j) for j in QT_PARTS["left_arm"]]]))
    with pytest.raises(InputError, match="rate"):
        command_stream(timed, 0)


def test_colliding_motion_is_refused_unless_forced(timed: JointPath, tmp_path: Path) -> None:
    """The one verdict decides, never a record in the file: a claim of contact in the file is
    ignored, a motion that really enters a margin is refused, and written marked when forced."""
    from retarget.checks.verdict import check

    claims = timed.replace(diagnostics={**timed.diagnostics, "playback": {
        "collision_samples": 3, "first_contact_pair": ["RightHand", "torso"]}})
    assert export(ROBOT, claims, "json", tmp_path / "claims.json").verdict.ok
    bad = timed.replace(positions=np.repeat(_forearm_in_head()[None], timed.n_frames, axis=0))
    line = check(ROBOT, bad).line()
    assert line.startswith("UNSAFE")
    with pytest.raises(VerificationError, match="export refused: " + re.escape(line)):
        export(ROBOT, bad, "json", tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()
    forced = export(ROBOT, bad, "json", tmp_path / "bad.json", force=True)
    assert forced.path.exists() and not forced.verdict.ok
    assert JointPath.load(forced.path).diagnostics["verdict"]["line"] == line  # marked failing


def _forearm_in_head() -> np.ndarray:
    """A pose of the paper's linear mapping of the bundled wave with the forearm through the head."""
    from retarget.checks.playback import check_playback
    from retarget.mapping.linear import retarget_linear
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    sample = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"
    linear = retarget_linear(ROBOT, clean(load(sample)), model=ROBOT.model).reordered(QT_JOINT_NAMES)
    rep = check_playback(linear, ROBOT.collision_model)
    assert rep.min_clearance_m < -0.01
    return linear.positions[int(np.argmin(np.abs(linear.times - rep.min_clearance_time_s)))]


def test_an_existing_file_is_never_replaced_silently(timed: JointPath, tmp_path: Path) -> None:
    target = tmp_path / "m.csv"
    target.write_text("precious")
    with pytest.raises(InputError, match="already exists; pass --overwrite"):
        export(ROBOT, timed, "csv", target)
    assert target.read_text() == "precious"
    assert export(ROBOT, timed, "csv", target, overwrite=True).path.read_text().startswith("time_s")


def test_untimed_motion_cannot_be_streamed(tmp_path: Path) -> None:
    m = JointPath(QT_JOINT_NAMES, [0.0, 1.0], np.zeros((2, 8)))
    with pytest.raises(InputError, match="timed"):
        export(ROBOT, m, "ros", tmp_path / "r.json")
    with pytest.raises(UnknownNameError, match="valid: json, csv, ros, stream"):
        export(ROBOT, m, "bvh", tmp_path / "r.bvh")


def test_bad_csv_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("time_s,HeadYaw_deg\n0.0,1.0\n0.1,abc\n")
    with pytest.raises(InputError, match="line 3"):
        read_export(stock_robot("v1"), p, "csv")
    p.write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="not a retarget.ros-joint-trajectories"):
        read_export(stock_robot("v1"), p, "ros")


@settings(max_examples=25, deadline=None)
@given(q=hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(8)),
                    elements=st.floats(-3.0, 3.0, allow_nan=False)),
       fmt=st.sampled_from(["csv", "ros", "json"]), units=st.sampled_from(["deg", "rad"]))
def test_round_trip_property(q: np.ndarray, fmt: str, units: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    t = np.arange(q.shape[0]) * 0.005
    m = JointPath(QT_JOINT_NAMES, t, q, velocity_limits=np.ones(8), acceleration_limits=np.ones(8))
    # the format, not the safety check, is under test here (arbitrary joint values): force
    out = export(ROBOT, m, fmt, tmp_path_factory.mktemp("rt") / f"m.{fmt}", units=units, force=True).path
    back = read_export(stock_robot("v1"), out, fmt).reordered(QT_JOINT_NAMES)
    np.testing.assert_allclose(back.positions, q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.times, t, atol=1e-9)
