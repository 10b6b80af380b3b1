"""The per-file work of a comparison: read and clean one recording, run each method on it,
evaluate (:func:`compare_file`, wrapped by the picklable :func:`compare_one` that batch workers
call), and expand folders into recordings (:func:`collect_recordings`, :func:`collect_items`).

:mod:`retarget.evaluation.compare` runs this over many files through :mod:`retarget.batch`;
the batch tasks call it per file, so it sits below both.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, RetargetError
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.evaluation.paper import TARGETS_FILE, load_author_targets
from retarget.mapping import get_method
from retarget.metrics.pose import evaluate, summarise_evaluations
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers import canonical, detect_format, load
from retarget.skeleton.cleaning import clean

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
