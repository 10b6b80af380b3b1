"""Run several mapping methods on the same demonstrations and compare their metrics.

:func:`compare_files` returns one JSON-ready object::

    {"files": [{"file": ..., "frames": ..., "kind": ..., "mirror": ...,
                "linear": {metrics}, "volumetric": {metrics}, "optimised": {metrics}}, ...],
     "summary": {"linear": {metrics}, ...},
     "methods": [...], "settings": {...}}

Each metrics object is :func:`retarget.metrics.pose.summarise_evaluations` (pose error
mean/p95, hand error, collision frames, min clearance, limit violations, jerk, ms per
frame); the summary pools the frames of every file. ``linear`` is the default
(calibrated) preset. On the paper authors' key poses (``kind == "key_poses"`` with
their ``robot_angles_qt.csv`` beside the file) each method also reports
``target_diff_deg_mean`` and ``target_diff_deg`` per joint: the mean absolute
difference to the authors' robot targets. Those targets mirror the performer, so key
poses are always compared with ``mirror=True``.

The per-file work is :func:`compare_file`, a top-level function of picklable
arguments, so a caller can fan files out to a process pool (``map_fn=pool.map``).
A file that cannot be read gives ``{"file": ..., "error": "..."}`` and is left out of
the summary.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import RetargetError, UnknownNameError

METHODS: tuple[str, ...] = ("linear", "volumetric", "optimised")


def _targets_for(demo: Any) -> Any:
    """The authors' robot targets aligned to a key-pose demonstration, or None."""
    if demo.kind != "key_poses" or not demo.source or demo.labels is None:
        return None
    from retarget.paper_eval import TARGETS_FILE, load_author_targets

    folder = Path(demo.source).parent
    if not (folder / TARGETS_FILE).exists():
        return None
    targets = load_author_targets(folder)
    index = {lab: i for i, lab in enumerate(targets.labels or ())}
    if not all(lab in index for lab in demo.labels):
        return None
    return targets.positions[[index[lab] for lab in demo.labels]]


def _load(path: str, max_frames: int | None) -> Any:
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = load(path)
    if demo.kind == "motion":
        demo = clean(demo)  # independent key poses are not a time series to clean
    if max_frames is not None and demo.n_frames > max_frames:
        demo = demo.select_frames(slice(0, max_frames))
    return demo


