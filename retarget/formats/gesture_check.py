"""Check a folder of QTrobot gesture files against the robot.

Per file (:func:`check_gesture`): duration and parts, position-limit violations, peak velocity
and acceleration against the servo limits, self-collision (clearance against every pair's
margin) of the points played back at <= 5 ms steps and of the player's own move from home to
the first point, and a verdict. Unreadable files get the verdict ``error`` with their one-line
message; the others are still checked.

Speeds are judged as the robot plays and records gestures:

* under both readings of the gesture player (linear between points; each point a timed move
  of its duration, :data:`retarget.formats.gesture_export.PLAYER_MODELS`), the worse one;
* robustly to the readings' 0.1 deg resolution (a constant of the robot description,
  :func:`retarget.checks.quantised.reading_quantum_rad`): the peaks of the gentlest motion
  within half a quantum of the points, so a recorded gesture does not fail on its rounding
  while a genuinely fast one still does (``raw_max_ratio``: the plain divided differences').

The player moves from wherever the robot is to the first point in its initial delay (not
published): that straight move from home is checked for collisions, and its shortest duration
at the servo limits is noted when the first point is away from home.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, RetargetError
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.checks.playback import check_playback, plot_clearance
from retarget.checks.quantised import reading_quantum_rad
from retarget.formats.gesture_export import player_rates
from retarget.formats.qtrobot_gesture import read_gesture, to_joint_path
from retarget.motion.path import JointPath, write_atomic

VERDICTS = ("safe", "unsafe", "error")


@dataclass(frozen=True)
class GestureCheck:
    """One gesture's check (JSON-ready through :meth:`as_dict`).

    Attributes:
        file: the path checked; ``play_name``: its name for ``/qt_robot/gesture/play``.
        verdict: one of :data:`VERDICTS`; ``reasons``: why not safe.
        limit_violations: per joint ``{joint, points, max_excess_deg}``.
        velocity / acceleration: ``{max_ratio, joint, time_s, peak}`` (peak in deg/s, deg/s^2).
        playback: :meth:`retarget.checks.playback.PlaybackReport.summary` of the 5 ms playback.
    """

    file: str
    play_name: str
    verdict: str
    reasons: tuple[str, ...] = ()
    name: str = ""
    parts: tuple[str, ...] = ()
    points: int = 0
    duration_s: float | None = None
    span_s: float | None = None
    rate_hz: float | None = None
    limit_violations: tuple[dict[str, Any], ...] = ()
    velocity: dict[str, Any] = field(default_factory=dict)
    acceleration: dict[str, Any] = field(default_factory=dict)
    playback: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {"file": self.file, "play_name": self.play_name, "verdict": self.verdict, "reasons": list(self.reasons),
                "name": self.name, "parts": list(self.parts), "points": self.points, "duration_s": self.duration_s,
                "span_s": self.span_s, "rate_hz": self.rate_hz, "limit_violations": list(self.limit_violations),
                "velocity": self.velocity, "acceleration": self.acceleration, "playback": self.playback,
                "notes": list(self.notes)}


#: A first point this close to home (every joint, degrees) needs no note about the player's first move.
NEAR_HOME_DEG = 0.5


def shortest_straight_move_s(q_from: np.ndarray, q_to: np.ndarray, velocity: np.ndarray,
                             acceleration: np.ndarray) -> float:
    """Shortest duration (s) of a straight joint-space move from rest to rest within per-joint
    velocity and acceleration limits (rad/s, rad/s^2): the slowest joint's trapezoid (or triangle)."""
    d = np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))
    v, a = np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float)
    triangle = d <= v * v / a
    t = np.where(triangle, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(t.max()) if t.size else 0.0


def _first_move(robot: Any, first: np.ndarray) -> tuple[Any, float]:
    """The player's move from home to the first point: straight, at the servo limits' pace (its
    collisions do not depend on the pace; at least 0.5 s long, so the 5 ms playback is dense)."""
    home = np.asarray(robot.home, dtype=float)
    lim = robot.limits.reordered(QT_JOINT_NAMES)
    shortest = shortest_straight_move_s(home, first, lim.velocity, lim.acceleration)
    move = JointPath(QT_JOINT_NAMES, np.array([0.0, max(shortest, 0.5)]), np.vstack([home, first]))
    return move, shortest


def check_gesture(robot: Robot, path: str | Path, *, collision_model: Any = None, play_name: str | None = None,
                  keep_report: dict[str, Any] | None = None) -> GestureCheck:
    """Check one gesture file against ``robot`` (limits, calibration, collision model, or
    ``collision_model`` overriding it); ``keep_report`` (a dict) receives the PlaybackReport
    under ``"playback"``."""
    collision_model = collision_model if collision_model is not None else robot.collision_model
    path = Path(path)
    play_name = play_name or path.stem
    try:
        g = read_gesture(path)
    except RetargetError as exc:
        return GestureCheck(file=str(path), play_name=play_name, verdict="error", reasons=(str(exc),))
    motion = to_joint_path(robot, g, source=str(path))
    joints = g.joint_names
    lim = robot.limits.reordered(joints)
    q = np.column_stack([motion.column(j) for j in joints])
    reasons, notes, violations = [], [], []
    for j, name in enumerate(joints):
        excess = np.maximum(lim.lower[j] - q[:, j], q[:, j] - lim.upper[j])
        bad = excess > 1e-9
        if bad.any():
            violations.append({"joint": name, "points": int(bad.sum()),
                               "max_excess_deg": float(np.degrees(excess.max())),
                               "first_point": int(np.argmax(bad)) + 1})
    if violations:
        reasons.append("position limits: " + ", ".join(f"{v['joint']} {v['max_excess_deg']:.1f} deg over at "
                                                      f"{v['points']} point(s)" for v in violations))
    t = motion.times
    rates = player_rates(t, q, joints, robot.limits, reading_quantum_rad())
    vel, acc = rates.velocity, rates.acceleration
    for what, peak in (("velocity", vel), ("acceleration", acc)):
        if peak["max_ratio"] > 1 + 1e-6:
            unit = "deg/s" if what == "velocity" else "deg/s^2"
            reasons.append(f"{what} {peak['peak']:.0f} {unit} on {peak['joint']} at {peak['time_s']:.2f} s is "
                           f"{peak['max_ratio']:.2f} x the servo limit ({peak['limit']:.0f} {unit}, an estimate; "
                           f"player model: {peak['model']})")
    rep = check_playback(motion, collision_model)
    if keep_report is not None:
        keep_report["playback"] = rep
    if rep.margin_violation_samples:
        where = (f"self-collision at {rep.collision_samples} of {rep.times.size} samples, first contact "
                 f"{' / '.join(rep.first_contact_pair)} at {rep.first_contact_time_s:.3f} s" if rep.collides else
                 f"inside a collision margin at {rep.margin_violation_samples} of {rep.times.size} samples")
        reasons.append(f"{where}, min clearance {100 * rep.min_clearance_m:+.1f} cm "
                       f"({' / '.join(rep.min_clearance_pair)} at {rep.min_clearance_time_s:.3f} s)")
    first = motion.reordered(QT_JOINT_NAMES).positions[0]
    if np.degrees(np.max(np.abs(first - np.asarray(robot.home, dtype=float)))) > NEAR_HOME_DEG:
        move, shortest = _first_move(robot, first)
        lead = check_playback(move, collision_model)
        if lead.margin_violation_samples:
            reasons.append(f"the player's straight move from home to the first point collides: clearance "
                           f"{100 * lead.min_clearance_m:+.1f} cm ({' / '.join(lead.min_clearance_pair)})")
        notes.append(f"the player moves from where the robot is to the first point in its initial delay "
                     f"(not published); from home that takes at least {shortest:.2f} s at the servo limits "
                     "(estimates)")
    if abs(g.duration_s - g.span_s) > max(0.1, 2.0 * g.span_s / max(len(g.times_ns) - 1, 1)):
        notes.append(f"<duration> {g.duration_s:.2f} s differs from the points' span {g.span_s:.2f} s")
    return GestureCheck(
        file=str(path), play_name=play_name, verdict="unsafe" if reasons else "safe", reasons=tuple(reasons),
        name=g.name, parts=g.parts, points=len(g.times_ns), duration_s=g.duration_s, span_s=g.span_s,
        rate_hz=(len(g.times_ns) - 1) / g.span_s if g.span_s > 0 else None,
        limit_violations=tuple(violations), velocity=vel, acceleration=acc, playback=rep.summary(),
        notes=tuple(notes))


def gesture_files(root: str | Path) -> list[tuple[Path, str]]:
    """``(file, play name)`` of every ``*.xml`` under ``root`` (or ``root`` itself if a file);
    the play name is the path relative to ``root`` without ``.xml`` (e.g. ``QT/happy``)."""
    root = Path(root)
    if root.is_file():
        return [(root, root.stem)]
    if not root.is_dir():
        raise InputError("no such gesture folder or file", file=str(root))
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() == ".xml")
    return [(p, p.relative_to(root).with_suffix("").as_posix()) for p in files]


