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
mapping's output; see :mod:`retarget.evaluation.paper`). Those poses mirror the performer,
so key poses are always compared with ``mirror=True``.

The per-file work is :func:`compare_file` (wrapped by :func:`compare_one`, a
top-level function of picklable arguments); :func:`compare_files` runs it through
:mod:`retarget.batch` - in this process, a process pool or a Dask cluster (``engine``,
``workers``, ``scheduler``), with a tqdm bar - storing each file's result as it
finishes (``out_dir``, resumable) and pooling the summary from the stored results.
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
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.batch.store import decode_evaluations
from retarget.evaluation.paper import TARGETS_FILE, load_author_targets
from retarget.mapping import METHODS as REGISTERED, get_method
from retarget.metrics.pose import evaluate, summarise_evaluations
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers import canonical, detect_format, load

METHODS: tuple[str, ...] = ("linear", "volumetric", "optimised")


def _targets_for(demo: Any) -> Any:
    """The authors' chosen robot poses aligned to a key-pose demonstration, or None."""
    if demo.kind != "key_poses" or not demo.source or demo.labels is None:
        return None

    folder = Path(demo.source).parent
    if not (folder / TARGETS_FILE).exists():
        return None
    targets = load_author_targets(folder)
    index = {lab: i for i, lab in enumerate(targets.labels or ())}
    if not all(lab in index for lab in demo.labels):
        return None
    return targets.positions[[index[lab] for lab in demo.labels]]


def _reader_for(path: str | os.PathLike[str], column_map: str | None) -> dict[str, Any]:
    """``load`` options: the detected reader, or with ``column_map`` the ``columns`` reader for a
    file no reader recognises."""
    if column_map is None:
        return {}

    try:
        detect_format(path)
        return {}
    except InputError:
        return {"format": "columns", "map": column_map}


def _is_recording(f: Path, column_map: str | None) -> bool:
    """Whether a file found in a folder is a recording to compare.

    JSON files are recordings only when they are this project's canonical skeletons
    (``.skel.json`` or its content marker): motion files, reports and manifests beside the
    recordings are not failed recordings. With ``column_map`` any other file no reader
    recognises is read through the map.
    """
    name = f.name.lower()
    if name.endswith(".json") and not name.endswith(".skel.json"):
        try:
            with open(f, encoding="utf-8", errors="replace") as fh:
                head = fh.read(8192)
        except OSError:
            return False
        return canonical.looks_like(head)
    try:
        detect_format(f)
        return True
    except InputError:
        return column_map is not None and f.suffix.lower() not in (".json", ".gz")


def load_recording(path: str, max_frames: int | None = None, column_map: str | None = None) -> Any:
    """A recording read and cleaned as every comparison sees it (key poses are not cleaned:
    they are no time series), cut to its first ``max_frames`` frames. ``column_map``: read a
    file no reader recognises through this column map (``--format columns``)."""
    from retarget.skeleton.cleaning import clean

    demo = load(path, **_reader_for(path, column_map))
    if demo.kind == "motion":
        demo = clean(demo)  # independent key poses are not a time series to clean
    if max_frames is not None and demo.n_frames > max_frames:
        demo = demo.select_frames(slice(0, max_frames))
    return demo


