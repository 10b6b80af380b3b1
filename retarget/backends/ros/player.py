"""Streaming a motion to any robot with ``read()``/``command(q)`` (ROS, dry run, simulated).

Whether a motion may be played is decided before, by :func:`retarget.checks.verdict.check`;
:func:`transition_move` the safe move from the measured pose to the first frame
(:func:`retarget.motion.transitions.transition`, the library's one transition),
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

from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES
from retarget.backends.ros.limits import CommandLimits
from retarget.backends.gate import GatedRobot
from retarget.backends.ros.modes import loop_moves_problem, prepend_reentry, reentry, run_bounds
from retarget.backends.ros.safety import (
    CommandTube,
    SafeCommander,
    SendChecker,
    Watchdog,
    WatchdogConfig,
    plan_escape,
)
from retarget.errors import VerificationError
from retarget.execution.tracking import TrackingGains, TrackingLaw, track
from retarget.motion.timing import Limits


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

    def tracking_gains(self):
        """The same law as :class:`retarget.execution.tracking.TrackingGains` (no feedforward):
        ``clip(∫ ki e dt, ±W)`` is ``ki * clip(∫ e dt, ±W / ki)``."""
        limit = self.windup_rad / self.ki if self.ki > 0 else float("inf")
        return TrackingGains(kp=self.kp, ki=self.ki, kd=self.kd, feedforward_s=0.0, integral_limit_rad=limit)


# ---------------------------------------------------------------- checking
# Whether a motion is safe to play is the one verdict's question (retarget.checks.verdict.check);
# what the player checks itself is each command and the move to it, as it sends them.
ClearanceFn = Callable[[np.ndarray], "tuple[float, str]"]


class ModelClearance:
    """``q -> (clearance m, pair)`` of a collision model, with :meth:`batch` for many at once."""

    def __init__(self, collision_model: Any) -> None:

        # only clearances are asked of it: the limits are the collision model's own kinematics'
        self.checker = SendChecker(collision_model.model.limits.reordered(QT_JOINT_NAMES), collision_model)

    def batch(self, Q: np.ndarray) -> tuple[np.ndarray, list[str]]:
        return self.checker.clearances(Q)

    def __call__(self, q: np.ndarray) -> tuple[float, str]:
        c, pairs = self.checker.clearances(np.asarray(q, dtype=float)[None])
        return float(c[0]), pairs[0]


def model_clearance(collision_model: Any) -> ModelClearance:
    """``q -> (clearance m, pair)`` of ``collision_model`` (e.g. ``robot.collision_model``)."""
    return ModelClearance(collision_model)


def _batch_clearance(clearance: ClearanceFn, Q: np.ndarray) -> tuple[np.ndarray, list[str]]:
    batch = getattr(clearance, "batch", None)
    if batch is not None:
        return batch(Q)
    values = [clearance(q) for q in Q]
    return np.array([v[0] for v in values], dtype=float), [str(v[1]) for v in values]


def worst_clearance(positions: np.ndarray, clearance: ClearanceFn) -> tuple[float, str, int]:
    """Smallest clearance over the rows of ``positions``: ``(metres, pair, row)``."""
    c, pairs = _batch_clearance(clearance, np.atleast_2d(positions))
    row = int(np.argmin(c))
    return float(c[row]), pairs[row], row


_DEFAULT = object()


# -------------------------------------------------------------- transition
def timing_limits(limits: CommandLimits):
    """``limits`` as :class:`retarget.motion.timing.Limits` (same arrays, ``QT_JOINT_NAMES`` order)."""
    return Limits(tuple(limits.names), limits.lower, limits.upper, limits.velocity, limits.acceleration)


def transition_move(
    q_start: np.ndarray, q_target: np.ndarray, limits: CommandLimits, *, speed_fraction: float = 0.5,
    collision_model: Any | None = None,
) -> JointPath:
    """The move from ``q_start`` to ``q_target``: :func:`retarget.motion.transitions.transition` under ``limits``.

    Time-optimal (TOPPRA) at ``speed_fraction`` of the velocity and acceleration
    limits, at rest at both ends, 5 ms samples. With ``collision_model`` it is
    collision-checked and routed through home when the straight move collides
    (``diagnostics["transition"]["via"]``); :class:`~retarget.errors.VerificationError`
    if no route is clear. Stream it with :func:`resample` at the control rate.
    """
    from retarget.motion.transitions import transition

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
class RunReport:
    """What was sent and measured. Angles radians, times seconds from the first tick.

    ``phase`` per tick: 0 transition (with any escape from a colliding start), 1 motion,
    2 settle. Tracking error pairs the reference of tick k with the measurement read at
    tick k+1 (the last measurement before the next command, as the paper's evaluation does).
    ``stopped``: the watchdog's (or the online check's) reason when it stopped the motion;
    ``state_age_s``: age of the joint state read at each tick.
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
    stopped: str | None = None
    state_age_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    safety: dict[str, Any] = field(default_factory=dict)

    @property
    def tracking_error(self) -> np.ndarray:
        """``(ticks-1, joints)`` reference minus the next measurement, motion phase only."""
        e = self.reference[:-1] - self.measured[1:]
        return e[self.phase[:-1] == 1]

    def lag_aligned_error(self, max_lag_ticks: int = 15) -> tuple[int, np.ndarray]:
        """``(lag, error)``: the reference shifted by the delay (in ticks, 0..``max_lag_ticks``)
        that best explains the measurements, and what is left, motion phase only.

        A robot that follows late (servo lag, transport, a busy computer) leaves little
        after the shift; an offset (a calibration error) stays whole.
        """
        motion = np.flatnonzero(self.phase == 1)
        best: tuple[float, int, np.ndarray] | None = None
        for lag in range(max_lag_ticks + 1):
            k = motion[motion + 1 + lag < len(self.measured)]
            if k.size == 0:
                break
            e = self.reference[k] - self.measured[k + 1 + lag]
            worst = float(np.max(np.abs(e)))
            if best is None or worst < best[0]:
                best = (worst, lag, e)
        return (0, np.zeros((0, self.reference.shape[1]))) if best is None else (best[1], best[2])

    def summary(self) -> dict[str, Any]:
        e = self.tracking_error
        deg = np.degrees
        out: dict[str, Any] = {
            "ticks": int(self.times.size),
            "duration_s": float(self.times[-1]) if self.times.size else 0.0,
            "interrupted": self.interrupted,
            "stopped": self.stopped,
            "final_error_deg": dict(zip(QT_JOINT_NAMES, deg(self.final_target - self.final_measured).round(3).tolist())),
            "guard": self.guard,
            "transition": self.transition,
            "safety": self.safety,
            "max_state_age_s": float(self.state_age_s.max()) if self.state_age_s.size else 0.0,
            "max_tick_interval_s": float(np.diff(self.times).max()) if self.times.size > 1 else 0.0,
        }
        if e.size:
            out["tracking_rms_deg"] = float(deg(np.sqrt(np.mean(e**2))))
            out["tracking_max_deg"] = float(deg(np.max(np.abs(e))))
            out["tracking_rms_deg_per_joint"] = dict(zip(QT_JOINT_NAMES, deg(np.sqrt(np.mean(e**2, axis=0))).round(3).tolist()))
            lag, rest = self.lag_aligned_error()
            if rest.size:
                out["tracking_lag_ticks"] = lag
                out["tracking_max_deg_lag_aligned"] = float(deg(np.max(np.abs(rest))))
        return out


