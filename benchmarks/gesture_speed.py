"""Timings of the gesture-file work: 5 ms playback (batch vs per-sample), export, folder check.

Prints figures; no assertions. Run: python benchmarks/gesture_speed.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from retarget.formats.gesture_check import check_folder
from retarget.formats.gesture_export import export_gesture
from retarget.motion.path import JointPath
from retarget.checks.playback import check_playback
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import time_motion


def seconds(fn) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main() -> None:
    robot = stock_robot("v1")
    cm = robot.collision_model
    h = robot.home.copy()
    t = np.linspace(0.0, 10.0, 11)
    q = np.tile(h, (t.size, 1))
    q[:, 2] += 1.2 * np.sin(t)  # right shoulder pitch swings
    q[:, 6] += 0.3 * (1 - np.cos(0.5 * t))  # left arm out sideways
    timed = time_motion(JointPath(QT_JOINT_NAMES, t, q, method="linear"), policy="demonstrated", limits=robot.limits)
    print(f"timed motion: {timed.duration_s:.2f} s, {timed.n_frames} samples")
    check_playback(timed, cm)  # build the batch once
    tb, rb = seconds(lambda: check_playback(timed, cm))
    # the reference: the same 5 ms samples one at a time through CollisionModel
    pose_at = np.column_stack([np.interp(rb.times, timed.times, timed.positions[:, j]) for j in range(len(QT_JOINT_NAMES))])
    tp, per_sample = seconds(lambda: min(cm.min_clearance(q).clearance for q in pose_at))
    print(f"  5 ms playback: batch {1000 * tb:7.1f} ms, per-sample {1000 * tp:7.1f} ms ({tp / tb:.0f}x); "
          f"same min clearance: {abs(rb.min_clearance_m - per_sample) < 1e-9}")
    with tempfile.TemporaryDirectory() as d:
        te, res = seconds(lambda: export_gesture(robot, timed, Path(d) / "swing.xml", collision_model=cm))
        print(f"  export: {1000 * te:7.1f} ms, {res.check.points} points at {res.check.rate_hz:g} Hz, "
              f"max deviation {res.check.max_deviation_deg:.3f} deg")
        for k in range(1, 20):
            (Path(d) / f"copy{k}.xml").write_bytes(res.path.read_bytes())
        tc, results = seconds(lambda: check_folder(robot, d))
        print(f"  gestures check: {len(results)} files of {timed.duration_s:.0f} s in {tc:.2f} s "
              f"({1000 * tc / len(results):.0f} ms per file)")


if __name__ == "__main__":
    main()
