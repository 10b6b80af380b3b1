"""``retarget convert``: any readable recording -> this project's canonical ``.skel.json``."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("convert", help="write any recording as a canonical .skel.json skeleton",
                       description="Read a recording with any reader (detected from the content, --format to "
                                   "choose; --format columns --map MAP.yaml for another tracker's text files) and "
                                   "write it losslessly as .skel.json (.skel.json.gz compressed); the format and "
                                   "its JSON Schema are in docs/formats.md.")
    p.add_argument("file", metavar="IN", help="recording")
    p.add_argument("--out", required=True, metavar="OUT", help="skeleton file to write (.skel.json or .skel.json.gz)")
    p.add_argument("--format", metavar="F", help="reader (default: detected; columns needs a map)")
    p.add_argument("--map", metavar="MAP.yaml", help="column map for --format columns (default: the file's "
                                                     "<IN>.map.yaml or columns.map.yaml beside it)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from retarget.errors import InputError
    from retarget.skeleton.readers import detect_format, load, save_canonical
    from retarget.skeleton.readers.columns import orientation_notes

    fmt = args.format
    if args.map is not None:
        if fmt not in (None, "columns"):
            raise InputError(f"--map applies to --format columns only (got --format {fmt})")
        fmt = "columns"
    fmt = fmt or detect_format(args.file)
    demo = load(args.file, format=fmt, **({"map": args.map} if args.map else {}))
    out = save_canonical(demo, args.out)
    notes = orientation_notes(demo)
    result = {"out": str(out), "format": fmt, "frames": demo.n_frames, "kind": demo.kind,
              "fps": round(demo.fps, 6) if demo.kind == "motion" and demo.n_frames > 1 else None,
              "duration_s": demo.duration_s, "joints": list(demo.joint_names), "notes": notes}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        rate = f", {result['fps']:.2f} fps" if result["fps"] else ""
        print(f"wrote {out}: {demo.n_frames} frames{rate} from {fmt}, joints {', '.join(demo.joint_names)}")
    for note in notes:
        print(f"retarget convert: warning: {note}", file=sys.stderr)
    return 0