def compare_file(robot: Robot, source: str | os.PathLike[str] | Any, methods: Sequence[str] = METHODS, *,
                 mirror: bool = False, mode: str = "trajectory", max_frames: int | None = None,
                 return_motions: bool = False, neutral_head: str | float | None = None,
                 column_map: str | None = None) -> tuple[dict[str, Any], ...]:
    """All methods on one recording for ``robot``: its entry of the ``files`` list, and the raw
    :class:`~retarget.metrics.pose.PoseEvaluation` per method (for pooling).

    Args:
        robot: the robot every method maps onto (its model and collision model evaluate them).
        source: a recording path (read and cleaned here), or a
            :class:`~retarget.skeleton.demonstration.Demonstration` used as it is.
        return_motions: also return the mapped :class:`~retarget.motion.path.JointPath` per method.
        neutral_head: every method's ``neutral_head`` (``"auto"``, ``"off"``, degrees); None: their defaults.
        column_map: read a recording no reader recognises through this column map.

    Returns:
        ``(entry, evaluations)``, or ``(entry, evaluations, motions)`` with ``return_motions``.
        A recording that cannot be read gives ``({"file": ..., "error": ...}, {})`` (plus ``{}``).
    """
    model, collision = robot.model, robot.collision_model
    given = isinstance(source, Demonstration)
    entry: dict[str, Any] = {"file": str(source.source if given else source)}
    try:
        demo = source if given else load_recording(str(source), max_frames, column_map)
    except RetargetError as exc:
        entry["error"] = str(exc)
        return (entry, {}, {}) if return_motions else (entry, {})
    use_mirror = True if demo.kind == "key_poses" else mirror
    entry.update({"frames": demo.n_frames, "kind": demo.kind, "mirror": use_mirror})
    targets = _targets_for(demo)
    evaluations: dict[str, Any] = {}
    motions: dict[str, Any] = {}
    for method in methods:
        options: dict[str, Any] = {"mirror": use_mirror}
        if neutral_head is not None:
            options["neutral_head"] = neutral_head
        if method == "optimised":
            options.update(mode=mode)
        run = get_method(method)  # imports outside the timed call
        t0 = time.perf_counter()
        out = run(robot, demo, **options)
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
    return [(path, dataset) for path, dataset, _ in collect_items(inputs)]


def collect_items(inputs: Iterable[str | os.PathLike[str]],
                  column_map: str | None = None) -> list[tuple[Path, str, str]]:
    """:func:`collect_recordings` with each file's path relative to its argument (a file
    argument: its name), from which batch runs derive the file's key in their output folder.
    In a folder, only recordings count (:func:`_is_recording`)."""
    inputs = list(inputs)
    out: list[tuple[Path, str, str]] = []
    for arg in inputs:
        p = Path(arg)
        if p.is_file():
            out.append((p, p.parent.name or ".", p.name))
        elif p.is_dir():
            for f in sorted(x for x in p.rglob("*") if x.is_file()):
                rel = f.relative_to(p)
                if f.suffix.lower() in _SKIP_SUFFIXES or any(part.startswith(".") for part in rel.parts):
                    continue
                if not _is_recording(f, column_map):
                    continue
                out.append((f, rel.parts[0] if len(rel.parts) > 1 else (p.resolve().name or "."), rel.as_posix()))
        else:
            raise InputError("no such file or folder", file=str(p))
    if not out:
        raise InputError(f"no recordings found in {', '.join(str(a) for a in inputs)}")
    return out


def compare_one(robot: Robot, path: str, methods: Sequence[str],
                options: Mapping[str, Any] | None = None) -> PerFileResult:
    """:func:`compare_file` on one recording for ``robot``, never raising (the default per-file work).

    Returns ``(entry, evaluations)`` as ``compare_file`` does; a crash inside it
    becomes ``({"file": path, "error": "..."}, {})`` so one file does not stop a batch.
    """
    try:
        return compare_file(robot, path, tuple(methods), **dict(options or {}))
    except Exception as exc:  # noqa: BLE001 - a batch reports a crash per file and goes on
        return {"file": path, "error": f"{type(exc).__name__}: {exc}"}, {}


def split_result(result: Any, path: str) -> PerFileResult:
    """A per-file function may return ``(entry, evaluations)`` or just the entry."""
    if isinstance(result, tuple) and len(result) == 2:
        return dict(result[0]), dict(result[1] or {})
    if isinstance(result, Mapping):
        return dict(result), {}
    return {"file": path, "error": f"per-file comparison returned {type(result).__name__}"}, {}


