"""``retarget check``: the one verdict on a motion file, alone."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check", help="print the verdict on a motion for the chosen robot (exit 0 safe, 1 unsafe)",
        description="Judge a motion (JSON or QTrobot gesture XML) as every other command does before it "
                    "writes, stores, exports or plays it: joint limits, sample velocity and acceleration, "
                    "clearance >= margin for every collision pair at <= 5 ms along the motion and along the "
                    "move from home to its first frame, all under the robot you chose "
                    "(retarget --robot-variant/--limits/--calibration), never limits written in the file.")
    p.add_argument("motion", help="motion JSON or gesture XML")
    p.add_argument("--start", default="home", metavar="POSE",
                   help="the pose the robot starts from: 'home' (default), 'first' (the motion alone), or 8 "
                        "comma-separated joint angles in degrees (QT_JOINT_NAMES order)")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p.set_defaults(func=run)


def start_pose(text: str):  # noqa: ANN201 - np.ndarray | str | None
    """``--start``: "home", None for "first", else (8,) radians."""
    from retarget.errors import InputError
    from retarget.robot import QT_JOINT_NAMES

    if text == "home":
        return "home"
    if text == "first":
        return None
    import numpy as np

    try:
        deg = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"--start must be 'home', 'first' or {len(QT_JOINT_NAMES)} numbers, got {text!r}") from None
    if deg.shape != (len(QT_JOINT_NAMES),) or not np.all(np.isfinite(deg)):
        raise InputError(f"--start needs {len(QT_JOINT_NAMES)} finite angles in degrees ({', '.join(QT_JOINT_NAMES)})")
    return np.radians(deg)


def run(args: argparse.Namespace) -> int:
    from retarget.checks.verdict import check
    from retarget.motion.path import load_robot_motion

    motion = load_robot_motion(args.motion, robot=args.chosen_robot)
    # a gesture file's values are rounded readings: speeds judged robustly to the robot's 0.1 deg
    verdict = check(args.chosen_robot, motion, start=start_pose(args.start))
    if args.json:
        print(json.dumps({"motion": args.motion, **verdict.as_dict()}, indent=1))
    else:
        print(f"verdict: {verdict.line()}")
        for problem in verdict.problems[1:]:
            print(f"  also: {problem}")
        for note in verdict.notes:
            print(f"  note: {note}")
    return 0 if verdict.ok else 1
