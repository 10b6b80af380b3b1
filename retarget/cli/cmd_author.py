"""``retarget author``: the authoring operations of :mod:`retarget.motion.authoring` from the command line.

Every operation reads timed motions (a motion JSON file, or the name of a library
motion), writes a new timed motion that passed the limit check and, unless
``--no-collision-check``, the collision-checked playback (a colliding result is
refused unless ``--allow-collision``).
"""

from __future__ import annotations

import argparse
import json
import sys

from retarget.cli import _numbers as num

#: Operation -> help line; the order ``retarget author --help`` lists them.
OPERATIONS: dict[str, str] = {
    "trim": "keep the part between --start and --end (s), re-timed to start and end at rest",
    "segment": "cut at --at times (s) into consecutive pieces, one file each",
    "loop": "repeat --repeats times with a safe transition from the end back to the start",
    "join": "two motions with a safe transition between them",
    "speed": "play --factor times as fast (slowed where the servos cannot follow)",
    "mirror": "swap the arms and negate the head yaw",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("author", help="trim, segment, loop, join, speed-scale or mirror timed motions",
                       description="Authoring operations on timed motions (retarget time output or library "
                                   "names); each writes a new, checked, timed motion.")
    ops = p.add_subparsers(dest="operation", metavar="OPERATION", required=True)
    parsers = {name: ops.add_parser(name, help=text, description=text) for name, text in OPERATIONS.items()}
    for name, q in parsers.items():
        q.add_argument("motion", help="timed motion JSON, or the name of a library motion")
        if name == "join":
            q.add_argument("second", help="the motion to append (file or library name)")
        if name == "segment":
            q.add_argument("--out", required=True,
                           help="output pattern containing {i} (piece number from 1), e.g. piece_{i}.json")
        else:
            q.add_argument("--out", required=True, help="timed motion JSON to write")
        q.add_argument("--library", metavar="DIR", help="library folder for motion names (default: as retarget library)")
        q.add_argument("--no-collision-check", action="store_true",
                       help="skip the collision-checked playback of the result")
        q.add_argument("--force", "--allow-collision", dest="force", action="store_true",
                       help="write the result even if it fails the verdict (it is marked failing)")
        q.add_argument("--json", action="store_true", help="print the result as JSON")
        q.set_defaults(func=run)
    parsers["trim"].add_argument("--start", type=num.number(0.0, 86400.0), default=0.0, help="start, s from the motion's start")
    parsers["trim"].add_argument("--end", type=num.number(0.0, 86400.0), required=True, help="end, s from the motion's start")
    parsers["segment"].add_argument("--at", type=num.number(0.0, 86400.0), nargs="+", required=True, metavar="T",
                                    help="cut times, s from the motion's start")
    parsers["loop"].add_argument("--repeats", type=num.count(1, 10000), default=2, help="how many times it plays (default 2)")
    parsers["speed"].add_argument("--factor", type=num.number(0.01, 100.0), required=True, help="> 1 faster, < 1 slower")


def _load(ref: str, library_dir: str | None, robot):  # noqa: ANN001 - retarget.robot.Robot
    """A motion file (a gesture XML read for ``robot``), else a library motion of that name."""
    from pathlib import Path

    from retarget.errors import InputError
    from retarget.library import Library
    from retarget.motion.path import JointPath

    if Path(ref).is_file():
        return JointPath.load(ref, robot)
    lib = Library(library_dir)
    if Path(ref).suffix == ".json" and ref not in lib:
        raise InputError(f"no such motion file (and no library motion of that name in {lib.root})", file=ref)
    return lib.get(ref).motion


def _summary(motion, out: str) -> dict:
    from retarget.motion.timed import timing_of

    pb = motion.diagnostics.get("playback", {})
    rec = timing_of(motion)
    check = dict(rec.check) if rec is not None else {}
    ops = motion.diagnostics.get("authoring", [])
    speed = next((o for o in reversed(ops) if o.get("op") == "speed_scale"), None)
    return {"out": out, "duration_s": motion.duration_s, "samples": motion.n_frames,
            "speed": None if speed is None else {"asked": speed["factor"], "reached": speed["achieved_factor"],
                                                 "reason": speed.get("reason")},
            "authoring": motion.diagnostics.get("authoring", []),
            "max_velocity_ratio": check.get("max_velocity_ratio"),
            "max_acceleration_ratio": check.get("max_acceleration_ratio"),
            "min_clearance_m": pb.get("min_clearance_m"), "collision_samples": pb.get("collision_samples")}


def run(args: argparse.Namespace) -> int:
    from retarget.errors import InputError
    from retarget.robot import profile_change_note

    robot = args.chosen_robot
    first = _load(args.motion, args.library, args.chosen_robot)
    second = _load(args.second, args.library, args.chosen_robot) if args.operation == "join" else None
    for name, motion in ((args.motion, first), (getattr(args, "second", None), second)):
        note = None if motion is None else profile_change_note(motion, robot, robot.limits)
        if note:
            print(f"retarget author: warning: {name}: {note}", file=sys.stderr)
    try:
        return _author(args, first, second, robot)
    except InputError as exc:
        # name the motion file the user gave, not the recording it was made from
        raise InputError(exc.message, file=args.motion, line=exc.line, frame=exc.frame,
                         joint=exc.joint) from None


def _author(args: argparse.Namespace, first, second, robot) -> int:  # noqa: ANN001 - JointPaths, Robot
    from retarget.checks.verdict import check as verdict_check
    from retarget.errors import InputError, VerificationError
    from retarget.motion import authoring

    from retarget.bounds import check_planned

    # the work bounds before the work: the result's duration and samples, from the inputs' own
    if args.operation == "loop":
        check_planned(first.duration_s * args.repeats, first.n_frames * args.repeats,
                      what=f"loop --repeats {args.repeats}")
    elif args.operation == "join":
        check_planned(first.duration_s + second.duration_s, first.n_frames + second.n_frames, what="join")
    elif args.operation == "speed":
        check_planned(first.duration_s / args.factor, first.n_frames * max(1.0, 1.0 / args.factor),
                      what=f"speed --factor {args.factor:g}")
    kw = {"allow_collision": args.force, "limits": robot.limits}
    if not args.no_collision_check:
        kw["collision_model"] = robot.collision_model
    from retarget.cli.progress import stage_bar

    op = args.operation
    with stage_bar([op], desc=f"retarget author {op}", disable=args.json) as advance:
        advance(op)
        if op == "trim":
            results = [authoring.trim(first, args.start, args.end, **kw)]
        elif op == "segment":
            if "{i}" not in args.out:
                raise InputError(f"--out must contain {{i}} for the piece number, got {args.out!r}")
            results = authoring.segment(first, args.at, **kw)
        elif op == "loop":
            results = [authoring.loop(first, args.repeats, **kw)]
        elif op == "join":
            results = [authoring.join(first, second, **kw)]
        elif op == "speed":
            results = [authoring.speed_scale(first, args.factor, **kw)]
        else:
            results = [authoring.mirror(first, **kw)]
    outs = [args.out.replace("{i}", str(i + 1)) for i in range(len(results))] if op == "segment" else [args.out]
    if op == "segment" and not getattr(args, "overwrite", False):
        from pathlib import Path

        taken = [o for o in outs if Path(o).exists()]
        if taken:
            raise InputError(f"--out {taken[0]} already exists; pass --overwrite to replace it")
    # every result judged by the one verdict before anything is written
    verdicts = [verdict_check(robot, motion) if not args.no_collision_check else None for motion in results]
    failing = [(out, v) for out, v in zip(outs, verdicts) if v is not None and not v.ok]
    if failing and not args.force:
        out, v = failing[0]
        raise VerificationError(f"{out} not written: {v.line()}; pass --force to write it marked failing")
    summaries = []
    for motion, out, v in zip(results, outs, verdicts):
        (motion if v is None or v.ok else v.mark(motion)).save(out)
        summaries.append({**_summary(motion, out), "verdict": None if v is None else v.as_dict()})
    if args.json:
        print(json.dumps(summaries if op == "segment" else summaries[0], indent=1))
    else:
        for s in summaries:
            clear = s["min_clearance_m"]
            print(f"wrote {s['out']} ({s['duration_s']:.2f} s, {s['samples']} samples"
                  + ("" if clear is None else f", min clearance {1000 * clear:.1f} mm") + ")")
            if s.get("speed"):
                print(f"  speed: {s['speed']['reason']}")
            if s.get("verdict"):
                print(f"  verdict: {s['verdict']['line']}")
    return 0
