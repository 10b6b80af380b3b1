"""``retarget time``: time-parameterise a motion under the servo limits and verify it."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("time", help="time a motion under the servo limits (TOPPRA) and verify it",
                       description="Time-parameterise a motion file within the robot's velocity and "
                                   "acceleration limits; the result is verified on 5 ms samples.")
    p.add_argument("motion", help="motion JSON (from retarget run)")
    p.add_argument("--policy", choices=("optimal", "demonstrated"), default="optimal",
                   help="optimal: shortest time; demonstrated: keep the human's timing, slowed only "
                        "where the servos cannot follow (default: optimal)")
    p.add_argument("--out", required=True, help="timed motion JSON to write")
    p.add_argument("--dt", type=float, default=0.005, help="sample step of the timed motion, s (default 0.005)")
    p.add_argument("--smooth", type=float, default=2.0, metavar="SIGMA",
                   help="Gaussian smoothing of noisy paths before timing, in frames (default 2; 0: off)")
    p.add_argument("--transitions", action="store_true",
                   help="add a timed move from home to the first frame and back home at the end")
    p.add_argument("--start", default="home", metavar="POSE",
                   help="with --transitions: start pose, 'home' or 8 comma-separated joint angles in degrees "
                        "(QT_JOINT_NAMES order, e.g. the robot's current pose); default home")
    p.add_argument("--no-collision-check", action="store_true",
                   help="skip the collision-checked playback (5 ms samples) of the timed motion and the "
                        "collision-safe smoothing (less smoothing where smoothing would collide)")
    p.add_argument("--plot", metavar="PNG", help="write the clearance curve as a PNG")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from retarget.errors import InputError
    from retarget.motion import JointPath
    from retarget.timing import time_motion, verify_motion, with_transitions

    if not (0 < args.dt <= 0.05):
        raise InputError(f"--dt must be in (0, 0.05] s, got {args.dt}")
    from retarget.robot import motion_profile, profile_change_note, profile_for_motion
    from retarget.timing import motion_limits

    path = JointPath.load(args.motion)
    # the configured robot (retarget --robot-variant/--limits/--calibration), else the motion's own
    profile = profile_for_motion(path)
    limits = motion_limits(path)  # the profile's limits in the motion's joint order
    notes = []
    made = motion_profile(path)
    if path.is_timed:
        note = profile_change_note(path, profile, limits)
        if note:
            notes.append(f"{args.motion}: {note}; re-timed now")
    elif made != profile:
        notes.append(f"{args.motion}: made for {made.label()}, timed under {profile.label()}")
    cm = None if args.no_collision_check else profile.load_collision_model()
    # with the model, smoothing that would bring a collision is reduced (reported)
    timed = time_motion(path, policy=args.policy, limits=limits, dt=args.dt, smooth_sigma=args.smooth,
                        collision_model=cm)
    if args.transitions:
        start = None
        if args.start != "home":
            import numpy as np

            from retarget.robot import QT_JOINT_NAMES

            try:
                deg = [float(x) for x in args.start.split(",")]
            except ValueError:
                raise InputError(f"--start must be 'home' or {len(QT_JOINT_NAMES)} numbers, got {args.start!r}") from None
            if len(deg) != len(QT_JOINT_NAMES):
                raise InputError(f"--start needs {len(QT_JOINT_NAMES)} angles ({', '.join(QT_JOINT_NAMES)})")
            order = {n: v for n, v in zip(QT_JOINT_NAMES, np.radians(deg))}
            start = np.array([order[n] for n in timed.joint_names])
        timed = with_transitions(timed, start=start, limits=limits, collision_model=cm)
    timed = profile.stamp(timed, timed=True)  # the file says which limits it was timed under
    check = verify_motion(timed, limits)
    playback = None
    if cm is not None:
        from retarget.playback import plot_clearance, with_playback_check

        timed, rep = with_playback_check(timed, cm)
        playback = rep.summary()
        if args.plot:
            plot_clearance(rep, args.plot)
    timed.save(args.out)
    tim = timed.diagnostics["timing"]
    result = {"out": args.out, "policy": args.policy, "duration_s": timed.duration_s,
              "source_duration_s": path.duration_s, "samples": timed.n_frames,
              "method": tim.get("method"), "report": tim.get("report", []), **check.as_dict(),
              "playback": playback, "robot": timed.robot, "robot_profile": profile.describe(), "notes": notes}
    for note in notes:
        print(f"retarget time: note: {note}", file=sys.stderr)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.out}: {timed.duration_s:.3f} s ({args.policy}; source {path.duration_s:.3f} s), "
              f"{timed.n_frames} samples, velocity ratio {check.max_velocity_ratio:.4f}, "
              f"acceleration ratio {check.max_acceleration_ratio:.4f}, ok={check.ok}, robot {profile.label()}")
        for line in result["report"]:
            print(f"  {line}")
        if playback is not None:
            print(f"  min clearance {100 * playback['min_clearance_m']:.1f} cm ({playback['min_clearance_pair']}), "
                  f"{playback['collision_samples']} colliding samples"
                  + (f", first contact at {playback['first_contact_time_s']:.3f} s {playback['first_contact_pair']}"
                     if playback["first_contact_time_s"] is not None else ""))
    if playback is not None and playback["collision_samples"]:
        pair = " / ".join(playback["first_contact_pair"] or ())
        print(f"retarget time: WARNING: {args.out} collides ({playback['collision_samples']} samples, first "
              f"contact {pair} at {playback['first_contact_time_s']:.3f} s); written anyway, exports refuse "
              "it unless forced", file=sys.stderr)
    return 0 if check.ok else 1
