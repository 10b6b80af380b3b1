"""The stages of ``retarget demo`` (:func:`retarget.demo.run.run_demo` times and announces each).

Each stage function does one stage's work and returns what the later stages need; the map
stage's output travels as the frozen :class:`Mapped`. Stages add their headline numbers to
the ``methods`` dict and the files they write to ``files`` (key of
:data:`OUTPUT_FILES` -> absolute path), as :class:`~retarget.demo.run.DemoResult` holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retarget.checks.verdict import check as verdict_check
from retarget.robot import Robot
from retarget.errors import InputError, VerificationError
from retarget.evaluation.compare import compare_file
from retarget.execution.interface import AUTHORS_START_POSE, SimulatedRobot
from retarget.execution.pid import PIDConfig, reproduce_motion
from retarget.mapping import get_method
from retarget.motion.pipeline import time_pipeline
from retarget.motion.timed import timing_of
from retarget.motion.timing import verify_motion
from retarget.skeleton.readers import load
from retarget.viz.plots import plot_tracking
from retarget.viz.scene import build_scene

#: The report folder's files, key -> file name.
OUTPUT_FILES: dict[str, str] = {
    "linear": "linear.json",
    "optimised": "optimised.json",
    "linear_timed": "linear_timed.json",
    "optimised_timed": "optimised_timed.json",
    "scene": "scene.html",
    "tracking_alg1": "tracking_alg1.png",
    "tracking_timed": "tracking_timed.png",
    "joint_angles": "joint_angles.png",
    "clearance": "clearance.png",
    "clearance_timed": "clearance_timed.png",
    "report": "report.md",
    "report_json": "report.json",
    "summary": "summary.json",
}

#: Methods that are mapped, timed and executed.
TIMED_METHODS: tuple[str, ...] = ("linear", "optimised")


def finite(x: Any) -> bool:
    """A real, finite number (not NaN, not None)."""
    return isinstance(x, (int, float)) and math.isfinite(float(x))


def _time_with_transitions(path: Any, policy: str, robot: Robot) -> tuple[Any, Any]:
    """Timed motion (collision-safe smoothing), planned transitions from/to home, 5 ms playback:
    :func:`retarget.motion.pipeline.time_pipeline`, as ``retarget time --transitions``.

    Returns:
        (timed motion with ``diagnostics["playback"]``, its :class:`~retarget.checks.playback.PlaybackReport`).
    """
    res = time_pipeline(path, policy=policy, limits=robot.limits, collision_model=robot.collision_model,
                        transitions=True)
    return res.motion, res.playback


def _smoothing_notes(name: str, timed: Any) -> list[str]:
    """One note per smoothing that :func:`~retarget.motion.timing.time_motion` rejected for a collision."""
    rec = timing_of(timed)
    if rec is None:
        return []
    return [f"{name}: smoothing sigma {r['smooth_sigma']:g} rejected: the timed motion collides although the "
            f"mapped one does not ({r['collision_samples']} samples at {1e3 * r['step_s']:.0f} ms, first contact "
            f"{' / '.join(r['first_contact_pair'])} at {r['first_contact_time_s']:.2f} s); "
            f"timed with sigma {rec.smooth_sigma:g}" for r in rec.rejected_smoothing]


@dataclass(frozen=True)
class Mapped:
    """The map stage's output, shared by the later stages.

    Attributes:
        demo: the cleaned demonstration (frames on the recording's clock, s).
        robot: the chosen robot (its models evaluate; it stamps every motion written).
        entry: method -> pose metrics as ``retarget compare`` reports them.
        clearances: method -> self-collision clearance per frame, m.
        paths: method -> mapped motion (untimed, on the demonstration's clock).
    """

    demo: Any
    robot: Any
    entry: dict[str, Any]
    clearances: dict[str, Any]
    paths: dict[str, Any]


def load_stage(src: Path, max_frames: int | None, notes: list[str]) -> tuple[Any, dict[str, Any]]:
    """Read and clean ``src``; returns (demonstration, repair summary). Appends truncation to ``notes``."""
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.cleaning import summarise as summarise_repairs

    demo = load(src)
    if demo.kind != "motion":
        raise InputError(f"holds {demo.kind.replace('_', ' ')}, not a motion; the demo times and executes "
                         "a motion (compare key poses with `retarget compare`)", file=str(src))
    demo = clean(demo)
    cleaning = summarise_repairs(demo.repairs)
    cleaning.pop("frames", None)  # long index lists belong in `retarget inspect`, not here
    if max_frames is not None and demo.n_frames > max_frames:
        demo = demo.select_frames(slice(0, max_frames))
        notes.append(f"first {max_frames} frames only")
    if demo.n_frames < 2:
        raise InputError(f"only {demo.n_frames} usable frame(s) after cleaning", file=str(src))
    return demo, cleaning


def _available_methods(notes: list[str]) -> list[str]:
    """Mapping methods to run: the timed ones must be installed, the volumetric one may be missing."""
    available = []
    for name in ("linear", "optimised", "volumetric"):
        try:
            get_method(name)
        except ModuleNotFoundError as exc:
            if name in TIMED_METHODS or not (exc.name or "").startswith("retarget.mapping"):
                raise
            notes.append(f"{name} mapping not installed: skipped")
            continue
        available.append(name)
    return available


def map_stage(robot: Robot, demo: Any, mirror: bool, out: Path, files: dict[str, str], notes: list[str], *,
              neutral_head: str | float | None = None) -> Mapped:
    """Map ``demo`` onto ``robot`` with every available method and save the timed methods' motions
    into ``out`` (``neutral_head``: every method's, None: their defaults)."""
    available = _available_methods(notes)
    # Mapping and pose metrics in one call, as `retarget compare` computes them.
    entry, evaluations, paths = compare_file(robot, demo, available, mirror=mirror, mode="trajectory",
                                             return_motions=True, neutral_head=neutral_head)
    paths = {name: robot.stamp(path) for name, path in paths.items()}  # the robot they were made for
    for name in TIMED_METHODS:
        files[name] = str(paths[name].save(out / OUTPUT_FILES[name]))
    clearances = {name: evaluations[name].clearance_m for name in paths}
    return Mapped(demo, robot, entry, clearances, paths)


def metrics_stage(mapped: Mapped) -> dict[str, dict[str, Any]]:
    """Method -> headline metrics so far: pose metrics plus the optimiser's solver status."""
    methods = {name: dict(mapped.entry[name]) for name in mapped.paths}
    diag = mapped.paths["optimised"].diagnostics
    methods["optimised"]["solver_status"] = dict(diag.get("status_counts", {}))
    methods["optimised"]["fallback_frames"] = len(diag.get("fallbacks", ()))
    return methods


def alg1_stage(mapped: Mapped, methods: dict[str, dict[str, Any]], files: dict[str, str], out: Path,
                src: Path, seed: int) -> None:
    """Alg. 1 (paper PID, simulated 30 Hz servo) on each timed method; E_t (signed) and mean |error|, deg."""
    # As retarget.evaluation.paper.run_paper_pipeline: closed loop, authors' start pose.
    alg1 = {}
    for name in TIMED_METHODS:
        alg1[name] = reproduce_motion(mapped.paths[name], SimulatedRobot(seed=seed), PIDConfig(dt_s=None),
                                      start=AUTHORS_START_POSE)
        rep = alg1[name].report()
        methods[name].update({
            # E_t is the paper's Eq.: the signed mean over the joints; mean |error| beside it
            "alg1_e_t_deg_mean": rep.eq_mean_deg, "alg1_e_t_deg_std": rep.eq_std_deg,
            "alg1_abs_error_deg_mean": rep.mean_deg, "alg1_abs_error_deg_std": rep.std_deg,
            "alg1_abs_error_deg_max": rep.max_deg, "alg1_iterations_capped": alg1[name].iterations_capped,
        })
    lin = methods["linear"]
    preset = mapped.paths["linear"].diagnostics.get("preset", "calibrated")
    files["tracking_alg1"] = str(plot_tracking(
        alg1["linear"], out / OUTPUT_FILES["tracking_alg1"],
        title=f"{src.name}, linear ({preset}): target vs executed, Alg. 1 closed loop, "
              f"E_t {lin['alg1_e_t_deg_mean']:+.2f} ± {lin['alg1_e_t_deg_std']:.2f} deg, "
              f"mean |error| {lin['alg1_abs_error_deg_mean']:.2f} ± {lin['alg1_abs_error_deg_std']:.2f} deg"))


def _timed_metrics(timed: Any, mapped_path: Any, rep: Any, robot: Robot) -> dict[str, Any]:
    """Headline metrics of one timed motion (durations s, clearance m, limit ratios under ``robot``'s
    limits) and its playback ``rep``."""
    record = timing_of(timed)
    check = verify_motion(timed, robot.limits)
    part = record.motion_part()
    return {
        "timed_collision_samples": rep.collision_samples,
        "timed_margin_violation_samples": rep.margin_violation_samples,
        "timed_min_clearance_m": rep.min_clearance_m,
        "timed_duration_s": timed.duration_s, "timed_ok": bool(check.ok),
        # the motion alone, without the transitions from and to home
        "timed_motion_s": part.duration_s if part is not None else None,
        "timed_slowdown": (part.duration_s / mapped_path.duration_s
                           if part is not None and mapped_path.duration_s > 0 else None),
        "timed_binding": None if record.binding is None else f"{record.binding.joint} {record.binding.limit}",
        "timing_smooth_sigma": record.smooth_sigma,
        "max_velocity_ratio": float(check.max_velocity_ratio),
        "max_acceleration_ratio": float(check.max_acceleration_ratio),
    }


def time_stage(mapped: Mapped, policy: str, methods: dict[str, dict[str, Any]], files: dict[str, str],
                out: Path, notes: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Time each timed method with transitions from/to home; returns (timed motions, playback reports)."""
    timed: dict[str, Any] = {}
    reports: dict[str, Any] = {}
    for name in TIMED_METHODS:
        try:
            timed[name], reports[name] = _time_with_transitions(mapped.paths[name], policy, mapped.robot)
            timed[name] = mapped.robot.stamp(timed[name], timed=True)
        except VerificationError as exc:
            raise VerificationError(f"timing the {name} motion: {exc}") from None
        notes += _smoothing_notes(name, timed[name])
        methods[name].update(_timed_metrics(timed[name], mapped.paths[name], reports[name], mapped.robot))
        # the one verdict, as every stage prints it (the linear motion may collide by design)
        verdict = verdict_check(mapped.robot, timed[name])
        methods[name].update({"verdict": verdict.line(), "verdict_safe": bool(verdict.ok)})
        files[f"{name}_timed"] = str(timed[name].save(out / OUTPUT_FILES[f"{name}_timed"]))
    return timed, reports


def execute_stage(robot: Robot, timed: dict[str, Any], methods: dict[str, dict[str, Any]], files: dict[str, str],
                  out: Path, seed: int) -> dict[str, Any]:
    """Time-indexed tracking of each timed motion on ``robot``'s simulated servos (its limits);
    E_t (signed) and mean |error|, deg."""
    from retarget.execution.tracking import execute_timed

    executions: dict[str, Any] = {}
    for name in TIMED_METHODS:
        plot = out / OUTPUT_FILES["tracking_timed"] if name == "optimised" else None
        limits = robot.limits.reordered(timed[name].joint_names)
        res = execute_timed(timed[name], limits=limits, plot=plot, seed=seed)  # clearance: checked in "time"
        executions[name] = res
        import numpy as np

        signed = res.e_t_signed_deg
        methods[name].update({
            "tracking_e_t_deg_mean": float(np.mean(signed)), "tracking_e_t_deg_std": float(np.std(signed)),
            "tracking_abs_error_deg_mean": res.tracking_error_deg_mean,
            "tracking_abs_error_deg_std": res.tracking_error_deg_std,
            "tracking_abs_error_deg_max": res.tracking_error_deg_max,
        })
        if res.plot:
            files["tracking_timed"] = res.plot
    return executions


def figures_stage(mapped: Mapped, timed: dict[str, Any], reports: dict[str, Any], executions: dict[str, Any],
                   files: dict[str, str], out: Path, src: Path) -> None:
    """Joint angles (rad, linear vs optimised vs executed) and clearance (m, per frame and timed) figures."""
    from retarget.viz.figures import clearance_figure, executed_on_source_clock, joint_angles_figure, save_figure

    paths = mapped.paths
    curves = {n: paths[n] for n in TIMED_METHODS}
    curves["executed (optimised, timed)"] = executed_on_source_clock(
        executions["optimised"], timed["optimised"], paths["optimised"])
    files["joint_angles"] = str(save_figure(
        joint_angles_figure(curves, title=f"{src.name}: joint angles, linear vs optimised vs executed"),
        out / OUTPUT_FILES["joint_angles"]))
    files["clearance"] = str(save_figure(
        clearance_figure({n: (paths[n].times, mapped.clearances[n]) for n in TIMED_METHODS},
                         title=f"{src.name}: self-collision clearance per frame"),
        out / OUTPUT_FILES["clearance"]))
    files["clearance_timed"] = str(save_figure(
        clearance_figure({n: (reports[n].times, reports[n].clearance_m) for n in TIMED_METHODS},
                         title=f"{src.name}: clearance of the timed motions (home, motion, home; 5 ms playback)"),
        out / OUTPUT_FILES["clearance_timed"]))


def scene_stage(mapped: Mapped, files: dict[str, str], out: Path, src: Path) -> None:
    """The offline MeshCat HTML: performer, linear and optimised side by side."""
    scene = build_scene(mapped.robot, mapped.paths["linear"], compare=mapped.paths["optimised"], skeleton=mapped.demo,
                        labels=("linear", "optimised"))
    files["scene"] = str(scene.write_html(out / OUTPUT_FILES["scene"], title=f"retarget demo: {src.name}"))


def demo_checks(methods: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """The demo's pass/fail checks (:data:`CHECK_TEXT`); the linear motion may collide by design."""
    return {
        "optimised_collision_free": methods["optimised"]["collision_frames"] == 0,
        "optimised_within_limits": methods["optimised"]["limit_violations"] == 0,
        "timed_within_limits": all(methods[n]["timed_ok"] for n in TIMED_METHODS),
        "optimised_timed_playback_collision_free": methods["optimised"]["timed_collision_samples"] == 0,
        "optimised_timed_verdict_safe": methods["optimised"]["verdict_safe"],
        "e_t_finite": all(finite(methods[n][k]) for n in TIMED_METHODS
                          for k in ("alg1_e_t_deg_mean", "alg1_e_t_deg_std",
                                    "tracking_e_t_deg_mean", "tracking_e_t_deg_std")),
    }
