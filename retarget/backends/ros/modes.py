"""QTrobot's two motor modes, told apart from the joint states, and what follows from the state rate.

QTrobot runs its motors in one of two setups (QTROBOT_FACTS.md §2 and §6; LuxAI's
``examples/motors_moveit/README.md``):

========== ======================== ============================================= =================================
mode       ``/qt_robot/joints/state`` commands                                      motor loop
========== ======================== ============================================= =================================
normal     2-5 Hz, **degrees**       ``/qt_robot/<part>_position/command``          2-5 Hz: straight moves between
           (the default)             (``Float64MultiArray``, degrees)               the commands it samples
advanced   30 Hz, **radians**        ``/qt_robot/<part>_controller/                 30 Hz ``JointTrajectoryController``
                                     follow_joint_trajectory/goal`` (radians)
========== ======================== ============================================= =================================

How the mode is decided (:func:`classify`), from a short measurement at connect:

* **Units decide the mode.** Every reading is interpreted both ways (degrees, radians) and
  each interpretation's distance outside the robot's joint limits is summed (rad per
  sample). The limits make this decisive: ElbowRoll's range is [-90, -7] deg = [-1.57,
  -0.12] rad, so the two interpretations of an elbow reading never both lie inside, and a
  degree reading of the arms at rest (ShoulderPitch +-89, ShoulderRoll -60) lies tens of
  radians outside read as radians. The interpretation with the smaller excess wins when the
  other's is at least :data:`UNITS_MARGIN_RAD` larger; otherwise the measurement is
  ambiguous and ``--motor-mode`` must say.
* **The rate is measured, not assumed**: the median interval of the driver's header stamps
  (when they are set and increasing), else of the local arrival times. It sets the watchdog's
  staleness bound (:func:`staleness_bound`) and, in normal mode, the motor loop period whose
  straight moves are collision-checked (:func:`loop_moves_problem`). A rate outside the
  mode's documented band is reported in one line; it does not change the mode.
* ``--motor-mode`` wins over the measurement; a contradiction is one line (:attr:`MotorMode.note`,
  printed to stderr at connect); a rate outside the band is part of :meth:`MotorMode.line`.

Angles radians in ``QT_JOINT_NAMES`` order inside; times seconds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from retarget.errors import RetargetError, RobotConnectionError, VerificationError
from retarget.robot import QT_JOINT_NAMES
from retarget.backends.ros.safety import WatchdogConfig, never_worse

ModeName = Literal["normal", "advanced"]
MODES: dict[str, str] = {"normal": "deg", "advanced": "rad"}
#: documented state rates (Hz): normal "2-5 Hz", advanced 30 Hz; outside these a line is printed
RATE_BANDS: dict[str, tuple[float, float]] = {"normal": (1.5, 6.0), "advanced": (20.0, 40.0)}
#: nominal rates when nothing was measured (tests, dry runs)
NOMINAL_RATE_HZ: dict[str, float] = {"normal": 3.0, "advanced": 30.0}
#: the losing units interpretation must lie at least this much further outside the limits (rad per sample)
UNITS_MARGIN_RAD = 0.1
#: the staleness bound never drops below today's 30 Hz bound, nor exceeds this (a stop within 1 s)
MIN_STALE_S = 0.3
MAX_STALE_S = 0.85
#: a start reading may lie at most this far past a soft limit to be brought back inside (deg): arms
#: hanging with the motors off sag a few degrees past; further out is a calibration the player was
#: not given, or a wrong robot profile, and is refused
REENTRY_MAX_DEG = 5.0


class MotorModeError(RetargetError):
    """The joint states do not say which motor mode the robot runs (or are too few to tell)."""


@dataclass(frozen=True)
class StateSample:
    """One joint state as received: local arrival (s, monotonic), header stamp (s; 0 if unset),
    joint names and positions in the robot's own units."""

    arrival_s: float
    stamp_s: float
    names: tuple[str, ...]
    positions: tuple[float, ...]


