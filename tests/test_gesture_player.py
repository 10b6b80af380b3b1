"""Gestures as the real player plays them and the real recorder writes them (issue 22).

LuxAI's files: the declaration, a folder in ``<name>``, two decimals, 0.1 deg readings at the
recorder's uneven spacing; the player's timed moves; its own move from home to the first point.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from retarget.errors import InputError
from retarget.formats.gesture_check import check_gesture, shortest_straight_move_s
from retarget.formats.gesture_export import export_gesture, player_rates, player_times
from retarget.formats.qtrobot_gesture import parse, qualified_name, read_gesture
from retarget.motion.path import JointPath
from retarget.motion.timing import time_motion
from retarget.robot import QT_JOINT_NAMES, stock_robot

ROBOT = stock_robot("v1")
DECL = '<?xml version="1.0" encoding="utf-8" standalone="yes" ?>\n'


def bye_xml(both_arms: bool) -> str:
    """The two published points of LuxAI's stock QT/bye, as excerpted (FAQ: both arms; docs: right arm)."""
    right = [(-31.90, -88.60, -59.30), (-30.60, -88.60, -60.60)]
    left = [(-33.50, 89.90, -62.90), (-33.50, 89.90, -64.80)]
    times = (1558971402671926152, 1558971402704626777)
    pts = []
    for k, t in enumerate(times):
        r = right[k]
        joints = (f"<RightElbowRoll>{r[0]:.2f}</RightElbowRoll><RightShoulderPitch>{r[1]:.2f}</RightShoulderPitch>"
                  f"<RightShoulderRoll>{r[2]:.2f}</RightShoulderRoll>")
        if both_arms:
            lf = left[k]
            joints = (f"<LeftElbowRoll>{lf[0]:.2f}</LeftElbowRoll><LeftShoulderPitch>{lf[1]:.2f}</LeftShoulderPitch>"
                      f"<LeftShoulderRoll>{lf[2]:.2f}</LeftShoulderRoll>") + joints
        pts.append(f'<point time="{t}">{joints}</point>')
    parts = "<part>left_arm</part><part>right_arm</part>" if both_arms else "<part>right_arm</part>"
    return (DECL + f"<gesture><name>QT/bye</name><parts>{parts}</parts><duration>5.54</duration>"
            f'<waypoints count="2">{"".join(pts)}</waypoints></gesture>\n')


def head_xml(name: str, times_s: np.ndarray, pitch_deg: np.ndarray) -> str:
    pts = "".join(f'<point time="{1_000_000_000 + int(round(t * 1e9))}"><HeadPitch>{p:.2f}</HeadPitch>'
                  f"<HeadYaw>0.00</HeadYaw></point>" for t, p in zip(times_s, pitch_deg))
    return (DECL + f"<gesture><name>QT/{name}</name><parts><part>head</part></parts>"
            f"<duration>{times_s[-1] - times_s[0]:.2f}</duration>"
            f'<waypoints count="{len(times_s)}">{pts}</waypoints></gesture>\n')


@pytest.mark.parametrize("both_arms", [True, False])
def test_stock_bye_reads_with_its_declaration_and_folder_and_checks_safe(tmp_path: Path, both_arms: bool) -> None:
    path = tmp_path / "QT" / "bye.xml"
    path.parent.mkdir()
    path.write_text(bye_xml(both_arms))
    g = read_gesture(path)
    assert g.name == "QT/bye" and len(g.times_ns) == 2
    res = check_gesture(ROBOT, path, play_name="QT/bye")
    assert res.verdict == "safe", res.reasons
    assert res.playback["margin_violation_samples"] == 0 and res.playback["min_clearance_m"] >= 0.0
    assert res.velocity["max_ratio"] < 1.0  # 1.9 deg in 32.7 ms = 58 deg/s, under the 60 deg/s estimate


def _recorder_times(n: int) -> np.ndarray:
    """Points at QT/bye's first spacing, 32.7 ms (even: both player models agree on it)."""
    return np.arange(n) * 0.0327


