"""``retarget play``: execute a checked motion on QTrobot (ROS) or record what would be sent."""

from __future__ import annotations

import argparse
import json
import sys

from retarget.cli import _numbers as num
from retarget.cli._ros_common import EXIT_STOPPED, add_master_option, add_motor_mode_option, add_v3_options, apply_master, check_v3_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "play",
        help="execute a motion on the robot (checked, safe transition, hold on Ctrl-C)",
        description="Refuse a motion failing the limit/collision checks (unless --force), move from the "
        "measured pose to its first frame (retarget.motion.transitions.transition: time-optimal within the joint limits, "
        "collision-checked, through home if the straight move collides), stream whole-part commands at "
        "the control rate, hold on Ctrl-C, and report the tracking error from the measured joint states. "
        "Every command and the move to it is checked (limits, velocity, self-collision at <= 5 ms); a "
        "watchdog stops on joint states older than its staleness bound (0.3 s at 30 Hz; it follows the measured state rate), tracking error beyond 20 deg or readings "
        "outside the limits (exit 3, holding the last checked command).",
    )
    p.add_argument("motion", help="motion JSON (retarget.motion.path)")
    p.add_argument("--robot", choices=("ros", "sim", "qtrobot-v3"), default="ros",
                   help="ros: QTrobot V1/V2 over ROS 1 (default); sim: the servo model, in simulated time; "
                   "qtrobot-v3: QTrobot V3 through LuxAI's SDK (--endpoint or --serial)")
    add_master_option(p)
    add_motor_mode_option(p)
    add_v3_options(p)
    p.add_argument("--gesture", action="store_true",
                   help="qtrobot-v3: play through the robot's gesture playback (checked 100 Hz keyframes, "
                   "no resampling, speed factor 1) instead of streaming joint commands")
    p.add_argument("--velocity", type=num.count(1, 100), metavar="PCT", help="call setVelocity with this percent first (1-100)")
    p.add_argument("--dry-run", nargs="?", const="play-dry-run.json", metavar="OUT",
                   help="send nothing; write the commands that would be sent to OUT (default play-dry-run.json)")
    p.add_argument("--home-after", action="store_true", help="call /qt_robot/motors/home when done")
    p.add_argument("--force", action="store_true", help="play even if the checks fail (commands stay clipped)")
    p.add_argument("--pid", action="store_true", help="close a PID loop on the measured joint states")
    p.add_argument("--rate", type=num.number(1.0, 200.0), default=30.0, help="command rate, Hz (default 30)")
    p.add_argument("--transition-speed", type=num.fraction(), default=0.5,
                   help="transition speed and acceleration as a fraction of the joint limits (default 0.5)")
    p.add_argument("--report", metavar="OUT", help="write the playback summary as JSON")
    p.set_defaults(func=run)


def slowed_for_velocity(path, percent: float, velocity_limits):
    """``path`` with its clock stretched so that it asks at most ``percent`` % of ``velocity_limits``.

    ``setVelocity`` caps each servo at that share of its maximum speed; a motion timed for
    the full speed would then lag far behind its commands. A uniform stretch by ``k``
    divides velocities by ``k`` and accelerations by ``k**2`` and keeps every pose (the
    collision check stays valid). Returns ``(path, k)``; ``k == 1`` when it already fits.
    """
    import numpy as np

    from retarget.errors import InputError
    from retarget.robot import QT_JOINT_NAMES

    if not 1 <= percent <= 100:
        raise InputError(f"--velocity must be a percentage in 1..100, got {percent}")
    p = path.reordered(QT_JOINT_NAMES)
    if p.n_frames < 2:
        return path, 1.0
    dt = np.diff(p.times)
    if np.any(dt <= 0):
        return path, 1.0  # check_motion reports it
    ratio = float(np.max(np.abs(np.diff(p.positions, axis=0)) / dt[:, None] / np.asarray(velocity_limits, float)))
    k = ratio / (percent / 100.0)
    if k <= 1.0:
        return path, 1.0
    t0 = path.times[0]
    return path.replace(times=t0 + (path.times - t0) * k), k


