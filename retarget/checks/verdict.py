"""The one verdict: is a motion safe for the chosen robot, as the robot will execute it?

:func:`check` is the only function in the project that decides it. ``time``, ``library add``,
``library export``, ``gestures export``/``check``, ``execute``, the studio's save/export/play,
``play`` and ``live`` call it and print :meth:`Verdict.line` the same way; ``retarget check``
prints it alone. What it checks, under ``robot`` (the user's chosen :class:`retarget.robot.Robot`,
never limits written in the motion, which are provenance only):

- every QTrobot joint present, no other, every value finite;
- joint positions within the robot's limits (:data:`POSITION_TOLERANCE_RAD` for file rounding);
- sample velocity and acceleration (first and 2x second divided differences, the stored
  samples' interpolation rule) within the robot's limits (:data:`RATIO_TOLERANCE`);
- clearance (distance - the pair's margin from ``collision.yaml``) >= 0 for every collision
  pair, at <= :data:`PLAYBACK_STEP_S` along the motion (positions linear between samples) and
  along the move from ``start`` (home by default) to the first frame that ``play`` makes
  (:func:`retarget.motion.transitions.plan_transition`: straight, or routed round the body).

Quantised readings (recorded gestures, 0.1 deg) are judged on their samples as they are; a
caller that knows its source is quantised passes ``quantum_rad`` and the speed check then
asks whether *some* motion within half a quantum of every sample keeps the limits
(:mod:`retarget.checks.quantised`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from retarget.errors import VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot, motion_profile, profile_change_note
from retarget.checks.playback import check_playback
from retarget.checks.quantised import reading_quantum_rad
from retarget.motion.timing import Limits
from retarget.motion.transitions import plan_transition

#: Position tolerance (rad) on the joint limits: rounding in files written and read back.
POSITION_TOLERANCE_RAD = 1e-6
#: Velocity/acceleration ratio tolerance over the limits: the rounding of written files (gesture
#: XML's decimals are chosen so that rounding moves an acceleration by at most 1e-3 of its limit,
#: :data:`retarget.formats.gesture_export.RATIO_SLACK`); far below what the servo limits' estimates are known to.
RATIO_TOLERANCE = 1e-3
#: Largest time step (s) between the samples the clearance is checked at (the robot is
#: commanded at 30 Hz or slower; 5 ms samples bound what a straight move between commands does).
PLAYBACK_STEP_S = 0.005
#: A start pose this close (rad, every joint) to the first frame needs no lead-in move.
SAME_POSE_RAD = 1e-6


@dataclass(frozen=True)
class Verdict:
    """Result of :func:`check`: whether the motion is safe for ``robot``, and why not.

    Attributes:
        robot: label of the robot profile judged against (``qtrobot-v1 (limits FILE)``).
        problems: one sentence per failed check, most important first (empty: safe).
        notes: facts that are not failures (e.g. made under another profile).
        samples_checked: clearance samples (motion and lead-in), <= ``max_step_s`` apart.
        max_step_s: largest step between clearance samples, s.
        min_clearance_m / min_clearance_pair / min_clearance_time_s: the worst sample
            (distance - margin, m; the pair ``A|B``; s from the motion's first frame, negative
            during the lead-in). None when clearance was not checked (joints missing).
        margin_violation_samples: samples with clearance < 0 (motion and lead-in).
        max_velocity_ratio / max_acceleration_ratio: of the samples over the limits (None: < 2 samples).
        lead_in: the move from the start pose: ``{"from": "home"|"given pose", "duration_s",
            "via"}``, or None when the motion starts there (or no start was given).
    """

    robot: str
    problems: tuple[str, ...]
    notes: tuple[str, ...] = ()
    samples_checked: int = 0
    max_step_s: float = 0.0
    min_clearance_m: float | None = None
    min_clearance_pair: str | None = None
    min_clearance_time_s: float | None = None
    margin_violation_samples: int = 0
    max_velocity_ratio: float | None = None
    max_acceleration_ratio: float | None = None
    lead_in: dict[str, Any] | None = field(default=None)

    @property
    def ok(self) -> bool:
        return not self.problems

    def line(self) -> str:
        """The verdict in one line, the same wherever it is printed."""
        if self.problems:
            more = f" (and {len(self.problems) - 1} more)" if len(self.problems) > 1 else ""
            return f"UNSAFE for {self.robot}: {self.problems[0]}{more}"
        parts = []
        if self.max_velocity_ratio is not None:
            parts.append(f"speeds within the limits (velocity {self.max_velocity_ratio:.2f}x, "
                         f"acceleration {self.max_acceleration_ratio:.2f}x)")
        if self.min_clearance_m is not None:
            parts.append(f"clearance >= margin (min {1000 * self.min_clearance_m:+.1f} mm, {self.min_clearance_pair}, "
                         f"{self.samples_checked} samples <= {1000 * PLAYBACK_STEP_S:.0f} ms)")
        if self.lead_in is not None:
            parts.append(f"the move from {self.lead_in['from']} included")
        return f"SAFE for {self.robot}: limits, " + ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record (what a motion written with ``--force`` keeps as ``diagnostics["verdict"]``)."""
        return {"ok": self.ok, "line": self.line(), "robot": self.robot, "problems": list(self.problems),
                "notes": list(self.notes), "samples_checked": self.samples_checked, "max_step_s": self.max_step_s,
                "min_clearance_m": self.min_clearance_m, "min_clearance_pair": self.min_clearance_pair,
                "min_clearance_time_s": self.min_clearance_time_s,
                "margin_violation_samples": self.margin_violation_samples,
                "max_velocity_ratio": self.max_velocity_ratio, "max_acceleration_ratio": self.max_acceleration_ratio,
                "lead_in": self.lead_in}

    def refuse_unless(self, force: bool, what: str) -> None:
        """:class:`VerificationError` naming ``what`` with :meth:`line`, unless safe or ``force``."""
        if self.problems and not force:
            raise VerificationError(f"{what} refused: {self.line()}; pass --force to override "
                                    "(the result is marked failing)")

    def mark(self, motion: JointPath) -> JointPath:
        """``motion`` with this verdict recorded (``diagnostics["verdict"]``; provenance, re-checked by every stage)."""
        return motion.replace(diagnostics={**dict(motion.diagnostics), "verdict": self.as_dict()})