def test_a_recorded_gesture_with_tenth_of_a_degree_steps_passes(tmp_path: Path) -> None:
    """A slow nod read to 0.1 deg: its divided differences exceed HeadPitch's acceleration limit on
    the rounding alone; the check, robust to the robot's reading quantum, calls it safe."""
    t = _recorder_times(97)
    pitch = np.round(3.0 * np.sin(2 * np.pi * 0.25 * t), 1)  # one decimal, as recorded
    path = tmp_path / "nod.xml"
    path.write_text(head_xml("nod", t, pitch))
    res = check_gesture(ROBOT, path)
    assert res.acceleration["raw_max_ratio"] > 1.0
    assert res.verdict == "safe", res.reasons
    assert res.acceleration["max_ratio"] <= 1.0


def test_a_genuinely_too_fast_recorded_gesture_fails(tmp_path: Path) -> None:
    t = _recorder_times(40)
    pitch = np.round(np.clip(0.5 * 150.0 * t ** 2, None, 20.0), 1)  # 3x HeadPitch's 50 deg/s^2, then held
    path = tmp_path / "jerk.xml"
    path.write_text(head_xml("jerk", t, pitch))
    res = check_gesture(ROBOT, path)
    assert res.verdict == "unsafe"
    assert res.acceleration["max_ratio"] > 2.0 and res.acceleration["joint"] == "HeadPitch"
    assert any("acceleration" in r and "HeadPitch" in r for r in res.reasons)


def test_timed_moves_pair_each_point_with_its_own_duration() -> None:
    np.testing.assert_allclose(player_times(np.array([0.0, 0.2, 0.25, 0.45]), "timed moves"), [0.0, 0.05, 0.25, 0.45])
    np.testing.assert_allclose(player_times(np.array([0.0, 0.2, 0.25]), "linear"), [0.0, 0.2, 0.25])
    # uneven spacing: 6 deg over 0.2 s is 30 deg/s linearly, but the timed move to it lasts 0.05 s
    t = np.array([0.0, 0.2, 0.25, 0.45, 0.65])
    q = np.radians(np.array([[0.0], [6.0], [6.0], [6.0], [6.0]]))
    rates = player_rates(t, q, ("RightShoulderRoll",), ROBOT.limits, math.radians(0.01))
    assert rates.velocity_model == "timed moves"
    assert rates.max_velocity_ratio == pytest.approx((6.0 - 0.01) / 0.05 / 60.0, rel=1e-3)


def test_an_uneven_gesture_fast_only_as_timed_moves_is_unsafe(tmp_path: Path) -> None:
    t = np.array([0.0, 0.4, 0.45, 0.85, 1.25, 1.65])
    pitch = np.array([0.0, 6.0, 6.0, 6.0, 6.0, 6.0])  # 15 deg/s linearly; 120 deg/s as timed moves
    path = tmp_path / "uneven.xml"
    path.write_text(head_xml("uneven", t, pitch))
    res = check_gesture(ROBOT, path)
    assert res.verdict == "unsafe" and res.velocity["model"] == "timed moves"
    assert any("velocity" in r and "timed moves" in r for r in res.reasons)


def test_the_players_first_move_from_home_is_noted_with_its_shortest_duration(tmp_path: Path) -> None:
    t = np.arange(10) * 0.05
    path = tmp_path / "look_down.xml"
    path.write_text(head_xml("look_down", t, np.full(10, 20.0)))
    res = check_gesture(ROBOT, path)
    # HeadPitch 0 -> 20 deg at 20 deg/s and 50 deg/s^2: 20/20 + 20/50 = 1.4 s (trapezoid)
    assert res.verdict == "safe" and any("initial delay" in n and "1.40 s" in n for n in res.notes)


def test_shortest_straight_move_known_answers() -> None:
    v, a = np.array([1.0, 1.0]), np.array([2.0, 2.0])
    assert shortest_straight_move_s(np.zeros(2), np.array([0.2, 0.0]), v, a) == pytest.approx(2 * math.sqrt(0.1))
    assert shortest_straight_move_s(np.zeros(2), np.array([2.0, -1.0]), v, a) == pytest.approx(2.0 + 0.5)


