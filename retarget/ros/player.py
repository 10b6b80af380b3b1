"""Streaming a motion to any robot with ``read()``/``command(q)`` (ROS, dry run, simulated).

:func:`check_motion` is the pre-flight check (limits, velocity, clearance),
:func:`transition_move` the safe move from the measured pose to the first frame
(:func:`retarget.timing.transition`, the library's one transition),
:func:`play` the control loop: fixed-rate whole-pose commands, optional PID
on the measured positions, hold on Ctrl-C, tracking error from measurements.
All angles are radians in ``QT_JOINT_NAMES`` order; times are seconds.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from retarget.motion import JointPath
from retarget.robot import QT_JOINT_NAMES
from retarget.ros.limits import CommandLimits, command_limits


@dataclass(frozen=True)
class PidGains:
    """Outer position loop: ``u = ref + kp*e + I + kd*de/dt``, ``I = clip(∫ ki*e dt, ±windup_rad)``, ``e = ref - measured``.

    QTrobot's servos already close a position loop, so this loop only removes
    what they leave (lag, deadband, load). The integral is bounded to
    ``windup_rad`` (1 deg): an inner loop that reaches its set-point leaves a
    residual ``I / (1 + kp)`` that decays with time constant ``(1 + kp) / ki``
    (0.75 s with the defaults), so the 1 s settle ends within a fraction of a degree.
    ``ki`` in 1/s, ``kd`` in s.
    """

    kp: float = 0.5
    ki: float = 2.0
    kd: float = 0.0
    windup_rad: float = 0.017453292519943295


# ---------------------------------------------------------------- checking
@dataclass(frozen=True)
class MotionCheck:
    """Result of :func:`check_motion`; ``ok`` is False if any problem was found."""

    ok: bool
    problems: tuple[str, ...]
    collision_checked: bool
    min_clearance_m: float | None
    notes: tuple[str, ...] = ()


ClearanceFn = Callable[[np.ndarray], "tuple[float, str]"]


def default_collision_model(variant: str | None = None) -> Any | None:
    """The robot's ``solvers.collision.CollisionModel`` (default variant: the active robot
    profile's), or None if it is not installed."""
    try:
        from retarget.robot import load_collision_model, load_model  # type: ignore[attr-defined]
    except ImportError:
        return None
    return load_collision_model(load_model(variant=variant))


def model_clearance(variant: str | None = None, collision_model: Any | None = None) -> ClearanceFn | None:
    """``q -> (clearance m, pair)`` from ``collision_model`` (default: the robot's), or None if none is installed."""
    cm = collision_model if collision_model is not None else default_collision_model(variant)
    if cm is None:
        return None

    def clearance(q: np.ndarray) -> tuple[float, str]:
        c = cm.min_clearance(np.asarray(q, dtype=float))
        value, which = c if isinstance(c, tuple) else (c, None)
        pair = getattr(which, "pair", which)
        return float(value), "" if pair is None else f"{getattr(pair, 'a', pair)}-{getattr(pair, 'b', '')}"

    return clearance


def worst_clearance(positions: np.ndarray, clearance: ClearanceFn) -> tuple[float, str, int]:
    """Smallest clearance over the rows of ``positions``: ``(metres, pair, row)``."""
    worst, pair, row = float("inf"), "", -1
    for k, q in enumerate(positions):
        c, p = clearance(q)
        if c < worst:
            worst, pair, row = c, p, k
    return worst, pair, row


_DEFAULT = object()


def check_motion(
    path: JointPath, limits: CommandLimits | None = None, *, velocity_tolerance: float = 1.05,
    clearance: ClearanceFn | None | object = _DEFAULT,
) -> MotionCheck:
    """Joint limits on every frame, velocity (finite differences) and clearance ≥ 0.

    ``clearance``: ``q -> (metres, pair)``; default :func:`model_clearance`; None skips the check.
    """
    limits = limits or command_limits()
    if clearance is _DEFAULT:
        clearance = model_clearance()
    problems: list[str] = []
    notes: list[str] = []
    missing = [n for n in QT_JOINT_NAMES if n not in path.joint_names]
    if missing:
        return MotionCheck(False, (f"motion lacks joints {', '.join(missing)}",), False, None)
    p = path.reordered(QT_JOINT_NAMES)
    q = p.positions
    for i, name in enumerate(QT_JOINT_NAMES):
        lo = np.flatnonzero(q[:, i] < limits.lower[i] - 1e-9)
        hi = np.flatnonzero(q[:, i] > limits.upper[i] + 1e-9)
        if lo.size or hi.size:
            f = int(min(np.r_[lo, hi]))
            problems.append(
                f"{name} outside [{np.degrees(limits.lower[i]):.1f}, {np.degrees(limits.upper[i]):.1f}] deg "
                f"at frame {f} ({np.degrees(q[f, i]):.1f} deg; {lo.size + hi.size} frames)"
            )
    if p.n_frames > 1:
        dt = np.diff(p.times)
        if np.any(dt <= 0):
            problems.append("times are not strictly increasing")
        else:
            v = np.abs(np.diff(q, axis=0)) / dt[:, None]
            ratio = v / limits.velocity
            f, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            if ratio[f, j] > velocity_tolerance:
                problems.append(
                    f"{QT_JOINT_NAMES[j]} moves at {np.degrees(v[f, j]):.0f} deg/s near frame {f} "
                    f"(limit {np.degrees(limits.velocity[j]):.0f} deg/s); time the motion first (retarget time)"
                )
    worst = None
    if clearance is None:
        notes.append("collision model not installed: clearance NOT checked")
    else:
        worst, pair, row = worst_clearance(q, clearance)  # type: ignore[arg-type]
        notes.append(f"clearance checked on {len(q)} frames: worst {worst * 1000:.1f} mm ({pair}, frame {row})")
        if worst < 0:
            problems.append(f"self-collision: clearance {worst * 1000:.1f} mm at frame {row} ({pair})")
    return MotionCheck(not problems, tuple(problems), clearance is not None, worst, tuple(notes))


