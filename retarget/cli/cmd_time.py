"""``retarget time``: time-parameterise a motion under the servo limits and verify it."""

from __future__ import annotations

import argparse
import json
import sys

from retarget.cli import _numbers as num


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("time", help="time a motion under the servo limits (TOPPRA) and verify it",
                       description="Time-parameterise a motion file within the robot's velocity and "
                                   "acceleration limits; the result is verified on 5 ms samples.")
    p.add_argument("motion", help="motion JSON (from retarget run)")
    p.add_argument("--policy", choices=("optimal", "demonstrated"), default="optimal",
                   help="optimal: shortest time; demonstrated: keep the human's timing, slowed only "
                        "where the servos cannot follow (default: optimal)")
    p.add_argument("--out", required=True, help="timed motion JSON to write")
    p.add_argument("--dt", type=num.number(1e-4, 0.1), default=0.005, help="sample step of the timed motion, s (default 0.005)")
    p.add_argument("--smooth", type=num.number(0.0, 100.0), default=2.0, metavar="SIGMA",
                   help="Gaussian smoothing of noisy paths before timing, in frames (default 2; 0: off)")
    p.add_argument("--transitions", action="store_true",
                   help="add a timed move from home to the first frame and back home at the end")
    p.add_argument("--start", default=None, metavar="POSE",
                   help="with --transitions: start pose, 'home' or 8 comma-separated joint angles in degrees "
                        "(QT_JOINT_NAMES order, e.g. the robot's current pose); default home")
    p.add_argument("--no-collision-check", action="store_true",
                   help="skip the collision-checked playback (5 ms samples) of the timed motion and the "
                        "collision-safe smoothing (less smoothing where smoothing would collide)")
    p.add_argument("--hold", type=num.number(0.0, 60.0), default=1.0, metavar="S",
                   help="key-pose files (independent poses): how long each pose is held, s (default 1)")
    p.add_argument("--plot", metavar="PNG", help="write the clearance curve as a PNG")
    p.add_argument("--force", action="store_true",
                   help="write the timed motion even if it fails the verdict (it is marked failing, and every "
                        "later stage refuses it unless forced too)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def _start_pose(args: argparse.Namespace, joint_names):
    """``--start`` as radians in ``joint_names`` order (None: home)."""
    from retarget.errors import InputError

    if args.start in (None, "home"):
        return None
    import numpy as np

    from retarget.robot import QT_JOINT_NAMES

    try:
        deg = [float(x) for x in args.start.split(",")]
    except ValueError:
        raise InputError(f"--start must be 'home' or {len(QT_JOINT_NAMES)} numbers, got {args.start!r}") from None
    if len(deg) != len(QT_JOINT_NAMES):
        raise InputError(f"--start needs {len(QT_JOINT_NAMES)} angles ({', '.join(QT_JOINT_NAMES)})")
    order = {n: v for n, v in zip(QT_JOINT_NAMES, np.radians(deg))}
    return np.array([order[n] for n in joint_names])


def run(args: argparse.Namespace) -> int:
    from retarget.errors import InputError
    from retarget.motion.path import JointPath

    if not (0 < args.dt <= 0.05):
        raise InputError(f"--dt must be in (0, 0.05] s, got {args.dt}")
    if not (args.smooth >= 0):
        raise InputError(f"--smooth must be >= 0 frames (0: off), got {args.smooth}")
    if args.start is not None and not args.transitions:
        raise InputError("--start only applies with --transitions (the move from that pose to the first frame)")
    from retarget.checks.verdict import check as verdict_check
    from retarget.cli.progress import stage_bar
    from retarget.errors import VerificationError
    from retarget.motion.pipeline import time_pipeline
    from retarget.motion.timing import motion_limits, verify_motion
    from retarget.robot import motion_profile, profile_change_note

    robot = args.chosen_robot
    path = JointPath.load(args.motion, robot)
    profile = robot.profile  # the chosen robot's; what the motion records is provenance only
    limits = motion_limits(path, robot.limits)  # the robot's limits in the motion's joint order
    notes = []
    made = motion_profile(path)
    if path.is_timed:
        note = profile_change_note(path, robot, limits)
        if note:
            notes.append(f"{args.motion}: {note}; re-timed now")
    elif made is not None and made != profile:  # None: a malformed record (provenance only)
        notes.append(f"{args.motion}: made for {made.label()}, timed under {profile.label()}")
    cm = None if args.no_collision_check else robot.collision_model
    stages = ["time"] + (["transitions"] if args.transitions else [])
    key_poses = not path.is_timed and _is_key_poses(path)
    if key_poses:
        notes.append(f"{args.motion}: independent key poses ({path.n_frames}): timed as a sequence of poses, "
                     f"each held {args.hold:g} s, from and back to home")
        res = _time_key_poses(args, path, limits, cm)
    else:
        with stage_bar(stages, desc=f"retarget time {args.motion}", disable=args.json) as advance:
            res = time_pipeline(path, policy=args.policy, limits=limits, dt=args.dt, smooth_sigma=args.smooth,
                                collision_model=cm, transitions=args.transitions,
                                start=_start_pose(args, path.joint_names), progress=advance)
    timed = profile.stamp(res.motion, timed=True)  # the file says which limits it was timed under
    check = verify_motion(timed, limits)
    # the one verdict (with --no-collision-check: limits and speeds only, said so)
    verdict = verdict_check(robot, timed) if cm is not None else None
    playback = None if res.playback is None else res.playback.summary()
    if res.playback is not None and args.plot:
        from retarget.checks.playback import plot_clearance

        plot_clearance(res.playback, args.plot)
    if verdict is not None and not verdict.ok:
        if not args.force:
            print(f"verdict: {verdict.line()}", file=sys.stderr)
            raise VerificationError(f"{args.out} not written: {verdict.line()}; pass --force to write it marked failing")
        timed = verdict.mark(timed)
    timed.save(args.out)
    rec = res.record
    core = res.core
    from retarget.motion.timed import timing_of

    core_rec = timing_of(core)
    binding = core_rec.binding if core_rec is not None else None
    names = timed.joint_names
    result = {"out": args.out, "policy": args.policy, "duration_s": timed.duration_s,
              "motion_duration_s": core.duration_s, "source_duration_s": path.duration_s,
              "slowdown": core.duration_s / path.duration_s if path.duration_s > 0 else None,
              "binding": None if binding is None else {"joint": binding.joint, "limit": binding.limit,
                                                       "share": binding.share},
              "samples": timed.n_frames, "method": rec.method, "report": list(rec.report), **check.as_dict(),
              "worst_velocity_joint_name": names[check.worst_velocity_joint],
              "worst_acceleration_joint_name": names[check.worst_acceleration_joint],
              "transition_routes": list(rec.transition_routes),
              "playback": playback, "robot": timed.robot, "robot_profile": profile.describe(), "notes": notes,
              "verdict": None if verdict is None else verdict.as_dict()}
    for note in notes:
        print(f"retarget time: note: {note}", file=sys.stderr)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        _print_summary(args, path, timed, core, binding, check, rec, playback, profile)
        print("verdict: " + (verdict.line() if verdict is not None else
                             "NOT JUDGED for clearance (--no-collision-check); `retarget check` judges it"))
    if verdict is not None and not verdict.ok:
        print(f"retarget time: WARNING: {args.out} written with --force, marked failing: {verdict.line()}",
              file=sys.stderr)
    return 0 if check.ok and (verdict is None or verdict.ok) else 1


def _is_key_poses(path) -> bool:
    """Whether ``path`` was mapped from a file of independent key poses (its source says so)."""
    from pathlib import Path

    if not path.source or not Path(path.source).is_file():
        return False
    try:
        from retarget.skeleton.readers import load

        return load(path.source).kind == "key_poses"
    except Exception:  # noqa: BLE001 - an unreadable source only means: not known to be key poses
        return False


def _time_key_poses(args, path, limits, cm):
    """Key poses of different people are not one trajectory: a transition to each, held."""
    from retarget.motion.pipeline import PipelineResult
    from retarget.motion.transitions import time_key_poses

    from retarget.cli.progress import count_bar

    with count_bar(path.n_frames, desc=f"retarget time {args.motion} (key poses)", unit="pose",
                   disable=args.json) as bar:
        motion, report = time_key_poses(path, hold_s=args.hold, limits=limits, dt=args.dt, collision_model=cm,
                                        progress=lambda _k: bar.update(1))
    return PipelineResult(motion, report, motion)


def _print_summary(args, path, timed, core, binding, check, rec, playback, profile) -> None:
    names = timed.joint_names
    print(f"{args.out}: {timed.duration_s:.3f} s ({args.policy}; source {path.duration_s:.3f} s), "
          f"{timed.n_frames} samples, ok={check.ok}, robot {profile.label()}")
    slow = core.duration_s / path.duration_s if path.duration_s > 0 else float("nan")
    why = (f"binding: {binding.joint} {binding.limit} limit ({100 * binding.share:.0f} % of the time near it)"
           if binding is not None else "no limit binds")
    print(f"  {slow:.2f}x slower than the performer ({core.duration_s:.2f} s vs {path.duration_s:.2f} s); {why}")
    from retarget.backends.ros.measure import speed_note  # estimates or measured: say which, and what measuring buys
    print(f"  {speed_note(profile, binding, core.duration_s)}")
    print(f"  peak velocity {check.max_velocity_ratio:.3f} of the limit ({names[check.worst_velocity_joint]}), "
          f"peak acceleration {check.max_acceleration_ratio:.3f} ({names[check.worst_acceleration_joint]})")
    for line in rec.report:
        print(f"  {line}")
    if rec.transitions:
        parts = [f"{p.kind} {p.duration_s:.2f} s" + (f" ({p.route})" if p.route else "") for p in rec.parts]
        more = f", ... ({len(parts)} parts)" if len(parts) > 6 else ""
        print("  parts: " + ", ".join(parts[:6]) + more)
    if playback is not None:
        print(f"  min clearance {1e3 * playback['min_clearance_m']:.0f} mm ({playback['min_clearance_pair']}), "
              f"{playback['collision_samples']} colliding samples"
              + (f", first contact at {playback['first_contact_time_s']:.3f} s {playback['first_contact_pair']}"
                 if playback["first_contact_time_s"] is not None else ""))
