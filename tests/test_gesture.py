"""QTrobot gesture XML: export round trip, format validity, calibration, import by every motion command."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main
from retarget.errors import InputError, VerificationError
from retarget.formats.exports import export, read_export
from retarget.formats.gesture_export import export_gesture
from retarget.motion.path import JointPath, load_robot_motion
from retarget.formats.qtrobot_gesture import parse
from retarget.robot import QT_JOINT_NAMES, QT_PARTS, Robot, RobotProfile, description_dir, stock_robot
from retarget.motion.timing import time_motion
from retarget.robot import stock_robot

HOME = np.asarray(stock_robot("v1").home.copy(), dtype=float)


def right_arm_motion() -> JointPath:
    """Home -> right arm forward and out -> home, head turning a little; left arm still at home."""
    q = np.tile(HOME, (5, 1))
    q[1:4, QT_JOINT_NAMES.index("RightShoulderPitch")] += [-0.6, -1.2, -0.6]
    q[2, QT_JOINT_NAMES.index("RightShoulderRoll")] += 0.3
    q[2, QT_JOINT_NAMES.index("HeadYaw")] += 0.3
    return JointPath(QT_JOINT_NAMES, np.arange(5.0), q, method="linear", source="test")


@pytest.fixture(scope="module")
def timed() -> JointPath:
    return time_motion(right_arm_motion(), policy="demonstrated", limits=stock_robot("v1").limits)


def play_back(gesture: JointPath, times: np.ndarray) -> np.ndarray:
    """The gesture player's linear interpolation of the points at ``times`` (QT_JOINT_NAMES order)."""
    g = gesture.reordered(QT_JOINT_NAMES)
    return np.column_stack([np.interp(times, g.times, g.positions[:, j]) for j in range(8)])


def test_round_trip_within_half_a_degree_and_one_sample(timed: JointPath, tmp_path: Path) -> None:
    res = export_gesture(stock_robot("v1"), timed, tmp_path / "reach.xml", start_ns=1549893042577720547)
    assert res.check.ok and res.check.rate_hz == 20.0
    back = JointPath.load(res.path, stock_robot("v1"))
    err = np.degrees(np.abs(play_back(back, timed.times - timed.times[0]) - timed.reordered(QT_JOINT_NAMES).positions))
    assert err.max() <= 0.5
    assert abs(back.duration_s - timed.duration_s) <= 1 / 20
    assert back.is_timed and back.method == "qtrobot-gesture"
    assert set(back.diagnostics["observed_joints"]) == set(QT_PARTS["head"] + QT_PARTS["right_arm"])


def test_written_xml_follows_the_published_layout(timed: JointPath, tmp_path: Path) -> None:
    """As LuxAI's files: the declaration, a folder-qualified name, two decimals everywhere."""
    out = export(stock_robot("v1"), timed, "qtrobot-gesture", tmp_path / "reach.xml", gesture_name="reach").path
    text = out.read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n<gesture>')
    root = ET.fromstring(text.encode())
    assert root.tag == "gesture" and [c.tag for c in root] == ["name", "parts", "duration", "waypoints"]
    assert root.findtext("name") == "retarget/reach"
    assert re.fullmatch(r"\d+\.\d\d", root.findtext("duration"))
    assert all(re.fullmatch(r"-?\d+\.\d\d", el.text) for p in root.find("waypoints") for el in p)
    parts = [p.text for p in root.find("parts")]
    assert parts == ["head", "right_arm"]  # the left arm stays at home: not listed
    points = root.find("waypoints").findall("point")
    # evenly spaced at 20 Hz, the last tick the first at or after the motion's end
    assert int(root.find("waypoints").get("count")) == len(points) == math.ceil(timed.duration_s * 20 - 1e-9) + 1
    t = np.array([int(p.get("time")) for p in points])
    assert np.all(np.diff(t) > 0)
    assert float(root.findtext("duration")) == pytest.approx((t[-1] - t[0]) * 1e-9, abs=1e-3)
    allowed = sorted(QT_PARTS["head"] + QT_PARTS["right_arm"])
    for p in points:
        assert sorted(el.tag for el in p) == allowed
        values = [float(el.text) for el in p]
        assert all(abs(v) <= 140.0 for v in values)  # degrees (radians would all be < 2.5)
    first = {el.tag: float(el.text) for el in points[0]}
    assert first["RightShoulderPitch"] == pytest.approx(math.degrees(HOME[2]), abs=0.006)
    assert first["RightElbowRoll"] == pytest.approx(math.degrees(HOME[4]), abs=0.006)


