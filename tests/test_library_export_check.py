"""``retarget library export`` re-checks collisions; an unchecked colliding entry is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main
from retarget.errors import VerificationError
from retarget.library import Library
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import time_motion
from retarget.robot import stock_robot

#: Right hand inside the body (Body / RightHand overlap, about 2 cm).
INSIDE = np.radians([65.4, 6.7, -56.1, -40.3, -87.6, -105.2, -20.0, -36.3])


def test_unchecked_colliding_entry_is_not_exported(tmp_path: Path, capsys) -> None:
    assert stock_robot("v1").collision_model.min_clearance(INSIDE).clearance < 0
    h = np.asarray(stock_robot("v1").home.copy(), float)
    timed = time_motion(JointPath(QT_JOINT_NAMES, np.linspace(0, 3, 3), np.vstack([h, INSIDE, h]), method="test"), limits=stock_robot("v1").limits)
    assert "playback" not in timed.diagnostics  # timed without the collision check
    lib = tmp_path / "lib"
    with pytest.raises(VerificationError, match="inside its .* margin"):  # add checks at 5 ms itself
        Library(lib).add(stock_robot(), "sneaky", timed)
    assert Library(lib).add(stock_robot(), "sneaky", timed, force=True).verification["forced"]
    out = tmp_path / "m.csv"
    assert main(["library", "--library", str(lib), "export", "sneaky", "--format", "csv", "--out", str(out)]) == 2
    assert "inside its 1.0 cm margin" in capsys.readouterr().err and not out.exists()
    assert main(["library", "--library", str(lib), "export", "sneaky", "--format", "csv", "--out", str(out),
                 "--force"]) == 0
    assert out.exists()


def test_clear_entry_is_exported(tmp_path: Path) -> None:
    h = np.asarray(stock_robot("v1").home.copy(), float)
    q = h.copy()
    q[2] += 0.5
    lib = tmp_path / "lib"
    Library(lib).add(stock_robot(), "ok", time_motion(JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0]), np.vstack([h, q])), limits=stock_robot("v1").limits))
    out = tmp_path / "ok.json"
    assert main(["library", "--library", str(lib), "export", "ok", "--out", str(out)]) == 0
    assert JointPath.load(out).n_frames > 2
