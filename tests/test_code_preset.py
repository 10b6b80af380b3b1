"""The ``code`` preset against an independent port of the authors' code (natalialqp/SBDL).

The port below follows the description in QTROBOT_FACTS.md section 3 (``calculate_all_angles`` +
``transform_ranges``) and reads the authors' key-pose CSV cells itself, in their own camera axes
(x away from the camera, y the robot's left, z up), so it shares no reader or frame code with
the project.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from conftest import PAPER_DATA
from retarget.mapping.angles import sbdl_angles
from retarget.mapping.linear import get_preset, map_angles, retarget_linear
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.skeleton.demonstration import Demonstration

KEY_POSES = PAPER_DATA / "combined_actions_filtered.csv"
needs_paper = pytest.mark.skipif(not KEY_POSES.exists(), reason=f"paper data not found at {PAPER_DATA}")

#: transform_ranges: skeleton range -> robot range, degrees
RANGES = {"neck_pitch": ((110.0, 265.0), (-15.0, 25.0)), "elbow": ((37.4, 175.7), (-77.0, -8.0)),
          "shoulder_right": ((-140.0, 140.0), (-120.0, 120.0)),
          "shoulder_left": ((-140.0, 140.0), (120.0, -120.0)), "shoulder_roll": ((0.0, 90.0), (-80.0, -20.0))}


def _angle(a, b) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b))))))


def _roll_pitch(elbow, shoulder, hand) -> tuple[float, float]:
    v = elbow - shoulder
    roll = abs(math.degrees(math.atan(v[1] / v[2])))
    if v[2] < 0 and v[0] > 0 and v[1] != 0:
        pitch = math.degrees(math.atan2(v[0], v[2])) - 270
    else:
        pitch = 90 + math.degrees(math.atan2(v[0], v[2]))
    return roll, (-pitch if hand[2] > shoulder[2] else pitch)


def _transform(name: str, x: float) -> float:
    (s0, s1), (r0, r1) = RANGES[name]
    x = min(max(x, min(s0, s1)), max(s0, s1))
    return (x - s0) * (r1 - r0) / (s1 - s0) + r0


def port(row: dict[str, str]) -> dict[str, float]:
    """One key-pose row -> the robot angles (deg) the authors' code sends, by robot joint name."""
    p = {k: np.array([float(t) for t in row[k].strip("[] ").split()][:3]) for k in row if k.startswith("JOINT_")}
    rr, rp = _roll_pitch(p["JOINT_RIGHT_ELBOW"], p["JOINT_RIGHT_SHOULDER"], p["JOINT_RIGHT_HAND"])
    lr, lp = _roll_pitch(p["JOINT_LEFT_ELBOW"], p["JOINT_LEFT_SHOULDER"], p["JOINT_LEFT_HAND"])
    neck = _angle(p["JOINT_HEAD"] - p["JOINT_NECK"], p["JOINT_LEFT_COLLAR"] - p["JOINT_NECK"])
    re = _angle(p["JOINT_RIGHT_SHOULDER"] - p["JOINT_RIGHT_ELBOW"], p["JOINT_RIGHT_HAND"] - p["JOINT_RIGHT_ELBOW"])
    le = _angle(p["JOINT_LEFT_SHOULDER"] - p["JOINT_LEFT_ELBOW"], p["JOINT_LEFT_HAND"] - p["JOINT_LEFT_ELBOW"])
    return {"HeadYaw": 0.0, "HeadPitch": _transform("neck_pitch", neck),
            "RightShoulderPitch": _transform("shoulder_right", rp), "RightShoulderRoll": _transform("shoulder_roll", rr),
            "RightElbowRoll": _transform("elbow", re), "LeftShoulderPitch": _transform("shoulder_left", lp),
            "LeftShoulderRoll": _transform("shoulder_roll", lr), "LeftElbowRoll": _transform("elbow", le)}


@needs_paper
def test_code_preset_equals_the_authors_code_on_their_key_poses() -> None:
    from retarget.skeleton.readers import load

    with KEY_POSES.open(newline="") as f:
        rows = list(csv.DictReader(f))
    expected = np.array([[port(r)[j] for j in QT_JOINT_NAMES] for r in rows])
    demo = load(KEY_POSES)
    assert demo.n_frames == len(rows) == 257
    preset = get_preset("code")
    lim = stock_robot("v1").limits
    # before the robot's joint limits: the authors' numbers exactly
    q, _ = map_angles(sbdl_angles(demo), preset, lower=np.full(8, -np.inf), upper=np.full(8, np.inf))
    np.testing.assert_allclose(np.degrees(q), expected, atol=0.01)
    # what the robot is sent: the same, within its limits
    path = retarget_linear(stock_robot("v1"), demo, preset="code")
    assert path.diagnostics["angles"] == "sbdl" and path.diagnostics["frame"].startswith("camera")
    np.testing.assert_allclose(np.degrees(path.positions),
                               np.clip(expected, np.degrees(lim.lower), np.degrees(lim.upper)), atol=0.01)
    # the pitch is negated whenever the hand is above the shoulder: several key poses do that
    assert np.any(np.abs(expected[:, QT_JOINT_NAMES.index("RightShoulderPitch")]) > 0)


