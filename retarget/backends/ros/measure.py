"""Measure a robot's joint speed, acceleration and stops from step moves (``retarget robot measure-limits``).

No public rated speed exists for QTrobot's servos (QTROBOT_FACTS.md), so the profile's
velocity and acceleration limits are guesses until measured. For each joint, alone, with
the others at home:

1. the collision-free interval of the joint within its limits is found (batch clearance on
   a 0.5 deg grid, the connected clear part around home, 2 deg kept from its ends);
2. the robot is moved slowly (30 % of the profile's speed, a checked straight move) to one
   end, then *stepped* to the other end and back: a single command, so the servo runs at its
   own top speed and acceleration;
3. every joint state is logged with its header stamp; the speed is the plateau of the
   finite-difference velocity (median of the samples above 80 % of the peak), the
   acceleration the slope of a line fitted to the velocity while it rises from 15 % to 85 %
   of the plateau (finite differences belong to the middle of their interval);
4. a stop is found where the joint settles more than 1 deg short of the command.

Both motor modes (:mod:`retarget.backends.ros.modes`): the steps go through whichever wire the
robot's mode uses (position topics, or trajectory-controller goals asking for the end in one
control period, so the servo again runs at its own speed). At a normal-mode robot's 2-5 Hz
states the "settled" window widens to 2.5 state periods (a reading that did not change
between two states is not a stop), the speed is still the plateau of the finite differences
(a step across the range spans several states), but the acceleration phase lasts a fraction of
one state period and cannot be seen: below :data:`MIN_ACCEL_RATE_HZ` it is reported as not
measured and the YAML keeps the profile's estimate (run in advanced mode, 30 Hz, to measure it).

Angles radians, times seconds (the driver's stamps); the YAML is in degrees.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.errors import VerificationError
from retarget.robot import QT_JOINT_NAMES, robot_for, stock_robot

#: settled: moved less than this over :data:`STILL_S` (rad)
STILL_RAD = math.radians(0.05)
STILL_S = 0.3
#: a joint that settles this far short of its command has met a stop (rad)
STOP_SHORT_RAD = math.radians(1.0)
#: joint states slower than this cannot show the acceleration phase of a servo step (Hz)
MIN_ACCEL_RATE_HZ = 10.0


def _still_s(robot: Any) -> float:
    """The settle window: :data:`STILL_S`, or 2.5 state periods of a slow (normal-mode) robot."""
    mode = getattr(robot, "motor_mode", None)
    return STILL_S if mode is None else max(STILL_S, 2.5 * mode.state_period_s)


@dataclass(frozen=True)
class JointMeasurement:
    """One joint's measured figures (rad, rad/s, rad/s^2); ``*_reached`` where it settled."""

    joint: str
    velocity: float
    acceleration: float
    lower_commanded: float
    upper_commanded: float
    lower_reached: float
    upper_reached: float
    samples: int

    @property
    def lower_stop(self) -> float | None:
        return self.lower_reached if self.lower_reached - self.lower_commanded > STOP_SHORT_RAD else None

    @property
    def upper_stop(self) -> float | None:
        return self.upper_reached if self.upper_commanded - self.upper_reached > STOP_SHORT_RAD else None


def clear_interval(checker: Any, q_base: np.ndarray, joint: int, *, grid_rad: float = math.radians(0.5),
                   keep_off_rad: float = math.radians(2.0)) -> tuple[float, float]:
    """The collision-free range of ``joint`` around ``q_base[joint]`` (others fixed), within the limits."""
    lim = checker.limits
    values = np.arange(lim.lower[joint], lim.upper[joint] + 1e-12, grid_rad)
    values = np.unique(np.r_[values, lim.upper[joint], q_base[joint]])
    Q = np.repeat(q_base[None], values.size, axis=0)
    Q[:, joint] = values
    clear = checker.clearances(Q)[0] >= 0.0
    k = int(np.argmin(np.abs(values - q_base[joint])))
    if not clear[k]:
        raise VerificationError(f"{QT_JOINT_NAMES[joint]}: the base pose is not clear of self-collision")
    lo = k
    while lo > 0 and clear[lo - 1]:
        lo -= 1
    hi = k
    while hi + 1 < values.size and clear[hi + 1]:
        hi += 1
    low = values[lo] + (keep_off_rad if lo > 0 else 0.0)
    high = values[hi] - (keep_off_rad if hi + 1 < values.size else 0.0)
    return float(min(low, q_base[joint])), float(max(high, q_base[joint]))


