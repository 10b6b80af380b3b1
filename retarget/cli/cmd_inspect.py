"""``retarget inspect FILE``: what a recording contains, and what cleaning would repair.

Prints the detected format, frames, rate, duration, joints (with the fraction of
valid samples), the cleaning report (:func:`retarget.skeleton.cleaning.clean`;
the file itself is never changed) and the segments found in the cleaned motion.
``--json`` prints one JSON object instead, with at least the keys ``format``,
``frames``, ``fps``, ``duration_s``, ``joints``, ``repaired_frames`` (input frame
indices), ``repairs``, ``kind`` and ``segments``. A set of key poses
(``kind == "key_poses"``) has no rate or duration: ``fps`` and ``duration_s`` are
null and ``poses`` counts them.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "inspect",
        help="show a recording's format, frames, rate, joints, cleaning report and segments",
        description="Load a recording (any supported format, detected from its content), report "
        "what it holds and what cleaning would repair. Nothing is written.",
    )
    p.add_argument("file", metavar="FILE", help="recording (.txt, .csv, .bvh, .skel.json ...)")
    p.add_argument("--format", metavar="F", help="reader to use instead of detecting it "
                   "(msr_action3d, msrc12, kinect_v2, bvh, nuitrack_paper, nuitrack_csv, canonical)")
    p.add_argument("--map", metavar="MAP.yaml", default=None,
                   help="column map of another tracker's text file (implies --format columns; docs/formats.md)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run)


def _clean(demo: Any) -> tuple[Any, bool, str]:
    """Cleaned demonstration, whether cleaning ran, and why not if it did not."""
    try:
        from retarget.skeleton.cleaning import clean
    except ImportError as exc:  # cleaning not installed/built: report no repairs
        return demo, False, f"cleaning unavailable ({exc})"
    return clean(demo), True, ""


def _segments(demo: Any) -> tuple[list[dict[str, Any]], str]:
    """Segments of the cleaned demonstration, and the method used (or why none)."""
    if demo.segments:
        return [_segment_dict(s) for s in demo.segments], "from file"
    if demo.kind != "motion" or demo.n_frames < 2:
        return [], "none (key poses)" if demo.kind != "motion" else "none (too short)"
    try:
        from retarget.skeleton.segmentation import segment
    except ImportError as exc:
        return [], f"unavailable ({exc})"
    from retarget.errors import RetargetError

    method = "labels" if demo.metadata.get("action_points") else "auto"
    try:
        segmented = segment(demo, method)
    except RetargetError as exc:  # e.g. action points outside the cleaned recording
        return [], f"none ({method} segmentation failed: {exc})"
    return [_segment_dict(s) for s in segmented.segments], method


def _segment_dict(s: Any) -> dict[str, Any]:
    return {"label": str(s.label), "start": int(s.start), "stop": int(s.stop)}


def report(path: str, fmt: str | None = None, column_map: str | None = None) -> dict[str, Any]:
    """The inspection report of one recording as a JSON-ready dict (``column_map``: read it as
    ``columns`` through that map)."""
    import numpy as np

    from retarget.skeleton.readers import detect_format, load
    from retarget.skeleton.readers.columns import reader_choice

    fmt, options = reader_choice(fmt, column_map)
    name = fmt or detect_format(path)
    demo = load(path, format=name, **options)
    cleaned, cleaning_ran, cleaning_note = _clean(demo)
    segments, seg_method = _segments(cleaned)
    repairs = [{"frame": int(r.frame), "joint": None if r.joint is None else str(r.joint),
                "reason": str(r.reason), "action": str(r.action)} for r in cleaned.repairs]
    valid = demo.valid.mean(axis=0) if demo.n_frames else np.zeros(len(demo.joint_names))
    meta = demo.metadata
    # independent poses have no clock: a rate or duration would be invented by the reader
    timed = demo.kind != "key_poses"
    out: dict[str, Any] = {
        "file": str(path),
        "format": name,
        "kind": demo.kind,
        "frame": demo.frame,
        "frames": demo.n_frames,
        "fps": round(demo.fps, 6) if timed else None,
        "duration_s": round(demo.duration_s, 6) if timed else None,
        "joints": list(demo.joint_names),
        "valid_fraction": {j: round(float(v), 4) for j, v in zip(demo.joint_names, valid)},
        "cleaning": "ran" if cleaning_ran else cleaning_note,
        "frames_after_cleaning": cleaned.n_frames,
        "repaired_frames": sorted({int(r.frame) for r in cleaned.repairs if r.frame >= 0}),
        "repairs": repairs,
        "segments": segments,
        "segmentation": seg_method,
    }
    if not timed:
        out["poses"] = demo.n_frames
    for key in ("sensor", "label", "action", "gesture", "subject", "participant", "user"):
        value = meta.get(key)
        if isinstance(value, (str, int, float)):
            out.setdefault("source_info", {})[key] = value
    if "action_points" in meta:
        out["action_points"] = len(meta["action_points"])
    if demo.labels is not None:
        out["labels"] = len(set(demo.labels))
    return out


def _text(r: dict[str, Any]) -> str:
    lines = [
        f"file       {r['file']}",
        f"format     {r['format']} ({r['kind']})",
        f"poses      {r['poses']} key poses (independent: no rate, no duration)" if "poses" in r else
        f"frames     {r['frames']}" + ("" if r["kind"] != "motion" else
                                       f" at {r['fps']:.2f} Hz, {r['duration_s']:.2f} s"),
    ]
    for key, value in r.get("source_info", {}).items():
        lines.append(f"{key:<10} {value}")
    if "action_points" in r:
        lines.append(f"annotated  {r['action_points']} action points")
    if "labels" in r:
        lines.append(f"labels     {r['labels']} distinct")
    low = [f"{j} {100 * v:.0f}%" for j, v in r["valid_fraction"].items() if v < 0.999]
    lines.append(f"joints     {len(r['joints'])}: {', '.join(r['joints'])}")
    lines.append("valid      all joints tracked in every frame" if not low else
                 f"valid      below 100%: {', '.join(low)}")
    if r["cleaning"] != "ran":
        lines.append(f"cleaning   {r['cleaning']}; no repairs reported")
    elif not r["repairs"]:
        lines.append("cleaning   nothing to repair")
    else:
        counts: dict[tuple[str, str], int] = {}
        for rep in r["repairs"]:
            k = (rep["reason"], rep["action"])
            counts[k] = counts.get(k, 0) + 1
        what = ", ".join(f"{n} {reason} {action}" for (reason, action), n in sorted(counts.items()))
        lines.append(f"cleaning   {len(r['repairs'])} repairs in {len(r['repaired_frames'])} frames "
                     f"({what}); {r['frames_after_cleaning']} frames kept")
        lines.append(f"           repaired frames: {_ranges(r['repaired_frames'])}")
    if r["segments"]:
        spans = ", ".join(f"{s['label']} [{s['start']}, {s['stop']})" for s in r["segments"][:12])
        more = "" if len(r["segments"]) <= 12 else f", ... ({len(r['segments'])} in all)"
        lines.append(f"segments   {len(r['segments'])} ({r['segmentation']}): {spans}{more}")
    else:
        lines.append(f"segments   {r['segmentation']}" if r["segmentation"].startswith(("none", "unavailable"))
                     else "segments   none found")
    return "\n".join(lines)


def _ranges(frames: list[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2, 5"``."""
    out: list[str] = []
    last: int | None = None
    for f in frames:
        if last is not None and f == last + 1:
            out[-1] = f"{out[-1].split('-')[0]}-{f}"
        else:
            out.append(str(f))
        last = f
    return ", ".join(out) or "none"


def run(args: argparse.Namespace) -> int:
    r = report(args.file, args.format, args.map)
    print(json.dumps(r, separators=(",", ":")) if args.json else _text(r))
    return 0