@dataclass(frozen=True)
class MotorMode:
    """The robot's motor mode and its measured joint-state rate.

    Attributes:
        name: ``"normal"`` (degrees, position topics) or ``"advanced"`` (radians, trajectory controller).
        state_rate_hz: the measured (or nominal) joint-state rate, Hz.
        measured: whether ``state_rate_hz`` and the units were measured.
        source: ``"measured"``, ``"flag"`` or ``"flag+measured"``.
        note: one line when the flag and the measurement disagree (printed at connect).
        rate_note: the measured rate lies outside the mode's documented band (part of :meth:`line`).
    """

    name: ModeName
    state_rate_hz: float
    measured: bool = True
    source: str = "measured"
    note: str | None = None
    rate_note: str | None = None

    @property
    def units(self) -> str:
        return MODES[self.name]

    @property
    def state_period_s(self) -> float:
        return 1.0 / self.state_rate_hz

    @property
    def max_state_age_s(self) -> float:
        return staleness_bound(self.state_period_s)

    @property
    def loop_period_s(self) -> float | None:
        """The motor loop's period in normal mode (it moves straight between the commands it
        samples at the state rate); None in advanced mode (the 30 Hz trajectory controller)."""
        return self.state_period_s if self.name == "normal" else None

    def watchdog(self, base: Any = None) -> Any:
        """``base`` (default :class:`~retarget.backends.ros.safety.WatchdogConfig`) with the
        staleness bound of this rate."""
        base = base if base is not None else WatchdogConfig()
        return replace(base, max_state_age_s=max(base.max_state_age_s, self.max_state_age_s))

    def line(self) -> str:
        how = "measured" if self.measured else "nominal"
        return (f"motor mode: {self.name} ({self.units}, joint states {self.state_rate_hz:.1f} Hz {how}; "
                f"stale after {self.max_state_age_s:.2f} s; from {self.source})"
                + (f"; {self.rate_note}" if self.rate_note else ""))

    def describe(self) -> dict[str, Any]:
        return {"mode": self.name, "units": self.units, "state_rate_hz": self.state_rate_hz,
                "measured": self.measured, "source": self.source, "note": self.note, "rate_note": self.rate_note,
                "max_state_age_s": self.max_state_age_s, "loop_period_s": self.loop_period_s}


def staleness_bound(period_s: float) -> float:
    """Seconds a joint state may age before the watchdog stops: ``max(0.3, 1.5 periods + 0.15)``,
    at most 0.85 s.

    A state is normally up to one period old; half a period plus 0.15 s more absorbs a late
    message. The cap keeps a stop within 1 s of the last state even at 2 Hz (0.85 s, plus the
    watchdog's own 30 Hz tick): at 30 Hz 0.3 s (as before), 5 Hz 0.45 s, 3 Hz 0.65 s."""
    return float(min(MAX_STALE_S, max(MIN_STALE_S, 1.5 * float(period_s) + 0.15)))


def to_radians(values: Sequence[float], units: str) -> np.ndarray:
    """Readings in ``units`` (``"deg"``/``"rad"``) as radians."""
    v = np.asarray(values, dtype=float)
    return np.radians(v) if units == "deg" else v.copy()