def test_calibration_offsets_are_applied_both_ways(timed: JointPath, tmp_path: Path) -> None:
    cal = tmp_path / "cal.yaml"
    cal.write_text("units: degrees\njoints:\n  RightShoulderRoll: {zero_offset: -2.0}\n  HeadYaw: {zero_offset: 1.5}\n")
    calibrated = Robot(RobotProfile(calibration=str(cal)))
    out = export_gesture(calibrated, timed, tmp_path / "c.xml").path
    back = JointPath.load(out, calibrated)
    plain = export_gesture(stock_robot("v1"), timed, tmp_path / "p.xml").path
    a, b = parse(out.read_bytes()), parse(plain.read_bytes())
    j = a.joint_names.index("RightShoulderRoll")
    np.testing.assert_allclose(a.readings_deg[:, j] - b.readings_deg[:, j], -2.0, atol=0.011)
    j = a.joint_names.index("HeadYaw")
    np.testing.assert_allclose(a.readings_deg[:, j] - b.readings_deg[:, j], 1.5, atol=0.011)
    # read under the same calibration: model angles again
    assert np.degrees(np.abs(play_back(back, timed.times - timed.times[0]) - timed.positions)).max() <= 0.5


def test_library_export_and_gestures_export_cli(timed: JointPath, tmp_path: Path, capsys) -> None:
    timed.save(tmp_path / "t.json")
    lib = str(tmp_path / "lib")
    assert main(["library", "--library", lib, "add", "reach", str(tmp_path / "t.json")]) == 0
    assert main(["library", "--library", lib, "export", "reach", "--format", "qtrobot-gesture",
                 "--out", str(tmp_path / "reach.xml")]) == 0
    assert parse((tmp_path / "reach.xml").read_bytes()).name == "retarget/reach"
    assert main(["gestures", "export", str(tmp_path / "t.json"), "--out", str(tmp_path / "g.xml"),
                 "--rate", "10", "--json"]) == 0
    out = capsys.readouterr().out
    res = json.loads(out[out.index("{"):])
    assert res["name"] == "retarget/g" and res["rate_hz"] >= 10 and res["failures"] == []
    g = parse((tmp_path / "g.xml").read_bytes())
    assert len(g.times_ns) == math.ceil(timed.duration_s * res["rate_hz"] - 1e-9) + 1
    # a gesture file goes wherever a motion goes: library add, time, author
    assert main(["library", "--library", lib, "add", "from_xml", str(tmp_path / "g.xml")]) == 0
    assert main(["time", str(tmp_path / "g.xml"), "--out", str(tmp_path / "re.json"), "--no-collision-check"]) == 0
    assert main(["author", "trim", str(tmp_path / "g.xml"), "--start", "1", "--end", "3",
                 "--out", str(tmp_path / "part.json")]) == 0
    assert read_export(stock_robot("v1"), tmp_path / "g.xml", "qtrobot-gesture").n_frames == len(g.times_ns)


def test_a_motion_timed_at_its_acceleration_limit_exports_at_20_hz(tmp_path: Path) -> None:
    """Optimal timing runs at the acceleration limit: the written (rounded) points must not exceed it."""
    timed = time_motion(right_arm_motion(), policy="optimal", limits=stock_robot("v1").limits)
    assert timed.diagnostics["timing"]["check"]["max_acceleration_ratio"] > 0.99
    res = export_gesture(stock_robot("v1"), timed, tmp_path / "fast.xml")
    assert res.tried_rates_hz == (20.0,) and res.check.ok and res.decimals == 2
    assert res.check.max_acceleration_ratio <= 1.001
    # the check is of what was written: the file's rounded points, read back, give the same peaks
    from retarget.formats.gesture_export import player_rates

    back = JointPath.load(res.path, stock_robot("v1"))
    again = player_rates(back.times, back.positions, back.joint_names, stock_robot("v1").limits, math.radians(0.01))
    assert again.max_acceleration_ratio == pytest.approx(res.check.max_acceleration_ratio, rel=1e-6)
    assert again.acceleration["raw_max_ratio"] > 1.001  # rounding to 0.01 deg alone, which the check allows for


