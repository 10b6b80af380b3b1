"""``retarget demo``: the whole pipeline on one recording, in seconds, into a report folder.

Stages (each timed, each output verified):

1. **load**: read the recording (default: the bundled Kinect v2 sample
   ``Ges01_wavehand.csv``, right hand raised above the head and waved) and clean it.
2. **map**: the linear mapping (``calibrated`` preset: the paper's equation on
   robot-oriented ranges) and the optimised, collision-aware mapping
   (``mode="trajectory"``); the volumetric linear variant too when it is
   installed (pose metrics only).
3. **metrics**: pose error, hand error, collision frames, clearance and limit
   violations of every mapping against the demonstration, computed with the
   mapping by :func:`retarget.evaluation.compare.compare_file` (as ``retarget compare``
   does), so the time of this stage is in **map**.
4. **Alg. 1**: the paper's PID executor on the simulated 30 Hz servo, from the
   authors' start pose, for linear (calibrated preset) and optimised targets; E_t
   mean ± std (the paper's Eq. of the average tracking error: signed mean over the
   joints, degrees), the mean |error| beside it, and the per-joint target-vs-executed
   figure in the style of the paper's Fig. 4 (linear).
5. **time**: TOPPRA under the servo limits, with safe transitions from and back
   to home; each timed motion re-verified from its samples and played back
   against the collision model every 5 ms. Timing smooths the path, which can
   cut a corner into the body; for a collision-free motion the timing reduces
   the smoothing until the playback is collision-free (reported in the notes).
6. **execute**: time-indexed tracking (PID + velocity feedforward) of each
   timed motion on the simulated servo; E_t and mean |error| over time.
7. **figures / scene / report**: joint angles linear vs optimised, clearance
   per frame and along the timed motions, the offline MeshCat HTML (performer,
   linear and optimised side by side), ``report.md`` (via
   :func:`retarget.viz.report.write_report`, which also writes ``report.json``)
   and ``summary.json``.

Files written into ``out_dir``: see :data:`OUTPUT_FILES`. The stages themselves live in
:mod:`retarget.demo.stages`; this module times them, checks the result and formats it.

Checks (``DemoResult.checks``): the optimised motion has no collision frame and
no limit violation, both timed motions pass their limit check, the timed
optimised motion plays back without a colliding sample, and every E_t is
finite. The linear motion is allowed to collide: that is what the demo shows.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retarget.errors import InputError, RetargetError
from retarget.robot import Robot

from retarget.demo.stages import (OUTPUT_FILES, TIMED_METHODS, alg1_stage, demo_checks, execute_stage, figures_stage,
                                  finite, load_stage, map_stage, metrics_stage, scene_stage, time_stage)
from retarget.evaluation.paper import sample_recording as bundled
from retarget.formats.outputs import check_output_dir
from retarget.motion.path import jsonable, write_atomic
from retarget.viz.report import write_report
from solvers.errors import SolverError

DEFAULT_OUT_DIR = "retarget-demo"

#: Check name -> what it means (report and console).
CHECK_TEXT: dict[str, str] = {
    "optimised_collision_free": "optimised motion: no frame closer than a collision margin",
    "optimised_within_limits": "optimised motion: every joint inside its position limits",
    "timed_within_limits": "timed motions: position, velocity and acceleration limits on the dense samples",
    "optimised_timed_playback_collision_free": "timed optimised motion: no colliding sample in the 5 ms playback",
    "optimised_timed_verdict_safe": "timed optimised motion: the one verdict (retarget check) says SAFE",
    "e_t_finite": "E_t (Alg. 1 and timed tracking) finite for both methods",
}

#: Stages in run order (for progress lines "[k/n] ...").
STAGES: tuple[str, ...] = ("load", "map", "metrics", "alg1", "time", "execute", "figures", "scene", "report")

Progress = Callable[[str], None]


class DemoStageError(RetargetError):
    """An unexpected failure inside one demo stage (the message names the stage)."""


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` did.

    Attributes:
        out_dir: absolute path of the report folder.
        recording: path of the recording that was used.
        frames / duration_s / repairs: of the cleaned demonstration.
        mirrored: whether the robot mirrored the performer.
        methods: method -> headline metrics (angles deg, clearance m, durations s;
            keys listed in :data:`HEADLINE_KEYS` and ``report.md``).
        checks: name -> passed.
        files: key of :data:`OUTPUT_FILES` -> absolute path written.
        stage_seconds: stage -> wall time, s.
        notes: facts worth a line (e.g. a method that is not installed).
    """

    out_dir: str
    recording: str
    frames: int
    duration_s: float
    repairs: int
    mirrored: bool
    methods: dict[str, dict[str, Any]]
    checks: dict[str, bool]
    files: dict[str, str]
    stage_seconds: dict[str, float]
    notes: tuple[str, ...] = ()
    cleaning: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(self.checks.values())

    @property
    def total_seconds(self) -> float:
        return float(sum(self.stage_seconds.values()))

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` object (also what ``retarget demo --json`` prints)."""
        return {
            "out_dir": self.out_dir, "recording": self.recording, "frames": self.frames,
            "duration_s": self.duration_s, "repairs": self.repairs, "mirrored": self.mirrored,
            "ok": self.ok, "checks": self.checks, "methods": self.methods, "files": self.files,
            "stage_seconds": self.stage_seconds, "total_seconds": self.total_seconds,
            "notes": list(self.notes), "cleaning": self.cleaning,
        }


#: Headline keys, in table order: (key, column title, format).
HEADLINE_KEYS: tuple[tuple[str, str, str], ...] = (
    ("pose_error_deg_mean", "pose error (deg)", "{:.1f}"),
    ("collision_frames", "collision frames", "{:d}"),
    ("min_clearance_m", "min clearance (mm)", "mm"),
    ("alg1_e_t_deg", "E_t Alg. 1 (deg, signed)", "pm"),
    ("alg1_abs_error_deg", "mean |error| Alg. 1 (deg)", "pm"),
    ("timed_duration_s", "timed duration (s)", "{:.2f}"),
    ("max_velocity_ratio", "max velocity ratio", "{:.3f}"),
    ("tracking_e_t_deg", "E_t timed (deg, signed)", "pm"),
    ("tracking_abs_error_deg", "mean |error| timed (deg)", "pm"),
    ("timed_collision_samples", "timed colliding samples", "{:d}"),
)


def sample_recording() -> Path:
    """The bundled default recording (package data, works from any directory)."""
    return bundled()


@contextmanager
def _stage(name: str, seconds: dict[str, float], progress: Progress | None, what: str) -> Iterator[None]:
    """Time one stage, announce it, and turn an unexpected exception into one clear line."""
    k = STAGES.index(name) + 1
    if progress is not None:
        progress(f"[{k}/{len(STAGES)}] {what}")
    t0 = time.perf_counter()
    try:
        yield
    except (RetargetError, SolverError):
        raise
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        raise DemoStageError(f"{name}: {exc.strerror or exc}{where}") from exc
    except Exception as exc:  # the demo is a first contact: name the stage, not a traceback
        raise DemoStageError(f"stage {name!r} failed unexpectedly: {type(exc).__name__}: {exc}") from exc
    finally:
        seconds[name] = time.perf_counter() - t0


def _prepare_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """The report folder, checked (:func:`retarget.formats.outputs.check_output_dir`) and created."""
    out = check_output_dir(Path(out_dir).expanduser(), option="out_dir").resolve()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"out_dir {out}: cannot create the output folder ({exc.strerror})") from None
    return out


def run_demo(
    robot: Robot,
    recording: str | os.PathLike[str] | None = None,
    out_dir: str | os.PathLike[str] = DEFAULT_OUT_DIR,
    *,
    mirror: bool = False,
    neutral_head: str | float | None = None,
    html: bool = True,
    max_frames: int | None = None,
    policy: str = "optimal",
    seed: int = 0,
    progress: Progress | None = None,
) -> DemoResult:
    """Run the whole pipeline on ``recording`` and write the report folder ``out_dir``.

    Args:
        robot: the robot every stage works for (mapped onto, timed, executed, drawn).
        recording: a skeleton recording in any supported format (default: the bundled sample).
        out_dir: report folder (created; files in it are overwritten).
        mirror: the robot mirrors the performer (its left arm follows their right).
        neutral_head: the mappings' ``neutral_head`` (``"auto"``, ``"off"`` or a lean in degrees,
            :mod:`retarget.skeleton.neutral_head`); None: each method's default.
        html: write ``scene.html`` (the MeshCat scene, offline).
        max_frames: use only the first ``max_frames`` cleaned frames (quick runs, tests).
        policy: timing policy, ``"optimal"`` or ``"demonstrated"``.
        seed: seed of the simulated servo noise.
        progress: called with one short line as each stage starts.

    Raises:
        InputError: unreadable recording, empty demonstration, unusable output folder.
        RetargetError / SolverError: a stage failed (one-line message naming the stage).
    """
    seconds: dict[str, float] = {}
    notes: list[str] = []
    files: dict[str, str] = {}
    out = _prepare_out_dir(out_dir)
    src = Path(recording) if recording is not None else sample_recording()
    if max_frames is not None and max_frames < 2:
        raise InputError(f"max_frames must be at least 2, got {max_frames}")

    with _stage("load", seconds, progress, f"load and clean {src.name}"):
        demo, cleaning = load_stage(src, max_frames, notes)
    with _stage("map", seconds, progress, "map and evaluate: linear (calibrated preset) and optimised (collision-aware QP)"):
        mapped = map_stage(robot, demo, mirror, out, files, notes, neutral_head=neutral_head)
    with _stage("metrics", seconds, progress, "pose metrics, clearance per frame and solver status"):
        methods = metrics_stage(mapped)
    with _stage("alg1", seconds, progress, "execute Alg. 1 (paper PID, simulated 30 Hz servo)"):
        alg1_stage(mapped, methods, files, out, src, seed)
    with _stage("time", seconds, progress, f"time under the servo limits ({policy}), transitions from/to home"):
        timed, reports = time_stage(mapped, policy, methods, files, out, notes)
    with _stage("execute", seconds, progress, "execute timed motions (PID + velocity feedforward, 30 Hz)"):
        executions = execute_stage(robot, timed, methods, files, out, seed)
    with _stage("figures", seconds, progress, "figures: joint angles and clearance, linear vs optimised"):
        figures_stage(mapped, timed, reports, executions, files, out, src)
    with _stage("scene", seconds, progress, "3-D scene (offline MeshCat HTML)" if html else "3-D scene skipped (--no-html)"):
        if html:
            scene_stage(mapped, files, out, src)

    result = DemoResult(
        out_dir=str(out), recording=str(src), frames=demo.n_frames, duration_s=demo.duration_s,
        repairs=len(demo.repairs), mirrored=bool(mirror), methods=methods, checks=demo_checks(methods),
        files=files, stage_seconds=seconds, notes=tuple(notes), cleaning=cleaning,
    )
    with _stage("report", seconds, progress, "report.md and summary.json"):
        files["summary"] = str(out / OUTPUT_FILES["summary"])  # listed in report.md, written last
        files.update(write_demo_report(result, {n: r.summary() for n, r in reports.items()}, out))
    try:  # after the report stage, so that summary.json holds every stage time
        write_atomic(Path(files["summary"]), json.dumps(jsonable(result.to_dict()), indent=1))
    except OSError as exc:
        raise InputError(f"cannot write summary.json ({exc.strerror})", file=str(out)) from None
    return result


# --------------------------------------------------------------------------- formatting
def _cell(m: dict[str, Any], key: str, fmt: str) -> str:
    if fmt == "pm":
        mean, std = m.get(f"{key}_mean"), m.get(f"{key}_std")
        signed = key.endswith("e_t_deg")  # E_t is the paper's signed mean: show its sign
        return (f"{mean:+.2f} ± {std:.2f}" if signed else f"{mean:.2f} ± {std:.2f}") if finite(mean) and finite(std) else "-"
    v = m.get(key)
    if v is None:
        return "-"
    if fmt == "mm":
        return f"{1000 * v:.0f}"
    return fmt.format(v)


def headline_table(result: DemoResult, *, markdown: bool = False) -> str:
    """The headline numbers per timed method, as aligned text or a markdown table."""
    cols = [("method", "method")] + [(k, title) for k, title, _ in HEADLINE_KEYS]
    rows = [[name] + [_cell(result.methods[name], k, fmt) for k, _, fmt in HEADLINE_KEYS]
            for name in TIMED_METHODS]
    if markdown:
        lines = ["| " + " | ".join(t for _, t in cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    # Text: one block per method, the terminal is narrower than the table.
    width = max(len(t) for _, t in cols[1:])
    out = []
    for r in rows:
        out.append(f"  {r[0]}:")
        out += [f"    {t:<{width}}  {v}" for (_, t), v in zip(cols[1:], r[1:])]
    return "\n".join(out)


def report_notes(result: DemoResult, playback: dict[str, dict[str, Any]] | None = None) -> list[str]:
    """The demo's part of ``report.md``: the headline table, checks, timed playback, notes, outputs.

    :func:`retarget.viz.report.write_report` puts these lines under the title and
    adds the table of every metric and the figures.
    """
    lines = [
        f"Recording `{result.recording}`: {result.frames} frames, {result.duration_s:.2f} s, "
        f"{result.repairs} repairs by cleaning{', robot mirrors the performer' if result.mirrored else ''}.",
        "",
        "## Headline",
        "",
        headline_table(result, markdown=True),
        "",
        "* pose error: angle between the robot's and the performer's upper-arm and forearm directions, "
        "mean over frames and links (`retarget.metrics.pose`).",
        "* collision frames / min clearance: frames of the mapped motion where a non-allowed pair is "
        "closer than its margin; clearance = distance − margin.",
        "* E_t Alg. 1: the paper's average tracking error, its Eq.: the signed mean over each method's "
        "observed joints of target − achieved (mean ± std over targets, degrees), of the paper's PID "
        "executor on the simulated 30 Hz servo; mean |error|: the same with absolute differences.",
        "* timed: TOPPRA under the servo limits with transitions from and back to home; velocity ratio = "
        "max |velocity| / limit over the dense samples (≤ 1 within limits). E_t / mean |error| timed: time-indexed "
        "tracking of the timed motion; colliding samples from the 5 ms collision-checked playback.",
        "",
    ]
    others = [n for n in result.methods if n not in TIMED_METHODS]
    if others:
        lines += ["Untimed methods (pose metrics only):", ""]
        for n in others:
            m = result.methods[n]
            lines.append(f"* {n}: pose error {_cell(m, 'pose_error_deg_mean', '{:.1f}')} deg, "
                         f"{m.get('collision_frames')} collision frames, "
                         f"min clearance {_cell(m, 'min_clearance_m', 'mm')} mm")
        lines.append("")
    opt = result.methods.get("optimised", {})
    if opt.get("solver_status"):
        lines += [f"Optimised solver status per frame: {opt['solver_status']} "
                  f"({opt.get('fallback_frames', 0)} fallback frames).", ""]
    lines += ["## Checks", ""]
    lines += [f"* {'PASS' if ok else 'FAIL'}: {CHECK_TEXT.get(name, name)}" for name, ok in result.checks.items()]
    if playback:
        lines += ["", "## Timed playback", ""]
        for name, pb in playback.items():
            first = pb.get("first_contact_time_s")
            contact = (f", first contact at {first:.2f} s between {' and '.join(pb.get('first_contact_pair') or ())}"
                       if first is not None else "")
            m = result.methods[name]
            lines.append(f"* {name}: {m['timed_duration_s']:.2f} s ({_cell(m, 'timed_motion_s', '{:.2f}')} s motion "
                         f"+ transitions; the human took {result.duration_s:.2f} s), "
                         f"min clearance {1000 * pb.get('min_clearance_m', float('nan')):.1f} mm "
                         f"({' / '.join(pb.get('min_clearance_pair') or ())}), "
                         f"{pb.get('collision_samples', 0)} colliding samples, "
                         f"{pb.get('margin_violation_samples', 0)} inside a margin{contact}")
    if result.notes:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in result.notes]
    lines += ["", "## Outputs", ""]
    lines += [f"* [`{Path(p).name}`]({Path(p).name})" for k, p in result.files.items()
              if not p.endswith(".png") and k != "report"]
    lines += ["", "Stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in result.stage_seconds.items())]
    return lines


#: Figure captions of report.md, by OUTPUT_FILES key.
FIGURE_CAPTIONS: dict[str, str] = {
    "tracking_alg1": "Target vs executed per joint, Alg. 1 on the linear (calibrated preset) targets, with E_t "
                     "(signed) and mean |error| (paper's Fig. 4 style)",
    "joint_angles": "Joint angles, linear vs optimised vs executed (optimised, timed; on the mapped clock)",
    "clearance": "Self-collision clearance per frame (distance − margin; below 0: collision)",
    "clearance_timed": "Clearance along the timed motions (5 ms playback)",
    "tracking_timed": "Mean |joint error| over time, timed optimised motion (PID + velocity feedforward)",
}


def write_demo_report(result: DemoResult, playback: dict[str, dict[str, Any]], out: Path) -> dict[str, str]:
    """``report.md`` and ``report.json`` via :func:`retarget.viz.report.write_report`; returns their paths."""
    # a compare file entry: the methods' metrics at the top level (as retarget compare writes them);
    # one recording, so its metrics are also the frame-pooled summary
    record = {"file": result.recording, "dataset": Path(result.recording).parent.name or ".",
              "error": None, **result.methods}
    md = write_report({"methods": list(result.methods), "files": [record]}, out,
                      title=f"retarget demo: {Path(result.recording).name}", figures=False,
                      extra_figures={cap: result.files[k] for k, cap in FIGURE_CAPTIONS.items() if k in result.files},
                      notes=report_notes(result, playback))
    return {"report": str(md), "report_json": str(out / "report.json")}


def format_summary(result: DemoResult) -> str:
    """What ``retarget demo`` prints: where the folder is and the headline numbers."""
    lines = [
        f"{Path(result.recording).name}: {result.frames} frames, {result.duration_s:.2f} s, "
        f"{result.repairs} repairs{', mirrored' if result.mirrored else ''}",
        headline_table(result),
    ]
    others = [n for n in result.methods if n not in TIMED_METHODS]
    for n in others:
        m = result.methods[n]
        lines.append(f"  {n}: pose error {_cell(m, 'pose_error_deg_mean', '{:.1f}')} deg, "
                     f"{m.get('collision_frames')} collision frames (not timed)")
    lines += [f"verdict ({n}, timed): {result.methods[n]['verdict']}" for n in TIMED_METHODS
              if "verdict" in result.methods[n]]
    failed = [k for k, ok in result.checks.items() if not ok]
    lines.append("checks: all passed" if not failed else f"checks FAILED: {', '.join(failed)}")
    lines += [f"note: {n}" for n in result.notes]
    lines.append(f"report folder: {result.out_dir}  ({result.total_seconds:.1f} s: "
                 + ", ".join(f"{k} {v:.1f}" for k, v in result.stage_seconds.items()) + ")")
    if "scene" in result.files:
        lines.append(f"  open {result.files['scene']} in a browser (performer | linear | optimised)")
    lines.append(f"  {result.files.get('report', '')}")
    return "\n".join(lines)