def check(robot: Robot, motion: JointPath, *, start: np.ndarray | str | None = "home",
          quantum_rad: float | None = None) -> Verdict:
    """The verdict on ``motion`` for ``robot`` (see the module docstring for what it checks);
    arguments as :func:`check_with_playback`."""
    return check_with_playback(robot, motion, start=start, quantum_rad=quantum_rad)[0]


def check_with_playback(robot: Robot, motion: JointPath, *, start: np.ndarray | str | None = "home",
                        quantum_rad: float | None = None) -> tuple[Verdict, Any]:
    """:func:`check`, with the 5 ms :class:`retarget.checks.playback.PlaybackReport` of the motion
    itself that the verdict was judged on (None when joints are missing or not finite), for callers
    that draw its clearance curve (the studio) without playing the motion back a second time.

    Args:
        robot: the chosen robot (limits, collision model with margins, home).
        motion: any JointPath; timed motions are judged on their stored samples, untimed ones
            on their frames at their own times (as ``play`` would send them).
        start: the pose the robot is in before the motion: ``"home"`` (default; the robot's
            home), a (8,) pose in ``QT_JOINT_NAMES`` order (rad, e.g. a measured one), or None to
            judge the motion alone.
        quantum_rad: the resolution of quantised samples; None (default): the robot's reading
            quantum for points read from a gesture file spaced like a recorder's
            (:data:`QUANTISED_MIN_STEP_S`), exact samples otherwise.
    """
    label = robot.profile.label()
    notes = tuple(n for n in (_provenance_note(motion, robot),) if n)
    missing = [n for n in QT_JOINT_NAMES if n not in motion.joint_names]
    unknown = [n for n in motion.joint_names if n not in QT_JOINT_NAMES]
    problems: list[str] = []
    if unknown:  # first: a typo explains the missing joint too
        problems.append(f"unknown joint(s) {', '.join(unknown)[:120]}; valid: {', '.join(QT_JOINT_NAMES)}")
    if missing:
        problems.append(f"lacks joint(s) {', '.join(missing)}")
    if problems:
        return Verdict(label, tuple(problems), notes), None
    m = motion.reordered(QT_JOINT_NAMES)
    bad = np.argwhere(~np.isfinite(m.positions))
    if bad.size:
        f, j = (int(x) for x in bad[0])
        return Verdict(label, (f"{QT_JOINT_NAMES[j]} is not a finite number at frame {f}",), notes), None
    lim = robot.limits.reordered(QT_JOINT_NAMES)
    problems += _position_problems(m, lim)
    if quantum_rad is None:
        quantum_rad = _reading_quantum(m)
    vr, ar, speed_problems = _speed_problems(m, lim, quantum_rad)
    problems += speed_problems
    lead_in, lead_problems = _lead_in(robot, m, start)
    problems = lead_problems + problems
    clearance = _clearance(robot, m, lead_in)
    if clearance["violations"]:
        problems.insert(0, clearance["problem"])
    return Verdict(label, tuple(problems), notes, clearance["samples"], clearance["max_step_s"],
                   clearance["min_m"], clearance["pair"], clearance["time_s"], clearance["violations"], vr, ar,
                   None if lead_in is None else {k: v for k, v in lead_in.items() if k != "move"}), clearance["report"]


