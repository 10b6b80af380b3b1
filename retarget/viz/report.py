"""Comparison reports over many recordings: statistics and ``report.md``/``report.json``.

The batch runner is :func:`retarget.evaluation.compare.compare_files` (process pool, progress,
per-file errors, datasets); :func:`compare_many` calls it (one worker per core by
default, a tqdm progress bar) and returns the JSON of ``retarget compare --json``::

    {"files": [{"file", "frames", ..., "<method>": {metrics}, "dataset"} | {"file", "error", "dataset"}],
     "summary": {method: {metrics pooled over the frames of every file}},
     "methods": [...], "settings": {...}}

extended with ``file_stats`` (per method and metric: mean, std and count of the
per-file values), ``datasets`` (the same per dataset: the first sub-folder of a
folder argument) and ``failed``. :func:`write_report` turns it into a folder:
``report.json`` (all of it), ``report.md`` (tables and figures) and ``figures/*.png``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from retarget.robot import Robot
from retarget.evaluation.compare import compare_files
from retarget.motion.path import jsonable, write_atomic

if TYPE_CHECKING:
    from retarget.evaluation.compare import PerFile

DEFAULT_METHODS: tuple[str, ...] = ("linear", "optimised")
#: Metrics of the bar charts and the headline table, when present.
HEADLINE_METRICS: tuple[str, ...] = ("pose_error_deg_mean", "collision_frames", "min_clearance_m",
                                     "hand_error_norm", "jerk_rms", "ms_per_frame")


# --------------------------------------------------------------------------- batch
def method_metrics(entry: Mapping[str, Any], method: str) -> dict[str, Any]:
    """The metrics object of ``method`` in a file entry (empty if absent or failed)."""
    m = entry.get(method)
    return dict(m) if isinstance(m, Mapping) and not entry.get("error") else {}


def compare_many(
    robot: Robot,
    paths: Iterable[str | os.PathLike[str]],
    methods: Sequence[str] = DEFAULT_METHODS,
    *,
    workers: int | None = None,
    progress: bool = True,
    options: Mapping[str, Any] | None = None,
    per_file: PerFile | None = None,
) -> dict[str, Any]:
    """:func:`retarget.evaluation.compare.compare_files` (one worker per core by default, a progress
    bar), with the report layer on top: ``file_stats``, ``datasets`` and ``failed``.

    Args:
        robot: the robot of the comparison (:func:`~retarget.evaluation.compare.compare_files`).
        paths: recording files and/or folders (searched recursively).
        methods: mapping method names (see :data:`retarget.mapping.METHODS`).
        workers: processes (default: ``os.cpu_count()``); 1 runs in this process.
        progress: show a tqdm bar on stderr.
        options: keyword options of :func:`retarget.evaluation.compare.compare_files` (``mirror``,
            ``mode``, ``max_frames``); recorded as ``settings``.
        per_file: replaces :func:`retarget.evaluation.compare.compare_one` (see ``compare_files``).

    Returns:
        The ``retarget compare --json`` object plus ``file_stats``, ``datasets``, ``failed``
        (see the module docstring); files in input order.
    """
    return with_statistics(compare_files(robot, paths, methods, workers=workers, progress=progress, per_file=per_file,
                                         **dict(options or {})))


def with_statistics(result: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`retarget.evaluation.compare.compare_files`' result plus ``file_stats``, ``datasets``, ``failed``."""
    return summarise(list(result["files"]), list(result["methods"]), summary=result.get("summary"),
                     settings=result.get("settings"))


def _stats(values: list[float]) -> dict[str, float | int | None]:
    n = len(values)
    if n == 0:
        return {"mean": None, "std": None, "n": 0}
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / n)
    return {"mean": mean, "std": std, "n": n}


