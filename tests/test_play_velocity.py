"""``retarget play --velocity PCT``: the motion is slowed to what the capped servos can follow."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.cmd_play import slowed_for_velocity
from retarget.cli.main import main
from retarget.errors import InputError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import time_motion

VMAX = stock_robot("v1").limits.reordered(QT_JOINT_NAMES).velocity


def _ramp(speed_fraction: float) -> JointPath:
    """RightShoulderPitch moving at ``speed_fraction`` of its limit for 1 s."""
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(np.asarray(stock_robot("v1").home.copy(), float), (t.size, 1))
    q[:, 2] += speed_fraction * VMAX[2] * t
    return JointPath(QT_JOINT_NAMES, t, q, method="test")


def test_known_answer() -> None:
    slowed, k = slowed_for_velocity(_ramp(0.9), 60, VMAX)
    assert k == pytest.approx(0.9 / 0.6)
    assert slowed.duration_s == pytest.approx(1.5)
    np.testing.assert_array_equal(slowed.positions, _ramp(0.9).positions)  # same poses, slower clock
    same, k = slowed_for_velocity(_ramp(0.5), 60, VMAX)
    assert k == 1.0 and same.duration_s == pytest.approx(1.0)
    with pytest.raises(InputError, match="1..100"):
        slowed_for_velocity(_ramp(0.5), 0, VMAX)


def test_dry_run_streams_the_slowed_motion(tmp_path: Path, capsys) -> None:
    h = np.asarray(stock_robot("v1").home.copy(), float)
    q = h.copy()
    q[2] += 0.6
    timed = time_motion(JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0, 2.0]), np.vstack([h, q, h]), method="test"), limits=stock_robot("v1").limits)
    f = timed.save(tmp_path / "m.json")

    def commands(*extra: str) -> int:
        out = tmp_path / "dry.json"
        assert main(["play", str(f), "--dry-run", str(out), "--overwrite", *extra]) == 0
        return len(json.loads(out.read_text())["commands"])

    full = commands()
    capsys.readouterr()
    half = commands("--velocity", "50")
    assert "slowed" in capsys.readouterr().out
    _, k = slowed_for_velocity(timed, 50, VMAX)
    assert k > 1.8  # time-optimal: nearly at the limit somewhere
    # the motion part takes k times as long at 30 commands/s (the transition from home is empty here)
    assert abs(half - full - (k - 1) * timed.duration_s * 30) <= 2