# ----------------------------------------------------------------------------- parts
#: Points of a gesture file are judged as readings quantised by the robot's reading resolution
#: only when they are at least this far apart (s): QTrobot's recorder writes a point every 32.7 ms
#: or more, the gesture export every 50 ms. A dense path that calls itself a gesture gets no slack
#: (half a quantum at 5 ms would hide accelerations of thousands of deg/s^2).
QUANTISED_MIN_STEP_S = 0.03


def _reading_quantum(m: JointPath) -> float | None:
    """The robot's reading quantum (rad) for a motion read from a gesture file, else None."""
    if m.method != "qtrobot-gesture" or m.n_frames < 3 or float(np.min(np.diff(m.times))) < QUANTISED_MIN_STEP_S:
        return None

    return reading_quantum_rad()


#: Samples judged per block by the position and speed checks: a long motion (10^5 frames timed
#: at 5 ms is 1.5 M samples) is judged in bounded memory, with the same numbers.
CHECK_CHUNK = 65536


def _position_problems(m: JointPath, lim: Any) -> list[str]:
    """One sentence naming the joint that leaves its limits furthest, by how much, where, and how often."""
    worst, at, outside = -np.inf, (0, 0), 0
    for lo in range(0, m.n_frames, CHECK_CHUNK):
        q = m.positions[lo:lo + CHECK_CHUNK]
        excess = np.maximum(lim.lower - q, q - lim.upper)  # (rows, 8) rad beyond a limit
        outside += int((excess > POSITION_TOLERANCE_RAD).sum())
        k = int(np.argmax(excess))
        if excess.flat[k] > worst:
            worst, at = float(excess.flat[k]), (lo + k // excess.shape[1], k % excess.shape[1])
    if not outside:
        return []
    f, j = at
    return [f"{QT_JOINT_NAMES[j]} up to {np.degrees(worst):.3g} deg outside the joint limits "
            f"[{np.degrees(lim.lower[j]):.4g}, {np.degrees(lim.upper[j]):.4g}] deg (at {np.degrees(m.positions[f, j]):.4g} "
            f"deg, frame {f}, {m.times[f] - m.times[0]:.3f} s; {outside} values outside)"]


def _peak(arr: np.ndarray, cap: np.ndarray, offset: int, best: tuple[float, int, int, float]
          ) -> tuple[float, int, int, float]:
    """``best`` = (ratio, row, joint, value) updated with ``arr``'s largest ``|arr| / cap`` (rows from ``offset``)."""
    if not arr.size:
        return best
    r = np.abs(arr) / cap
    k = int(np.argmax(r))
    row, j = divmod(k, arr.shape[1])
    return (float(r.flat[k]), offset + row, j, float(arr[row, j])) if r.flat[k] > best[0] else best


def _rates_peaks(m: JointPath, lim: Any, quantum_rad: float | None):  # noqa: ANN202
    """The largest velocity and acceleration ratios ``(ratio, row, joint, value)`` of the samples.

    Plain divided differences are taken in blocks (``solvers.timing_check.difference_blocks``),
    so memory stays bounded; the quantisation-aware rates (gesture points, short) are one piece:
    their gentlest motion is a property of the whole sequence."""
    from solvers.timing_check import difference_blocks

    none = (0.0, 0, 0, 0.0)
    if quantum_rad:
        from retarget.checks.quantised import peak_rates

        v, a = peak_rates(m.times, m.positions, quantum_rad)
        return _peak(v, lim.velocity, 0, none), _peak(a, lim.acceleration, 0, none)
    vbest = abest = none
    for v0, v, a0, a in difference_blocks(m.times, m.positions, CHECK_CHUNK):
        vbest, abest = _peak(v, lim.velocity, v0, vbest), _peak(a, lim.acceleration, a0, abest)
    return vbest, abest


def _speed_problems(m: JointPath, lim: Any, quantum_rad: float | None) -> tuple[float | None, float | None, list[str]]:
    if m.n_frames < 2:
        return None, None, []
    dt = np.diff(m.times)
    if np.any(dt <= 0):
        return None, None, [f"repeated sample time at frame {int(np.flatnonzero(dt <= 0)[0]) + 1}"]
    vpeak, apeak = _rates_peaks(m, lim, quantum_rad)
    problems = []
    for kind, (ratio, k, j, value), cap in (("velocity", vpeak, lim.velocity), ("acceleration", apeak, lim.acceleration)):
        if ratio > 1.0 + RATIO_TOLERANCE:
            unit = "deg/s^2" if kind == "acceleration" else "deg/s"
            hint = "" if m.is_timed else "; time it first (retarget time)"
            problems.append(f"{kind} {np.degrees(abs(value)):.4g} {unit} on {QT_JOINT_NAMES[j]} near "
                            f"{m.times[min(k, m.n_frames - 1)] - m.times[0]:.3f} s exceeds its limit "
                            f"({ratio:.3g}x {np.degrees(cap[j]):.4g} {unit}){hint}")
    return vpeak[0], apeak[0], problems


def _lead_in(robot: Robot, m: JointPath, start: np.ndarray | str | None) -> tuple[dict[str, Any] | None, list[str]]:
    """The move ``play`` makes from ``start`` to the first frame, planned the way it plans it."""
    if start is None:
        return None, []
    q0 = np.array(robot.home, dtype=float) if isinstance(start, str) else np.asarray(start, dtype=float)
    what = "home" if isinstance(start, str) else "the given pose"
    if q0.shape != (len(QT_JOINT_NAMES),) or not np.all(np.isfinite(q0)):
        return None, [f"the start pose is not {len(QT_JOINT_NAMES)} finite joint angles"]
    if np.max(np.abs(q0 - m.positions[0])) <= SAME_POSE_RAD:
        return None, []

    lim = robot.limits.reordered(QT_JOINT_NAMES)
    try:
        move, _ = plan_transition(q0, m.positions[0], joint_names=QT_JOINT_NAMES,
                                  limits=Limits(QT_JOINT_NAMES, lim.lower, lim.upper, lim.velocity, lim.acceleration),
                                  collision_model=robot.collision_model)
    except VerificationError as exc:
        return None, [f"no clear move from {what} to the first frame ({exc})"]
    route = (move.diagnostics.get("transition") or {}).get("via")
    return {"from": what, "duration_s": float(move.duration_s), "via": route, "move": move}, []


def _clearance(robot: Robot, m: JointPath, lead_in: dict[str, Any] | None) -> dict[str, Any]:
    """Smallest clearance along the lead-in and the motion, one batch playback each."""
    parts = [(m, 0.0)]
    if lead_in is not None:
        move = lead_in["move"]
        parts.insert(0, (move, -move.duration_s))  # lead-in times count up to the motion's first frame
    worst: dict[str, Any] = {"samples": 0, "max_step_s": 0.0, "min_m": np.inf, "violations": 0}
    for part, offset in parts:
        rep = check_playback(part, robot.collision_model, max_step_s=PLAYBACK_STEP_S)
        worst["samples"] += int(rep.times.size)
        worst["max_step_s"] = max(worst["max_step_s"], rep.max_step_s)
        worst["violations"] += rep.margin_violation_samples
        if part is m:
            worst["report"] = rep  # the motion's own playback (the lead-in's is not the motion's)
        if rep.min_clearance_m < worst["min_m"]:
            worst.update(min_m=float(rep.min_clearance_m), pair="|".join(rep.min_clearance_pair),
                         time_s=float(rep.min_clearance_time_s - part.times[0] + offset),
                         during="the move from the start pose" if offset < 0 else None)
    if worst["violations"]:
        margins = dict(zip((f"{a}|{b}" for a, b in _pairs(robot)), _margins(robot)))
        margin = margins.get(worst["pair"])
        inside = f" inside its {100 * margin:.1f} cm margin" if margin is not None else ""
        where = f" during {worst['during']}" if worst.get("during") else _between_frames(m, worst["time_s"])
        worst["problem"] = (f"clearance {1000 * worst['min_m']:+.1f} mm at {worst['time_s']:.3f} s{where} "
                            f"({worst['pair']}){inside}; {worst['violations']} of {worst['samples']} samples "
                            "inside a margin")
    return worst


def _between_frames(m: JointPath, t_s: float) -> str:
    """`` on the straight move from frame i to frame i+1`` when ``t_s`` (s from the first frame)
    falls between two frames of ``m`` rather than on one (each frame alone may be clear)."""
    t = m.times - m.times[0]
    k = int(np.searchsorted(t, t_s))
    if k < t.size and abs(t[k] - t_s) < 1e-9 or k == 0 or k >= t.size:
        return ""
    return f" on the straight move from frame {k - 1} to frame {k}"


def _pairs(robot: Robot) -> tuple[tuple[str, str], ...]:
    batch = robot.batch_clearance(QT_JOINT_NAMES)
    return tuple((p.a, p.b) for p in batch.pairs)


def _margins(robot: Robot) -> np.ndarray:
    return np.asarray(robot.batch_clearance(QT_JOINT_NAMES).margins, dtype=float)


def _provenance_note(motion: JointPath, robot: Robot) -> str | None:
    """A sentence when the motion records another profile, or limits other than the robot's."""
    try:
        note = profile_change_note(motion, robot, robot.limits)
    except Exception:  # noqa: BLE001 - a malformed record is only missing provenance
        note = None
    if note is None:
        made = motion_profile(motion)
        if made is not None and made != robot.profile:
            note = f"made under {made.label()}, verified under {robot.profile.label()}"
    return note
