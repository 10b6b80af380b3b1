"""Timed motion -> QTrobot gesture file, verified as the robot's gesture player would play it.

The player is closed source (QTROBOT_FACTS.md §6): its low-level call moves each waypoint as a
timed move (``moveMotorsRaw(cmd, duration_ms)``) and it moves from wherever the robot is to the
first point by itself (``initial_delay``). How it pairs points with durations is not published,
so the points are checked under both readings (:data:`PLAYER_MODELS`, :func:`player_times`) and
the worse one counts:

* ``linear``: the points interpolated linearly, point ``k`` reached at its own time;
* ``timed moves``: each point a timed move lasting *its* duration (the time to the next point),
  started when the previous move ends: the displacement to point ``k`` takes
  ``t[k+1] - t[k]`` (the last point: the last interval).

Both follow the same straight segments, so one 5 ms playback covers their collisions; they
differ in speed wherever the point spacing is uneven (the exports' is even: :func:`resample`).

An export writes what real files carry (declaration, ``FOLDER/NAME``, two decimals) and then
checks *what is written*: the points read back from the rounded values are

* within ``tolerance_deg`` of the timed trajectory at every one of its samples (``linear``),
* within the position limits, and within the velocity/acceleration limits under both player
  models (peaks of the gentlest motion within half the written resolution, 0.01 deg, of the
  points: :func:`retarget.checks.quantised.peak_rates`),
* collision-free at <= 5 ms steps (:func:`retarget.checks.playback.check_playback`).

The file begins at home: a motion that does not is given a planned, collision-checked move
from home first (:func:`retarget.motion.transitions.with_transitions`), so the player's own
first move (from home, where the robot rests) is nil. If a check fails at ``rate_hz``, the rate
is doubled (up to :data:`MAX_RATE_HZ`); the chosen rate is reported. A motion whose own
trajectory collides is refused unless ``force``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.checks.playback import check_playback
from retarget.checks.quantised import peak_rates
from retarget.formats.qtrobot_gesture import (
    WRITTEN_QUANTUM_DEG,
    gesture_from_motion,
    qualified_name,
    to_joint_path,
    write_gesture,
)
from retarget.motion.timing import Limits
from retarget.motion.transitions import with_transitions
from solvers.timing import finite_differences

#: Highest rate tried when the default one's interpolation fails a check, Hz.
MAX_RATE_HZ = 200.0
#: Largest deviation of the interpolated points from the timed trajectory, degrees.
DEFAULT_TOLERANCE_DEG = 0.25
#: Slack on the limit ratios, dimensionless (LP tolerances of the quantised peaks).
RATIO_SLACK = 1e-3
#: How the gesture player may pair points with durations (see the module docstring).
PLAYER_MODELS = ("linear", "timed moves")
#: A first frame this close to home (every joint, degrees) needs no move from home.
AT_HOME_DEG = 1e-3


def resample(motion: JointPath, rate_hz: float) -> JointPath:
    """Samples at ``k / rate_hz`` (linear between the motion's samples), evenly spaced: the last
    tick is the first at or after the motion's end, where the end pose is held."""
    T = motion.duration_s
    k = int(math.ceil(T * rate_hz - 1e-9))
    ticks = np.arange(max(k, 1) + 1) / rate_hz
    t = np.minimum(ticks, T) + motion.times[0]
    q = np.column_stack([np.interp(t, motion.times, motion.positions[:, j]) for j in range(motion.positions.shape[1])])
    return motion.replace(times=ticks, positions=q, diagnostics={})


def player_times(times: np.ndarray, model: str) -> np.ndarray:
    """When each point is reached under a :data:`PLAYER_MODELS` reading, from the points' times (s).

    ``timed moves``: the move to point ``k`` lasts ``t[k+1] - t[k]`` (the last one the last
    interval) and starts when the move to ``k - 1`` ends; point 0 is where the move from the
    robot's pose ends (at ``t[0]``, its duration being the player's initial delay).
    """
    t = np.asarray(times, dtype=float)
    if model == "linear" or t.size < 2:
        return t.copy()
    if model != "timed moves":
        raise ValueError(f"unknown player model {model!r}; valid: {', '.join(PLAYER_MODELS)}")
    d = np.diff(t)
    durations = np.append(d[1:], d[-1])  # of the moves to points 1 .. K-1
    return np.concatenate([[t[0]], t[0] + np.cumsum(durations)])


@dataclass(frozen=True)
class PlayerRates:
    """Worst velocity/acceleration ratios of points over the player models, and where."""

    max_velocity_ratio: float
    max_acceleration_ratio: float
    velocity_model: str
    acceleration_model: str
    velocity: dict[str, Any] = field(default_factory=dict)
    acceleration: dict[str, Any] = field(default_factory=dict)


def _peak(values: np.ndarray, limit: np.ndarray, times: np.ndarray, joints: tuple[str, ...], raw: np.ndarray,
          model: str) -> dict[str, Any]:
    if values.size == 0:
        return {"max_ratio": 0.0, "joint": None, "time_s": None, "peak": 0.0, "limit": None, "model": model,
                "raw_max_ratio": 0.0}
    ratio = np.abs(values) / limit
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return {"max_ratio": float(ratio[k, j]), "joint": joints[j], "time_s": float(times[k]),
            "peak": float(np.degrees(abs(values[k, j]))), "limit": float(np.degrees(limit[j])), "model": model,
            "raw_max_ratio": float((np.abs(raw) / limit).max())}


def player_rates(times: np.ndarray, positions: np.ndarray, joints: tuple[str, ...], limits: Any,
                 quantum_rad: float) -> PlayerRates:
    """Velocity and acceleration peaks of gesture points (``(K, J)`` rad, ``joints`` order) over
    the limits under every :data:`PLAYER_MODELS` reading, the worse kept; peaks are those of the
    gentlest motion within half ``quantum_rad`` of the points (:func:`retarget.checks.quantised.peak_rates`)
    for joints whose plain divided differences break a limit, the plain ones elsewhere (never lower,
    so the verdict is the same); ``raw_max_ratio`` is the plain divided differences'. ``time_s``
    is the point time."""
    lim = limits.reordered(joints)
    t = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    best: dict[str, dict[str, Any]] = {}
    for model in PLAYER_MODELS:
        tm = player_times(t, model)
        rv, ra = finite_differences(tm, positions)
        # the gentlest motion's peaks are never above the plain ones: only joints whose plain
        # peaks break a limit need the linear programme (the verdict is the same, much faster)
        v, a = rv.copy(), ra.copy()
        for raw, out, cap, kind in ((rv, v, lim.velocity, 0), (ra, a, lim.acceleration, 1)):
            cols = np.flatnonzero((np.abs(raw) / cap).max(axis=0, initial=0.0) > 1.0) if raw.size else []
            if len(cols):
                out[:, cols] = peak_rates(tm, positions[:, cols], quantum_rad, velocity=kind == 0,
                                          acceleration=kind == 1)[kind]
        for kind, vals, raw, cap, at in (("velocity", v, rv, lim.velocity, t[1:]),
                                         ("acceleration", a, ra, lim.acceleration, t[1:-1])):
            peak = _peak(vals, cap, at, joints, raw, model)
            if kind not in best or peak["max_ratio"] > best[kind]["max_ratio"]:
                best[kind] = peak
    return PlayerRates(best["velocity"]["max_ratio"], best["acceleration"]["max_ratio"], best["velocity"]["model"],
                       best["acceleration"]["model"], best["velocity"], best["acceleration"])


@dataclass(frozen=True)
class PointsCheck:
    """How gesture points, as the player plays them, compare with the timed motion and the limits."""

    rate_hz: float
    points: int
    max_deviation_deg: float
    position_violation_deg: float
    max_velocity_ratio: float
    max_acceleration_ratio: float
    playback: dict[str, Any] = field(default_factory=dict)
    failures: tuple[str, ...] = ()
    velocity_model: str = "linear"
    acceleration_model: str = "linear"

    @property
    def ok(self) -> bool:
        return not self.failures

    def as_dict(self) -> dict[str, Any]:
        return {"rate_hz": self.rate_hz, "points": self.points, "max_deviation_deg": self.max_deviation_deg,
                "position_violation_deg": self.position_violation_deg,
                "max_velocity_ratio": self.max_velocity_ratio, "max_acceleration_ratio": self.max_acceleration_ratio,
                "velocity_model": self.velocity_model, "acceleration_model": self.acceleration_model,
                "playback": self.playback, "failures": list(self.failures)}


def check_points(motion: JointPath, points: JointPath, limits: Any, collision_model: Any | None,
                 tolerance_deg: float, rate_hz: float, quantum_rad: float | None = None) -> PointsCheck:
    """Check the points (as read back from the written file) as the gesture player plays them.

    ``quantum_rad``: resolution of the written values (default: :data:`WRITTEN_QUANTUM_DEG`).
    """
    quantum = math.radians(WRITTEN_QUANTUM_DEG) if quantum_rad is None else quantum_rad
    names = tuple(points.joint_names)
    lim = limits.reordered(names)
    back = np.column_stack([np.interp(motion.times - motion.times[0], points.times, points.positions[:, j])
                            for j in range(points.positions.shape[1])])
    ref = motion.reordered(names).positions
    dev = float(np.degrees(np.max(np.abs(back - ref))))
    outside = np.maximum(lim.lower - points.positions, points.positions - lim.upper)
    position_violation = float(max(outside.max(), 0.0))
    rates = player_rates(points.times, points.positions, names, limits, quantum)
    failures = []
    if dev > tolerance_deg:
        failures.append(f"interpolation deviates {dev:.3f} deg from the trajectory (> {tolerance_deg} deg)")
    if position_violation > 1e-6:
        failures.append(f"a point is {math.degrees(position_violation):.3f} deg outside the position limits")
    if rates.max_velocity_ratio > 1 + RATIO_SLACK:
        failures.append(f"velocity {rates.max_velocity_ratio:.3f} x the limit ({rates.velocity_model})")
    if rates.max_acceleration_ratio > 1 + RATIO_SLACK:
        failures.append(f"acceleration {rates.max_acceleration_ratio:.3f} x the limit ({rates.acceleration_model})")
    pb: dict[str, Any] = {}
    if collision_model is not None:
        rep = check_playback(points, collision_model)
        pb = rep.summary()
        if rep.margin_violation_samples:
            failures.append(f"interpolated points collide at {rep.margin_violation_samples} samples (first "
                            f"{' / '.join(rep.min_clearance_pair)} clearance {1000 * rep.min_clearance_m:+.1f} mm "
                            f"at {rep.min_clearance_time_s:.3f} s)")
    return PointsCheck(rate_hz=rate_hz, points=points.n_frames, max_deviation_deg=dev,
                       position_violation_deg=math.degrees(position_violation),
                       max_velocity_ratio=rates.max_velocity_ratio, max_acceleration_ratio=rates.max_acceleration_ratio,
                       playback=pb, failures=tuple(failures), velocity_model=rates.velocity_model,
                       acceleration_model=rates.acceleration_model)


@dataclass(frozen=True)
class GestureExport:
    """What :func:`export_gesture` wrote and how it was verified.

    ``lead_in_s``: duration of the move from home prepended because the motion did not start
    there (0 when it did)."""

    path: Path
    name: str
    parts: tuple[str, ...]
    check: PointsCheck
    tried_rates_hz: tuple[float, ...]
    forced: bool
    decimals: int = 2
    lead_in_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"out": str(self.path), "name": self.name, "parts": list(self.parts), **self.check.as_dict(),
                "tried_rates_hz": list(self.tried_rates_hz), "forced": self.forced, "decimals": self.decimals,
                "lead_in_s": self.lead_in_s}