def _settle(robot: Any, target: np.ndarray, timeout_s: float, *, moved_from: np.ndarray | None = None) -> None:
    """Wait until the robot stops moving (or ``timeout_s``); with ``moved_from``, only after it
    has first moved away from that pose (a late start on a busy machine is not a settle)."""
    t_end = time.monotonic() + timeout_s
    still_s = _still_s(robot)
    history: list[tuple[float, np.ndarray]] = []
    if moved_from is not None:
        away = min(math.radians(1.0), 0.5 * float(np.max(np.abs(target - moved_from))))
        while time.monotonic() < t_end and np.max(np.abs(robot.read() - moved_from)) < away:
            robot.tick()
    while time.monotonic() < t_end:
        robot.tick()
        now = time.monotonic()
        history.append((now, robot.read()))
        recent = [q for t, q in history if now - t <= still_s]
        if now - history[0][0] > still_s and np.ptp(np.asarray(recent), axis=0).max() < STILL_RAD:
            return
    raise VerificationError(f"the robot did not settle within {timeout_s:g} s of commanding "
                            f"{np.round(np.degrees(target), 1).tolist()} deg")


def slow_move(robot: Any, checker: Any, q_to: np.ndarray, *, speed_fraction: float = 0.3,
              timeout_s: float = 30.0) -> None:
    """A checked straight move from the measured pose to ``q_to`` at ``speed_fraction`` of the limits."""
    last = getattr(getattr(robot, "gate", None), "last_sent", None)  # start where the gate stands
    q_from = checker.limits.clip(robot.read() if last is None else last)
    rate = float(robot.control_rate_hz)
    per_tick = speed_fraction * checker.limits.velocity / rate
    n = max(1, int(math.ceil(float(np.max(np.abs(q_to - q_from) / per_tick)))))
    commands = q_from + (q_to - q_from) * (np.arange(n + 1) / n)[:, None]
    check = checker.check(commands, np.arange(n + 1) / rate)
    if not check.ok:
        raise VerificationError(f"measure-limits: refusing the move to {np.round(np.degrees(q_to), 1).tolist()} "
                                f"deg: {check.problem}")
    for q in commands:
        robot.command(q)
        robot.tick()
    _settle(robot, q_to, timeout_s)


