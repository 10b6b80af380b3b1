"""Run several mapping methods on the same demonstrations and compare their metrics.

:func:`compare_files` returns one JSON-ready object::

    {"files": [{"file": ..., "dataset": ..., "frames": ..., "kind": ..., "mirror": ...,
                "linear": {metrics}, "volumetric": {metrics}, "optimised": {metrics}}, ...],
     "summary": {"linear": {metrics}, ...},
     "methods": [...], "settings": {...}}

Each metrics object is :func:`retarget.metrics.pose.summarise_evaluations` (pose error
mean/p95, hand error, collision frames, min clearance, limit violations, jerk, ms per
frame); the summary pools the frames of every file. ``linear`` is the default
(calibrated) preset. On the paper authors' key poses (``kind == "key_poses"`` with
their ``robot_angles_qt.csv`` beside the file) each method also reports
``target_diff_deg_mean`` and ``target_diff_deg`` per joint: the mean absolute
difference to the authors' chosen robot poses (hand-set per key pose, not their
mapping's output; see :mod:`retarget.paper_eval`). Those poses mirror the performer,
so key poses are always compared with ``mirror=True``.

The per-file work is :func:`compare_file` (wrapped by :func:`compare_one`, a
top-level function of picklable arguments); :func:`compare_files` runs it in this
process or fans the files out to a process pool (``workers``), with a tqdm bar.
Folders are expanded by :func:`collect_recordings` (recursively; each file gets
a ``dataset``: the first sub-folder). A file that cannot be read, or whose
comparison crashes, gives ``{"file": ..., "error": "..."}`` and is left out of
the summary. :mod:`retarget.viz.report` adds per-file statistics, per-dataset
statistics and the report folder on top.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, RetargetError, UnknownNameError

METHODS: tuple[str, ...] = ("linear", "volumetric", "optimised")


def _targets_for(demo: Any) -> Any:
    """The authors' chosen robot poses aligned to a key-pose demonstration, or None."""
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


def compare_file(source: str | os.PathLike[str] | Any, methods: Sequence[str] = METHODS, *, mirror: bool = False,
                 mode: str = "trajectory", max_frames: int | None = None, model: Any = None, collision: Any = None,
                 return_motions: bool = False) -> tuple[dict[str, Any], ...]:
    """All methods on one recording: its entry of the ``files`` list, and the raw
    :class:`~retarget.metrics.pose.PoseEvaluation` per method (for pooling).

    Args:
        source: a recording path (read and cleaned here), or a
            :class:`~retarget.skeleton.demonstration.Demonstration` used as it is.
        return_motions: also return the mapped :class:`~retarget.motion.JointPath` per method.

    Returns:
        ``(entry, evaluations)``, or ``(entry, evaluations, motions)`` with ``return_motions``.
        A recording that cannot be read gives ``({"file": ..., "error": ...}, {})`` (plus ``{}``).
    """
    from retarget.mapping import get_method
    from retarget.metrics.pose import evaluate, summarise_evaluations
    from retarget.robot import QT_JOINT_NAMES, load_collision_model, load_model
    from retarget.skeleton.demonstration import Demonstration

    model = load_model() if model is None else model
    collision = load_collision_model(model) if collision is None else collision
    given = isinstance(source, Demonstration)
    entry: dict[str, Any] = {"file": str(source.source if given else source)}
    try:
        demo = source if given else _load(str(source), max_frames)
    except RetargetError as exc:
        entry["error"] = str(exc)
        return (entry, {}, {}) if return_motions else (entry, {})
    use_mirror = True if demo.kind == "key_poses" else mirror
    entry.update({"frames": demo.n_frames, "kind": demo.kind, "mirror": use_mirror})
    targets = _targets_for(demo)
    evaluations: dict[str, Any] = {}
    motions: dict[str, Any] = {}
    for method in methods:
        options: dict[str, Any] = {"mirror": use_mirror, "model": model}
        if method == "optimised":
            options.update(mode=mode, collision=collision)
        run = get_method(method)  # imports outside the timed call
        t0 = time.perf_counter()
        out = run(demo, **options)
        seconds = time.perf_counter() - t0
        ev = evaluate(demo, out, model=model, collision=collision, mirror=use_mirror, seconds=seconds)
        evaluations[method], motions[method] = ev, out
        metrics = summarise_evaluations([ev])
        if targets is not None:
            diff = np.degrees(np.abs(out.reordered(QT_JOINT_NAMES).positions - targets))
            metrics["target_diff_deg_mean"] = float(np.mean(diff))
            metrics["target_diff_deg"] = {n: float(v) for n, v in zip(QT_JOINT_NAMES, diff.mean(axis=0))}
        if method == "optimised":
            metrics["fallback_frames"] = len(out.diagnostics.get("fallbacks", []))
        entry[method] = metrics
    return (entry, evaluations, motions) if return_motions else (entry, evaluations)


#: Files never taken for recordings when a folder is expanded.
_SKIP_SUFFIXES = {".md", ".tagstream", ".png", ".html", ".yaml", ".yml", ".py", ".pdf"}

#: The per-file work of :func:`compare_files`: ``(path, methods, options) -> (entry, evaluations)``
#: (or just the entry); a picklable top-level function when run in a process pool.
PerFile = Callable[[str, Sequence[str], Mapping[str, Any]], Any]
PerFileResult = tuple[dict[str, Any], dict[str, Any]]


