"""Time-indexed tracking of a timed motion: PID with velocity feedforward at the control rate.

At control tick ``k`` (time ``t_k = k / rate``) the reference ``r(t_k)`` and its
velocity ``ṙ(t_k)`` come from the timed motion's samples (linear between
samples, velocity = divided difference, see :mod:`retarget.motion.timing`). With
measured position ``y`` and error ``e = r - y`` the command is::

    u = r + T_ff ṙ + Kp e + Ki ∫e dt + Kd ė

``T_ff ṙ`` is velocity feedforward for a position servo that lags its set-point
by a time constant ``T_ff`` (the simulated servo's ``time_constant_s``): a
first-order lag driven by ``r + T ṙ`` follows ``r`` exactly. Unlike the paper's
Alg. 1 (:func:`retarget.execution.pid.reproduce_motion`, kept beside it as
``controller="alg1"``), the clock never waits for a joint to converge, so the
motion keeps its timing.

E_t (the paper's Eq. of the average tracking error: the signed mean over the joints, see
:mod:`retarget.metrics.tracking`) and the mean absolute joint error beside it are evaluated
at every control tick between the reference and the measured position.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.motion.path import JointPath

CONTROLLERS: tuple[str, ...] = ("tracking", "alg1")


@dataclass(frozen=True)
class TrackingGains:
    """Gains of the tracking law (per joint, same for all): Kp (1), Ki (1/s), Kd (s), T_ff (s).

    ``feedforward_s=None`` takes the simulated servo's time constant.
    """

    kp: float = 0.6
    ki: float = 1.0
    kd: float = 0.0
    feedforward_s: float | None = None
    integral_limit_rad: float = 0.2


@dataclass(frozen=True)
class TimedExecutionResult:
    """Tracking of one timed motion.

    Attributes:
        controller: ``"tracking"`` or ``"alg1"``.
        times: ``(K,)`` control-tick times, s.
        reference / measured / commanded: ``(K, n)`` rad, ``joint_names`` order.
        e_t_deg: ``(K,)`` mean absolute joint error over ``observed_joints`` at every tick,
            degrees (the name is historical: it is not the paper's signed E_t).
        tracking_error_deg_mean / _std / _max: statistics of ``e_t_deg`` over time.
        e_t_signed_deg: ``(K,)`` E_t of the paper's Eq.: signed mean over the observed joints
            of reference - measured, degrees.
        per_joint_max_abs_deg: joint -> max |r - y| over time.
        min_clearance_m / collision_samples: from the collision-checked playback
            (None / 0 when no collision model was given).
        max_velocity_ratio / max_acceleration_ratio: the motion's dense limit check.
        control_rate_hz: the loop rate.
        playback: playback summary (or {}).
        plot: PNG path, if one was written.
    """

    controller: str
    joint_names: tuple[str, ...]
    observed_joints: tuple[str, ...]
    times: np.ndarray
    reference: np.ndarray
    measured: np.ndarray
    commanded: np.ndarray
    e_t_deg: np.ndarray
    tracking_error_deg_mean: float
    tracking_error_deg_std: float
    tracking_error_deg_max: float
    per_joint_max_abs_deg: dict[str, float]
    min_clearance_m: float | None
    collision_samples: int
    max_velocity_ratio: float
    max_acceleration_ratio: float
    control_rate_hz: float
    playback: dict[str, Any] = field(default_factory=dict)
    plot: str | None = None
    e_t_signed_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict[str, Any]:
        """The JSON keys ``retarget execute --json`` prints (no per-tick arrays)."""
        return {
            "controller": self.controller,
            "e_t_paper_eq_signed_deg_mean": float(np.mean(self.e_t_signed_deg)) if self.e_t_signed_deg.size else None,
            "e_t_paper_eq_signed_deg_std": float(np.std(self.e_t_signed_deg)) if self.e_t_signed_deg.size else None,
            "tracking_error_deg_mean": self.tracking_error_deg_mean,
            "tracking_error_deg_std": self.tracking_error_deg_std,
            "tracking_error_deg_max": self.tracking_error_deg_max,
            "per_joint_max_abs_deg": self.per_joint_max_abs_deg,
            "min_clearance_m": self.min_clearance_m,
            "collision_samples": self.collision_samples,
            "max_velocity_ratio": self.max_velocity_ratio,
            "max_acceleration_ratio": self.max_acceleration_ratio,
            "control_rate_hz": self.control_rate_hz,
            "duration_s": float(self.times[-1] - self.times[0]) if self.times.size else 0.0,
            "observed_joints": list(self.observed_joints),
            "playback": self.playback,
            "plot": self.plot,
        }


def reference_at(motion: JointPath, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference positions and velocities at times ``t`` (linear between samples; 0 velocity outside)."""
    ts, q = motion.times - motion.times[0], motion.positions
    t = np.asarray(t, dtype=float)
    if ts.size == 1:
        return np.repeat(q, t.size, axis=0), np.zeros((t.size, q.shape[1]))
    r = np.column_stack([np.interp(t, ts, q[:, j]) for j in range(q.shape[1])])
    v_seg = np.diff(q, axis=0) / np.diff(ts)[:, None]
    i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
    v = v_seg[i]
    v[(t < 0) | (t >= ts[-1])] = 0.0
    return r, v


class TrackingLaw:
    """The time-indexed PID law of :class:`TrackingGains` for ``n`` joints at period ``dt_s``.

    ``u = r + T_ff ṙ + Kp e + Ki clip(∫e dt, ±integral_limit) + Kd ė``, ``e = r - y``
    (radians, seconds). The clock is the caller's tick: nothing here waits.
    """

    def __init__(self, gains: TrackingGains, n: int, dt_s: float, feedforward_s: float = 0.0) -> None:
        self.gains, self.dt_s, self.feedforward_s = gains, float(dt_s), float(feedforward_s)
        self._integral = np.zeros(n)
        self._e_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the integral and the previous error (the next call starts afresh)."""
        self._integral[:] = 0.0
        self._e_prev = None

    def __call__(self, ref: np.ndarray, vel: np.ndarray | None, y: np.ndarray) -> np.ndarray:
        g, dt = self.gains, self.dt_s
        e = ref - y
        self._integral = np.clip(self._integral + e * dt, -g.integral_limit_rad, g.integral_limit_rad)
        e_dot = np.zeros_like(e) if self._e_prev is None else (e - self._e_prev) / dt
        self._e_prev = e
        ff = 0.0 if vel is None else self.feedforward_s * vel
        return ref + ff + g.kp * e + g.ki * self._integral + g.kd * e_dot


@dataclass(frozen=True)
class TrackingRun:
    """What one run of :func:`track` read and sent (radians; ``K`` ticks actually run).

    Attributes:
        times: ``(K,)`` the robot's ``time_s`` at each command, s from the first tick.
        reference / measured / commanded: ``(K, n)``.
        state_age_s: ``(K,)`` age of the joint state read at each tick (0 for a simulation).
        stopped: why the loop stopped early (a watchdog or a refused command), else None.
        interrupted: Ctrl-C or the ``stop`` event.
    """

    times: np.ndarray
    reference: np.ndarray
    measured: np.ndarray
    commanded: np.ndarray
    state_age_s: np.ndarray
    stopped: str | None = None
    interrupted: bool = False


class StopMotion(Exception):
    """Raised by a ``shape`` or ``watchdog`` callback of :func:`track`: stop, for the reason given."""


def track(
    robot: Any,
    reference: np.ndarray,
    *,
    velocity: np.ndarray | None = None,
    law: TrackingLaw | None = None,
    pid_active: np.ndarray | None = None,
    shape: Any = None,
    watchdog: Any = None,
    stop: Any = None,
) -> TrackingRun:
    """The one time-indexed tracking loop (simulator and ROS player): tick ``k`` sends a command for ``reference[k]``.

    Per tick: ``y = robot.read()``; ``watchdog(k, y, state_age)`` may raise
    :class:`StopMotion`; the command is ``reference[k]``, or ``law(reference[k],
    velocity[k], y)`` where ``pid_active[k]`` (default: every tick); ``shape(k, u)``
    returns what may be sent (or raises :class:`StopMotion`); ``robot.command``;
    ``robot.tick()``. Nothing is ever sent after a stop. ``state_age`` is
    ``robot.state_age_s()`` when the robot has it (ROS), else 0.

    Args:
        robot: a :class:`~retarget.execution.interface.RobotInterface`.
        reference: ``(K, n)`` rad, one row per control tick.
        velocity: ``(K, n)`` rad/s for the law's feedforward (None: none).
        law: None streams the references (no feedback).
        stop: a ``threading.Event``; when set, the loop ends as on Ctrl-C.
    """
    reference = np.asarray(reference, dtype=float)
    n_ticks, n = reference.shape
    active = np.ones(n_ticks, dtype=bool) if pid_active is None else np.asarray(pid_active, dtype=bool)
    age_of = getattr(robot, "state_age_s", None)
    times, meas, cmds, ages = [], [], [], []
    stopped: str | None = None
    interrupted = False
    t0 = robot.time_s
    was_active = False
    try:
        for k in range(n_ticks):
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            y = np.asarray(robot.read(), dtype=float)
            age = float(age_of()) if age_of is not None else 0.0
            if watchdog is not None:
                watchdog(k, y, age)
            u = reference[k]
            if law is not None and active[k]:
                if not was_active:
                    law.reset()
                u = law(reference[k], None if velocity is None else velocity[k], y)
            was_active = law is not None and bool(active[k])
            if shape is not None:
                u = shape(k, u)
            sent = robot.command(u)
            times.append(robot.time_s - t0)
            meas.append(y)
            ages.append(age)
            cmds.append(np.asarray(u if sent is None else sent, dtype=float))
            robot.tick()
    except StopMotion as exc:
        stopped = str(exc)
    except KeyboardInterrupt:
        interrupted = True
    k = len(times)
    return TrackingRun(times=np.asarray(times), reference=reference[:k].copy(),
                       measured=np.asarray(meas).reshape(k, n), commanded=np.asarray(cmds).reshape(k, n),
                       state_age_s=np.asarray(ages), stopped=stopped, interrupted=interrupted)


def _track(motion: JointPath, robot: Any, gains: TrackingGains, ff_s: float, settle_s: float,
           lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rate = robot.control_rate_hz
    dt = 1.0 / rate
    n_ticks = int(np.floor((motion.duration_s + settle_s) * rate + 1e-9)) + 1
    times = np.arange(n_ticks) * dt
    ref, vel = reference_at(motion, times)
    run = track(robot, ref, velocity=vel, law=TrackingLaw(gains, ref.shape[1], dt, ff_s),
                shape=lambda _k, u: np.clip(u, lower, upper))
    return times, ref, run.measured, run.commanded


def execute_timed(
    motion: JointPath,
    *,
    controller: str = "tracking",
    robot: Any | None = None,
    servo_config: Any | None = None,
    control_rate_hz: float | None = None,
    gains: TrackingGains = TrackingGains(),
    start: np.ndarray | None = None,
    settle_s: float = 0.5,
    collision_model: Any | None = None,
    limits: Any,
    plot: str | Path | None = None,
    seed: int | None = 0,
) -> TimedExecutionResult:
    """Execute a timed motion on a (simulated) robot and report tracking error and clearance.

    Args:
        motion: a timed JointPath (``retarget time``); re-verified here.
        controller: ``"tracking"`` (PID + velocity feedforward, time-indexed) or
            ``"alg1"`` (the paper's executor on the motion resampled at the control rate).
        robot: a :class:`~retarget.execution.interface.RobotInterface`; default a
            :class:`~retarget.execution.interface.SimulatedRobot` with ``servo_config``
            at ``control_rate_hz`` (default 30 Hz), started at ``start``.
        start: initial robot pose (rad, motion order); default the motion's first frame.
            A start far from it shows the large initial error of a missing transition.
        settle_s: ticks after the end of the motion (the robot catches up).
        collision_model: if given, the motion is playback-checked (≤ 5 ms samples).
        limits: :class:`retarget.motion.timing.Limits` of the chosen robot (``robot.limits``)
            for position clipping and the check.
        plot: PNG path for E_t over time (and the clearance curve if checked).
    """
    from retarget.execution.interface import QT_ADVANCED_CONTROL_RATE_HZ, SimulatedRobot
    from retarget.execution.servo import ServoConfig
    from retarget.metrics.tracking import tracking_errors
    from retarget.motion.timing import motion_limits, verify_motion

    if controller not in CONTROLLERS:
        raise UnknownNameError("controller", controller, CONTROLLERS)
    if not motion.is_timed:
        raise InputError("execute_timed needs a timed motion (run retarget time first)", file=motion.source or None)
    lim = motion_limits(motion, limits)
    check = verify_motion(motion, lim)
    names = motion.joint_names
    if robot is None:
        cfg = servo_config or ServoConfig(lower=tuple(lim.lower), upper=tuple(lim.upper))
        q0 = motion.positions[0] if start is None else np.asarray(start, float)
        robot = SimulatedRobot(cfg, control_rate_hz or QT_ADVANCED_CONTROL_RATE_HZ, start=q0, seed=seed,
                               joint_names=names)
    elif tuple(robot.joint_names) != names:
        motion = motion.reordered(tuple(robot.joint_names))
        lim = lim.reordered(motion.joint_names)
        names = motion.joint_names
    ff = gains.feedforward_s
    if ff is None:
        servo = getattr(robot, "servo", None)
        ff = float(servo.config.time_constant_s) if servo is not None else 0.0

    observed = tuple(j for j in (motion.diagnostics.get("observed_joints") or names) if j in names)
    if controller == "tracking":
        times, ref, meas, cmd = _track(motion, robot, gains, ff, settle_s, lim.lower, lim.upper)
    else:
        from retarget.execution.pid import PIDConfig, reproduce_motion

        ticks = np.arange(int(np.floor(motion.duration_s * robot.control_rate_hz)) + 1) / robot.control_rate_hz
        ref_t, _ = reference_at(motion, ticks)
        targets = JointPath(names, ticks, ref_t, method="resampled", diagnostics={"observed_joints": list(observed)})
        res = reproduce_motion(targets, robot, PIDConfig(dt_s=None), lower=lim.lower, upper=lim.upper)
        times, ref, meas, cmd = ticks, res.targets, res.achieved, res.achieved
    cols = [names.index(j) for j in observed]
    e_t = tracking_errors(np.degrees(ref[:, cols]), np.degrees(meas[:, cols]))
    per_joint = {j: float(np.max(np.abs(np.degrees(ref[:, names.index(j)] - meas[:, names.index(j)]))))
                 for j in observed}

    pb_summary: dict[str, Any] = {}
    min_clear = None
    n_coll = 0
    report = None
    if collision_model is not None:
        from retarget.checks.playback import check_playback

        report = check_playback(motion, collision_model)
        pb_summary = report.summary()
        min_clear, n_coll = report.min_clearance_m, report.collision_samples
    plot_path = None
    if plot is not None:
        plot_path = str(_plot(times, e_t, report, Path(plot), controller))
    return TimedExecutionResult(
        controller=controller, joint_names=names, observed_joints=observed, times=times, reference=ref,
        measured=meas, commanded=cmd, e_t_deg=e_t,
        tracking_error_deg_mean=float(np.mean(e_t)), tracking_error_deg_std=float(np.std(e_t)),
        tracking_error_deg_max=float(np.max(e_t)), per_joint_max_abs_deg=per_joint,
        min_clearance_m=min_clear, collision_samples=n_coll,
        max_velocity_ratio=check.max_velocity_ratio, max_acceleration_ratio=check.max_acceleration_ratio,
        control_rate_hz=float(robot.control_rate_hz), playback=pb_summary, plot=plot_path,
        e_t_signed_deg=tracking_errors(np.degrees(ref[:, cols]), np.degrees(meas[:, cols]), signed=True),
    )


def _plot(times: np.ndarray, e_t: np.ndarray, report: Any, path: Path, controller: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = 2 if report is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows), squeeze=False)
    ax = axes[0, 0]
    ax.plot(times, e_t, lw=1)
    ax.axhline(float(np.mean(e_t)), color="k", ls="--", lw=0.7,
               label=f"mean {np.mean(e_t):.2f}° ± {np.std(e_t):.2f}°")
    ax.set_ylabel("mean |joint error| (deg)")
    ax.set_xlabel("time (s)")
    ax.set_title(f"tracking error ({controller})")
    ax.legend(fontsize=7)
    if report is not None:
        ax = axes[1, 0]
        ax.plot(report.times, 100 * report.clearance_m, lw=1)
        ax.axhline(0.0, color="r", lw=0.5)
        ax.set_ylabel("clearance (cm)")
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