def test_export_writes_a_folder_name_two_decimals_and_begins_at_home(tmp_path: Path) -> None:
    """A motion that starts away from home gets a planned move from home first: the player's own
    first move (from where the robot rests) is then nil; values are written with two decimals and
    the checks ran on them."""
    home = np.asarray(ROBOT.home, dtype=float)
    away = home.copy()
    away[QT_JOINT_NAMES.index("RightShoulderPitch")] += 0.8
    q = np.vstack([away, away + np.r_[0, 0, 0.3, 0, 0, 0, 0, 0], away])
    timed = time_motion(JointPath(QT_JOINT_NAMES, np.arange(3.0), q), policy="demonstrated", limits=stock_robot("v1").limits)
    res = export_gesture(ROBOT, timed, tmp_path / "wave.xml", name="demo/wave", start_ns=1)
    assert res.check.ok and res.lead_in_s > 0.5 and res.name == "demo/wave"
    text = (tmp_path / "wave.xml").read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8" standalone="yes"?>')
    g = parse(text.encode())
    assert g.name == "demo/wave"
    first = dict(zip(g.joint_names, g.readings_deg[0]))
    for j, value in first.items():
        assert value == pytest.approx(math.degrees(home[QT_JOINT_NAMES.index(j)]), abs=0.005)
    assert np.array_equal(g.readings_deg, np.round(g.readings_deg, 2))
    assert check_gesture(ROBOT, tmp_path / "wave.xml").verdict == "safe"


@pytest.mark.parametrize("name, full", [("wave", "retarget/wave"), ("QT/bye", "QT/bye"), ("a/b/c", "a/b/c")])
def test_names_get_a_folder(name: str, full: str) -> None:
    assert qualified_name(name) == full


@pytest.mark.parametrize("bad", ["", "/x", "x/", "../x", "a/./b", "a<b", "a\\b"])
def test_bad_names_are_refused(bad: str) -> None:
    with pytest.raises(InputError, match="gesture name"):
        qualified_name(bad)


def test_a_motion_at_its_acceleration_limit_exports_through_the_one_verdict(tmp_path: Path) -> None:
    """exports.export re-judges the file as written (two decimals) allowing for that rounding: a
    motion timed at its acceleration limit still exports, and the verdict is of the written points."""
    from retarget.formats.exports import export

    home = np.asarray(ROBOT.home, dtype=float)
    q = np.tile(home, (3, 1))
    q[1, QT_JOINT_NAMES.index("RightShoulderPitch")] -= 1.0
    timed = time_motion(JointPath(QT_JOINT_NAMES, np.arange(3.0), q), policy="optimal", limits=stock_robot("v1").limits)
    done = export(ROBOT, timed, "qtrobot-gesture", tmp_path / "reach.xml")
    assert done.verdict.ok and done.verdict.max_acceleration_ratio <= 1.0 + 1e-3
    g = read_gesture(done.path)
    assert g.name == "retarget/reach" and np.array_equal(g.readings_deg, np.round(g.readings_deg, 2))


def test_gestures_check_cli_passes_the_recorded_nod_and_fails_the_jerk(tmp_path: Path, capsys) -> None:
    from retarget.cli.main import main

    t = _recorder_times(97)
    (tmp_path / "ok").mkdir()
    (tmp_path / "ok" / "nod.xml").write_text(head_xml("nod", t, np.round(3.0 * np.sin(2 * np.pi * 0.25 * t), 1)))
    assert main(["gestures", "check", str(tmp_path / "ok")]) == 0
    assert "nod: SAFE" in capsys.readouterr().out
    (tmp_path / "bad").mkdir()
    fast = np.round(np.clip(0.5 * 150.0 * t[:40] ** 2, None, 20.0), 1)
    (tmp_path / "bad" / "jerk.xml").write_text(head_xml("jerk", t[:40], fast))
    assert main(["gestures", "check", str(tmp_path / "bad")]) == 1
    out = capsys.readouterr().out
    assert "jerk: UNSAFE" in out and "acceleration" in out
