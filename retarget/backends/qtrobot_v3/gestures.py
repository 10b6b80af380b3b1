"""QTrobot V3 gestures: a checked motion played as keyframes, gesture files, recordings into motions.

Playback (:func:`play_gesture`): the SDK's ``gesture.play(keyframes, resample, rate_hz,
speed_factor)`` would by default resample the keyframes to 100 Hz on the robot with an
interpolation LuxAI does not publish, and scale time by ``speed_factor``. So that what the robot
executes is what was checked, this module sends its own samples at :data:`GESTURE_RATE_HZ`
(100 Hz, 10 ms apart: the rate the robot would resample to) with ``resample=False`` and
``speed_factor=1.0``: the robot plays exactly these points at their times. The points are the
player's plan (:func:`retarget.backends.ros.player.plan`: an escape if the start collides, the
checked transition from the measured pose, the motion, its last frame), checked before sending
by :class:`~retarget.backends.ros.safety.SendChecker` (limits, velocity, self-collision of every
point and the straight moves between them at <= 5 ms) and checked *again* after conversion to
the keyframe dict, from the dict itself (what goes on the wire: whole microseconds, degrees).
While it plays, the joint-state stream and the error stream are watched: stale states, readings
outside the limits or a motor fault cancel the gesture (``gesture.cancel``).

Keyframe dict (the hub's ``/gesture/record/start`` returns the same shape):
``{"meta": {"time_unit": "us", "position_unit": "deg", "joints": [...]},
"points": [{"time_us": int, "joints": {name: {"position": deg}}}]}``.

Recording (:func:`path_from_keyframes`): a recorded keyframe dict becomes a ``JointPath`` every
other command takes; joints the recording does not list are held at the pose measured when the
recording started (the robot's own pose, not a guess). The recorder's default refinement keeps a
keyframe only when a joint moved by 0.75 deg or 100 ms passed, so consecutive points are up to
100 ms apart; the motion keeps them as recorded (``retarget time`` re-times it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.robot import QT_JOINT_NAMES
from retarget.backends.qtrobot_v3.sdk import rpc
from retarget.backends.ros.player import plan
from retarget.backends.ros.safety import SendChecker, Watchdog, WatchdogConfig
from retarget.execution.tracking import StopMotion
from retarget.motion.path import JointPath

#: keyframe spacing sent to the robot (Hz); also the hub's default resample rate
GESTURE_RATE_HZ = 100.0
#: the playback call's arguments: no resampling on the robot, no time scaling
PLAY_OPTIONS: dict[str, Any] = {"resample": False, "rate_hz": GESTURE_RATE_HZ, "speed_factor": 1.0}


def keyframes_from_positions(times: np.ndarray, q_wire: np.ndarray, joints: tuple[str, ...] = QT_JOINT_NAMES
                             ) -> dict[str, Any]:
    """The SDK's keyframe dict of wire positions ``q_wire`` (rad, ``joints`` order) at ``times`` (s)."""
    t_us = np.rint((np.asarray(times, dtype=float) - float(times[0])) * 1e6).astype(np.int64)
    deg = np.degrees(np.asarray(q_wire, dtype=float))
    return {"meta": {"time_unit": "us", "position_unit": "deg", "joints": list(joints)},
            "points": [{"time_us": int(t), "joints": {n: {"position": float(v)} for n, v in zip(joints, row)}}
                       for t, row in zip(t_us, deg)]}