@dataclass(frozen=True)
class PlaybackPlan:
    """References per control tick and their phase (0 transition, 1 motion, 2 settle), radians.

    ``transition`` describes the move to the first frame: duration (s), route
    (``via``: None straight, ``"home"`` through home), whether it was collision-checked,
    and ``escape_ticks``: the leading ticks that leave a colliding start pose.
    """

    references: np.ndarray
    phase: np.ndarray
    transition: dict[str, Any]


def plan(
    q_start: np.ndarray, path: JointPath, limits: CommandLimits, *, rate_hz: float, transition_speed: float = 0.5,
    settle_s: float = 1.0, collision_model: Any | None = None, checker: Any | None = None,
) -> PlaybackPlan:
    """Escape (if ``q_start`` collides, :func:`retarget.backends.ros.safety.plan_escape`), move
    (:func:`transition_move`, sampled at ``rate_hz``), the motion resampled at ``rate_hz``, a settle."""
    _, motion = resample(path, rate_hz)
    escape = None
    if collision_model is not None:
        checker = checker if checker is not None else SendChecker(limits, collision_model)
        escape = plan_escape(q_start, checker, rate_hz=rate_hz)
    q_from = q_start if escape is None else escape[-1]
    move_path = transition_move(q_from, motion[0], limits, speed_fraction=transition_speed,
                                collision_model=collision_model)
    _, move = resample(move_path, rate_hz)
    if escape is not None:
        move = np.vstack([escape[:-1], move])
    settle = np.repeat(motion[-1:], max(1, int(round(settle_s * rate_hz))), axis=0)
    refs = np.vstack([move, motion, settle])
    phase = np.concatenate([np.zeros(len(move)), np.ones(len(motion)), np.full(len(settle), 2)]).astype(int)
    route = move_path.diagnostics.get("transition", {})
    info = {"duration_s": float(len(move) - 1) / rate_hz if len(move) > 1 else float(move_path.duration_s),
            "via": route.get("via"),
            "collision_checked": bool(route.get("collision_checked", False)), "speed_fraction": float(transition_speed),
            "escape_ticks": 0 if escape is None else int(len(escape) - 1)}
    return PlaybackPlan(refs, phase, info)


