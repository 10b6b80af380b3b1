"""The one gate in front of a robot: every command passes here, last, before the wire.

A backend (ROS, dry run, simulator, any future transport) hands its sending function to a
:class:`SendGate` and keeps no other way to send: ``transport.send_raw(q)`` is called by the
gate only. Playback, ``live``, escapes from a colliding start, transitions, holds (Ctrl-C, at
exit, after a stop), ``robot measure-limits`` all reach the robot through
:meth:`SendGate.send`. It refuses, with one line, any command that

- is not 8 finite numbers;
- lies outside the robot's position limits;
- steps faster than the velocity limits from the last command actually sent: per command
  ``|q - q_last| <= tol * v * clamp(elapsed, T, 2 T)`` (``T`` the control period, ``elapsed``
  the real time since that command on the gate's clock), and over the last
  :data:`WINDOW_S` ``|q - q_j| <= tol * v * (t - t_j + T)`` for every command ``j`` sent in
  it (a burst of quick commands cannot add up to a jump; one period of jitter is allowed);
- or whose straight move from the last command sent, sampled at <= 5 ms (or 0.1 deg), is
  not clear (clearance = distance - margin >= 0 for every pair; leaving a colliding pose is
  allowed only with clearance rising until clear).

A refusal stops the motion: the gate latches (:attr:`SendGate.stopped`), holds the last
command actually sent, and raises :class:`GateRefused` (a
:class:`~retarget.execution.tracking.StopMotion`, so the tracking loop ends cleanly). A hold
is a command like any other: :meth:`SendGate.hold_at` sends the requested pose if it passes,
else the last command sent again. :meth:`SendGate.arm` starts a new motion from a measured pose.

With a state reader, a watchdog thread runs on its own clock (:meth:`SendGate.start_watchdog`):
stale joint states, readings outside the limits or not numbers, and a tracking error beyond
the bound stop the gate even while nobody is sending.

:func:`claim_robot` takes the one claim on a robot endpoint (e.g. a ROS master URI): a lock
file with an ``fcntl`` lock, so a second player is refused with a line naming the holder and
a dead holder's claim is released by the kernel.

Angles radians in ``QT_JOINT_NAMES`` order; times seconds on the gate's clock.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from retarget.errors import RetargetError
from retarget.execution.tracking import StopMotion
from retarget.robot import QT_JOINT_NAMES
from retarget.backends.ros.safety import SendChecker, Watchdog, WatchdogConfig, never_worse

#: Commands may ask this multiple of the velocity limits (timed motions are verified to 1.05).
VELOCITY_TOLERANCE = 1.05
#: One command may step at most this many control periods' worth of the velocity limits.
MAX_PERIODS_PER_STEP = 2.0
#: Sent commands the window check looks back over, s.
WINDOW_S = 1.0
#: Position tolerance on the limits, rad (float noise of clipping and conversions).
LIMIT_TOLERANCE_RAD = 1e-9
#: Step tolerance, rad (float noise).
STEP_TOLERANCE_RAD = 1e-9


class GateRefused(StopMotion, RetargetError):
    """The gate refused a command (one line); the robot holds the last command sent."""


class RobotBusyError(RetargetError):
    """Another process holds the claim on this robot."""


class Transport(Protocol):
    """What a backend hands the gate: the raw wire, nothing checked."""

    def send_raw(self, q: np.ndarray) -> None:
        """Put ``q`` (model radians, ``QT_JOINT_NAMES`` order) on the wire."""
        ...


@dataclass
class GateReport:
    """What the gate did, over all commands so far."""

    sent: int = 0
    refused: int = 0
    holds: int = 0
    servo_steps: int = 0
    clearance_samples: int = 0
    min_clearance_m: float = math.inf
    stopped: str | None = None
    #: why the hold after a stop could not be sent (the link was already closed or lost), or None
    hold_failed: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["min_clearance_m"] = None if not math.isfinite(self.min_clearance_m) else self.min_clearance_m
        return d


class SendGate:
    """The last thing before the wire (see the module doc).

    Args:
        robot: the chosen :class:`retarget.robot.Robot` (limits and collision model), or None
            when ``limits`` (and ``collision_model``) are given.
        transport: the only path to the wire (``send_raw(q)``).
        limits: position/velocity limits (``QT_JOINT_NAMES`` order; default ``robot.limits``).
        collision_model: clearance model (default ``robot.collision_model``; None: not checked).
        rate_hz: the control rate; its period ``T`` scales the step bounds.
        clock: seconds, monotonic (the robot's: real for ROS, virtual for a dry run).
        reader: ``() -> (measured q, state age s)`` for arming and the watchdog (None: no readings).
        watchdog: :class:`~retarget.backends.ros.safety.WatchdogConfig` of the watchdog thread.
        allow_servo_steps: :meth:`send` may take ``servo_step=True`` (``measure-limits`` only).
    """

    def __init__(self, robot: Any | None, transport: Transport, *, limits: Any = None,
                 collision_model: Any = "robot", rate_hz: float = 30.0, clock: Callable[[], float] = time.monotonic,
                 reader: Callable[[], tuple[np.ndarray, float]] | None = None, watchdog: Any = None,
                 allow_servo_steps: bool = False) -> None:
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        if limits is None:
            limits = robot.limits
        self.limits = limits.reordered(QT_JOINT_NAMES) if hasattr(limits, "reordered") else limits
        if isinstance(collision_model, str):
            collision_model = None if robot is None else robot.collision_model

        self._checker = SendChecker(self.limits, collision_model)
        self.__transport = transport  # name-mangled: reachable through the gate only
        self.period_s = 1.0 / float(rate_hz)
        self.clock = clock
        self.reader = reader
        self.watchdog_config = watchdog
        self.allow_servo_steps = allow_servo_steps
        self.report = GateReport()
        self._lock = threading.RLock()
        self._history: deque[tuple[float, np.ndarray]] = deque()  # (time, command) sent in the window
        self._last: np.ndarray | None = None  # the last command sent (or the armed pose)
        self._last_t: float | None = None
        self._stopped: str | None = None
        self._sent_any = False  # a command went on the wire since the last arm
        self._thread: threading.Thread | None = None
        self._quit = threading.Event()

    # ------------------------------------------------------------- state
    @property
    def collision_checked(self) -> bool:
        return self._checker.collision_checked

    @property
    def collision_model(self) -> Any:
        """The collision model every command is checked against (None: unchecked)."""
        return self._checker.collision_model

    @property
    def stopped(self) -> str | None:
        """Why the gate stopped the motion (None: it did not)."""
        return self._stopped

    @property
    def last_sent(self) -> np.ndarray | None:
        """The last command that went on the wire (or the pose armed from)."""
        return None if self._last is None else self._last.copy()

    @property
    def last_time(self) -> float | None:
        return self._last_t

    def arm(self, q_measured: np.ndarray | None = None) -> None:
        """Start a motion from the measured pose (default: the reader's): clears a stop; the
        next command's step and move are checked from there."""
        with self._lock:
            if q_measured is None:
                q_measured = self._measured_start()
            q = self._vector(q_measured)
            if q is None:
                raise GateRefused("refusing to start: the measured pose is not 8 finite numbers")
            self._stopped = None
            self.report.stopped = None
            self._last, self._last_t = q, self.clock()
            self._history.clear()
            self._history.append((self._last_t, q.copy()))  # the robot stands there: bursts count from it
            self._sent_any = False

    def disarm(self) -> None:
        """Forget the reference (the robot's own controller moved it, e.g. a home service): the
        next command starts a new motion, armed from the measured pose."""
        with self._lock:
            self._last, self._last_t = None, None
            self._history.clear()
            self._sent_any = False

    def _measured_start(self) -> np.ndarray:
        if self.reader is None:
            raise GateRefused("refusing to send: no reference pose (no joint state and nothing sent yet)")

        try:
            q, age = self.reader()
        except RetargetError as exc:
            raise GateRefused(f"refusing to send: {exc}") from None
        config = self.watchdog_config or WatchdogConfig()
        q = np.asarray(q, dtype=float)
        problem = Watchdog(config, self.limits, ()).reading_problem(q) if q.shape == (len(QT_JOINT_NAMES),) \
            else "the joint state has the wrong number of joints"
        if problem is None and age > config.max_state_age_s:
            problem = f"joint states {age:.2f} s old (bound {config.max_state_age_s:g} s)"
        if problem:
            raise GateRefused(f"refusing to send: {problem}")
        return self.limits.clip(q)

    # ----------------------------------------------------------- checks
    @staticmethod
    def _vector(q: Any) -> np.ndarray | None:
        try:
            v = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            return None
        if v.shape != (len(QT_JOINT_NAMES),) or not np.all(np.isfinite(v)):
            return None
        return v.copy()

    def _speed_radii(self, now: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(centre, radius per joint)`` boxes a command sent at ``now`` must lie in."""
        v, T = self.limits.velocity, self.period_s
        elapsed = T if self._last_t is None else now - self._last_t
        boxes = [(self._last, VELOCITY_TOLERANCE * v * min(max(elapsed, T), MAX_PERIODS_PER_STEP * T))]
        for t_j, q_j in self._history:
            if now - t_j <= WINDOW_S:
                boxes.append((q_j, VELOCITY_TOLERANCE * v * (max(now - t_j, 0.0) + T)))
        return boxes

    def problem(self, q: Any, now: float | None = None, *, servo_step: bool = False) -> str | None:
        """Why ``q`` may not be sent now (one line), or None. Needs a reference pose."""
        now = self.clock() if now is None else now
        v = self._vector(q)
        if v is None:
            return "command is not 8 finite numbers"
        lim = self.limits
        excess = np.maximum(lim.lower - v, v - lim.upper)
        if np.any(excess > LIMIT_TOLERANCE_RAD):
            j = int(np.argmax(excess))
            return (f"command {QT_JOINT_NAMES[j]} {math.degrees(v[j]):.1f} deg outside "
                    f"[{math.degrees(lim.lower[j]):.1f}, {math.degrees(lim.upper[j]):.1f}] deg")
        if self._last is None:
            return "no reference pose"
        if not servo_step:
            for k, (centre, radius) in enumerate(self._speed_radii(now)):
                over = np.abs(v - centre) - radius
                if np.any(over > STEP_TOLERANCE_RAD):
                    j = int(np.argmax(over / np.maximum(radius, 1e-12)))
                    ratio = abs(v[j] - centre[j]) / max(radius[j] / VELOCITY_TOLERANCE, 1e-300)
                    return (f"command steps {QT_JOINT_NAMES[j]} {math.degrees(abs(v[j] - centre[j])):.2f} deg "
                            f"{'from the last command sent' if k == 0 else 'within the last second'}: "
                            f"{ratio:.1f}x the velocity limit ({math.degrees(lim.velocity[j]):.0f} deg/s)")
        return self._move_problem(v, servo_step)

    def move_problem(self, a: Any, b: Any, *, slack_m: float = 0.0) -> str | None:
        """Why the straight move ``a -> b`` (sampled by angle, <= 0.1 deg) is not clear (clearance
        below ``-slack_m``), or None: for moves the robot's own controller makes (the home service),
        checked before asking it."""
        va, vb = self._vector(a), self._vector(b)
        if va is None or vb is None:
            return "pose is not 8 finite numbers"
        with self._lock:
            saved, self._last = self._last, va
            try:
                return self._move_problem(vb, True, slack_m)
            finally:
                self._last = saved

    def _move_problem(self, v: np.ndarray, servo_step: bool, slack_m: float = 0.0) -> str | None:
        if not self._checker.collision_checked:
            return None

        span = 1e9 if servo_step else self.period_s  # a servo step: sampled by angle only
        dense, _ = self._checker.densify(np.vstack([self._last, v]), np.array([0.0, span]))
        c, pairs = self._checker.clearances(dense)
        self.report.clearance_samples += int(c.size - 1)
        c = c + slack_m
        if np.all(c[1:] >= 0.0) or (c[0] < 0.0 and never_worse(c)):
            self.report.min_clearance_m = min(self.report.min_clearance_m, float(c[1:].min()))
            return None
        k = 1 + int(np.argmin(c[1:]))
        return f"the move to the command collides ({pairs[k]}, clearance {(c[k] - slack_m) * 1000:.1f} mm)"

    def move_clear(self, q: Any) -> bool:
        """Whether the straight move from the last command sent to ``q`` passes the clearance check."""
        v = self._vector(q)
        with self._lock:
            return v is not None and self._last is not None and self._move_problem(v, False) is None

    def fit_clear(self, q: Any, bisections: int = 6) -> np.ndarray | None:
        """``q`` if its move is clear, else the farthest point found (bisection) on the straight line
        towards it whose move is, else None. Shapes, never checks: send the result."""
        v = self._vector(q)
        if v is not None and self._last is None and self.reader is not None:
            self.arm()
        if v is None or self._last is None:
            return None
        if self.move_clear(v):
            return v
        last, lo, hi = self._last.copy(), 0.0, 1.0
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.move_clear(last + mid * (v - last)) else (lo, mid)
        return None if lo == 0.0 else last + lo * (v - last)

    def fit(self, q: Any, scale: float = 1.0, now: float | None = None) -> np.ndarray | None:
        """The farthest point on the straight line from the last command sent towards ``q`` whose
        step keeps ``scale`` (0 < scale <= 1) of the velocity limits over the spans :meth:`send`
        judges (which allows 1.05 x; None: ``q`` is not finite). Shapes, never checks: send the result."""
        v = self._vector(q)
        if v is None or not (0.0 < scale <= 1.0):
            return None
        with self._lock:
            if self._last is None and self.reader is not None:
                self.arm()  # a new motion starts from the measured pose
            if self._last is None:
                return v
            now = self.clock() if now is None else now
            d = v - self._last
            s_max = 1.0
            for centre, radius in self._speed_radii(now):
                r = scale * radius / VELOCITY_TOLERANCE  # aim at the limit itself: the tolerance stays headroom
                # |last + s d - centre| <= r per joint, s in [0, 1]: the largest s (last lies inside)
                off = self._last - centre
                with np.errstate(divide="ignore", invalid="ignore"):
                    hi = np.where(d > 0, (r - off) / d, np.where(d < 0, (-r - off) / d, np.inf))
                s_max = min(s_max, float(np.min(hi)))
            return self._last + max(0.0, s_max) * d

    # ------------------------------------------------------------- send
    def send(self, q: Any, *, servo_step: bool = False) -> np.ndarray:
        """Send ``q`` if it passes every check (returns it); else stop, hold, raise :class:`GateRefused`.

        ``servo_step`` (gates made with ``allow_servo_steps``): one step at the servo's own speed
        (limits and the clearance of the straight move still checked; ``measure-limits``)."""
        with self._lock:
            if servo_step and not self.allow_servo_steps:
                raise GateRefused("servo steps are allowed only to robot measure-limits")
            if self._last is None:
                self.arm()
            v = self._vector(q)
            if self._stopped is not None:
                if v is not None and np.array_equal(v, self._last):
                    return self._put(v, hold=True)
                self.report.refused += 1
                raise GateRefused(f"stopped earlier: {self._stopped}")
            problem = self.problem(q, servo_step=servo_step)
            if problem is not None:
                self.report.refused += 1
                self._stop(problem)
                raise GateRefused(problem)
            if servo_step:
                self.report.servo_steps += 1
                self._history.clear()  # the step is deliberate: later steps are judged from it
            return self._put(v)

    def _put(self, v: np.ndarray, hold: bool = False) -> np.ndarray:
        self.__transport.send_raw(v.copy())
        now = self.clock()
        self._last, self._last_t = v.copy(), now
        self._sent_any = True
        self._history.append((now, v.copy()))
        while self._history and now - self._history[0][0] > WINDOW_S:
            self._history.popleft()
        self.report.sent += 1
        self.report.holds += int(hold)
        return v.copy()

    def _stop(self, reason: str) -> None:
        """Latch the stop and hold the last command sent (if anything was sent).

        The latch comes first and always holds: a hold the transport cannot send (its link
        closed, e.g. the command exiting while the watchdog thread finds the same stale
        readings) is recorded in :attr:`GateReport.hold_failed`, not raised, so that a stop
        from the watchdog's thread never ends in a traceback and every later send is refused."""
        self._stopped = reason
        self.report.stopped = reason
        if self._last is not None and self._sent_any:
            try:
                self._put(self._last, hold=True)
            except Exception as exc:  # noqa: BLE001 - any transport failure: the stop is latched anyway
                self.report.hold_failed = f"{type(exc).__name__}: {exc}"

    def hold(self) -> np.ndarray | None:
        """Send the last command sent again (None: nothing sent yet)."""
        with self._lock:
            if self._last is None or not self._sent_any:
                return None
            return self._put(self._last, hold=True)

    def hold_at(self, q: Any) -> np.ndarray | None:
        """Hold ``q`` (e.g. the measured pose) if it passes the checks, else the last command sent.
        Never raises for ``q``; a hold is never a refusal."""
        with self._lock:
            if self._stopped is None and self._last is not None and self.problem(q) is None:
                return self._put(self._vector(q), hold=True)
            return self.hold()

    def stop(self, reason: str) -> None:
        """Stop from outside (the caller's own watchdog): latch and hold the last command sent."""
        with self._lock:
            if self._stopped is None:
                self._stop(reason)

    # ---------------------------------------------------------- watchdog
    def watch_once(self) -> str | None:
        """One watchdog check of the newest reading against the commands sent (stops the gate on
        a problem, returns it); nothing to watch before anything is sent."""
        if self.reader is None:
            return None

        config = self.watchdog_config or WatchdogConfig()
        with self._lock:
            if self._stopped is not None or not self._sent_any:
                return None
            now = self.clock()
            recent = [q for t, q in self._history if now - t <= config.max_state_age_s + self.period_s]
            reference = self._history[-1][1]
        try:
            y, age = self.reader()
            Watchdog(config, self.limits, ()).check(np.asarray(y, dtype=float), float(age), reference,
                                                    np.asarray(recent) if recent else None)
        except StopMotion as exc:
            self.stop(f"watchdog: {exc}")
            return str(exc)
        except RetargetError as exc:
            self.stop(f"watchdog: {exc}")
            return str(exc)
        return None

    def start_watchdog(self, period_s: float = 0.05) -> None:
        """Run :meth:`watch_once` every ``period_s`` on its own thread (until :meth:`close`)."""
        if self.reader is None or self._thread is not None:
            return

        def loop() -> None:
            while not self._quit.wait(period_s):
                self.watch_once()

        self._thread = threading.Thread(target=loop, name="retarget-gate-watchdog", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._quit.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None


class GatedRobot:
    """Any :class:`~retarget.execution.interface.RobotInterface` (e.g. ``SimulatedRobot``) behind a
    :class:`SendGate`: ``command`` goes through the gate; the inner robot's ``command`` is the
    transport. Read, tick and time pass through."""

    def __init__(self, inner: Any, robot: Any | None = None, *, limits: Any = None, collision_model: Any = "robot",
                 ) -> None:
        self._inner = inner
        self.control_rate_hz = float(inner.control_rate_hz)
        self.joint_names = QT_JOINT_NAMES

        class _Wire:
            def send_raw(_self, q: np.ndarray) -> None:  # noqa: N805
                inner.command(q)

        age_of = getattr(inner, "state_age_s", None)
        self.gate = SendGate(robot, _Wire(), limits=limits, collision_model=collision_model,
                             rate_hz=self.control_rate_hz, clock=lambda: float(inner.time_s),
                             reader=lambda: (np.asarray(inner.read(), dtype=float),
                                             float(age_of()) if age_of is not None else 0.0))
        self.limits = self.gate.limits

    def __getattr__(self, name: str) -> Any:
        """Everything else (``state_age_s``, a stand-in's records) is the inner robot's."""
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._inner, name)

    def read(self) -> np.ndarray:
        return np.asarray(self._inner.read(), dtype=float)

    def tick(self) -> None:
        self._inner.tick()

    @property
    def time_s(self) -> float:
        return float(self._inner.time_s)

    def command(self, q: Any) -> np.ndarray:
        return self.gate.send(q)

    def hold(self) -> np.ndarray | None:
        return self.gate.hold_at(self.read())

    def hold_last(self) -> np.ndarray | None:
        return self.gate.hold()

    def close(self) -> None:
        self.gate.close()
        inner_close = getattr(self._inner, "close", None)
        if inner_close is not None:
            inner_close()


# ---------------------------------------------------------------- claim
def _claims_dir() -> Path:
    base = os.environ.get("XDG_RUNTIME_DIR")
    d = Path(base) / "retarget" if base and Path(base).is_dir() else Path(f"/tmp/retarget-claims-{os.getuid()}")
    d.mkdir(mode=0o700, parents=True, exist_ok=True)
    return d


def endpoint_key(endpoint: str) -> str:
    """``endpoint`` normalised: ``http://localhost:11311/`` and ``http://127.0.0.1:11311`` are one robot."""
    from urllib.parse import urlsplit
    import socket

    s = urlsplit(endpoint.strip())
    host = (s.hostname or "").lower()
    try:
        host = socket.gethostbyname(host) if host else host
    except OSError:
        pass
    return f"{s.scheme or 'http'}://{host}:{s.port or ''}" if host else endpoint.strip().rstrip("/")


class RobotClaim:
    """The one claim on a robot endpoint, held while this object lives (or until :meth:`release`)."""

    def __init__(self, endpoint: str, command: str | None = None) -> None:
        import fcntl
        import sys

        self.endpoint = endpoint
        key = endpoint_key(endpoint)
        self.path = _claims_dir() / (hashlib.sha256(key.encode()).hexdigest()[:16] + ".lock")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = self._holder(fd)
            os.close(fd)
            raise RobotBusyError(f"robot {endpoint} is in use by {holder}; stop it first") from None
        self._fd: int | None = fd
        info = {"pid": os.getpid(), "command": command or " ".join(["retarget", *sys.argv[1:]])[:200],
                "since": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "endpoint": key}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)  # a stale holder's line is overwritten

    @staticmethod
    def _holder(fd: int) -> str:
        try:
            info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
            return f"pid {info['pid']} ({info['command']}) since {info['since']}"
        except (OSError, ValueError, KeyError, TypeError):
            return "another process"

    def __del__(self) -> None:
        self.release()

    def release(self) -> None:
        if getattr(self, "_fd", None) is not None:
            os.close(self._fd)  # closing drops the lock
            self._fd = None

    def __enter__(self) -> RobotClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim_robot(endpoint: str, command: str | None = None) -> RobotClaim:
    """Take the one claim on ``endpoint``; :class:`RobotBusyError` names the holder if taken."""
    return RobotClaim(endpoint, command)