def parse_keyframes(keyframes: Any, *, fill_deg: Mapping[str, float] | None = None, where: str = "keyframes"
                    ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``(times s, positions deg (N, 8) QT_JOINT_NAMES order, joints listed)`` of a keyframe dict.

    A joint missing from a point takes its value from the previous point, else ``fill_deg``;
    InputError naming the point and joint for anything malformed."""
    if not isinstance(keyframes, Mapping) or not isinstance(keyframes.get("points"), list):
        raise InputError(f"{where}: expected a mapping with a 'points' list")
    points = keyframes["points"]
    if not points:
        raise InputError(f"{where}: no points")
    unit = (keyframes.get("meta") or {}).get("position_unit", "deg") if isinstance(keyframes.get("meta"), Mapping) else "deg"
    if unit not in ("deg", "degree", "degrees"):
        raise InputError(f"{where}: position_unit {unit!r}; expected degrees")
    listed: list[str] = []
    current = {n: float("nan") for n in QT_JOINT_NAMES}
    current.update({k: float(v) for k, v in (fill_deg or {}).items()})
    times, rows = [], []
    for i, p in enumerate(points):
        if not isinstance(p, Mapping) or not isinstance(p.get("joints"), Mapping):
            raise InputError(f"{where}: point {i} lacks 'joints'")
        t = p.get("time_us")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise InputError(f"{where}: point {i} time_us {t!r} is not a number")
        for name, fields in p["joints"].items():
            if name not in current:
                raise InputError(f"{where}: point {i}: unknown joint {name!r}")
            v = fields.get("position") if isinstance(fields, Mapping) else None
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{where}: point {i}: {name} position {v!r} is not a number")
            current[name] = float(v)
            if name not in listed:
                listed.append(name)
        times.append(float(t) / 1e6)
        rows.append([current[n] for n in QT_JOINT_NAMES])
    t = np.asarray(times)
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InputError(f"{where}: point {k}: time_us does not increase")
    q = np.asarray(rows)
    if not np.all(np.isfinite(q)):
        j = int(np.argmax(~np.all(np.isfinite(q), axis=0)))
        raise InputError(f"{where}: joint {QT_JOINT_NAMES[j]} has no value at the first points")
    return t - t[0], q, tuple(n for n in QT_JOINT_NAMES if n in listed)


def path_from_keyframes(keyframes: Any, wire: Any, measured_start: np.ndarray, *, where: str = "recording",
                        method: str = "qtrobot-v3-gesture-record") -> Any:
    """A recorded keyframe dict as a ``JointPath`` (model radians); unlisted joints at ``measured_start``
    (model radians). ``wire``: the :class:`~retarget.backends.ros.backend.WireCalibration` in use."""
    fill = dict(zip(QT_JOINT_NAMES, np.degrees(wire.to_wire(np.asarray(measured_start, dtype=float)))))
    t, q_deg, listed = parse_keyframes(keyframes, fill_deg=fill, where=where)
    q_model = np.vstack([wire.from_wire(np.radians(row)) for row in q_deg])
    diag = {"qtrobot_v3_recording": {"points": int(len(t)), "joints_recorded": list(listed),
                                     "held_at_measured_start": [n for n in QT_JOINT_NAMES if n not in listed],
                                     "meta": dict(keyframes.get("meta") or {})}}
    return JointPath(QT_JOINT_NAMES, t, q_model, method=method, diagnostics=diag)


@dataclass(frozen=True)
class GestureReport:
    """One gesture playback: what was sent and how it ended (seconds, radians)."""

    points: int
    duration_s: float
    completed: bool
    stopped: str | None
    transition: dict[str, Any] = field(default_factory=dict)
    checked: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=lambda: dict(PLAY_OPTIONS))

    def summary(self) -> dict[str, Any]:
        return dict(self.__dict__)


def planned_keyframes(robot: Any, path: Any, *, limits: Any, collision_model: Any, transition_speed: float = 0.5,
                      verify: bool = True) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``(keyframes, transition, checked)`` for ``path`` from the robot's measured pose, checked twice
    (the plan, then the dict as it will be sent); VerificationError if either check fails."""
    checker = SendChecker(limits, collision_model)
    q_start = np.asarray(robot.read(), dtype=float)
    problem = Watchdog(WatchdogConfig(), limits, q_start[None]).reading_problem(q_start)
    if problem:
        raise VerificationError(f"refusing to start: {problem}")
    schedule = plan(limits.clip(q_start), path, limits, rate_hz=GESTURE_RATE_HZ, transition_speed=transition_speed,
                    settle_s=0.0, collision_model=collision_model, checker=checker)
    refs = schedule.references
    times = np.arange(len(refs)) / GESTURE_RATE_HZ
    pre = checker.check(refs, times, allow_escape=True, what="keyframe")
    if not pre.ok and verify:
        raise VerificationError(f"refusing to play the gesture: {pre.problem}")
    keyframes = keyframes_from_positions(times, np.vstack([robot.wire.to_wire(r) for r in refs]))
    # what the robot will execute: the dict itself, read back (rounded times, degrees, calibration)
    t_sent, q_deg, _ = parse_keyframes(keyframes, where="keyframes to send")
    q_sent = np.vstack([robot.wire.from_wire(np.radians(r)) for r in q_deg])
    sent = checker.check(q_sent, t_sent, allow_escape=True, what="keyframe")
    if not sent.ok and verify:
        raise VerificationError(f"refusing to play the gesture as sent: {sent.problem}")
    checked = {"keyframes": int(len(refs)), "samples": sent.samples, "min_clearance_m": sent.min_clearance_m,
               "ok": bool(pre.ok and sent.ok), "escape_points": pre.escape_rows}
    return keyframes, schedule.transition, checked


def play_gesture(robot: Any, path: Any, *, limits: Any, collision_model: Any, transition_speed: float = 0.5,
                 watchdog: Any = None, verify: bool = True, poll_s: float = 0.02) -> GestureReport:
    """Play ``path`` through the SDK's gesture playback (see the module doc), watching the streams."""
    keyframes, transition, checked = planned_keyframes(robot, path, limits=limits, collision_model=collision_model,
                                                       transition_speed=transition_speed, verify=verify)
    config = watchdog or WatchdogConfig()
    dog = Watchdog(config, limits, np.zeros((1, len(QT_JOINT_NAMES))))
    duration = keyframes["points"][-1]["time_us"] / 1e6
    handle = robot.client.gesture.play_async(keyframes=keyframes, **PLAY_OPTIONS)
    stopped = None
    t0 = time.monotonic()
    try:
        while not handle.done:
            try:
                if robot.fault is not None:
                    raise StopMotion(robot.fault)
                dog.check(robot.read(), robot.state_age_s(), None)
            except StopMotion as exc:
                stopped = str(exc)
                break
            if time.monotonic() - t0 > duration + 10.0:
                stopped = f"the gesture did not finish within {duration + 10.0:.1f} s"
                break
            time.sleep(poll_s)
    except KeyboardInterrupt:
        stopped = "interrupted"
    completed = False
    if stopped is not None:
        try:
            handle.cancel(timeout=2.0)
        except Exception:  # noqa: BLE001 - the hub may be gone; nothing more is sent either way
            pass
    else:
        try:
            completed = bool(handle.result(timeout=5.0))
        except Exception as exc:  # noqa: BLE001 - the robot reported a failure
            stopped = f"the robot reported: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
    return GestureReport(len(keyframes["points"]), duration, completed, stopped, transition, checked)


def list_gestures(client: Any) -> list[str]:

    names = rpc("gesture.list_files()", client.gesture.list_files)
    return [str(n) for n in (names or [])]


def store_recording(client: Any, name: str) -> bool:
    """Store the robot's last recording as gesture ``name`` (on the robot, ``<name>.xml``)."""
    if not name or name.startswith("/") or ".." in name.split("/"):
        raise InputError(f"gesture name {name!r}: a relative name such as my/wave")
    return bool(rpc(f"gesture.store_record({name})", client.gesture.store_record, name))