def run(args: argparse.Namespace) -> int:
    from retarget.motion.path import load_robot_motion

    return _play(args, load_robot_motion(args.motion, robot=args.chosen_robot), args.chosen_robot)


def _play(args: argparse.Namespace, path, qt) -> int:  # noqa: ANN001 - JointPath, retarget.robot.Robot
    from retarget.backends.ros.limits import command_limits

    limits = command_limits(qt)
    collision_model = qt.collision_model
    # ---- QTrobot V3 (retarget.backends.qtrobot_v3): connect first, the robot's own table narrows the limits
    if not args.dry_run:
        check_v3_options(args)
    if args.gesture and args.robot != "qtrobot-v3":
        from retarget.errors import InputError

        raise InputError("--gesture applies to --robot qtrobot-v3")
    v3 = None
    if args.robot == "qtrobot-v3" and not args.dry_run:
        from retarget.backends.qtrobot_v3.session import open_robot

        v3 = open_robot(args, limits, calibration=qt.calibration, rate_hz=args.rate)
        limits = v3.limits
    try:
        return _play_on(args, path, qt, limits, collision_model, v3)
    finally:
        if v3 is not None:
            v3.close()


def _play_on(args: argparse.Namespace, path, qt, limits, collision_model, v3) -> int:  # noqa: ANN001
    from retarget.backends.ros.backend import DryRunRobot
    from retarget.backends.ros.driver_sim import home_pose
    from retarget.backends.ros.player import PidGains, play
    from retarget.checks.verdict import check as verdict_check
    from retarget.errors import VerificationError
    from retarget.robot import profile_change_note

    print(f"check: robot {qt.profile.label()}")
    note = profile_change_note(path, qt, qt.limits)
    if note:
        print(f"check: WARNING {args.motion} {note}")
    # the one verdict, on the motion and the move from home (the move from the measured pose
    # is planned and checked again by the player before anything is sent)
    verdict = verdict_check(qt, path)
    for line in verdict.notes:
        print(f"check: {line}")
    print(f"verdict: {verdict.line()}")
    if v3 is not None:  # QTrobot V3: the limits and speeds again, under the robot's own (narrower) table
        from retarget.backends.qtrobot_v3.session import robot_limits_problem

        problem = robot_limits_problem(path, limits)
        print(f"check: under {v3.client.robot_id or 'the robot'}'s own motor table: " + (problem or "within its limits"))
        if problem and not args.force:
            raise VerificationError(f"{args.motion} not played: {problem} (the robot's own limits); re-time it "
                                    "with them (retarget robot measure-limits --robot qtrobot-v3, then --limits)")
    if not verdict.ok:
        if not args.force:
            raise VerificationError(f"{args.motion} not played: {verdict.line()}; fix it or pass --force")
        print("check: --force given, playing anyway (commands are still clipped to the limits)")
    owned = None  # a robot connection this command opened (and closes)
    if args.dry_run:
        robot = DryRunRobot(home_pose(qt), limits=limits, control_rate_hz=args.rate, robot=qt)
    elif v3 is not None:
        robot = v3
        if args.gesture:
            return _play_gesture(args, robot, path, limits, collision_model)
    elif args.robot == "sim":
        from retarget.execution.interface import SimulatedRobot

        from retarget.backends.gate import GatedRobot

        robot = GatedRobot(SimulatedRobot(start=home_pose(qt), control_rate_hz=args.rate), qt, limits=limits)
        if args.velocity is not None or args.home_after:
            print("play: --velocity/--home-after are robot services; ignored with --robot sim")
            args.velocity, args.home_after = None, False
    else:
        apply_master(args)
        from retarget.backends.ros.backend import RosRobot

        robot = owned = RosRobot(node_name="retarget_play", limits=limits, control_rate_hz=args.rate, robot=qt,
                                 motor_mode=args.motor_mode or "detect")  # claims the robot; closed below
    try:
        if owned is not None:  # (inside: a robot that never reports is released too)
            owned.wait_for_state()
            print(owned.motor_mode.line())
        if args.velocity is not None:
            path, stretch = slowed_for_velocity(path, args.velocity, limits.velocity)
            if stretch > 1.0:
                print(f"play: --velocity {args.velocity} %: motion slowed x{stretch:.2f} "
                      f"({path.duration_s:.2f} s) to stay within {args.velocity} % of the joint speed limits")
            args.transition_speed = min(args.transition_speed, args.velocity / 100.0)
            robot.set_velocity(args.velocity)

        if collision_model is None or args.force:
            print("play: the transition to the first frame is NOT collision-checked"
                  + (" (--force)" if args.force else " (no collision model installed)"))
        try:
            report = play(robot, path, limits=limits, pid=PidGains() if args.pid else None,
                          transition_speed=args.transition_speed,
                          collision_model=None if args.force else collision_model, verify=not args.force)
        except VerificationError as exc:
            raise VerificationError(f"{exc}; move the robot clear of its body first "
                                    "(--force plays the straight move unchecked)") from None
        move = report.transition
        print(f"play: transition {move['duration_s']:.2f} s"
              + (f" via {move['via']}" if move.get("via") else "")
              + (", collision-checked" if move.get("collision_checked") else "")
              + (f", leaving a colliding start pose in {move['escape_ticks']} ticks of rising clearance"
                 if move.get("escape_ticks") else ""))
        summary = report.summary()
        if report.interrupted:
            print("play: interrupted, holding the current pose")
        elif report.stopped is not None:
            pass  # reported last, in one line
        elif args.home_after:
            robot.home()
        print(f"play: {summary['ticks']} commands in {summary['duration_s']:.2f} s; "
              f"tracking RMS {summary.get('tracking_rms_deg', float('nan')):.2f} deg, "
              f"max {summary.get('tracking_max_deg', float('nan')):.2f} deg; "
              f"clipped {summary['guard'].get('clipped_position', 0)} commands")
        if args.report:
            from retarget.motion.path import write_atomic
            from pathlib import Path

            write_atomic(Path(args.report), json.dumps(summary, indent=1))
        if args.dry_run:
            print(f"play: dry run written to {robot.save(args.dry_run)}")
        if report.stopped is not None:
            print(f"play: STOPPED after {summary['ticks']} commands: {report.stopped}; "
                  "holding the last checked command", file=sys.stderr)
            return EXIT_STOPPED
        return 130 if report.interrupted else 0
    finally:
        if owned is not None:  # the watchdog thread stops before the node's topics close at exit
            owned.close()