def _one_pose(points_camera: dict[str, tuple[float, float, float]]) -> Demonstration:
    """A one-frame performer-frame demonstration from points in the authors' camera axes."""
    names = tuple(points_camera)
    P = np.array([points_camera[n] for n in names], float) * np.array([-1.0, -1.0, 1.0])  # camera -> performer
    return Demonstration(positions=P[None], joint_names=names, times=np.zeros(1), valid=np.ones((1, len(names)), bool),
                         confidence=np.ones((1, len(names))), source="pose")


def _pose(r_elbow, r_hand, l_elbow=(2.0, -0.2, 0.0), l_hand=(2.0, -0.2, -0.3)) -> Demonstration:
    return _one_pose({"head": (2.0, 0.0, 0.45), "neck": (2.0, 0.0, 0.3), "left_collar": (2.0, 0.0, 0.2),
                      "collar": (2.0, 0.0, 0.2), "torso": (2.0, 0.0, 0.0), "pelvis": (2.0, 0.0, -0.3),
                      "right_shoulder": (2.0, 0.2, 0.2), "right_elbow": r_elbow, "right_hand": r_hand,
                      "left_shoulder": (2.0, -0.2, 0.2), "left_elbow": l_elbow, "left_hand": l_hand})


def test_code_angles_known_answers() -> None:
    # right upper arm forward and down toward the camera, v = (-0.18, 0, -0.24) = 0.3 (-0.6, 0, -0.8);
    # forearm straight on: roll |atan(0 / -0.24)| = 0, pitch 90 + atan2(-0.6, -0.8) = -53.130 deg
    # (hand below the shoulder: not negated), elbow 180 deg; head straight over the neck: 180 deg
    a = sbdl_angles(_pose(r_elbow=(1.82, 0.2, -0.04), r_hand=(1.64, 0.2, -0.28)))
    assert a.column("RSR")[0] == pytest.approx(0.0, abs=1e-9)
    assert a.column("RSP")[0] == pytest.approx(90.0 + math.degrees(math.atan2(-0.6, -0.8)), abs=1e-9)
    assert a.column("RE")[0] == pytest.approx(180.0, abs=1e-4)  # acos near -1
    assert a.column("HP")[0] == pytest.approx(180.0, abs=1e-9)
    q = retarget_linear(stock_robot("v1"), _pose(r_elbow=(1.82, 0.2, -0.04), r_hand=(1.64, 0.2, -0.28)), preset="code")
    deg = dict(zip(QT_JOINT_NAMES, np.degrees(q.positions[0])))
    assert deg["RightShoulderPitch"] == pytest.approx((-53.130102 + 140) * 240 / 280 - 120, abs=1e-4)
    assert deg["RightElbowRoll"] == pytest.approx(-8.0, abs=1e-9)  # 180 clamped to 175.7 -> -8
    assert deg["HeadPitch"] == pytest.approx((180 - 110) * 40 / 155 - 15, abs=1e-9)
    # the same upper arm with the hand raised above the shoulder: the pitch flips sign
    up = sbdl_angles(_pose(r_elbow=(1.82, 0.2, -0.04), r_hand=(1.82, 0.2, 0.3)))
    assert up.column("RSP")[0] == pytest.approx(-a.column("RSP")[0], abs=1e-9)
    # arm sideways-down in the frontal plane, v = (0, 0.3, -0.3) (robot's left = performer's right):
    # roll |atan(0.3 / -0.3)| = 45; pitch 90 + atan2(0, -0.3) = 270 deg
    side = sbdl_angles(_pose(r_elbow=(2.0, 0.5, -0.1), r_hand=(2.0, 0.7, -0.3)))
    assert side.column("RSR")[0] == pytest.approx(45.0, abs=1e-9)
    assert side.column("RSP")[0] == pytest.approx(270.0, abs=1e-9)
    # folded branch: v_z < 0, v_x > 0 (elbow away from the camera), v_y != 0
    back = sbdl_angles(_pose(r_elbow=(2.1, 0.25, -0.1), r_hand=(2.2, 0.3, -0.3)))
    assert back.column("RSP")[0] == pytest.approx(math.degrees(math.atan2(0.1, -0.3)) - 270.0, abs=1e-9)


def test_code_preset_is_not_torso_frame() -> None:
    """Their angles use the camera axes: a performer turned away from the camera changes them."""
    demo = _pose(r_elbow=(1.82, 0.2, -0.04), r_hand=(1.64, 0.2, -0.28))
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = demo.replace(positions=demo.positions @ Rz.T)
    a, b = sbdl_angles(demo), sbdl_angles(turned)
    assert abs(a.column("RSR")[0] - b.column("RSR")[0]) > 10.0
    assert abs(a.column("RSP")[0] - b.column("RSP")[0]) > 3.0
    from retarget.mapping.angles import human_angles  # Table I's angles: torso frame, turn-invariant

    np.testing.assert_allclose(human_angles(turned).values, human_angles(demo).values, atol=1e-5)
    assert b.column("RE")[0] == pytest.approx(a.column("RE")[0])