def _numeric(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def method_stats(files: Sequence[Mapping[str, Any]], methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per method and numeric metric: mean, std and count over the files without error."""
    out: dict[str, dict[str, Any]] = {}
    for m in methods:
        values: dict[str, list[float]] = {}
        for rec in files:
            for k, v in method_metrics(rec, m).items():
                if _numeric(v):
                    values.setdefault(k, []).append(float(v))
        out[m] = {k: _stats(v) for k, v in values.items()}
    return out


def summarise(files: list[dict[str, Any]], methods: Sequence[str], *,
              summary: Mapping[str, Any] | None = None, settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The whole comparison result from file entries (see the module docstring).

    ``summary`` is the frame-pooled metrics per method (``compare_files``'); for a
    method it lacks (no evaluations pooled, e.g. a stand-in per-file function), the
    per-file means stand in.
    """
    datasets: dict[str, list[dict[str, Any]]] = {}
    for rec in files:
        datasets.setdefault(rec.get("dataset", "."), []).append(rec)
    stats = method_stats(files, methods)
    means = {m: {k: s["mean"] for k, s in per.items()} for m, per in stats.items()}
    summary = dict(summary or {})
    summary.update({m: means[m] for m in methods if m not in summary})
    return {
        "files": files,
        "summary": dict(summary),
        "methods": list(methods),
        "settings": dict(settings or {}),
        "file_stats": stats,
        "datasets": {ds: method_stats(recs, methods) for ds, recs in datasets.items()},
        "failed": [{"file": r["file"], "error": r["error"]} for r in files if r.get("error")],
    }


# --------------------------------------------------------------------------- report
def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.3e}"
    return str(v).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return lines


#: Metrics that are totals over the pooled frames (no spread over files applies).
POOLED_TOTALS = frozenset({"collision_frames", "limit_violations", "frames"})


def _means(stats: Mapping[str, Mapping[str, Mapping[str, Any]]], key: str) -> dict[str, dict[str, Any]]:
    return {m: {k: s.get(key) for k, s in per.items()} for m, per in stats.items()}


def _metric_order(summary: Mapping[str, Any], methods: Sequence[str]) -> tuple[list[str], list[str], list[str]]:
    """``(numeric metric names, table order: headline first, metrics drawn as bars)``."""
    metric_names: list[str] = []
    for m in methods:
        metric_names += [k for k, v in (summary.get(m) or {}).items() if k not in metric_names and _numeric(v)]
    ordered = [k for k in HEADLINE_METRICS if k in metric_names] + [k for k in metric_names if k not in HEADLINE_METRICS]
    bar_metrics = [k for k in ("pose_error_deg_mean", "collision_frames") if k in metric_names]
    return metric_names, ordered, bar_metrics


def _bar_figures(result: Mapping[str, Any], methods: Sequence[str], bar_metrics: Sequence[str],
                 fig_dir: Path) -> list[tuple[str, Path]]:
    """The bar charts (all files; per dataset when there are several) as ``(caption, png)``."""
    from retarget.viz.figures import dataset_bars_figure, save_figure

    summary, stats, datasets = result["summary"], result["file_stats"], result["datasets"]
    overall = {"all files": {m: dict(summary.get(m) or {}) for m in methods}}
    # error bars (std over files) belong on per-frame means; a pooled total (collision frames of
    # all files) is one count, not a mean of the files, so it gets none
    spread = ({"all files": {m: {k: v for k, v in per.items() if k not in POOLED_TOTALS}
                             for m, per in _means(stats, "std").items()}} if len(result["files"]) > 1 else None)
    images = [("Pose error and collision frames, all files (pooled; error bars on means: std over files)",
               save_figure(dataset_bars_figure(overall, metrics=bar_metrics, spread=spread,
                                               title=" vs ".join(methods) + ", all files"),
                           fig_dir / "bars_overall.png"))]
    if len(datasets) > 1:
        per_ds = {ds: _means(st, "mean") for ds, st in datasets.items()}
        per_ds_std = {ds: _means(st, "std") for ds, st in datasets.items()}
        images.append(("Pose error and collision frames per dataset (mean ± std over files)",
                       save_figure(dataset_bars_figure(per_ds, metrics=bar_metrics, spread=per_ds_std),
                                   fig_dir / "bars_per_dataset.png")))
    return images


def _linked_figures(extra_figures: Mapping[str, str | os.PathLike[str]], out: Path,
                    fig_dir: Path) -> list[tuple[str, Path]]:
    """Existing images as ``(caption, path)``, copied into ``figures/`` unless already inside ``out``."""
    import shutil

    images = []
    for caption, src in extra_figures.items():
        src = Path(src)
        if not src.is_file():
            continue
        dst = src if out.resolve() in src.resolve().parents else fig_dir / src.name
        if dst != src:
            fig_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
        images.append((caption, dst))
    return images


def _table_sections(result: Mapping[str, Any], methods: Sequence[str], ordered: Sequence[str],
                    bar_metrics: Sequence[str]) -> list[str]:
    """Markdown: pooled summary, mean ± std across files, per-dataset means."""
    summary, stats, datasets = result["summary"], result["file_stats"], result["datasets"]
    md = ["## Summary (all frames of all files pooled, as `retarget compare`)", ""]
    md += _table(["metric", *methods], [[k, *[(summary.get(m) or {}).get(k) for m in methods]] for k in ordered])
    md += [""]
    if len(result["files"]) - len(result["failed"]) > 1:
        md += ["## Across files (mean ± std of the per-file values)", ""]
        rows = []
        for k in ordered:
            row = [k]
            for m in methods:
                st = stats.get(m, {}).get(k)
                row.append("–" if not st or st["mean"] is None else
                           f"{_fmt(st['mean'])} ± {_fmt(st['std'])} (n={st['n']})")
            rows.append(row)
        md += _table(["metric", *methods], rows) + [""]
    if len(datasets) > 1:
        md += ["## Per dataset (mean of the per-file values)", ""]
        rows = []
        for ds, st in datasets.items():
            n = max((s.get("n", 0) for per in st.values() for s in per.values()), default=0)
            rows.append([ds, n, *[(st.get(m, {}).get(k) or {}).get("mean") for k in bar_metrics for m in methods]])
        md += _table(["dataset", "files", *[f"{k} {m}" for k in bar_metrics for m in methods]], rows) + [""]
    return md


def _files_section(result: Mapping[str, Any], methods: Sequence[str], metric_names: Sequence[str]) -> list[str]:
    """Markdown: one row per recording (pose error deg, collision frames, clearance m, error)."""
    head = [k for k in ("pose_error_deg_mean", "collision_frames", "min_clearance_m") if k in metric_names]
    rows = []
    for rec in result["files"]:
        cells = [method_metrics(rec, m).get(k) for k in head for m in methods]
        rows.append([Path(rec["file"]).name, rec.get("dataset", ""), *cells, rec.get("error") or ""])
    return ["## Files", ""] + _table(["file", "dataset", *[f"{k} {m}" for k in head for m in methods], "error"],
                                     rows) + [""]


def write_report(
    result: Mapping[str, Any],
    out_dir: str | os.PathLike[str],
    *,
    title: str = "Linear vs optimised retargeting",
    figures: bool = True,
    extra_figures: Mapping[str, str | os.PathLike[str]] | None = None,
    notes: Sequence[str] = (),
) -> Path:
    """Write ``report.json``, ``report.md`` and ``figures/`` into ``out_dir``; return the ``.md`` path.

    Args:
        result: :func:`compare_many`'s result, or ``retarget compare --json``'s
            (:func:`retarget.evaluation.compare.compare_files`); ``file_stats``/``datasets`` are
            computed if absent.
        figures: draw the bar charts (all files; per dataset when there are several).
        extra_figures: caption -> existing image file to link (copied into ``figures/``
            unless already inside ``out_dir``), e.g. joint angle plots or a scene screenshot.
        notes: free lines written under the title (e.g. headline numbers).
    """
    out = Path(out_dir)
    fig_dir = out / "figures"
    out.mkdir(parents=True, exist_ok=True)
    methods = list(result.get("methods") or DEFAULT_METHODS)
    if "file_stats" not in result or "datasets" not in result:
        result = summarise(list(result.get("files", [])), methods, summary=result.get("summary"),
                           settings=result.get("settings"))
    write_atomic(out / "report.json", json.dumps(jsonable(dict(result)), indent=1))
    n_files, n_failed = len(result["files"]), len(result["failed"])
    metric_names, ordered, bar_metrics = _metric_order(result["summary"], methods)

    images: list[tuple[str, Path]] = []
    if figures and bar_metrics and n_files > n_failed:
        images += _bar_figures(result, methods, bar_metrics, fig_dir)
    images += _linked_figures(extra_figures or {}, out, fig_dir)

    md = [f"# {title}", ""]
    md += [f"{n_files} recording(s), {n_failed} failed; methods: {', '.join(methods)}.", ""]
    md += list(notes) + ([""] if notes else [])
    md += _table_sections(result, methods, ordered, bar_metrics)
    if images:
        md += ["## Figures", ""]
        for caption, p in images:
            md += [f"**{caption}**", "", f"![{caption}]({p.resolve().relative_to(out.resolve()).as_posix()})", ""]
    md += _files_section(result, methods, metric_names)
    path = out / "report.md"
    write_atomic(path, "\n".join(md))
    return path
