"""Paper-style figures with matplotlib (Agg backend, headless).

Every ``*_figure`` function returns a ``matplotlib.figure.Figure`` (so tests and
notebooks can inspect it); :func:`save_figure` writes a PNG and closes it.
Angles are plotted in degrees, clearances in centimetres, times in seconds.

- :func:`joint_angles_figure`: per joint, several motions (linear, optimised, executed...).
- :func:`paper_fig4_figure`: the paper's Fig. 4: one joint's target vs executed, one panel per action.
  (Per-joint panels of one execution: :func:`retarget.viz.plots.plot_tracking`.)
- :func:`execution_error_figure`: the paper's Fig. 5: E_t (signed mean over the joints) ± the std over
  the joints of the signed errors, over tracking frames.
- :func:`clearance_figure`: clearance over time per method, contact line at 0.
- :func:`dataset_bars_figure`: per-dataset bars of metrics (pose error, collisions) per method.
- :func:`executed_on_source_clock`: an execution (robot clock) resampled onto the untimed motion's clock.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from retarget.errors import InputError
from retarget.motion.path import JointPath
from retarget.motion.timed import timing_of
from retarget.viz.animation import resample_rows

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Fixed colours so every figure shows a method the same way.
METHOD_COLOURS: dict[str, str] = {
    "linear": "tab:blue", "volumetric": "tab:purple", "optimised": "tab:green",
    "executed": "tab:orange", "target": "tab:blue", "timed": "tab:cyan",
}


def fixed_layout(fig: Figure, **margins: float) -> None:
    """:func:`retarget.viz.plots.fixed_layout` (margins and gaps in inches)."""
    from retarget.viz.plots import fixed_layout as place

    place(fig, **margins)


def _plt():  # noqa: ANN202 - the pyplot module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colour(label: str, i: int) -> str:
    return METHOD_COLOURS.get(label.split(" ")[0], f"C{i % 10}")


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 100) -> Path:
    """Write ``fig`` as PNG (parents created), close it and return the path."""
    plt = _plt()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _grid(n: int, cols: int) -> tuple[int, int]:
    cols = max(1, min(cols, n))
    return math.ceil(n / cols), cols


def joint_angles_figure(
    motions: Mapping[str, JointPath],
    *,
    joints: Sequence[str] | None = None,
    title: str = "",
    cols: int = 2,
) -> Figure:
    """One panel per joint with every motion's angle (degrees) over time.

    Args:
        motions: label -> motion, e.g. ``{"linear": ..., "optimised": ..., "executed": ...}``.
            Labels starting with "executed" are dashed.
        joints: panels (default: the first motion's joints).
    """
    if not motions:
        raise InputError("joint_angles_figure needs at least one motion")
    first = next(iter(motions.values()))
    names = tuple(joints) if joints is not None else first.joint_names
    plt = _plt()
    rows, cols = _grid(len(names), cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 1.9 * rows + 0.6), sharex=True, squeeze=False)
    for k, name in enumerate(names):
        ax = axes.flat[k]
        for i, (label, m) in enumerate(motions.items()):
            if name not in m.joint_names:
                continue
            ax.plot(m.times, np.degrees(m.column(name)), label=label, color=_colour(label, i), lw=1.2,
                    ls="--" if label.startswith("executed") else "-")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("deg", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=8)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(title or "joint angles", fontsize=10)
    fixed_layout(fig, left=0.72, right=0.15, top=0.7, bottom=0.58, hgap=0.45, wgap=0.72)
    return fig


def _target_executed(result: Any, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """(targets, executed) of one joint, degrees, from an ExecutionResult-like object or a pair."""
    if isinstance(result, tuple) and len(result) == 2:
        return np.degrees(np.asarray(result[0], float)), np.degrees(np.asarray(result[1], float))
    j = list(result.joint_names).index(joint)
    return np.degrees(result.targets[:, j]), np.degrees(result.achieved[:, j])


def paper_fig4_figure(
    actions: Mapping[str, Any],
    *,
    joint: str = "RightElbowRoll",
    title: str = "",
    cols: int = 2,
) -> Figure:
    """The paper's Fig. 4: for one joint, target ("measured") vs executed ("estimated") per action.

    Args:
        actions: action label -> an :class:`retarget.execution.pid.ExecutionResult`
            (``joint_names``, ``targets``, ``achieved`` in radians) or a pair
            ``(targets, achieved)`` of that joint's radians over the targets.
        joint: the joint shown (the paper: the right elbow).
    """
    plt = _plt()
    rows, cols = _grid(len(actions), cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 2.3 * rows + 0.5), squeeze=False)
    for ax, (label, res) in zip(axes.flat, actions.items()):
        target, executed = _target_executed(res, joint)
        k = np.arange(len(target))
        ax.plot(k, target, color="tab:blue", lw=1.2, label="measured (target)")
        ax.plot(k, executed, color="tab:orange", lw=1.2, ls="--", label="estimated (executed)")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("target index t", fontsize=8)
        ax.set_ylabel(f"{joint} (deg)", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(actions):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title or f"PID open-loop tracking, {joint}", fontsize=10)
    fig.tight_layout()
    return fig


def error_band(data: np.ndarray | Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation per tracking frame.

    Args:
        data: either one ``(T, n)`` array of per-joint errors, as given (statistics over the
            joints at each frame: of signed errors, the paper's E_t and the authors' spread,
            the std over the joints of the signed errors), or a sequence of 1-D ``E_t`` arrays
            of several demonstrations (statistics across them, over their common length).
    """
    if isinstance(data, np.ndarray) and data.ndim == 2:
        a = np.asarray(data, float)
        return a.mean(axis=1), a.std(axis=1)
    series = [np.asarray(d, float).ravel() for d in data]
    if not series or min(len(s) for s in series) == 0:
        raise ValueError("error_band needs non-empty error series")
    n = min(len(s) for s in series)
    stack = np.stack([s[:n] for s in series])
    return stack.mean(axis=0), stack.std(axis=0)


def execution_error_figure(
    panels: Mapping[str, Mapping[str, np.ndarray | Sequence[np.ndarray]]],
    *,
    dt_s: float | None = None,
    title: str = "",
) -> Figure:
    """The paper's Fig. 5: average execution error E_t (degrees) with a ±1 std band.

    Args:
        panels: panel title (e.g. participant) -> line label (e.g. action) -> data
            for :func:`error_band` (degrees).
        dt_s: seconds per tracking frame for the x axis (default: frame index).
    """
    plt = _plt()
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.4 * len(panels) + 0.5), squeeze=False)
    for ax, (panel, lines) in zip(axes[:, 0], panels.items()):
        for i, (label, data) in enumerate(lines.items()):
            mean, std = error_band(data)
            x = np.arange(len(mean)) * (dt_s or 1.0)
            ax.plot(x, mean, color=f"C{i % 10}", lw=1.2, label=label)
            # magnitudes: the band stops at 0; signed errors: it does not
            magnitudes = all(np.all(np.asarray(d) >= 0) for d in ([data] if isinstance(data, np.ndarray) else data))
            low = np.maximum(mean - std, 0.0) if magnitudes else mean - std
            ax.fill_between(x, low, mean + std, color=f"C{i % 10}", alpha=0.2, lw=0)
        ax.set_title(panel, fontsize=9)
        ax.set_ylabel("E_t (deg)", fontsize=8)
        ax.set_xlabel("time (s)" if dt_s else "tracking frame", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, ncol=min(3, max(1, len(lines))))
    fig.suptitle(title or "trajectory execution error (mean ± std)", fontsize=10)
    fig.tight_layout()
    return fig


