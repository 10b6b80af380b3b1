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
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from retarget.batch.store import decode_evaluations
from retarget.errors import UnknownNameError
from retarget.evaluation.per_file import (  # noqa: F401  (re-exported: the per-file work)
    METHODS,
    PerFile,
    PerFileResult,
    collect_items,
    collect_recordings,
    compare_file,
    compare_one,
    load_recording,
    split_result,
)
from retarget.mapping import METHODS as REGISTERED
from retarget.metrics.pose import summarise_evaluations
from retarget.robot import Robot
from retarget.batch.engines import make_engine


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
