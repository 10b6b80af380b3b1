"""Transitions keep the motion's provenance: source recording and mapping diagnostics."""

from __future__ import annotations

import numpy as np

from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import concatenate, time_motion
from retarget.motion.transitions import transition, with_transitions


def _timed() -> JointPath:
    h = np.asarray(stock_robot("v1").home.copy(), float)
    q = h.copy()
    q[2] += 0.4
    path = JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0, 2.0]), np.vstack([h + 0.05, q, h + 0.05]), method="linear",
                     source="rec/wave.csv", diagnostics={"observed_joints": list(QT_JOINT_NAMES[2:5]), "mode": "x"})
    return time_motion(path, limits=stock_robot("v1").limits)


def test_with_transitions_keeps_source_and_diagnostics() -> None:
    m = _timed()
    out = with_transitions(m, limits=stock_robot("v1").limits)
    assert out.source == "rec/wave.csv"
    assert out.diagnostics["observed_joints"] == list(QT_JOINT_NAMES[2:5]) and out.diagnostics["mode"] == "x"
    assert out.diagnostics["timing"]["transitions"] is True and len(out.diagnostics["parts"]) == 3
    np.testing.assert_allclose(out.positions[0], stock_robot("v1").home.copy(), atol=1e-9)


def test_concatenate_takes_the_first_known_source() -> None:
    m = _timed()
    lead = transition(np.asarray(stock_robot("v1").home.copy(), float), m.positions[0], joint_names=m.joint_names, limits=stock_robot("v1").limits)
    assert lead.source == ""
    assert concatenate([lead, m]).source == "rec/wave.csv"