# -------------------------------------------------------------- transition
def timing_limits(limits: CommandLimits):
    """``limits`` as :class:`retarget.timing.Limits` (same arrays, ``QT_JOINT_NAMES`` order)."""
    from retarget.timing import Limits

    return Limits(tuple(limits.names), limits.lower, limits.upper, limits.velocity, limits.acceleration)


def transition_move(
    q_start: np.ndarray, q_target: np.ndarray, limits: CommandLimits, *, speed_fraction: float = 0.5,
    collision_model: Any | None = None,
) -> JointPath:
    """The move from ``q_start`` to ``q_target``: :func:`retarget.timing.transition` under ``limits``.

    Time-optimal (TOPPRA) at ``speed_fraction`` of the velocity and acceleration
    limits, at rest at both ends, 5 ms samples. With ``collision_model`` it is
    collision-checked and routed through home when the straight move collides
    (``diagnostics["transition"]["via"]``); :class:`~retarget.errors.VerificationError`
    if no route is clear. Stream it with :func:`resample` at the control rate.
    """
    from retarget.timing import transition

    return transition(np.asarray(q_start, dtype=float), np.asarray(q_target, dtype=float),
                      joint_names=QT_JOINT_NAMES, limits=timing_limits(limits), speed_fraction=speed_fraction,
                      collision_model=collision_model)