def check_folder(robot: Robot, root: str | Path, *, progress: bool = False,
                 plots: dict[str, Any] | None = None) -> list[GestureCheck]:
    """:func:`check_gesture` against ``robot`` for every gesture file under ``root``.

    ``plots``: a dict that receives ``play_name -> PlaybackReport`` of every unsafe gesture.
    """
    files = gesture_files(root)
    if not files:
        raise InputError("no .xml gesture files found", file=str(root))
    cm = robot.collision_model
    it: Any = files
    if progress:
        from tqdm import tqdm

        it = tqdm(files, desc="gestures", unit="file", leave=False)
    out = []
    for path, name in it:
        keep: dict[str, Any] = {}
        res = check_gesture(robot, path, collision_model=cm, play_name=name, keep_report=keep)
        if plots is not None and res.verdict == "unsafe" and "playback" in keep:
            plots[name] = keep["playback"]
        out.append(res)
    return out


def write_report(results: Sequence[GestureCheck], folder: str | Path, plots: dict[str, Any], *,
                 title: str = "Gesture library check", profile_label: str = "") -> Path:
    """``report.md`` (+ ``report.json`` and a clearance plot per unsafe gesture) in ``folder``."""
    import json


    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    lines = [f"# {title}", "", f"Robot profile: {profile_label or 'active'}. "
             f"{counts['safe']} safe, {counts['unsafe']} unsafe, {counts['error']} unreadable.", "",
             "| gesture | verdict | parts | duration s | points | max vel ratio | max acc ratio | "
             "min clearance cm | colliding samples |", "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if r.verdict == "error":
            lines.append(f"| {r.play_name} | error | | | | | | | |")
            continue
        pb = r.playback
        lines.append(f"| {r.play_name} | {r.verdict} | {', '.join(r.parts)} | {r.duration_s:.2f} | {r.points} | "
                     f"{r.velocity['max_ratio']:.2f} | {r.acceleration['max_ratio']:.2f} | "
                     f"{100 * pb['min_clearance_m']:.1f} | {pb['collision_samples']} |")
    for r in results:
        if r.verdict == "safe":
            continue
        lines += ["", f"## {r.play_name}: {r.verdict}", ""] + [f"- {reason}" for reason in r.reasons]
        lines += [f"- note: {n}" for n in r.notes]
        if r.play_name in plots:
            png = folder / ("clearance_" + r.play_name.replace("/", "_") + ".png")
            plot_clearance(plots[r.play_name], png, title=f"{r.play_name}: clearance at 5 ms playback")
            lines += ["", f"![clearance of {r.play_name}]({png.name})"]
    md = folder / "report.md"
    write_atomic(md, "\n".join(lines) + "\n")
    write_atomic(folder / "report.json", json.dumps({"profile": profile_label, "counts": counts,
                                                     "gestures": [r.as_dict() for r in results]}, indent=1))
    return md


def summary_line(r: GestureCheck) -> str:
    """One line per gesture for the terminal."""
    if r.verdict == "error":
        return f"{r.play_name}: ERROR {r.reasons[0]}"
    pb = r.playback
    head = (f"{r.play_name}: {r.verdict.upper()} {r.duration_s:.2f} s, {r.points} points, parts "
            f"{', '.join(r.parts)}, vel x{r.velocity['max_ratio']:.2f}, acc x{r.acceleration['max_ratio']:.2f}, "
            f"min clearance {100 * pb['min_clearance_m']:.1f} cm")
    return head + "".join(f"\n  - {x}" for x in r.reasons) + "".join(f"\n  - note: {n}" for n in r.notes)


__all__ = ["GestureCheck", "check_folder", "check_gesture", "gesture_files", "summary_line", "write_report"]
