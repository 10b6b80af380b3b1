"""The whole pipeline on one recording, written as a report folder (what ``retarget demo`` runs).

load -> clean -> every method (linear, optimised) -> time (TOPPRA, the human's
timing where the servos allow) -> execute (simulated servos, tracking controller)
-> compare (pose error, collisions, clearance, tracking error) -> figures, MeshCat
HTML scene (and a screenshot if Chromium is installed), motion files, report.

Folder layout::

    out/report.md  report.json  scene.html  scene.png
    out/motions/<method>.json  <method>_timed.json
    out/figures/*.png
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` wrote and measured.

    Attributes:
        out_dir: the report folder.
        report: ``report.md`` path.
        scene_html: the offline MeshCat scene.
        scene_png: its screenshot, or None (no Chromium).
        motions: method -> motion file (untimed), plus ``"<method>_timed"``.
        figures: caption -> PNG path.
        headline: method -> the headline metrics (pose error deg, collision frames,
            min clearance m, tracking error deg, timed duration s, ms per frame).
        seconds: wall time of the whole run.
    """

    out_dir: Path
    report: Path
    scene_html: Path
    scene_png: Path | None
    motions: dict[str, Path]
    figures: dict[str, Path]
    headline: dict[str, dict[str, Any]]
    seconds: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    def summary_lines(self) -> list[str]:
        """Lines for the terminal: where things are and the numbers that matter."""
        lines = [f"report: {self.report}", f"scene:  {self.scene_html}"]
        if self.scene_png is not None:
            lines.append(f"image:  {self.scene_png}")
        for method, h in self.headline.items():
            lines.append(f"{method:>10}: " + ", ".join(_headline_text(h)))
        lines.append(f"done in {self.seconds:.1f} s")
        return lines


def _headline_text(h: dict[str, Any]) -> list[str]:
    def num(key: str, fmt: str) -> str:
        v = h.get(key)
        return "–" if v is None else format(v, fmt)

    return [f"pose error {num('pose_error_deg_mean', '.1f')} deg",
            f"{num('collision_frames', 'd')} colliding frames",
            f"min clearance {num('min_clearance_cm', '.1f')} cm",
            f"tracking error {num('tracking_error_deg_mean', '.2f')} deg",
            f"timed {num('timed_duration_s', '.2f')} s"]


