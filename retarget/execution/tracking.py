"""Time-indexed tracking of a timed motion: PID with velocity feedforward at the control rate.

At control tick ``k`` (time ``t_k = k / rate``) the reference ``r(t_k)`` and its
velocity ``ṙ(t_k)`` come from the timed motion's samples (linear between
samples, velocity = divided difference, see :mod:`retarget.timing`). With
measured position ``y`` and error ``e = r - y`` the command is::

    u = r + T_ff ṙ + Kp e + Ki ∫e dt + Kd ė

``T_ff ṙ`` is velocity feedforward for a position servo that lags its set-point
by a time constant ``T_ff`` (the simulated servo's ``time_constant_s``): a
first-order lag driven by ``r + T ṙ`` follows ``r`` exactly. Unlike the paper's
Alg. 1 (:func:`retarget.execution.pid.reproduce_motion`, kept beside it as
``controller="alg1"``), the clock never waits for a joint to converge, so the
motion keeps its timing.

E_t (the paper's Eq. of the average tracking error, absolute differences, see
:mod:`retarget.metrics.tracking`) is evaluated at every control tick between the
reference and the measured position; its mean and std over time are the
numbers of the paper's Fig. 5.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.motion import JointPath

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
        e_t_deg: ``(K,)`` E_t over ``observed_joints`` at every tick, degrees.
        tracking_error_deg_mean / _std / _max: statistics of ``e_t_deg`` over time.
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

    def to_dict(self) -> dict[str, Any]:
        """The JSON keys ``retarget execute --json`` prints (no per-tick arrays)."""
        return {
            "controller": self.controller,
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


def _track(motion: JointPath, robot: Any, gains: TrackingGains, ff_s: float, settle_s: float,
           lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rate = robot.control_rate_hz
    dt = 1.0 / rate
    n_ticks = int(np.floor((motion.duration_s + settle_s) * rate + 1e-9)) + 1
    times = np.arange(n_ticks) * dt
    ref, vel = reference_at(motion, times)
    n = ref.shape[1]
    meas = np.empty((n_ticks, n))
    cmd = np.empty((n_ticks, n))
    e_int = np.zeros(n)
    e_prev = None
    for k in range(n_ticks):
        y = robot.read()
        e = ref[k] - y
        e_int = np.clip(e_int + e * dt, -gains.integral_limit_rad, gains.integral_limit_rad)
        e_dot = np.zeros(n) if e_prev is None else (e - e_prev) / dt
        u = ref[k] + ff_s * vel[k] + gains.kp * e + gains.ki * e_int + gains.kd * e_dot
        u = np.clip(u, lower, upper)
        robot.command(u)
        meas[k], cmd[k] = y, u
        e_prev = e
        robot.tick()
    return times, ref, meas, cmd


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
    limits: Any | None = None,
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
        limits: :class:`retarget.timing.Limits` for position clipping and the check
            (default: the robot variant's).
        plot: PNG path for E_t over time (and the clearance curve if checked).
    """
    from retarget.execution.interface import QT_ADVANCED_CONTROL_RATE_HZ, SimulatedRobot
    from retarget.execution.servo import ServoConfig
    from retarget.metrics.tracking import tracking_errors
    from retarget.timing import motion_limits, verify_motion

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
        from retarget.playback import check_playback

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
    ax.set_ylabel("E_t (deg)")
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