def clearance_figure(
    series: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    title: str = "",
) -> Figure:
    """Clearance (distance - margin, mm) over time per method; below 0 is a collision.

    Args:
        series: label -> ``(times_s, clearance_m)``.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3))
    for i, (label, (t, c)) in enumerate(series.items()):
        c = np.asarray(c, float)
        ax.plot(t, 1000 * c, color=_colour(label, i), lw=1.2,
                label=f"{label} (min {1000 * np.nanmin(c):.0f} mm)")
    ax.axhline(0.0, color="r", lw=0.8, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("clearance (mm)")
    ax.legend(fontsize=7)
    ax.set_title(title or "self-collision clearance", fontsize=10)
    fixed_layout(fig, left=0.95, right=0.15, top=0.4, bottom=0.62)
    return fig


def dataset_bars_figure(
    summary: Mapping[str, Mapping[str, Mapping[str, float | None]]],
    *,
    metrics: Sequence[str] = ("pose_error_deg_mean", "collision_frames"),
    spread: Mapping[str, Mapping[str, Mapping[str, float | None]]] | None = None,
    title: str = "",
) -> Figure:
    """One panel per metric; per dataset a group of bars, one per method.

    Args:
        summary: dataset -> method -> metric -> value (missing or None: no bar).
        metrics: the panels, in order.
        spread: same nesting, error-bar half heights (e.g. std over files), optional.
    """
    plt = _plt()
    datasets = list(summary)
    methods: list[str] = []
    for ds in datasets:
        methods += [m for m in summary[ds] if m not in methods]
    width = 0.8 / max(1, len(methods))
    fig, axes = plt.subplots(1, len(metrics), figsize=(max(3.6, 1.1 * len(datasets) + 2.2) * len(metrics), 3.4),
                             squeeze=False)
    x = np.arange(len(datasets))
    for ax, metric in zip(axes[0], metrics):
        for i, m in enumerate(methods):
            h = np.array([_value(summary, ds, m, metric) for ds in datasets])
            err = None if spread is None else np.array([_value(spread, ds, m, metric) for ds in datasets])
            ax.bar(x + (i - (len(methods) - 1) / 2) * width, h, width, yerr=err, capsize=2,
                   color=_colour(m, i), label=m)
        ax.set_xticks(x, datasets, rotation=20 if len(datasets) > 3 else 0, fontsize=8)
        ax.set_title(metric, fontsize=9)
        ax.tick_params(labelsize=8)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title or "linear vs optimised per dataset", fontsize=10)
    fig.tight_layout()
    return fig


def _value(table: Mapping[str, Mapping[str, Mapping[str, Any]]], ds: str, method: str, metric: str) -> float:
    v = table.get(ds, {}).get(method, {}).get(metric)
    return float(v) if isinstance(v, (int, float)) and v is not None else np.nan


def executed_on_source_clock(execution: Any, timed: Any, source: Any) -> Any:
    """The executed joint angles at the instants the timed motion passed each source frame.

    Timing stretches the human's clock non-uniformly; the timed motion's record
    (:func:`retarget.motion.timed.timing_of`: ``waypoint_times``, on the clock of the whole timed
    motion, transitions included) says when each source frame is reached, so the execution
    can be drawn on the source's time axis next to the untimed methods. Falls back to a
    uniform stretch.
    """
    t_exec = execution.times - execution.times[0]
    if isinstance(timed, JointPath):
        rec = timing_of(timed)
        wt = None if rec is None else rec.waypoint_times
    else:
        wt = (timed.diagnostics.get("timing") or {}).get("waypoint_times")
    wt = np.asarray([] if wt is None else wt, float)
    if wt.shape != (source.n_frames,):
        span = source.duration_s or 1.0
        wt = (source.times - source.times[0]) / span * timed.duration_s
    q = resample_rows(t_exec, execution.measured, wt)
    return JointPath(tuple(execution.joint_names), source.times, q, method="executed")


def timed_tracking_figure(execution: Any, *, joints: Sequence[str] | None = None, title: str = "") -> Figure:
    """Per joint, the timed target and the executed angle (degrees) over time, plus E_t (signed) and mean |error|.

    ``execution``: a :class:`retarget.execution.tracking.TimedExecutionResult` (``times``,
    ``reference``, ``measured``, ``e_t_deg``, ``joint_names``, ``observed_joints``).
    """
    plt = _plt()
    names = tuple(joints) if joints is not None else tuple(execution.observed_joints or execution.joint_names)
    cols = [list(execution.joint_names).index(j) for j in names]
    fig, axes = plt.subplots(len(cols) + 1, 1, figsize=(8, 1.5 * (len(cols) + 1)), sharex=True, squeeze=False)
    t = np.asarray(execution.times)
    for ax, j, name in zip(axes[:, 0], cols, names):
        ax.plot(t, np.degrees(execution.reference[:, j]), color="tab:blue", lw=1, label="target")
        ax.plot(t, np.degrees(execution.measured[:, j]), color="tab:orange", lw=1, ls="--", label="executed")
        ax.set_ylabel(f"{name}\n[deg]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].plot(t, execution.e_t_deg, color="tab:red", lw=1, label="mean |error|")
    signed = getattr(execution, "e_t_signed_deg", None)
    if signed is not None and np.size(signed) == t.size:
        axes[-1, 0].plot(t, signed, color="tab:purple", lw=1, label="E_t (signed)")
        axes[-1, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_ylabel("error [deg]", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or f"target vs executed (mean |error| {np.mean(execution.e_t_deg):.2f} deg)", fontsize=9)
    fig.tight_layout()
    return fig