def from_radians(values: Sequence[float], units: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return np.degrees(v) if units == "deg" else v.copy()


def _excess(samples: Sequence[StateSample], limits: Any, units: str) -> float:
    """Mean over samples of the summed distance (rad) of the readings, read in ``units``,
    outside the limits (joints by name; others ignored)."""
    index = {n: i for i, n in enumerate(limits.names)}
    total = 0.0
    for s in samples:
        for name, value in zip(s.names, to_radians(s.positions, units)):
            i = index.get(name)
            if i is None or not np.isfinite(value):
                continue
            total += max(0.0, float(limits.lower[i] - value), float(value - limits.upper[i]))
    return total / max(1, len(samples))


def measured_rate_hz(samples: Sequence[StateSample]) -> float | None:
    """Median rate of the samples: header stamps when set and increasing, else arrival times."""
    if len(samples) < 2:
        return None
    stamps = np.array([s.stamp_s for s in samples])
    clock = stamps if np.all(stamps > 0) and np.all(np.diff(stamps) > 0) else np.array([s.arrival_s for s in samples])
    dt = np.diff(clock)
    dt = dt[dt > 0]
    return None if dt.size == 0 else float(1.0 / np.median(dt))


def units_of(samples: Sequence[StateSample], limits: Any) -> tuple[str | None, float, float]:
    """``(units or None if ambiguous, excess read as degrees, excess read as radians)``."""
    deg, rad = _excess(samples, limits, "deg"), _excess(samples, limits, "rad")
    if rad - deg >= UNITS_MARGIN_RAD:
        return "deg", deg, rad
    if deg - rad >= UNITS_MARGIN_RAD:
        return "rad", deg, rad
    return None, deg, rad


def classify(samples: Sequence[StateSample], limits: Any, flag: str | None = None) -> MotorMode:
    """The motor mode from joint states received at connect (see the module doc), ``flag`` winning.

    Raises:
        MotorModeError: no flag and fewer than 2 states, or units that the limits cannot tell apart.
    """
    if flag is not None and flag not in MODES:
        from retarget.errors import UnknownNameError

        raise UnknownNameError("motor mode", flag, MODES)
    rate = measured_rate_hz(samples)
    units, deg, rad = units_of(samples, limits) if samples else (None, 0.0, 0.0)
    seen: str | None = None if units is None else ("normal" if units == "deg" else "advanced")
    if flag is None:
        if rate is None:
            raise MotorModeError(f"motor mode: {len(samples)} joint state(s) received at connect, too few to "
                                 "measure the rate; pass --motor-mode normal|advanced")
        if seen is None:
            raise MotorModeError(f"motor mode: the joint-state units are ambiguous (outside the limits by "
                                 f"{deg:.2f} rad read as degrees, {rad:.2f} rad read as radians); pass "
                                 "--motor-mode normal|advanced")
        name: str = seen
    else:
        name = flag
    note = rate_note = None
    if flag is not None and seen is not None and seen != flag:
        note = f"--motor-mode {flag} given, but the joint states read as {MODES[seen]} ({seen} mode); using {flag}"
    if rate is not None:
        lo, hi = RATE_BANDS[name]
        if not lo <= rate <= hi:
            rate_note = f"{rate:.1f} Hz is outside {name} mode's documented {lo:g}-{hi:g} Hz"
    source = "measured" if flag is None else ("flag+measured" if rate is not None else "flag")
    return MotorMode(name=name, state_rate_hz=rate if rate is not None else NOMINAL_RATE_HZ[name],  # type: ignore[arg-type]
                     measured=rate is not None, source=source, note=note, rate_note=rate_note)


def nominal(name: str) -> MotorMode:
    """A mode at its documented rate, unmeasured (dry runs, tests)."""
    return MotorMode(name=name, state_rate_hz=NOMINAL_RATE_HZ[name], measured=False, source="flag")  # type: ignore[arg-type]


# ------------------------------------------------------------- loop-rate moves
def loop_strides(rate_hz: float, loop_period_s: float) -> list[int]:
    """Command strides (in commands at ``rate_hz``) between the commands a motor loop of period
    ``loop_period_s`` samples: ``floor`` to ``ceil`` of ``period * rate``, one more either side
    for a loop that runs a little early or late; [] when the loop is as fast as the commands."""
    m = float(loop_period_s) * float(rate_hz)
    if m <= 1.0 + 1e-9:
        return []
    return list(range(max(2, math.floor(m) - 1), math.ceil(m) + 2))


def loop_moves_problem(checker: Any, commands: np.ndarray, rate_hz: float, loop_period_s: float | None, *,
                       max_step_s: float = 0.005, fine_enough_rad: float = math.radians(0.1)
                       ) -> tuple[str | None, int]:
    """Self-collision along the straight moves a slow motor loop makes between the commands it samples.

    A normal-mode QTrobot samples the newest command every ``loop_period_s`` and moves straight
    to it: the robot executes chords ``commands[i] -> commands[i + m]`` for the strides ``m``
    of :func:`loop_strides`, not the 5 ms moves between consecutive commands. Each chord is
    sampled at <= ``max_step_s`` of its duration (or <= 0.1 deg per joint for short ones), all
    in one batch. A chord that starts in collision (an escape) must never get worse.

    Returns ``(problem line or None, samples checked)``.
    """
    Q = np.atleast_2d(np.asarray(commands, dtype=float))
    if loop_period_s is None or not checker.collision_checked:
        return None, 0
    samples = 0
    for m in loop_strides(rate_hz, loop_period_s):
        if m >= len(Q):
            continue
        a, b = Q[:-m], Q[m:]
        span = np.abs(b - a).max(axis=1)
        k = np.maximum(1, np.minimum(math.ceil(m / rate_hz / max_step_s), np.ceil(span / fine_enough_rad))).astype(int)
        moving = span > 1e-12
        if not np.any(moving):
            continue
        a, b, k = a[moving], b[moving], k[moving]
        rows = np.repeat(np.arange(len(a)), k + 1)
        s = np.concatenate([np.linspace(0.0, 1.0, n + 1) for n in k])
        dense = a[rows] + s[:, None] * (b[rows] - a[rows])
        c, pairs = checker.clearances(dense)
        samples += int(c.size)
        if np.all(c >= 0.0):
            continue
        starts = np.flatnonzero(np.diff(np.concatenate([[-1], rows])) != 0)
        for r, (lo, hi) in enumerate(zip(starts, np.append(starts[1:], len(rows)))):
            seg = c[lo:hi]
            if np.all(seg[1:] >= 0.0) or (seg[0] < 0.0 and never_worse(seg)):
                continue
            worst = lo + int(np.argmin(seg))
            first = int(np.flatnonzero(moving)[r])
            return (f"the robot's {1.0 / loop_period_s:.1f} Hz motor loop moves straight from command {first} to "
                    f"{first + m} ({m / rate_hz:.2f} s): self-collision {pairs[worst]} "
                    f"(clearance {c[worst] * 1000:.1f} mm)"), samples
    return None, samples


# ----------------------------------------------------------------- re-entry
@dataclass(frozen=True)
class Reentry:
    """A start reading past a soft limit, and the planned move back inside.

    ``inside``: the reading clipped to the limits (rad); ``excess_rad``: the largest distance
    past a limit; ``commands``: the move's commands at the send rate (all ``inside``: the gate
    never sends a command outside the limits; they are held while the servo covers the distance
    at the transition speed)."""

    reading: np.ndarray
    inside: np.ndarray
    excess_rad: float
    commands: np.ndarray


def reentry(q_reading: np.ndarray, limits: Any, checker: Any, *, rate_hz: float, speed_fraction: float,
            max_excess_deg: float = REENTRY_MAX_DEG) -> Reentry | None:
    """The checked move from a reading past a soft limit back inside; None if the reading is inside.

    Refused (:class:`~retarget.errors.VerificationError` naming the joint, the reading and the
    limit) when a joint lies more than ``max_excess_deg`` past its limit, or when the straight
    move from the reading to the clipped pose collides (sampled at <= 5 ms of the move)."""
    q = np.asarray(q_reading, dtype=float)
    inside = limits.clip(q)
    excess = np.abs(q - inside)
    if not np.any(excess > 1e-9):
        return None
    j = int(np.argmax(excess))
    side = "upper" if q[j] > limits.upper[j] else "lower"
    limit = limits.upper[j] if side == "upper" else limits.lower[j]
    what = (f"reading {QT_JOINT_NAMES[j]} {math.degrees(q[j]):.1f} deg outside [{math.degrees(limits.lower[j]):.1f}, "
            f"{math.degrees(limits.upper[j]):.1f}] deg: {math.degrees(excess[j]):.1f} deg past its {side} limit "
            f"{math.degrees(limit):.1f} deg")
    if math.degrees(excess[j]) > max_excess_deg:
        raise VerificationError(f"refusing to start: {what} (more than {max_excess_deg:g} deg; move it inside "
                                "by hand, or check the calibration)")
    duration = float(np.max(excess / (speed_fraction * limits.velocity)))
    n = max(1, math.ceil(duration * rate_hz))
    if checker.collision_checked:
        dense, _ = checker.densify(np.vstack([q, inside]), np.array([0.0, n / rate_hz]))
        c, pairs = checker.clearances(dense)
        from retarget.backends.ros.safety import never_worse

        if not (np.all(c[1:] >= 0.0) or (c[0] < 0.0 and never_worse(c))):
            k = int(np.argmin(c))
            raise VerificationError(f"refusing to start: {what}; the move back inside collides ({pairs[k]}, "
                                    f"clearance {c[k] * 1000:.1f} mm)")
    return Reentry(q.copy(), inside, float(excess.max()), np.repeat(inside[None], n, axis=0))


def reentry_line(r: Reentry) -> str:
    j = int(np.argmax(np.abs(r.reading - r.inside)))
    return (f"play: {QT_JOINT_NAMES[j]} reads {math.degrees(r.reading[j]):.1f} deg, past its limit "
            f"{math.degrees(r.inside[j]):.1f} deg: first moving back inside ({len(r.commands)} commands)")


# ----------------------------------------------------------------- at connect
#: the measurement at connect: at least this long and this many joint states, at most MEASURE_MAX_S
MEASURE_MIN_S = 0.5
MEASURE_MIN_STATES = 4
MEASURE_MAX_S = 2.5


def connect_mode(robot: Any, flag: str | None, *, min_s: float = MEASURE_MIN_S, min_states: int = MEASURE_MIN_STATES,
                 max_s: float = MEASURE_MAX_S) -> MotorMode:
    """Measure the motor mode of a connecting :class:`~retarget.backends.ros.backend.RosRobot`.

    Collects the joint states (robot units, arrival times, stamps) for at least ``min_s`` and
    ``min_states`` states (at 2 Hz that is 1.5 s), at most ``max_s`` (after the first state,
    which may take the robot's ``connect_timeout``), decides with :func:`classify` (``flag``
    winning), sets ``robot.units`` and takes the newest state as the first reading. Prints the
    contradiction line, if any, to stderr.

    Raises:
        RobotConnectionError: no joint state within ``connect_timeout``.
        MotorModeError: too few states or ambiguous units, and no flag.
    """
    import sys
    import time


    robot._raw_log = log = []
    first_deadline = time.monotonic() + float(getattr(robot, "connect_timeout", 5.0))
    while not log:
        if time.monotonic() > first_deadline:
            robot._raw_log = None
            raise RobotConnectionError("no message on /qt_robot/joints/state at connect (is qt_motor running?)")
        time.sleep(0.01)
    t0 = time.monotonic()
    while True:
        elapsed = time.monotonic() - t0
        if (elapsed >= min_s and len(log) >= min_states) or elapsed >= max_s:
            break
        time.sleep(0.01)
    samples = list(log)
    robot._raw_log = None
    mode = classify(samples, robot.limits, flag)
    robot.units = mode.units
    robot._apply_state(samples[-1])
    if mode.note:
        print(f"motor mode: {mode.note}", file=sys.stderr)
    return mode


def prepend_reentry(schedule: Any, back: Reentry | None) -> Any:
    """``schedule`` (a :class:`~retarget.backends.ros.player.PlaybackPlan`) with the re-entry move
    at its head (transition phase); unchanged when ``back`` is None."""
    if back is None:
        return schedule
    j = int(np.argmax(np.abs(back.reading - back.inside)))
    info = dict(schedule.transition)
    info["reentry"] = {"joint": QT_JOINT_NAMES[j], "reading_deg": float(np.degrees(back.reading[j])),
                       "limit_deg": float(np.degrees(back.inside[j])), "excess_deg": float(np.degrees(back.excess_rad)),
                       "ticks": int(len(back.commands))}
    refs = np.vstack([back.commands, schedule.references])
    phase = np.concatenate([np.zeros(len(back.commands), dtype=int), schedule.phase])
    return dataclasses.replace(schedule, references=refs, phase=phase, transition=info)


def run_bounds(config: Any, mode: MotorMode | None, schedule: Any, rate_hz: float) -> tuple[Any, int]:
    """The watchdog bounds of one run: ``(config, lag ticks)``.

    * After a re-entry, readings may lie past the limits by the start's excess until the
      servo is back: the reading tolerance is raised to that excess + 1 deg for the run.
    * In normal mode a reading may show the robot up to ``max_state_age_s`` late, following
      a command it sampled up to one loop period late and took one loop period to reach: the
      tracking error is measured against the references of the last
      ``ceil((max_state_age_s + 2 loop periods) * rate)`` ticks (0 in advanced mode)."""
    back = schedule.transition.get("reentry")
    if back:
        config = replace(config, reading_tolerance_rad=max(config.reading_tolerance_rad,
                                                           math.radians(back["excess_deg"] + 1.0)))
    lag = 0
    if mode is not None and mode.loop_period_s is not None:
        lag = math.ceil((config.max_state_age_s + 2.0 * mode.loop_period_s) * rate_hz)
    return config, lag