def resample(path: JointPath, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """``(times, positions)`` at ``rate_hz`` by linear interpolation, last frame included."""
    p = path.reordered(QT_JOINT_NAMES)
    t = p.times - p.times[0]
    if p.n_frames == 1 or t[-1] <= 0:
        return np.zeros(1), p.positions[:1].copy()
    ts = np.arange(0.0, t[-1], 1.0 / rate_hz)
    ts = np.append(ts, t[-1]) if t[-1] - ts[-1] > 1e-9 else ts
    q = np.column_stack([np.interp(ts, t, p.positions[:, j]) for j in range(p.positions.shape[1])])
    return ts, q


# -------------------------------------------------------------------- play
@dataclass(frozen=True)
class PlaybackReport:
    """What was sent and measured. Angles radians, times seconds from the first tick.

    ``phase`` per tick: 0 transition, 1 motion, 2 settle. Tracking error pairs
    the reference of tick k with the measurement read at tick k+1 (the last
    measurement before the next command, as the paper's evaluation does).
    """

    times: np.ndarray
    phase: np.ndarray
    reference: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    interrupted: bool
    final_target: np.ndarray
    final_measured: np.ndarray
    guard: dict[str, Any] = field(default_factory=dict)
    transition: dict[str, Any] = field(default_factory=dict)

    @property
    def tracking_error(self) -> np.ndarray:
        """``(ticks-1, joints)`` reference minus the next measurement, motion phase only."""
        e = self.reference[:-1] - self.measured[1:]
        return e[self.phase[:-1] == 1]

    def summary(self) -> dict[str, Any]:
        e = self.tracking_error
        deg = np.degrees
        out: dict[str, Any] = {
            "ticks": int(self.times.size),
            "duration_s": float(self.times[-1]) if self.times.size else 0.0,
            "interrupted": self.interrupted,
            "final_error_deg": dict(zip(QT_JOINT_NAMES, deg(self.final_target - self.final_measured).round(3).tolist())),
            "guard": self.guard,
            "transition": self.transition,
        }
        if e.size:
            out["tracking_rms_deg"] = float(deg(np.sqrt(np.mean(e**2))))
            out["tracking_max_deg"] = float(deg(np.max(np.abs(e))))
            out["tracking_rms_deg_per_joint"] = dict(zip(QT_JOINT_NAMES, deg(np.sqrt(np.mean(e**2, axis=0))).round(3).tolist()))
        return out


@dataclass(frozen=True)
class PlaybackPlan:
    """References per control tick and their phase (0 transition, 1 motion, 2 settle), radians.

    ``transition`` describes the move to the first frame: duration (s), route
    (``via``: None straight, ``"home"`` through home) and whether it was collision-checked.
    """

    references: np.ndarray
    phase: np.ndarray
    transition: dict[str, Any]


def plan(
    q_start: np.ndarray, path: JointPath, limits: CommandLimits, *, rate_hz: float, transition_speed: float = 0.5,
    settle_s: float = 1.0, collision_model: Any | None = None,
) -> PlaybackPlan:
    """Move (:func:`transition_move`, sampled at ``rate_hz``), the motion resampled at ``rate_hz``, a settle."""
    _, motion = resample(path, rate_hz)
    move_path = transition_move(q_start, motion[0], limits, speed_fraction=transition_speed,
                                collision_model=collision_model)
    _, move = resample(move_path, rate_hz)
    settle = np.repeat(motion[-1:], max(1, int(round(settle_s * rate_hz))), axis=0)
    refs = np.vstack([move, motion, settle])
    phase = np.concatenate([np.zeros(len(move)), np.ones(len(motion)), np.full(len(settle), 2)]).astype(int)
    route = move_path.diagnostics.get("transition", {})
    info = {"duration_s": float(move_path.duration_s), "via": route.get("via"),
            "collision_checked": bool(route.get("collision_checked", False)), "speed_fraction": float(transition_speed)}
    return PlaybackPlan(refs, phase, info)


def play(
    robot: Any,
    path: JointPath,
    *,
    limits: CommandLimits | None = None,
    pid: PidGains | None = None,
    transition_speed: float = 0.5,
    settle_s: float = 1.0,
    check_transition: Callable[[np.ndarray], None] | None = None,
    stop: threading.Event | None = None,
    collision_model: Any | None | object = _DEFAULT,
) -> PlaybackReport:
    """Move to the first frame, stream ``path`` at the robot's control rate, settle, report.

    Args:
        robot: a :class:`retarget.execution.interface.RobotInterface` (``read``,
            ``command``, ``tick``, ``time_s``, ``control_rate_hz``), e.g.
            :class:`~retarget.ros.backend.RosRobot` or ``SimulatedRobot``.
        path: the motion (radians); resampled to the control rate.
        pid: close an outer PID loop on the measured positions (None: stream references).
        transition_speed: speed and acceleration of the transition as a fraction of the limits.
        settle_s: seconds the final pose is held (and measured) at the end.
        check_transition: called with the transition samples before anything is
            sent; raise (e.g. :class:`~retarget.errors.VerificationError`) to refuse.
        stop: when set, stop as on Ctrl-C.
        collision_model: checks the transition and routes it through home if the
            straight move collides (default: the robot's; None: straight, unchecked).

    Raises:
        VerificationError: the transition has no collision-free route (nothing is sent).

    On ``KeyboardInterrupt`` (Ctrl-C) or ``stop``, the robot is commanded to hold
    its measured pose and the report has ``interrupted=True``.
    """
    limits = limits or command_limits()
    rate_hz = float(robot.control_rate_hz)
    dt = 1.0 / rate_hz
    if collision_model is _DEFAULT:
        collision_model = default_collision_model()
    q_start = np.asarray(robot.read(), dtype=float)
    schedule = plan(q_start, path, limits, rate_hz=rate_hz, transition_speed=transition_speed, settle_s=settle_s,
                    collision_model=collision_model)
    refs, phase = schedule.references, schedule.phase
    if check_transition is not None:
        check_transition(refs[phase == 0])

    times, cmds, meas = [], [], []
    integral = np.zeros(len(QT_JOINT_NAMES))
    prev_e: np.ndarray | None = None
    interrupted = False
    t0 = robot.time_s
    try:
        for k, ref in enumerate(refs):
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            q = np.asarray(robot.read(), dtype=float)
            u = ref
            if pid is not None and phase[k] > 0:
                e = ref - q
                integral = np.clip(integral + pid.ki * e * dt, -pid.windup_rad, pid.windup_rad)
                de = np.zeros_like(e) if prev_e is None else (e - prev_e) / dt
                u = ref + pid.kp * e + integral + pid.kd * de
                prev_e = e
            sent = robot.command(u)
            times.append(robot.time_s - t0)
            meas.append(q)
            cmds.append(np.asarray(u if sent is None else sent, dtype=float))
            robot.tick()
    except KeyboardInterrupt:
        interrupted = True
        hold = getattr(robot, "hold", None)
        if hold is not None:
            hold()
        else:
            robot.command(robot.read())
    final = np.asarray(robot.read(), dtype=float)
    n = len(times)
    guard = getattr(getattr(robot, "guard", None), "report", None)
    return PlaybackReport(
        times=np.asarray(times),
        phase=phase[:n],
        reference=refs[:n],
        commanded=np.asarray(cmds).reshape(n, -1),
        measured=np.asarray(meas).reshape(n, -1),
        interrupted=interrupted,
        final_target=refs[n - 1] if n else q_start,
        final_measured=final,
        guard=guard.to_dict() if guard is not None else {},
        transition=schedule.transition,
    )