def collect_recordings(inputs: Iterable[str | os.PathLike[str]]) -> list[tuple[Path, str]]:
    """Files to compare, each with its dataset name, in a stable order.

    A file argument is taken as it is (dataset: its folder's name). A folder is
    searched recursively for files a reader recognises (hidden entries and
    documentation, figures, tag streams skipped); the dataset is the first
    sub-folder below it (or the folder's own name for files directly inside).

    Raises:
        InputError: an argument that does not exist, or no recording found at all.
    """
    from retarget.skeleton.readers import detect_format

    out: list[tuple[Path, str]] = []
    for arg in inputs:
        p = Path(arg)
        if p.is_file():
            out.append((p, p.parent.name or "."))
        elif p.is_dir():
            for f in sorted(x for x in p.rglob("*") if x.is_file()):
                rel = f.relative_to(p)
                if f.suffix.lower() in _SKIP_SUFFIXES or any(part.startswith(".") for part in rel.parts):
                    continue
                try:
                    detect_format(f)
                except InputError:
                    continue
                out.append((f, rel.parts[0] if len(rel.parts) > 1 else (p.resolve().name or ".")))
        else:
            raise InputError("no such file or folder", file=str(p))
    if not out:
        raise InputError(f"no recordings found in {', '.join(str(a) for a in inputs)}")
    return out


def compare_one(path: str, methods: Sequence[str], options: Mapping[str, Any] | None = None) -> PerFileResult:
    """:func:`compare_file` on one recording, never raising (the default per-file work).

    Returns ``(entry, evaluations)`` as ``compare_file`` does; a crash inside it
    becomes ``({"file": path, "error": "..."}, {})`` so one file does not stop a batch.
    """
    try:
        return compare_file(path, tuple(methods), **dict(options or {}))
    except Exception as exc:  # noqa: BLE001 - a batch reports a crash per file and goes on
        return {"file": path, "error": f"{type(exc).__name__}: {exc}"}, {}


def _split(result: Any, path: str) -> PerFileResult:
    """A per-file function may return ``(entry, evaluations)`` or just the entry."""
    if isinstance(result, tuple) and len(result) == 2:
        return dict(result[0]), dict(result[1] or {})
    if isinstance(result, Mapping):
        return dict(result), {}
    return {"file": path, "error": f"per-file comparison returned {type(result).__name__}"}, {}


def _run(func: PerFile, files: Sequence[str], methods: tuple[str, ...], options: Mapping[str, Any],
         workers: int, progress: bool) -> list[PerFileResult]:
    """``func`` on every file, in this process or a process pool; results in input order."""
    from tqdm import tqdm

    records: list[PerFileResult | None] = [None] * len(files)
    bar = tqdm(total=len(files), desc="compare", unit="file", disable=not progress, dynamic_ncols=True)
    try:
        if workers == 1:
            for i, f in enumerate(files):
                records[i] = _split(func(f, methods, options), f)
                bar.update(1)
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = {pool.submit(func, f, methods, options): i for i, f in enumerate(files)}
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        records[i] = _split(fut.result(), files[i])
                    except Exception as exc:  # noqa: BLE001 - a dead worker fails its file only
                        records[i] = ({"file": files[i], "error": f"{type(exc).__name__}: {exc}"}, {})
                    bar.update(1)
    finally:
        bar.close()
    return [r for r in records if r is not None]


def compare_files(
    paths: Iterable[str | os.PathLike[str]],
    methods: Sequence[str] = METHODS,
    *,
    workers: int | None = 1,
    progress: bool = False,
    mirror: bool = False,
    mode: str = "trajectory",
    max_frames: int | None = None,
    model: Any = None,
    collision: Any = None,
    per_file: PerFile | None = None,
) -> dict[str, Any]:
    """Every method on every file, in the JSON shape of the module docstring.

    Args:
        paths: recording files and/or folders (see :func:`collect_recordings`).
        methods: names registered in :mod:`retarget.mapping`.
        workers: processes (``None``: one per core); 1 runs in this process and
            shares one robot model (``model``/``collision``) among all files.
        progress: a tqdm bar over files (stderr).
        mirror: the robot mirrors the performer (key poses: always, see above).
        mode: the optimised method's mode.
        max_frames: use only the first frames of each file (quick runs).
        per_file: replaces :func:`compare_one` (a picklable top-level function
            ``(path, methods, options) -> (entry, evaluations)`` or ``-> entry``).

    Returns:
        ``files`` (input order, each entry with its ``dataset``), ``summary`` (the
        frames of every file pooled, per method that returned evaluations),
        ``methods`` and ``settings``.

    Raises:
        UnknownNameError: a method that is not registered.
        InputError: a path that does not exist, or no recording at all.
    """
    from retarget.mapping import METHODS as REGISTERED
    from retarget.metrics.pose import summarise_evaluations

    for m in methods:
        if m not in REGISTERED:
            raise UnknownNameError("method", m, REGISTERED)
    methods = tuple(methods)
    items = collect_recordings(paths)
    files = [str(f) for f, _ in items]
    workers = min(max(1, int(workers or os.cpu_count() or 1)), len(items))
    settings = {"mirror": mirror, "mode": mode, "max_frames": max_frames}
    options: dict[str, Any] = dict(settings)
    if workers == 1 and per_file is None:
        from retarget.robot import load_collision_model, load_model

        options["model"] = model = load_model() if model is None else model
        options["collision"] = load_collision_model(model) if collision is None else collision
    records = _run(per_file or compare_one, files, methods, options, workers, progress)
    entries, pooled = [], {m: [] for m in methods}
    for (f, dataset), (entry, evaluations) in zip(items, records):
        entries.append({**entry, "file": str(f), "dataset": dataset})
        for m, ev in evaluations.items():
            pooled.setdefault(m, []).append(ev)
    summary = {m: summarise_evaluations(evs) for m, evs in pooled.items() if evs}
    return {"files": entries, "summary": summary, "methods": list(methods), "settings": settings}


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
