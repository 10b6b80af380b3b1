"""``retarget gestures check`` and ``execute`` on hand-made gesture files: an arm through the head is unsafe."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main

T0 = 1549893042577720547  # a recorder timestamp, ns


def gesture_xml(name: str, right: np.ndarray, left: np.ndarray, rate_hz: float = 20.0) -> str:
    """A gesture of both arms, ``right``/``left`` (K, 3) degrees: ShoulderPitch, ShoulderRoll, ElbowRoll."""
    pts = []
    for k, (r, l) in enumerate(zip(right, left)):
        t = T0 + int(round(k * 1e9 / rate_hz))
        pts.append(f'    <point time="{t}">\n'
                   f"      <LeftElbowRoll>{l[2]:.2f}</LeftElbowRoll><LeftShoulderPitch>{l[0]:.2f}</LeftShoulderPitch>"
                   f"<LeftShoulderRoll>{l[1]:.2f}</LeftShoulderRoll>\n"
                   f"      <RightElbowRoll>{r[2]:.2f}</RightElbowRoll><RightShoulderPitch>{r[0]:.2f}"
                   f"</RightShoulderPitch><RightShoulderRoll>{r[1]:.2f}</RightShoulderRoll>\n    </point>")
    return (f"<gesture>\n  <name>{name}</name>\n  <parts><part>left_arm</part><part>right_arm</part></parts>\n"
            f"  <duration>{(len(pts) - 1) / rate_hz:.2f}</duration>\n  <waypoints count=\"{len(pts)}\">\n"
            + "\n".join(pts) + "\n  </waypoints>\n</gesture>\n")


def bump(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """a -> b -> a with a raised-cosine profile over n points."""
    s = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, n))
    return a + s[:, None] * (b - a)


@pytest.fixture(scope="module")
def gesture_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("gestures")
    (d / "QT").mkdir()
    home_r, home_l = np.array([-90.0, -55.0, -35.0]), np.array([90.0, -55.0, -35.0])
    n = 101  # 5 s at 20 Hz
    # safe: arms swing outward beside the body (roll -55 -> -25 -> -55)
    (d / "QT" / "swing.xml").write_text(gesture_xml("swing", bump(home_r, np.array([-90.0, -25.0, -35.0]), n),
                                                    bump(home_l, np.array([90.0, -25.0, -35.0]), n)))
    # unsafe: right arm raised, then its forearm folds through the head (and back)
    up = np.array([90.0, -10.0, -10.0])
    right = np.vstack([bump(home_r, up, 61)[:31], bump(up, np.array([90.0, -75.0, -90.0]), 61),
                       bump(up, home_r, 61)[30:]])  # 6 s
    (d / "through_head.xml").write_text(gesture_xml("through_head", right, np.tile(home_l, (len(right), 1))))
    return d


def test_check_reports_the_head_collision_and_passes_the_safe_gesture(gesture_dir: Path, tmp_path: Path,
                                                                       capsys) -> None:
    code = main(["gestures", "check", str(gesture_dir), "--json", "--report", str(tmp_path / "rep")])
    assert code == 1
    out = json.loads(capsys.readouterr().out)
    by_name = {g["play_name"]: g for g in out["gestures"]}
    assert set(by_name) == {"QT/swing", "through_head"}
    safe, bad = by_name["QT/swing"], by_name["through_head"]
    assert safe["verdict"] == "safe" and safe["reasons"] == [] and safe["playback"]["collision_samples"] == 0
    assert safe["parts"] == ["left_arm", "right_arm"] and safe["duration_s"] == pytest.approx(5.0)
    assert safe["rate_hz"] == pytest.approx(20.0) and safe["playback"]["max_step_s"] <= 0.005 + 1e-9
    assert bad["verdict"] == "unsafe" and bad["playback"]["collision_samples"] > 0
    pair = bad["playback"]["first_contact_pair"]
    assert "Head" in pair and any(p.startswith("Right") for p in pair)
    assert 1.5 < bad["playback"]["first_contact_time_s"] < bad["duration_s"]
    assert any("self-collision" in r and "Head" in r for r in bad["reasons"])
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "through_head" in md and "clearance_through_head.png" in md
    assert (tmp_path / "rep" / "clearance_through_head.png").stat().st_size > 1000
    assert json.loads((tmp_path / "rep" / "report.json").read_text())["counts"] == {"safe": 1, "unsafe": 1, "error": 0}


def test_execute_reports_colliding_samples_and_the_first_contact(gesture_dir: Path, capsys) -> None:
    # exit 1: this sharp fixture is also faster than the profile's limits (execute says so, docs/safety.md)
    assert main(["execute", str(gesture_dir / "through_head.xml"), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["collision_samples"] > 0
    assert "Head" in out["playback"]["first_contact_pair"]
    assert set(out["observed_joints"]) == {"RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll",
                                           "LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll"}


def test_too_fast_and_out_of_limit_gestures_are_unsafe(tmp_path: Path, capsys) -> None:
    home_r, home_l = np.array([-90.0, -55.0, -35.0]), np.array([90.0, -55.0, -35.0])
    fast = bump(home_r, np.array([-90.0, -5.0, -35.0]), 11)  # 50 deg in 0.25 s
    (tmp_path / "fast.xml").write_text(gesture_xml("fast", fast, np.tile(home_l, (11, 1))))
    over = np.tile(home_r, (5, 1))
    over[2, 2] = -100.0  # elbow beyond -90
    (tmp_path / "over.xml").write_text(gesture_xml("over", over, np.tile(home_l, (5, 1)), rate_hz=2))
    (tmp_path / "broken.xml").write_text("<gesture><name>x</name></gesture>")
    assert main(["gestures", "check", str(tmp_path), "--json"]) == 1
    res = {g["play_name"]: g for g in json.loads(capsys.readouterr().out)["gestures"]}
    assert res["fast"]["verdict"] == "unsafe" and res["fast"]["velocity"]["max_ratio"] > 1
    assert res["fast"]["velocity"]["joint"] == "RightShoulderRoll"
    v = res["over"]["limit_violations"]
    assert v and v[0]["joint"] == "RightElbowRoll" and v[0]["max_excess_deg"] == pytest.approx(10.0, abs=0.01)
    assert res["broken"]["verdict"] == "error" and "broken.xml" in res["broken"]["reasons"][0]
    assert main(["gestures", "check", str(tmp_path / "fast.xml")]) == 1
    assert "UNSAFE" in capsys.readouterr().out


def test_execute_text_names_the_first_contact(tmp_path: Path, capsys) -> None:
    home_l = np.array([90.0, -55.0, -35.0])
    right = bump(np.array([90.0, -10.0, -10.0]), np.array([90.0, -75.0, -90.0]), 41)  # 2 s, folds into the head
    (tmp_path / "fold.xml").write_text(gesture_xml("fold", right, np.tile(home_l, (41, 1))))
    # exit 1: the fold is also about 2x faster than the profile allows (execute says so, docs/safety.md)
    assert main(["execute", str(tmp_path / "fold.xml"), "--start", "current"]) == 1
    text = capsys.readouterr().out
    assert " 0 colliding samples" not in text and "first contact" in text and "Head" in text