def _start_pose(robot: Any, config: Any, limits: CommandLimits) -> np.ndarray:
    """The measured start pose (rad); VerificationError if it is outside the limits or stale."""
    from dataclasses import replace

    q_start = np.asarray(robot.read(), dtype=float)
    age_of = getattr(robot, "state_age_s", None)
    age = float(age_of()) if age_of is not None else 0.0
    # a reading past a soft limit is not refused here: modes.reentry plans the move back inside
    # (or refuses naming the joint, the reading and the limit)
    problem = Watchdog(replace(config, reading_tolerance_rad=float("inf")), limits, q_start[None]).reading_problem(q_start)
    if age > config.max_state_age_s:
        problem = f"joint states {age:.2f} s old (bound {config.max_state_age_s:g} s)"
    if problem:
        raise VerificationError(f"refusing to start: {problem}")
    return q_start


def _checked_plan(q_start: np.ndarray, path: JointPath, limits: CommandLimits, checker: Any, rate_hz: float, *,
                  transition_speed: float, settle_s: float, collision_model: Any | None,
                  check_transition: Callable[[np.ndarray], None] | None, verify: bool
                  ) -> tuple[PlaybackPlan, np.ndarray, Any]:
    """``(plan, references (ticks, joints) rad, pre-flight check)``: every command checked before
    anything is sent; VerificationError if the check fails and ``verify`` (else clipped to the limits)."""

    back = reentry(q_start, limits, checker, rate_hz=rate_hz, speed_fraction=transition_speed)
    schedule = plan(limits.clip(q_start), path, limits, rate_hz=rate_hz, transition_speed=transition_speed,
                    settle_s=settle_s, collision_model=collision_model, checker=checker)
    schedule = prepend_reentry(schedule, back)
    refs, phase = schedule.references, schedule.phase
    if check_transition is not None:
        check_transition(refs[phase == 0])
    if not verify:
        refs = np.clip(refs, limits.lower, limits.upper)
    pre = checker.check(refs, np.arange(len(refs)) / rate_hz, allow_escape=True)
    if not pre.ok and verify:
        raise VerificationError(f"refusing to play: {pre.problem}")
    return schedule, refs, pre


def _hold_after(robot: Any, run: Any) -> None:
    """After an interrupted or stopped run, leave the robot on a pose that is safe to hold,
    through the gate like any command: on Ctrl-C the measured pose if the gate passes it
    (else the last command sent), after a stop the last command actually sent."""
    if run.interrupted:
        robot.hold()
    elif run.stopped is not None:
        robot.hold_last()