def _from_home(motion: JointPath, robot: Any, collision_model: Any) -> tuple[JointPath, float]:
    """``motion`` (QT_JOINT_NAMES order) starting at ``robot.home``: as it is, or after a planned,
    checked move from home (its duration is returned)."""
    home = np.asarray(robot.home, dtype=float)
    if np.degrees(np.max(np.abs(motion.positions[0] - home))) <= AT_HOME_DEG:
        return motion, 0.0
    lim = robot.limits.reordered(QT_JOINT_NAMES)
    out = with_transitions(motion, start=home, end=False, collision_model=collision_model,
                           limits=Limits(QT_JOINT_NAMES, lim.lower, lim.upper, lim.velocity, lim.acceleration))
    return out, float(out.duration_s - motion.duration_s)


def export_gesture(robot: Robot, motion: JointPath, path: str | Path, *, name: str | None = None,
                   rate_hz: float = 20.0, tolerance_deg: float = DEFAULT_TOLERANCE_DEG, force: bool = False,
                   collision_model: Any | None = None, start_ns: int | None = None) -> GestureExport:
    """Write ``motion`` (timed) as a gesture file for ``robot``; see the module docstring for the checks.

    Args:
        robot: the chosen robot (limits, calibration, collision model), never the motion's record.
        name: ``<name>``, ``FOLDER/NAME`` or ``NAME`` (then in
            :data:`retarget.formats.qtrobot_gesture.DEFAULT_FOLDER`); default: the file name
            without ``.xml``.
        rate_hz: first rate tried, Hz (doubled while a check fails, up to :data:`MAX_RATE_HZ`).
        force: write even if the points collide or break a limit (reported in ``check.failures``).
        collision_model: a self-collision model overriding ``robot``'s (a test's stand-in).

    Raises:
        InputError: untimed motion, bad rate or name.
        VerificationError: no rate up to :data:`MAX_RATE_HZ` passes every check (not forced).
    """
    if not motion.is_timed:
        raise InputError("a gesture export needs a timed motion (run retarget time first)", file=motion.source or None)
    if not (0 < rate_hz <= MAX_RATE_HZ):
        raise InputError(f"gesture rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz}")
    path = Path(path)
    name = qualified_name(name or path.name.removesuffix(".xml"))
    missing = [j for j in QT_JOINT_NAMES if j not in motion.joint_names]
    if missing:
        raise InputError(f"motion lacks QTrobot joint(s) {', '.join(missing)}", file=motion.source or None)
    limits = robot.limits
    cm = collision_model if collision_model is not None else robot.collision_model
    motion, lead_in_s = _from_home(motion.reordered(QT_JOINT_NAMES), robot, cm)
    rate, tried, chk, gesture = float(rate_hz), [], None, None
    source_collides: bool | None = None
    while True:
        tried.append(rate)
        gesture = gesture_from_motion(robot, resample(motion, rate), name, start_ns=start_ns)
        points = to_joint_path(robot, gesture)  # exactly what a reader gets back: rounded first
        chk = check_points(motion, points, limits, cm, tolerance_deg, rate)
        retry = list(chk.failures)
        if chk.playback.get("margin_violation_samples"):
            if source_collides is None:
                source_collides = check_playback(motion, cm).margin_violation_samples > 0
            if source_collides:  # denser points cannot help a trajectory that collides itself
                retry = [f for f in retry if not f.startswith("interpolated points collide")]
        if not retry or rate >= MAX_RATE_HZ:
            break
        rate = min(2 * rate, MAX_RATE_HZ)
    if not chk.ok and not force:
        rates = ", ".join(f"{r:g}" for r in tried)
        raise VerificationError(f"gesture points fail their checks (tried {rates} Hz): {'; '.join(chk.failures)}; "
                                "use force to export anyway")
    out = write_gesture(gesture, path)
    return GestureExport(path=out, name=name, parts=gesture.parts, check=chk, tried_rates_hz=tuple(tried),
                         forced=bool(force and not chk.ok), decimals=gesture.decimals, lead_in_s=lead_in_s)