def compare_file(path: str, methods: Sequence[str] = METHODS, *, mirror: bool = False, mode: str = "trajectory",
                 max_frames: int | None = None, model: Any = None, collision: Any = None
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    """All methods on one recording: its entry of the ``files`` list, and the raw
    :class:`~retarget.metrics.pose.PoseEvaluation` per method (for pooling)."""
    from retarget.mapping import get_method
    from retarget.metrics.pose import evaluate, summarise_evaluations
    from retarget.robot import QT_JOINT_NAMES, load_collision_model, load_model

    model = load_model() if model is None else model
    collision = load_collision_model(model) if collision is None else collision
    entry: dict[str, Any] = {"file": str(path)}
    try:
        demo = _load(str(path), max_frames)
    except RetargetError as exc:
        entry["error"] = str(exc)
        return entry, {}
    use_mirror = True if demo.kind == "key_poses" else mirror
    entry.update({"frames": demo.n_frames, "kind": demo.kind, "mirror": use_mirror})
    targets = _targets_for(demo)
    evaluations: dict[str, Any] = {}
    for method in methods:
        options: dict[str, Any] = {"mirror": use_mirror, "model": model}
        if method == "optimised":
            options.update(mode=mode, collision=collision)
        t0 = time.perf_counter()
        out = get_method(method)(demo, **options)
        seconds = time.perf_counter() - t0
        ev = evaluate(demo, out, model=model, collision=collision, mirror=use_mirror, seconds=seconds)
        evaluations[method] = ev
        metrics = summarise_evaluations([ev])
        if targets is not None:
            diff = np.degrees(np.abs(out.reordered(QT_JOINT_NAMES).positions - targets))
            metrics["target_diff_deg_mean"] = float(np.mean(diff))
            metrics["target_diff_deg"] = {n: float(v) for n, v in zip(QT_JOINT_NAMES, diff.mean(axis=0))}
        if method == "optimised":
            metrics["fallback_frames"] = len(out.diagnostics.get("fallbacks", []))
        entry[method] = metrics
    return entry, evaluations


def expand_paths(paths: Iterable[str]) -> list[str]:
    """Files as given; a directory stands for its readable recordings (sorted)."""
    from retarget.skeleton.readers import detect_format

    out: list[str] = []
    for p in map(Path, paths):
        if p.is_dir():
            for child in sorted(p.iterdir()):
                if not child.is_file() or child.suffix.lower() in (".md", ".tagstream"):
                    continue
                try:
                    detect_format(child)
                except RetargetError:
                    continue
                out.append(str(child))
        else:
            out.append(str(p))
    return out


def compare_files(
    paths: Sequence[str],
    methods: Sequence[str] = METHODS,
    *,
    mirror: bool = False,
    mode: str = "trajectory",
    max_frames: int | None = None,
    model: Any = None,
    collision: Any = None,
    map_fn: Callable[..., Iterable[Any]] = map,
    progress: bool = False,
) -> dict[str, Any]:
    """Every method on every file, in the JSON shape of the module docstring.

    Args:
        paths: recordings (directories are expanded, see :func:`expand_paths`).
        methods: names registered in :mod:`retarget.mapping`.
        mirror: the robot mirrors the performer (key poses: always, see above).
        mode: the optimised method's mode.
        max_frames: use only the first frames of each file (quick runs).
        map_fn: ``map``-like function over files (e.g. a process pool's ``map``); with
            the default, one robot model is shared by all files.
        progress: a tqdm bar over files.
    """
    from retarget.mapping import METHODS as REGISTERED
    from retarget.metrics.pose import summarise_evaluations

    for m in methods:
        if m not in REGISTERED:
            raise UnknownNameError("method", m, REGISTERED)
    files = expand_paths(paths)
    if map_fn is map and model is None:
        from retarget.robot import load_collision_model, load_model

        model = load_model()
        collision = load_collision_model(model) if collision is None else collision
    work = partial(compare_file, methods=tuple(methods), mirror=mirror, mode=mode, max_frames=max_frames,
                   model=model, collision=collision)
    results: Iterable[Any] = map_fn(work, files)
    if progress:
        from tqdm import tqdm

        results = tqdm(results, total=len(files), desc="compare", unit="file")
    entries, pooled = [], {m: [] for m in methods}
    for entry, evaluations in results:
        entries.append(entry)
        for m, ev in evaluations.items():
            pooled[m].append(ev)
    summary = {m: summarise_evaluations(evs) for m, evs in pooled.items()}
    return {"files": entries, "summary": summary, "methods": list(methods),
            "settings": {"mirror": mirror, "mode": mode, "max_frames": max_frames}}


def format_table(result: dict[str, Any]) -> str:
    """A plain-text table of the summary (one row per method)."""
    cols = [("pose_error_deg_mean", "pose err mean (deg)", "{:.2f}"), ("pose_error_deg_p95", "p95 (deg)", "{:.2f}"),
            ("hand_error_norm", "hand err (arm len)", "{:.3f}"), ("collision_frames", "collision frames", "{:d}"),
            ("min_clearance_m", "min clearance (mm)", "{:.1f}"), ("limit_violations", "limit viol.", "{:d}"),
            ("jerk_rms", "jerk rms (rad/s^3)", "{:.1f}"), ("ms_per_frame", "ms/frame", "{:.3f}")]
    header = ["method"] + [c[1] for c in cols]
    rows = [header]
    for method, metrics in result["summary"].items():
        row = [method]
        for key, _title, fmt in cols:
            v = metrics.get(key)
            if v is None:
                row.append("-")
            elif key == "min_clearance_m":
                row.append(fmt.format(1000 * v))
            else:
                row.append(fmt.format(v))
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    frames = next(iter(result["summary"].values()), {}).get("frames", 0)
    n_ok = sum(1 for f in result["files"] if "error" not in f)
    lines.append(f"{n_ok} file(s), {frames} frames" + "".join(
        f"\n  skipped {f['file']}: {f['error']}" for f in result["files"] if "error" in f))
    return "\n".join(lines)