def _play_gesture(args: argparse.Namespace, robot, path, limits, collision_model) -> int:  # noqa: ANN001
    """``play --robot qtrobot-v3 --gesture``: the checked plan as keyframes through the gesture playback."""
    from retarget.backends.qtrobot_v3.gestures import GESTURE_RATE_HZ, play_gesture

    if args.velocity is not None or args.pid:
        print("play: --velocity/--pid do not apply to --gesture (the keyframes carry the timing)")
    report = play_gesture(robot, path, limits=limits, collision_model=None if args.force else collision_model,
                          transition_speed=args.transition_speed, verify=not args.force)
    c = report.checked
    print(f"play: gesture of {report.points} keyframes ({report.duration_s:.2f} s, {GESTURE_RATE_HZ:g} Hz, "
          f"resample off, speed factor 1), checked as sent: {c['samples']} samples"
          + (f", min clearance {c['min_clearance_m'] * 1000:.1f} mm" if c.get("min_clearance_m") is not None else ""))
    if args.report:
        from pathlib import Path

        from retarget.motion.path import write_atomic

        write_atomic(Path(args.report), json.dumps({**report.summary(), "robot": robot.describe()}, indent=1,
                                                   default=str))
    if report.stopped is not None:
        print(f"play: STOPPED: {report.stopped}; the gesture was cancelled", file=sys.stderr)
        return 130 if report.stopped == "interrupted" else EXIT_STOPPED
    if args.home_after:
        robot.home()
    print("play: gesture completed" if report.completed else "play: the robot reported the gesture unfinished")
    return 0 if report.completed else EXIT_STOPPED