def run_demo(
    out_dir: str | os.PathLike[str],
    recording: str | os.PathLike[str] | None = None,
    *,
    methods: Sequence[str] = ("linear", "optimised"),
    screenshot: bool = True,
    policy: str = "demonstrated",
) -> DemoResult:
    """Run the pipeline on ``recording`` (default: the bundled Kinect v2 sample) into ``out_dir``.

    Args:
        out_dir: report folder (created; files inside are overwritten).
        recording: any recording a reader understands.
        methods: mapping methods, compared side by side (the first two go in the scene).
        screenshot: also save ``scene.png`` when Chromium is available.
        policy: timing policy (``"demonstrated"`` keeps the human's pace where possible).
    """
    from retarget.execution.tracking import execute_timed
    from retarget.mapping import get_method
    from retarget.metrics.pose import frame_clearance, summarise
    from retarget.robot import load_collision_model, load_model
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load
    from retarget.timing import time_motion
    from retarget.viz import figures as F
    from retarget.viz.report import summarise as summarise_files
    from retarget.viz.report import write_report
    from retarget.viz.scene import build_scene

    t_start = time.perf_counter()
    if recording is None:
        from importlib import resources

        recording = Path(str(resources.files("retarget.data").joinpath("samples", "Ges01_wavehand.csv")))
    out = Path(out_dir)
    (out / "motions").mkdir(parents=True, exist_ok=True)
    fig_dir = out / "figures"
    demo = clean(load(recording))
    model = load_model()
    collision = load_collision_model(model)

    paths, timed, executions, metrics, motions = {}, {}, {}, {}, {}
    headline: dict[str, dict[str, Any]] = {}
    for m in methods:
        t0 = time.perf_counter()
        path = get_method(m)(demo)
        ms = 1000 * (time.perf_counter() - t0) / max(1, path.n_frames)
        paths[m] = path
        motions[m] = path.save(out / "motions" / f"{m}.json")
        timed[m] = time_motion(path, policy=policy)
        motions[f"{m}_timed"] = timed[m].save(out / "motions" / f"{m}_timed.json")
        executions[m] = execute_timed(timed[m], collision_model=collision)
        metrics[m] = {**summarise(demo, path, model=model, collision=collision, ms_per_frame=ms),
                      **{f"exec_{k}": v for k, v in executions[m].to_dict().items()
                         if k in ("tracking_error_deg_mean", "tracking_error_deg_std", "tracking_error_deg_max",
                                  "collision_samples")},
                      "timed_duration_s": timed[m].duration_s}
        mc = metrics[m].get("min_clearance_m")
        headline[m] = {"pose_error_deg_mean": metrics[m].get("pose_error_deg_mean"),
                       "collision_frames": metrics[m].get("collision_frames"),
                       "min_clearance_cm": None if mc is None else 100 * mc,
                       "tracking_error_deg_mean": executions[m].tracking_error_deg_mean,
                       "timed_duration_s": timed[m].duration_s, "ms_per_frame": ms}

    figs: dict[str, Path] = {}
    first = methods[-1]  # the executed one shown is the last method (optimised by default)
    ex = executions[first]
    executed = executed_on_source_clock(ex, timed[first], paths[first])
    figs["Joint angles: " + ", ".join(methods) + f", executed ({first}; robot clock mapped back to the human's)"] = \
        F.save_figure(F.joint_angles_figure({**{m: paths[m] for m in methods}, f"executed {first}": executed},
                                            title=f"{Path(recording).name}: joint angles"),
                      fig_dir / "joint_angles.png")
    figs["Fig. 4 style: right elbow target vs executed, per method"] = F.save_figure(
        F.paper_fig4_figure({m: (executions[m].reference[:, list(executions[m].joint_names).index("RightElbowRoll")],
                                 executions[m].measured[:, list(executions[m].joint_names).index("RightElbowRoll")])
                             for m in methods}, joint="RightElbowRoll"), fig_dir / "fig4_tracking.png")
    figs["Fig. 5 style: E_t over time (mean ± std over the observed joints)"] = F.save_figure(
        F.execution_error_figure({Path(recording).name: {m: np.degrees(np.abs(
            executions[m].reference - executions[m].measured)[:, [list(executions[m].joint_names).index(j)
                                                                  for j in executions[m].observed_joints]])
            for m in methods}}, dt_s=float(np.median(np.diff(ex.times))) if ex.times.size > 1 else None),
        fig_dir / "fig5_execution_error.png")
    figs["Self-collision clearance over time"] = F.save_figure(
        F.clearance_figure({m: (paths[m].times, frame_clearance(paths[m].reordered(model.joint_names).positions,
                                                                collision)) for m in methods}),
        fig_dir / "clearance.png")

    scene = build_scene(paths[methods[0]], compare=paths[methods[1]] if len(methods) > 1 else None,
                        skeleton=demo, model=model, collision_model=collision)
    scene_html = scene.write_html(out / "scene.html", title=f"{Path(recording).name}: " + " vs ".join(methods[:2]))
    scene_png = None
    if screenshot:
        from retarget.errors import RetargetError
        from retarget.viz.browser import find_chromium, screenshot_html

        if find_chromium() is not None:
            try:
                scene_png = screenshot_html(scene_html, out / "scene.png", size=(960, 600),
                                            at_time_s=scene.duration_s / 2)
                figs["MeshCat scene at mid-motion (open scene.html to play it)"] = scene_png
            except RetargetError:
                scene_png = None

    record = {"file": str(recording), "dataset": Path(recording).parent.name, "error": None, "methods": metrics}
    result = summarise_files([record], list(methods))
    seconds = time.perf_counter() - t_start
    notes = [f"Recording `{Path(recording).name}`: {demo.n_frames} frames, {demo.duration_s:.2f} s, "
             f"{len(demo.repairs)} cleaning repairs. Scene: [scene.html](scene.html) (offline, plays in a browser).",
             ""] + [f"- **{m}**: " + ", ".join(_headline_text(h)) for m, h in headline.items()]
    report = write_report(result, out, title="retarget demo: linear vs optimised", extra_figures=figs,
                          notes=notes)
    return DemoResult(out, report, scene_html, scene_png, motions, figs, headline, seconds, tuple(notes))


def executed_on_source_clock(execution: Any, timed: Any, source: Any) -> Any:
    """The executed joint angles at the instants the timed motion passed each source frame.

    Timing stretches the human's clock non-uniformly; ``diagnostics["timing"]["waypoint_times"]``
    says when each source frame is reached, so the execution can be drawn on the source's
    time axis next to the untimed methods. Falls back to a uniform stretch.
    """
    from retarget.motion import JointPath
    from retarget.viz.animation import resample_rows

    t_exec = execution.times - execution.times[0]
    wt = (timed.diagnostics.get("timing") or {}).get("waypoint_times")
    wt = np.asarray([] if wt is None else wt, float)
    if wt.shape != (source.n_frames,):
        span = source.duration_s or 1.0
        wt = (source.times - source.times[0]) / span * timed.duration_s
    q = resample_rows(t_exec, execution.measured, wt)
    return JointPath(tuple(execution.joint_names), source.times, q, method="executed")