def step_response(robot: Any, q_to: np.ndarray, *, timeout_s: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Command ``q_to`` at once; ``(stamps s, positions rad (K, n))`` of every joint state until settled."""
    robot.state_log = []
    try:
        q_from = robot.read()
        step = getattr(robot, "servo_step", None)  # through the gate, at the servo's own speed
        if step is None:
            raise VerificationError("measure-limits needs a robot whose gate allows servo steps")
        step(q_to)
        _settle(robot, q_to, timeout_s, moved_from=q_from)
        log = list(robot.state_log)
    finally:
        robot.state_log = None
    return np.array([s for s, _ in log]), np.array([q for _, q in log])


def speed_and_acceleration(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """Plateau speed (rad/s) and rising acceleration (rad/s^2) of one joint's step response."""
    keep = np.r_[True, np.diff(t) > 1e-6]  # repeated stamps carry no new state
    t, x = t[keep], x[keep]
    if t.size < 6:
        raise VerificationError("too few joint states to measure (is the driver publishing?)")
    v = np.diff(x) / np.diff(t)
    tm = 0.5 * (t[1:] + t[:-1])
    s = v * np.sign(v[np.argmax(np.abs(v))])  # speed in the direction of the step
    peak = float(s.max())
    plateau = float(np.median(s[s >= 0.8 * peak]))
    if 1.0 / float(np.median(np.diff(t))) < MIN_ACCEL_RATE_HZ:
        # a few states per step: each finite difference may straddle a speed change, so the speed
        # is the slope through the states in the middle 60 % of the way (cruise for any servo
        # whose speed-up covers less than a fifth of the step); the rise lasts less than a state
        # period and is not measurable here
        progress = (x - x[0]) / (x[-1] - x[0]) if abs(x[-1] - x[0]) > 0 else np.zeros_like(x)
        mid = np.flatnonzero((progress >= 0.2) & (progress <= 0.8))
        if mid.size < 2:
            raise VerificationError(f"the step is crossed in too few joint states at "
                                    f"{1.0 / float(np.median(np.diff(t))):.1f} Hz to measure its speed "
                                    "(use the advanced motor mode, 30 Hz)")
        i, k = np.triu_indices(mid.size, 1)
        return float(abs(np.median((x[mid][k] - x[mid][i]) / (t[mid][k] - t[mid][i])))), float("nan")
    start = int(np.argmax(s > 0.15 * plateau))
    end = start + int(np.argmax(s[start:] > 0.85 * plateau))
    band = np.arange(start, max(end, start + 1))
    if band.size < 2:
        band = np.arange(max(start - 1, 0), end + 1)
    if band.size < 2:
        raise VerificationError("the speed rose too fast to measure its acceleration at this joint-state rate")
    # Theil-Sen: the median of the pairwise slopes, so one late joint state cannot tilt the line
    i, k = np.triu_indices(band.size, 1)
    ti, si = tm[band], s[band]
    slope = float(np.median((si[k] - si[i]) / (ti[k] - ti[i])))
    return plateau, slope


def measure_joint(robot: Any, checker: Any, joint: str, home: np.ndarray, *, timeout_s: float = 30.0,
                  ) -> JointMeasurement:
    """Step ``joint`` across its collision-free range and back (see the module doc)."""
    j = QT_JOINT_NAMES.index(joint)
    lo, hi = clear_interval(checker, home, j)
    low, high = home.copy(), home.copy()
    low[j], high[j] = lo, hi
    slow_move(robot, checker, low, timeout_s=timeout_s)
    figures = []
    reached = {}
    samples = 0
    for target in (high, low):
        t, q = step_response(robot, target, timeout_s=timeout_s)
        figures.append(speed_and_acceleration(t, q[:, j]))
        reached[float(target[j])] = float(q[-1, j])
        samples += t.size
    slow_move(robot, checker, home, timeout_s=timeout_s)
    v, a = np.mean(figures, axis=0)  # a is NaN when the joint states are too slow to show it
    return JointMeasurement(joint, float(v), float(a), lo, hi, reached[lo], reached[hi], samples)


def measure_limits(robot: Any, checker: Any, joints: tuple[str, ...] = QT_JOINT_NAMES, *,
                   home: np.ndarray, timeout_s: float = 30.0, progress: Any = None,
                   ) -> list[JointMeasurement]:
    """Measure ``joints`` one after the other, starting and ending at ``home`` (the chosen
    robot's ``robot.home``, radians, QT_JOINT_NAMES order)."""
    home = np.asarray(home, dtype=float)
    slow_move(robot, checker, home, timeout_s=timeout_s)
    out = []
    for name in joints:
        if progress is not None:
            progress(name)
        out.append(measure_joint(robot, checker, name, home, timeout_s=timeout_s))
    return out


def limits_yaml(measurements: list[JointMeasurement], *, robot: str = "") -> str:
    """A partial limits YAML (``retarget --limits FILE``): measured velocity and acceleration,
    and the stops found (only where the joint settled short of its command)."""
    d = math.degrees
    lines = ["# Measured by `retarget robot measure-limits`"
             + (f" on {robot}" if robot else "") + f", {time.strftime('%Y-%m-%d %H:%M:%S')}.",
             "# velocity: plateau speed of step moves; acceleration: slope of the speed while it rises;",
             "# lower/upper only where a joint stopped more than 1 deg short of its command.",
             "units: degrees", "joints:"]
    if any(not math.isfinite(m.acceleration) for m in measurements):
        lines.insert(3, f"# acceleration not measured where absent: joint states below {MIN_ACCEL_RATE_HZ:g} Hz "
                        "(normal motor mode); the profile's estimate stays.")
    for m in measurements:
        fields = [f"velocity: {d(m.velocity):.2f}"]
        if math.isfinite(m.acceleration):
            fields.append(f"acceleration: {d(m.acceleration):.2f}")
        if m.lower_stop is not None:
            fields.append(f"lower: {d(m.lower_stop):.2f}")
        if m.upper_stop is not None:
            fields.append(f"upper: {d(m.upper_stop):.2f}")
        lines.append(f"  {m.joint}: {{{', '.join(fields)}}}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ what the timing says
ESTIMATE_NOTE = "no rated QTrobot servo speed is published: the profile's velocity/acceleration limits are estimates"


def is_measured_file(path: str | None) -> bool:
    """Whether ``path`` is a limits YAML written by ``retarget robot measure-limits``."""
    if not path:
        return False
    try:
        with open(path, encoding="utf-8") as f:
            return f.readline().startswith("# Measured by `retarget robot measure-limits`")
    except OSError:
        return False


def speed_note(profile: Any, binding: Any, duration_s: float) -> str:
    """One line for a timing summary: whether the speed limits it was timed under are estimates
    or measured, and what measured limits change.

    With a measured limits file in use (``retarget --limits FILE``): the measured/estimated
    ratio of the binding limit (velocity as is, acceleration as its square root: time scales
    with 1/v and 1/sqrt(a)) and the duration this motion would have had under the estimates,
    counting only the share of time spent at that limit (a first-order figure; re-time to know).
    Without one: how to measure."""
    if not is_measured_file(getattr(profile, "limits", None)):
        return (f"speed limits: estimates ({ESTIMATE_NOTE}); measure yours with `retarget robot measure-limits "
                "--robot ros --out my_qt.yaml --yes` and time with `retarget --limits my_qt.yaml time ...`")
    if binding is None:
        return f"speed limits: measured ({profile.limits}); no limit binds this motion"
    est = stock_robot(profile.variant).limits  # the variant's estimates
    used = robot_for(profile).limits  # the profile's, with its measured file
    j_est, j_used = list(est.names).index(binding.joint), list(used.names).index(binding.joint)
    attr = "velocity" if binding.limit == "velocity" else "acceleration"
    a, b = float(getattr(est, attr)[j_est]), float(getattr(used, attr)[j_used])
    if a == b:
        return (f"speed limits: {binding.joint} {binding.limit} is the profile's estimate ({ESTIMATE_NOTE}); "
                f"{profile.limits} does not measure it")
    r = b / a if attr == "velocity" else math.sqrt(b / a)
    under_estimates = duration_s * ((1.0 - binding.share) + binding.share * r)
    faster = under_estimates / duration_s if duration_s > 0 else float("nan")
    return (f"speed limits: measured ({profile.limits}): {binding.joint} {binding.limit} {math.degrees(b):.0f} vs "
            f"estimate {math.degrees(a):.0f} deg/s{'' if attr == 'velocity' else '^2'}; under the estimates this "
            f"motion would take about {under_estimates:.2f} s ({faster:.2f}x; first order, from the "
            f"{100 * binding.share:.0f} % of the time at that limit)")