def test_coarse_points_that_deviate_raise_the_rate(tmp_path: Path) -> None:
    """Points at 0.5 Hz cut the trajectory's corners; the export doubles the rate until they follow it."""
    timed = time_motion(right_arm_motion(), policy="demonstrated", limits=stock_robot("v1").limits)
    res = export_gesture(stock_robot("v1"), timed, tmp_path / "slow.xml", rate_hz=0.5, tolerance_deg=0.25)
    assert res.check.ok and res.tried_rates_hz[0] == 0.5 and res.check.rate_hz > 0.5
    assert res.check.max_deviation_deg <= 0.25


def colliding_timed() -> JointPath:
    q = np.tile(HOME, (2, 1))
    q[1, 2:5] = np.radians([90.0, -75.0, -90.0])  # right hand inside the head
    return time_motion(JointPath(QT_JOINT_NAMES, np.arange(2.0), q, method="linear"), policy="optimal", limits=stock_robot("v1").limits)


def test_colliding_motion_is_refused_unless_forced(tmp_path: Path) -> None:
    from retarget.robot import stock_robot

    timed, cm = colliding_timed(), stock_robot("v1").collision_model
    with pytest.raises(VerificationError, match="export refused: UNSAFE .* inside its .* margin"):
        export(stock_robot("v1"), timed, "qtrobot-gesture", tmp_path / "x.xml")
    assert not (tmp_path / "x.xml").exists()
    with pytest.raises(VerificationError, match="collide"):
        export_gesture(stock_robot("v1"), timed, tmp_path / "y.xml", collision_model=cm)
    assert not (tmp_path / "y.xml").exists()
    res = export_gesture(stock_robot("v1"), timed, tmp_path / "z.xml", force=True, collision_model=cm)
    assert res.forced and res.check.rate_hz == 20.0 and res.check.playback["collision_samples"] > 0


def test_untimed_motion_and_missing_joints_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="timed"):
        export_gesture(stock_robot("v1"), right_arm_motion(), tmp_path / "u.xml")
    with pytest.raises(InputError, match="rate"):
        export_gesture(stock_robot("v1"), time_motion(right_arm_motion(), limits=stock_robot("v1").limits), tmp_path / "u.xml", rate_hz=0)


def test_gesture_import_holds_home_for_unlisted_parts(tmp_path: Path) -> None:
    p = tmp_path / "head.xml"
    p.write_text("<gesture><name>nod</name><parts><part>head</part></parts><duration>0.1</duration>"
                 "<waypoints count=\"3\">"
                 + "".join(f"<point time=\"{1000 + k * 50_000_000}\"><HeadYaw>0</HeadYaw><HeadPitch>{k}</HeadPitch>"
                           "</point>" for k in range(3)) + "</waypoints></gesture>")
    m = load_robot_motion(p, robot=stock_robot("v1"))
    assert m.joint_names == QT_JOINT_NAMES
    np.testing.assert_allclose(m.times, [0.0, 0.05, 0.1])
    np.testing.assert_allclose(m.positions[:, 2:], np.tile(HOME[2:], (3, 1)))
    np.testing.assert_allclose(np.degrees(m.column("HeadPitch")), [0, 1, 2])
    assert (description_dir() / "qtrobot.urdf").exists()


def test_view_and_play_take_a_gesture(tmp_path: Path, capsys) -> None:
    p = tmp_path / "nod.xml"
    p.write_text("<gesture><name>nod</name><parts><part>head</part></parts><duration>0.5</duration>"
                 "<waypoints count=\"11\">"
                 + "".join(f"<point time=\"{k * 50_000_000}\"><HeadYaw>0</HeadYaw><HeadPitch>{k}</HeadPitch></point>"
                           for k in range(11)) + "</waypoints></gesture>")
    assert main(["view", str(p), "--html", str(tmp_path / "v.html")]) == 0
    assert (tmp_path / "v.html").stat().st_size > 1000
    assert main(["play", str(p), "--robot", "sim", "--dry-run", str(tmp_path / "o.json")]) == 0
    assert "dry run written" in capsys.readouterr().out