def _safety_summary(refs: np.ndarray, pre: Any, commander: Any, checker: Any, run: Any, config: Any,
                    tube_rad: float) -> dict[str, Any]:
    """What the checks saw: before play (clearance m), online (tube shaping, offsets deg), watchdog bounds."""
    n = run.times.size
    return {
        "checked_before_play": {"commands": int(len(refs)), "samples": pre.samples,
                                "min_clearance_m": pre.min_clearance_m, "escape_ticks": pre.escape_rows},
        "commands_shaped_by_tube": commander.tube.shaped, "commands_replaced_by_reference": commander.replaced,
        "online_samples_checked": commander.checked_samples,
        "min_command_clearance_m": None if not checker.collision_checked or n == 0 else commander.min_clearance_m,
        "max_command_offset_deg": float(np.degrees(np.abs(run.commanded - refs[:n]).max())) if n else 0.0,
        "tube_deg": float(np.degrees(tube_rad)),
        "watchdog": {"max_state_age_s": config.max_state_age_s,
                     "max_tracking_error_deg": float(np.degrees(config.max_tracking_error_rad)),
                     "reading_tolerance_deg": float(np.degrees(config.reading_tolerance_rad))},
    }


def _report_of(robot: Any, run: Any, schedule: PlaybackPlan, refs: np.ndarray, q_start: np.ndarray,
               final: np.ndarray, safety: dict[str, Any]) -> RunReport:
    """The :class:`RunReport` of the ticks that ran (all of them unless stopped or interrupted)."""
    n = run.times.size
    guard = getattr(getattr(robot, "guard", None), "report", None)
    return RunReport(
        times=run.times,
        phase=schedule.phase[:n],
        reference=refs[:n],
        commanded=run.commanded,
        measured=run.measured,
        interrupted=run.interrupted,
        final_target=refs[n - 1] if n else q_start,
        final_measured=final,
        guard=guard.to_dict() if guard is not None else {},
        transition=schedule.transition,
        stopped=run.stopped,
        state_age_s=run.state_age_s,
        safety=safety,
    )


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
    watchdog: Any | None = None,
    tube_rad: float = np.radians(5.0),
    verify: bool = True,
) -> RunReport:
    """Move to the first frame, stream ``path`` at the robot's control rate, settle, report.

    Before anything is sent, every planned command (transition, motion, settle) and the
    straight moves between them (<= 5 ms) are checked against ``limits`` and
    self-collision (:class:`~retarget.backends.ros.safety.SendChecker`); a start pose already in
    collision is left by a planned escape whose clearance rises monotonically, or refused.
    In the loop (:func:`retarget.execution.tracking.track`) every command is kept within
    ``tube_rad`` of the checked reference and within the limits and velocity limits
    (:class:`~retarget.backends.ros.safety.CommandTube`), and the move to it is checked again; the
    :class:`~retarget.backends.ros.safety.Watchdog` stops on stale joint states, tracking error or
    readings outside the limits: the robot keeps its last checked command and the report
    says why (``stopped``).

    Args:
        robot: a :class:`retarget.execution.interface.RobotInterface` (``read``,
            ``command``, ``tick``, ``time_s``, ``control_rate_hz``; optionally
            ``state_age_s()``), e.g. :class:`~retarget.backends.ros.backend.RosRobot` or ``SimulatedRobot``.
        path: the motion (radians); resampled to the control rate.
        pid: close an outer PID loop on the measured positions (None: stream references).
        transition_speed: speed and acceleration of the transition as a fraction of the limits.
        settle_s: seconds the final pose is held (and measured) at the end.
        check_transition: called with the transition samples before anything is
            sent; raise (e.g. :class:`~retarget.errors.VerificationError`) to refuse.
        stop: when set, stop as on Ctrl-C.
        collision_model: checks the plan and every command, and routes the transition
            through home if the straight move collides (default: the robot's; None: unchecked).
        watchdog: :class:`~retarget.backends.ros.safety.WatchdogConfig` (default bounds).
        tube_rad: how far the PID may move a command from its checked reference.
        verify: False (``play --force``) plays a plan that fails its pre-flight check;
            commands still stay within the limits and the tube, and the watchdog runs.

    Raises:
        VerificationError: a reading outside the limits, stale joint states, or a plan that
            fails its checks before the start (nothing is sent).

    On ``KeyboardInterrupt`` (Ctrl-C) or ``stop``, the robot is commanded to hold
    its measured pose and the report has ``interrupted=True``.
    """

    gate = getattr(robot, "gate", None)  # a gated device was built for the chosen robot: its limits and model
    if limits is None:
        if gate is None:
            raise TypeError("play needs the robot's limits (limits=robot.limits) for a device without a send gate")
        limits = gate.limits
    rate_hz = float(robot.control_rate_hz)
    if collision_model is _DEFAULT:
        if gate is None:
            raise TypeError("play needs collision_model= (robot.collision_model, or None for unchecked) "
                            "for a device without a send gate")
        collision_model = gate.collision_model
    if getattr(robot, "gate", None) is None:  # every command passes one gate, whatever the robot
        robot = GatedRobot(robot, limits=limits, collision_model=collision_model)
    checker = SendChecker(limits, collision_model)
    config = watchdog or WatchdogConfig()
    mode = getattr(robot, "motor_mode", None)  # measured at connect (RosRobot): the state rate sets the bounds
    if mode is not None:
        config = mode.watchdog(config)
        if pid is not None and mode.loop_period_s is not None and mode.loop_period_s > 2.0 / rate_hz:
            from retarget.errors import VerificationError

            # its corrections would be sampled by the slow loop as unchecked chords, on readings a period old
            raise VerificationError(f"refusing --pid: the robot's joint states and motor loop run at "
                                    f"{mode.state_rate_hz:.1f} Hz ({mode.name} motor mode); a PID needs them at the "
                                    "control rate (advanced mode, 30 Hz)")
    q_start = _start_pose(robot, config, limits)
    schedule, refs, pre = _checked_plan(q_start, path, limits, checker, rate_hz, transition_speed=transition_speed,
                                        settle_s=settle_s, collision_model=collision_model,
                                        check_transition=check_transition, verify=verify)
    phase = schedule.phase

    loop_problem, loop_samples = loop_moves_problem(checker, refs, rate_hz, None if mode is None else mode.loop_period_s)
    if loop_problem is not None and verify:
        from retarget.errors import VerificationError

        raise VerificationError(f"refusing to play: {loop_problem}")
    config, lag_ticks = run_bounds(config, mode, schedule, rate_hz)

    law = TrackingLaw(pid.tracking_gains(), refs.shape[1], 1.0 / rate_hz) if pid is not None else None
    commander = SafeCommander(checker, CommandTube(limits, refs, rate_hz, tube_rad=tube_rad), rate_hz, refs[0])
    dog = Watchdog(config, limits, refs)
    dog.lag_ticks = lag_ticks
    # a new motion: its steps are checked from the measured pose (clipped: a reading past a soft
    # limit was brought back by the checked re-entry move at the head of the plan)
    robot.gate.arm(limits.clip(q_start))
    gate_config = getattr(robot.gate, "watchdog_config", None)
    if gate_config is not None:  # the gate's own watchdog thread follows the same bounds for this run
        robot.gate.watchdog_config = config
    try:
        run = track(robot, refs, law=law, pid_active=phase > 0, shape=commander, watchdog=dog, stop=stop)
    finally:
        if gate_config is not None:
            robot.gate.watchdog_config = gate_config
    _hold_after(robot, run)
    final = np.asarray(robot.read(), dtype=float)
    safety = _safety_summary(refs, pre, commander, checker, run, config, tube_rad)
    safety["gate"] = robot.gate.report.to_dict()
    if mode is not None:
        safety["motor_mode"] = {**mode.describe(), "loop_moves_checked": loop_samples, "tracking_lag_ticks": lag_ticks}
    if schedule.transition.get("reentry"):
        safety["reentry"] = schedule.transition["reentry"]
    return _report_of(robot, run, schedule, refs, q_start, final, safety)