def compare_files(
    robot: Robot,
    paths: Iterable[str | os.PathLike[str]],
    methods: Sequence[str] = METHODS,
    *,
    workers: int | None = 1,
    progress: bool = False,
    mirror: bool = False,
    mode: str = "trajectory",
    max_frames: int | None = None,
    neutral_head: str | float | None = None,
    column_map: str | None = None,
    per_file: PerFile | None = None,
    engine: str | Any = "local",
    scheduler: str | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Every method on every file, in the JSON shape of the module docstring.

    Each file's result is stored as it finishes (:mod:`retarget.batch.store`: under
    ``out_dir``, or a temporary folder); the summary is then pooled from the stored
    per-frame arrays in file order, so it is the same whichever engine ran the files.

    Args:
        robot: the robot of the job (workers rebuild it from its profile).
        paths: recording files and/or folders (see :func:`collect_recordings`).
        methods: names registered in :mod:`retarget.mapping`.
        workers: processes or Dask workers (``None``: one per core); with the local engine 1
            runs in this process and shares ``robot`` (its loaded models) among all files.
        progress: a tqdm bar over files (stderr): done, failed, remaining, files/s.
        mirror: the robot mirrors the performer (key poses: always, see above).
        mode: the optimised method's mode.
        max_frames: use only the first frames of each file (quick runs).
        neutral_head: every method's ``neutral_head`` (None: their defaults; recorded in the
            settings only when given, so earlier runs still resume).
        column_map: a column map (path) for the files no reader recognises (recorded in the
            settings only when given).
        per_file: replaces :func:`compare_one` (a picklable top-level function
            ``(path, methods, options) -> (entry, evaluations)`` or ``-> entry``).
        engine: ``"local"`` (process pool), ``"dask"`` (a LocalCluster, or ``scheduler``'s
            cluster), or a :class:`retarget.batch.engines.Engine`.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler (``engine="dask"``).
        out_dir: keep the per-file results and manifest there (``results/``, ``manifest.json``).
        resume: skip files ``out_dir`` already holds a result for (failed ones are redone).
        overwrite: discard the results of an earlier run in ``out_dir``.

    Returns:
        ``files`` (input order, each entry with its ``dataset``), ``summary`` (the
        frames of every file pooled, per method that returned evaluations),
        ``methods``, ``settings`` and ``engine`` (name, workers, where).

    Raises:
        UnknownNameError: a method or engine that is not registered.
        InputError: a path that does not exist, no recording at all, an ``out_dir`` that is
            a file or holds another run, Dask not installed.
    """
    import contextlib
    import tempfile

    from retarget.batch.engines import make_engine
    from retarget.batch.runner import run_batch

    for m in methods:
        if m not in REGISTERED:
            raise UnknownNameError("method", m, REGISTERED)
    methods = tuple(methods)
    settings = {"mirror": mirror, "mode": mode, "max_frames": max_frames,
                **({} if neutral_head is None else {"neutral_head": neutral_head}),
                **({} if column_map is None else {"column_map": str(Path(column_map).resolve())})}
    if isinstance(engine, str):
        engine = make_engine(engine, workers=workers, scheduler=scheduler, profile=robot.profile)
    keep = contextlib.nullcontext(out_dir)  # an output folder that outlives the call
    with tempfile.TemporaryDirectory(prefix="retarget-compare-") if out_dir is None else keep as out:
        run = run_batch(robot, "compare", paths, out, methods=methods, settings=settings, engine=engine,
                        resume=resume, overwrite=overwrite, progress=progress, per_file=per_file)
        summary = pooled_summary(run, methods)
    return {"files": run.files, "summary": summary, "methods": list(methods), "settings": settings,
            "engine": run.engine}


def pooled_summary(run: Any, methods: Sequence[str]) -> dict[str, Any]:
    """Per method, the metrics pooled over the frames of every file without error, read from
    the stored per-frame arrays in manifest order (the order fixes the floating-point sums)."""
    pooled: dict[str, list[Any]] = {m: [] for m in methods}
    for rec, entry in zip(run.recordings, run.files):
        if "error" in entry:
            continue
        for m, ev in decode_evaluations(run.store.read_arrays(rec.key), methods).items():
            pooled[m].append(ev)
    return {m: summarise_evaluations(evs) for m, evs in pooled.items() if evs}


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
