"""``retarget library``: add, list, show, remove and export named motions."""

from __future__ import annotations

import argparse
import json

from retarget.cli import _numbers as num


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("library", help="manage the library of named, timed motions",
                       description="The library folder is $RETARGET_LIBRARY, else "
                                   "$XDG_DATA_HOME/retarget/library, else ~/.local/share/retarget/library.")
    p.add_argument("--library", metavar="DIR", help="library folder (overrides RETARGET_LIBRARY)")
    p.add_argument("--json", action="store_true", help="print results as JSON")
    acts = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    a = acts.add_parser("add", help="store a timed motion under a name")
    a.add_argument("name")
    a.add_argument("motion", help="timed motion JSON (from retarget time)")
    a.add_argument("--method", help="how it was made (default: from the motion)")
    a.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="parameters to record")
    a.add_argument("--source", help="recording to store in the entry (a regular file; default: none, the "
                                    "motion's own source is kept as text only)")
    a.add_argument("--overwrite", action="store_true")
    a.add_argument("--force", action="store_true",
                   help="store even if the motion fails the verdict for the chosen robot (limits, speeds, "
                        "clearance >= margin at 5 ms, the move from home); the entry is marked failing")
    acts.add_parser("list", help="list stored motions")
    s = acts.add_parser("show", help="show one motion's record")
    s.add_argument("name")
    r = acts.add_parser("remove", help="delete a motion")
    r.add_argument("name")
    e = acts.add_parser("export", help="export a motion (json, csv, ros, stream, qtrobot-gesture)")
    e.add_argument("name")
    e.add_argument("--format", default="json", choices=("json", "csv", "ros", "stream", "qtrobot-gesture"))
    e.add_argument("--out", required=True, help="file to write (its folder must exist unless --mkdir)")
    e.add_argument("--mkdir", action="store_true", help="create the folder of --out if it does not exist")
    e.add_argument("--units", default="deg", choices=("deg", "rad"), help="csv units (default deg)")
    e.add_argument("--rate", type=num.number(1.0, 200.0), default=None,
                   help="stream rate, Hz (default 30); qtrobot-gesture point rate (default 20)")
    e.add_argument("--force", action="store_true",
                   help="export even if the motion fails the verdict (it is judged again, and on what is written)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from retarget.errors import InputError
    from retarget.library import Library
    from retarget.motion.path import JointPath

    from retarget.errors import RetargetError

    lib = Library(args.library)
    if lib.root.exists() and not lib.root.is_dir():
        raise RetargetError(f"library folder {lib.root} is a file, not a folder")
    if args.action == "add":
        params = {}
        for kv in args.param:
            if "=" not in kv:
                raise InputError(f"--param must be KEY=VALUE, got {kv!r}")
            k, v = kv.split("=", 1)
            params[k] = v
        entry = lib.add(args.chosen_robot, args.name, JointPath.load(args.motion, args.chosen_robot), method=args.method,
                        parameters=params, source_demonstration=args.source, overwrite=args.overwrite,
                        force=args.force)
        out = entry.summary()
        ver = entry.verification
        text = f"verdict: {ver['line']}\nadded {entry.name} ({entry.motion.duration_s:.2f} s) to {lib.root}"
        if ver.get("forced"):
            text += " (FORCED: marked failing)"
        for note in ver.get("notes", []):
            import sys

            print(f"note: {note}", file=sys.stderr)
    elif args.action == "list":
        out = lib.list()
        text = "\n".join(f"{e['name']:24s} {e.get('duration_s', 0):7.2f} s  {e.get('method', '')}  {e.get('created', '')}"
                         if "error" not in e else f"{e['name']:24s} ERROR {e['error']}" for e in out) or \
            f"(no motions in {lib.root})"
    elif args.action == "show":
        entry = lib.get(args.name)
        out = {k: v for k, v in entry.to_dict().items() if k != "motion"}
        out["samples"] = entry.motion.n_frames
        text = json.dumps(out, indent=1)
    elif args.action == "remove":
        lib.remove(args.name)
        out = {"removed": args.name}
        text = f"removed {args.name}"
    else:
        # judged again here by the one verdict (never taken from the entry), and on what is written
        rates = {"gesture_rate_hz": args.rate or 20.0, "gesture_name": args.name} if args.format == "qtrobot-gesture" \
            else {"rate_hz": args.rate or 30.0}
        done = lib.export(args.chosen_robot, args.name, args.format, args.out, units=args.units, force=args.force,
                          overwrite=args.overwrite, **rates)
        out = {"exported": args.name, "format": args.format, "out": str(done.path), "verdict": done.verdict.as_dict()}
        text = f"verdict: {done.verdict.line()}\nwrote {done.path}"
    print(json.dumps(out, indent=1) if args.json else text)
    return 0
