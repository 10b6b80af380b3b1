"""What is sent is what was checked: commands, the moves between them, and a watchdog.

* :class:`SendChecker` checks a sequence of commands at their send times against the
  chosen robot's position and velocity limits and, densified to at most 5 ms
  between samples (the straight move the servos make between two commands), against
  self-collision, in one batch (:class:`solvers.clearance.BatchClearance`).
* :func:`plan_escape` leaves a start pose that is already in collision along a path
  whose clearance rises monotonically (or refuses).
* :class:`CommandTube` shapes each command of the player loop: within a tube around the
  checked reference, within the limits, and no faster than the limits (or the reference).
  :class:`SafeCommander` then checks the move from the last command to it online.
* :class:`Watchdog` stops the motion on stale joint states, a tracking error beyond a
  bound, or readings outside the limits.

Clearance is the collision model's (distance - margin, metres): a configuration is clear
when it is >= 0. Angles are radians in ``QT_JOINT_NAMES`` order; times seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.execution.tracking import StopMotion
from retarget.robot import QT_JOINT_NAMES, Robot, clearance_engine
from retarget.backends.ros.limits import CommandLimits
from retarget.errors import VerificationError

#: Longest time between two checked samples of the interpolated commands, s.
MAX_CHECK_STEP_S = 0.005
#: A clearance sequence may dip this much (m) and still count as non-decreasing (float noise).
MONOTONIC_SLACK_M = 1e-7
#: Moves between samples this small on every joint need no finer sampling, rad (0.1 deg).
FINE_ENOUGH_RAD = math.radians(0.1)


@dataclass(frozen=True)
class SendCheck:
    """Result of :meth:`SendChecker.check`.

    Attributes:
        ok: no problem found.
        problem: the first problem, one line (None if ok).
        index: the command (row) of that problem.
        min_clearance_m: smallest clearance over every checked sample (None: not checked).
        samples: configurations checked for collision (commands and the moves between them).
        escape_rows: leading rows that leave a colliding start with rising clearance.
    """

    ok: bool
    problem: str | None
    index: int | None
    min_clearance_m: float | None
    samples: int
    escape_rows: int = 0


def leaves_monotonically(c: np.ndarray) -> int | None:
    """For a clearance sequence ``c``: the first index where it is >= 0 if it rises (never
    falls by more than :data:`MONOTONIC_SLACK_M`) until then and stays >= 0 after; else None."""
    c = np.asarray(c, dtype=float)
    clear = np.flatnonzero(c >= 0.0)
    if clear.size == 0:
        return None
    k = int(clear[0])
    if k and np.any(np.diff(c[: k + 1]) < -MONOTONIC_SLACK_M):
        return None
    return k if np.all(c[k:] >= 0.0) else None


def densify(commands: np.ndarray, times: np.ndarray, max_step_s: float = MAX_CHECK_STEP_S,
            fine_enough_rad: float = FINE_ENOUGH_RAD) -> tuple[np.ndarray, np.ndarray]:
    """Samples of the straight moves between consecutive rows, <= ``max_step_s`` apart, or
    closer than ``fine_enough_rad`` on every joint (slow moves: the work stays bounded by
    the path's length, not its duration).

    Returns ``(Q (M, n), row (M,))``: each sample and the row its move ends at (the first
    row is row 0); every row of ``commands`` is one of the samples."""
    commands = np.atleast_2d(np.asarray(commands, dtype=float))
    if len(commands) == 1:
        return commands.copy(), np.zeros(1, dtype=int)
    dt = np.diff(np.asarray(times, dtype=float))
    by_time = np.ceil(np.maximum(dt, 0.0) / max_step_s - 1e-9)
    by_angle = np.ceil(np.abs(np.diff(commands, axis=0)).max(axis=1) / fine_enough_rad - 1e-9)
    subs = np.maximum(1, np.minimum(by_time, by_angle)).astype(int)
    row = np.repeat(np.arange(1, len(commands)), subs)
    start = np.repeat(np.cumsum(subs) - subs, subs)
    frac = (np.arange(row.size) - start + 1) / subs[row - 1]
    Q = commands[row - 1] + frac[:, None] * (commands[row] - commands[row - 1])
    return np.vstack([commands[:1], Q]), np.concatenate([[0], row])


def never_worse(c: np.ndarray) -> bool:
    """A move's clearance sequence ``c`` is acceptable: clear throughout, or, starting in
    collision, rising until clear and clear after (an escape in progress)."""
    c = np.asarray(c, dtype=float)
    clear = np.flatnonzero(c >= 0.0)
    k = int(clear[0]) if clear.size else c.size
    return bool(np.all(np.diff(c[: k + 1]) >= -MONOTONIC_SLACK_M) and np.all(c[k:] >= 0.0))


class SendChecker:
    """Limits, velocity and self-collision of commands as they will be sent.

    Args:
        limits: the chosen robot's limits (``QT_JOINT_NAMES`` order).
        collision_model: a ``solvers.collision.CollisionModel`` (batch clearance) or any
            object with ``min_clearance(q) -> (m, pair)``; None: collision not checked.
        max_step_s: densification step of the moves between commands.
        velocity_tolerance: commands may ask this multiple of the velocity limits (timed
            motions are verified to 1.05).
        clearance: the batch clearance engine of ``collision_model`` (``robot.batch_clearance()``,
            shared with playback); None: the collision model's own (None for stand-in models).

    :meth:`for_robot` builds one from the chosen robot.
    """

    def __init__(self, limits: CommandLimits, collision_model: Any | None, *, max_step_s: float = MAX_CHECK_STEP_S,
                 velocity_tolerance: float = 1.05, clearance: Any = None) -> None:
        self.limits = limits
        self.collision_model = collision_model
        self.max_step_s = float(max_step_s)
        self.velocity_tolerance = float(velocity_tolerance)
        self._batch = clearance if clearance is not None else (
            None if collision_model is None else clearance_engine(collision_model, QT_JOINT_NAMES))

    @classmethod
    def for_robot(cls, robot: Robot, limits: CommandLimits | None = None, **options: Any) -> "SendChecker":
        """The checker of ``robot``: its limits (or ``limits``), collision model and shared clearance engine."""
        return cls(robot.limits if limits is None else limits, robot.collision_model,
                   clearance=robot.batch_clearance(QT_JOINT_NAMES), **options)

    @property
    def collision_checked(self) -> bool:
        return self.collision_model is not None

    def clearances(self, Q: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """``(N,)`` clearance (m) of each row of ``Q`` and its pair, in one batch."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if self._batch is not None:
            c, i = self._batch.clearances(Q)
            return c, [self._batch.pair_name(int(k)) for k in i]
        out, pairs = np.empty(len(Q)), []
        for k, q in enumerate(Q):  # stand-in models of the tests: one at a time
            value = self.collision_model.min_clearance(q)
            c, which = value if isinstance(value, tuple) else (value, "")
            out[k] = float(c)
            pairs.append(str(getattr(which, "pair", which)))
        return out, pairs

    def densify(self, commands: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`densify` at this checker's ``max_step_s``."""
        return densify(commands, times, self.max_step_s)

    def check(self, commands: np.ndarray, times: np.ndarray, *, allow_escape: bool = False,
              what: str = "command") -> SendCheck:
        """Check ``commands`` sent at ``times``: limits, velocity, clearance along the moves.

        ``allow_escape``: a colliding start is accepted when the clearance rises
        monotonically until clear (and stays clear after)."""
        Q = np.atleast_2d(np.asarray(commands, dtype=float))
        t = np.asarray(times, dtype=float)
        lim = self.limits
        excess = np.maximum(lim.lower - Q, Q - lim.upper)
        bad = np.argwhere(excess > 1e-9)
        if bad.size:
            k, j = bad[0]
            return SendCheck(False, f"{what} {k}: {QT_JOINT_NAMES[j]} {math.degrees(Q[k, j]):.1f} deg outside "
                             f"[{math.degrees(lim.lower[j]):.1f}, {math.degrees(lim.upper[j]):.1f}] deg "
                             f"({len(np.unique(bad[:, 0]))} {what}s)", int(k), None, 0)
        if len(Q) > 1:
            dt = np.diff(t)
            if np.any(dt <= 0):
                k = int(np.argmax(dt <= 0)) + 1
                return SendCheck(False, f"{what} {k}: times are not strictly increasing", k, None, 0)
            ratio = np.abs(np.diff(Q, axis=0)) / dt[:, None] / lim.velocity
            k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            if ratio[k, j] > self.velocity_tolerance:
                return SendCheck(False, f"{what} {k + 1}: {QT_JOINT_NAMES[j]} moves at "
                                 f"{math.degrees(ratio[k, j] * lim.velocity[j]):.0f} deg/s "
                                 f"(limit {math.degrees(lim.velocity[j]):.0f} deg/s)", int(k + 1), None, 0)
        if not self.collision_checked:
            return SendCheck(True, None, None, None, 0)
        dense, row = self.densify(Q, t)
        c, pairs = self.clearances(dense)
        escape = 0
        if allow_escape and c[0] < 0:
            first_clear = leaves_monotonically(c)
            if first_clear is None:
                k = int(np.argmax(c))  # how far the best of it got
                return SendCheck(False, f"the start pose is in self-collision ({pairs[0]}, {c[0] * 1000:.1f} mm) and "
                                 f"the planned move does not leave it with rising clearance", int(row[k]),
                                 float(c.min()), int(c.size))
            escape = int(row[first_clear])
        elif np.any(c < 0):
            k = int(np.argmax(c < 0))
            between = "" if k == 0 or row[k] != row[k - 1] or (k + 1 < len(row) and row[k + 1] != row[k]) \
                else f" on the move from {what} {row[k] - 1}"
            return SendCheck(False, f"{what} {row[k]}{between}: self-collision {pairs[k]} "
                             f"(clearance {c[k] * 1000:.1f} mm, worst {c.min() * 1000:.1f} mm)",
                             int(row[k]), float(c.min()), int(c.size))
        return SendCheck(True, None, None, float(c.min()), int(c.size), escape)


# ------------------------------------------------------------------ escape
def plan_escape(q_start: np.ndarray, checker: SendChecker, *, rate_hz: float, clear_by_m: float = 0.003,
                step_rad: float = math.radians(0.5), speed_fraction: float = 0.25, max_steps: int = 400,
                ) -> np.ndarray | None:
    """Commands (one per tick at ``rate_hz``) that leave a colliding ``q_start`` by gradient
    ascent on its clearance, each step checked to raise it, until ``clear_by_m`` clear.

    Returns ``(K, n)`` commands starting at ``q_start``, None when ``q_start`` is clear,
    and raises :class:`~retarget.errors.VerificationError` when no rising escape is found.
    Joints move at most ``speed_fraction`` of their velocity limits; every vertex of the
    ascent is a tick, so the moves between ticks are the checked straight steps.
    """
    lim = checker.limits
    q = lim.clip(np.asarray(q_start, dtype=float))
    c = float(checker.clearances(q)[0][0])
    if c >= 0.0:
        return None
    vertices = [q]
    h = 1e-4
    n = q.size
    for _ in range(max_steps):
        if c >= clear_by_m:
            break
        probes = np.vstack([q + h * np.eye(n), q - h * np.eye(n)])
        cp = checker.clearances(np.clip(probes, lim.lower, lim.upper))[0]
        grad = (cp[:n] - cp[n:]) / (2 * h)
        scale = float(np.max(np.abs(grad)))
        if not np.isfinite(scale) or scale < 1e-9:
            break
        step = step_rad
        for _ in range(6):  # shorten until the step raises the clearance
            q_new = lim.clip(q + step * grad / scale)
            c_new = float(checker.clearances(q_new)[0][0])
            if c_new > c:
                break
            step /= 2
        else:
            break
        q, c = q_new, c_new
        vertices.append(q)
    if c < 0.0:
        pair = checker.clearances(q_start)[1][0]
        raise VerificationError(f"the start pose is in self-collision ({pair}, "
                                f"{checker.clearances(q_start)[0][0] * 1000:.1f} mm) and no move found raises its "
                                "clearance; move the robot clear by hand first")
    per_tick = speed_fraction * lim.velocity / rate_hz
    out = [vertices[0]]
    for a, b in zip(vertices[:-1], vertices[1:]):
        k = max(1, int(math.ceil(float(np.max(np.abs(b - a) / per_tick)) - 1e-9)))
        out.extend(a + (b - a) * (i / k) for i in range(1, k + 1))
    return np.asarray(out)


# ------------------------------------------------------------ player loop
class CommandTube:
    """Keeps each command within ``tube_rad`` of its reference, within the limits, and its step
    from the previous command within the velocity limits (or the reference's own step).

    ``u_k = u_{k-1} + clip(clip(candidate, ref_k ± tube, limits) - u_{k-1}, ±s_k)`` with
    ``s_k = max(tolerance * v * dt, |ref_k - ref_{k-1}|)`` per joint: when ``u_{k-1}`` was in
    the tube of ``ref_{k-1}`` (and within the limits), ``u_k`` is in the tube of ``ref_k``.
    """

    def __init__(self, limits: CommandLimits, references: np.ndarray, rate_hz: float, *,
                 tube_rad: float = math.radians(5.0), velocity_tolerance: float = 1.0) -> None:
        self.limits = limits
        self.references = np.asarray(references, dtype=float)
        self.tube_rad = float(tube_rad)
        self.max_step = velocity_tolerance * limits.velocity / rate_hz
        self.shaped = 0

    def __call__(self, k: int, candidate: np.ndarray, previous: np.ndarray) -> np.ndarray:
        ref = self.references[k]
        lo = np.maximum(self.limits.lower, ref - self.tube_rad)
        hi = np.minimum(self.limits.upper, ref + self.tube_rad)
        target = np.clip(candidate, lo, hi)
        step = self.max_step if k == 0 else np.maximum(self.max_step, np.abs(ref - self.references[k - 1]))
        u = previous + np.clip(target - previous, -step, step)
        if np.any(np.abs(u - candidate) > 1e-12):
            self.shaped += 1
        return u


class SafeCommander:
    """``shape`` of :func:`retarget.execution.tracking.track` for the player.

    Each command goes through the :class:`CommandTube`, and the move from the last command
    to it (<= 5 ms samples) is checked for self-collision; a command that fails is replaced
    by the reference (the checked plan); if that fails too, the motion stops (the last
    command, which was checked, stays the robot's target).
    """

    def __init__(self, checker: SendChecker, tube: CommandTube, rate_hz: float, start: np.ndarray) -> None:
        self.checker, self.tube = checker, tube
        self.dt = 1.0 / rate_hz
        self.last = np.asarray(start, dtype=float).copy()
        self.replaced = 0
        self.checked_samples = 0
        self.min_clearance_m = math.inf

    def _move_ok(self, u: np.ndarray) -> bool:
        if not self.checker.collision_checked:
            return True
        dense, _ = self.checker.densify(np.vstack([self.last, u]), np.array([0.0, self.dt]))
        c = self.checker.clearances(dense)[0]  # row 0: the last command (already sent)
        self.checked_samples += c.size - 1
        ok = bool(np.all(c[1:] >= 0.0)) or (c[0] < 0 and never_worse(c))
        if ok:
            self.min_clearance_m = min(self.min_clearance_m, float(c[1:].min()))
        return ok

    def __call__(self, k: int, candidate: np.ndarray) -> np.ndarray:
        u = self.tube(k, candidate, self.last)
        if not self._move_ok(u):
            self.replaced += 1
            u = self.tube(k, self.tube.references[k], self.last)
            if not self._move_ok(u):
                c, pair = self.checker.clearances(u)
                raise StopMotion(f"command {k} would move into self-collision ({pair[0]}, "
                                 f"{c[0] * 1000:.1f} mm)")
        self.last = u
        return u


@dataclass(frozen=True)
class WatchdogConfig:
    """Bounds that stop a motion (seconds, radians).

    Attributes:
        max_state_age_s: the newest joint state may be at most this old.
        max_tracking_error_rad: |reference - measured| of any joint, from the second tick on.
        reading_tolerance_rad: a reading may lie this far outside the limits (noise at a stop).
    """

    max_state_age_s: float = 0.3
    max_tracking_error_rad: float = math.radians(20.0)
    reading_tolerance_rad: float = math.radians(3.0)


class Watchdog:
    """``watchdog`` of :func:`retarget.execution.tracking.track`: raises :class:`StopMotion`.

    Tracking error compares the measurement at tick ``k`` with the reference sent at
    tick ``k - 1`` (the newest the robot can have been asked to follow).
    """

    def __init__(self, config: WatchdogConfig, limits: CommandLimits, references: np.ndarray) -> None:
        self.config, self.limits = config, limits
        self.references = np.asarray(references, dtype=float)
        self.max_age_seen = 0.0
        self.max_error_seen = 0.0
        #: earlier references (ticks) a reading may still lag: a slow motor loop (normal mode) follows
        #: the commands it samples a loop period late and reports them a state period later
        self.lag_ticks = 0

    def reading_problem(self, y: np.ndarray) -> str | None:
        """One line if a reading is non-finite or outside the limits (beyond the tolerance)."""
        tol = self.config.reading_tolerance_rad
        if not np.all(np.isfinite(y)):
            j = int(np.argmax(~np.isfinite(y)))
            return f"joint state {QT_JOINT_NAMES[j]} is not a number"
        out = np.maximum(self.limits.lower - y, y - self.limits.upper)
        if np.any(out > tol):
            j = int(np.argmax(out))
            return (f"reading {QT_JOINT_NAMES[j]} {math.degrees(y[j]):.1f} deg outside "
                    f"[{math.degrees(self.limits.lower[j]):.1f}, {math.degrees(self.limits.upper[j]):.1f}] deg")
        return None

    def __call__(self, k: int, y: np.ndarray, age_s: float) -> None:
        recent = self.references[max(0, k - 1 - self.lag_ticks):max(0, k - 1)] if self.lag_ticks and k > 1 else None
        self.check(y, age_s, self.references[k - 1] if k > 0 else None, recent)

    def check(self, y: np.ndarray, age_s: float, reference: np.ndarray | None,
              recent: np.ndarray | None = None) -> None:
        """One tick's checks of the reading ``y`` (rad) of age ``age_s`` (s) against the newest
        command sent before it, ``reference`` (None: nothing sent yet); raises :class:`StopMotion`.

        ``recent``: ``(M, 8)`` earlier commands the robot may still be on its way from. ``retarget
        live`` passes those of the last ``max_state_age_s``: its commands follow the performer
        at up to the velocity limits, not a timed reference, and a reading that old (accepted
        above) may show the robot still at any of them; the tracking error is then the distance
        from ``y`` to the per-joint range of ``reference`` and ``recent`` (so a robot that stops
        following still stops the commands once the performer has moved on by the bound)."""
        cfg = self.config
        self.max_age_seen = max(self.max_age_seen, age_s)
        if age_s > cfg.max_state_age_s:
            raise StopMotion(f"joint states {age_s:.2f} s old (bound {cfg.max_state_age_s:g} s): "
                             "is the driver running?")
        problem = self.reading_problem(y)
        if problem:
            raise StopMotion(problem)
        if reference is not None:
            span = np.asarray(reference, dtype=float)[None]
            if recent is not None and len(recent):
                span = np.vstack([span, np.asarray(recent, dtype=float)])
            err = np.maximum(np.maximum(span.min(axis=0) - y, y - span.max(axis=0)), 0.0)
            self.max_error_seen = max(self.max_error_seen, float(err.max()))
            if err.max() > cfg.max_tracking_error_rad:
                j = int(np.argmax(err))
                raise StopMotion(f"tracking error {QT_JOINT_NAMES[j]} {math.degrees(err[j]):.1f} deg (bound "
                                 f"{math.degrees(cfg.max_tracking_error_rad):.0f} deg): is the robot moving?")
