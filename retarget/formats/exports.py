"""Exports of robot motions, each with a reader that reads it back.

Formats (:data:`FORMATS`):
    ``json``: our canonical motion JSON (:mod:`retarget.motion.path`).
    ``csv``: ``time_s`` + one column per joint, ``<joint>_deg`` or ``<joint>_rad``.
    ``ros``: per QTrobot part (head, right_arm, left_arm) a JSON object shaped like
        ``trajectory_msgs/JointTrajectory`` (joint order as the controllers take it,
        radians, rad/s, rad/s^2, ``time_from_start`` as ``{secs, nsecs}``).
    ``stream``: the per-part command stream in degrees at a fixed rate, as the
        ``/qt_robot/<part>_position/command`` topics (``std_msgs/Float64MultiArray``) take it.
    ``qtrobot-gesture``: QTrobot's gesture XML (:mod:`retarget.formats.gesture_export`, 20 Hz points
        verified as the gesture player interpolates them).

Every export is judged by the one verdict (:func:`retarget.checks.verdict.check`) for the chosen
robot, before writing and again on what was written, read back; a failing motion is refused
unless ``force=True`` (:class:`~retarget.errors.VerificationError` with the verdict's line), and an
existing file is never replaced without ``overwrite=True``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError, VerificationError
from retarget.motion.path import JointPath, write_atomic
from retarget.robot import QT_JOINT_NAMES, QT_PARTS, Robot
from retarget.checks.verdict import check
from solvers.timing import finite_differences

FORMATS: tuple[str, ...] = ("json", "csv", "ros", "stream", "qtrobot-gesture")
UNITS: tuple[str, ...] = ("deg", "rad")

#: Command topic of each part (QTROBOT_FACTS.md §2).
COMMAND_TOPICS: dict[str, str] = {part: f"/qt_robot/{part}_position/command" for part in QT_PARTS}

ROS_FORMAT = "retarget.ros-joint-trajectories"
STREAM_FORMAT = "retarget.command-stream"


# --------------------------------------------------------------------------- checks
def _velocities(motion: JointPath) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample velocity and acceleration from the samples' divided differences (0 at the ends)."""
    t, q = motion.times, motion.positions
    n = q.shape[0]
    v_mid, a_in = finite_differences(t, q)
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    if n > 2:
        v[1:-1] = 0.5 * (v_mid[1:] + v_mid[:-1])
        a[1:-1] = a_in
    return v, a


# --------------------------------------------------------------------------- csv
def write_csv(motion: JointPath, path: str | Path, *, units: str = "deg") -> Path:
    """``time_s`` + 8 joint columns (``QT_JOINT_NAMES`` order) in ``units``."""
    if units not in UNITS:
        raise UnknownNameError("unit", units, UNITS)
    m = motion.reordered(QT_JOINT_NAMES) if set(motion.joint_names) == set(QT_JOINT_NAMES) else motion
    q = np.degrees(m.positions) if units == "deg" else m.positions
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s"] + [f"{n}_{units}" for n in m.joint_names])
    for t, row in zip(m.times, q):
        w.writerow([repr(float(t))] + [repr(float(x)) for x in row])
    path = Path(path)
    write_atomic(path, buf.getvalue())
    return path


def read_csv(path: str | Path) -> JointPath:
    """Read :func:`write_csv` output back (radians)."""
    path = Path(path)
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except OSError as exc:
        raise InputError(f"cannot read CSV ({exc.strerror})", file=str(path)) from None
    if not rows or rows[0][:1] != ["time_s"]:
        raise InputError("not a motion CSV (first column must be time_s)", file=str(path), line=1)
    header = rows[0][1:]
    names, units = [], set()
    for h in header:
        name, _, unit = h.rpartition("_")
        if unit not in UNITS or not name:
            raise InputError(f"column {h!r} must end in _deg or _rad", file=str(path), line=1)
        names.append(name)
        units.add(unit)
    if len(units) != 1:
        raise InputError("mixed units in one CSV", file=str(path), line=1)
    data = []
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header) + 1:
            raise InputError(f"{len(r)} values, expected {len(header) + 1}", file=str(path), line=i)
        try:
            data.append([float(x) for x in r])
        except ValueError:
            raise InputError("non-numeric value", file=str(path), line=i) from None
    if not data:
        raise InputError("CSV has no samples", file=str(path))
    arr = np.asarray(data)
    q = np.radians(arr[:, 1:]) if units == {"deg"} else arr[:, 1:]
    return JointPath(tuple(names), arr[:, 0], q, method="csv", source=str(path))


# --------------------------------------------------------------------------- ROS JointTrajectory
def _duration(t: float) -> dict[str, int]:
    secs = int(math.floor(t))
    nsecs = int(round((t - secs) * 1e9))
    if nsecs >= 1_000_000_000:
        secs, nsecs = secs + 1, nsecs - 1_000_000_000
    return {"secs": secs, "nsecs": nsecs}


def ros_trajectories(motion: JointPath) -> dict[str, dict[str, Any]]:
    """Per part, a ``trajectory_msgs/JointTrajectory``-shaped dict (radians, SI)."""
    v, a = _velocities(motion)
    out: dict[str, dict[str, Any]] = {}
    for part, joints in QT_PARTS.items():
        idx = [motion.index(j) for j in joints]
        out[part] = {
            "header": {"frame_id": "base_link"},
            "joint_names": list(joints),
            "points": [
                {"positions": motion.positions[k, idx].tolist(), "velocities": v[k, idx].tolist(),
                 "accelerations": a[k, idx].tolist(), "effort": [],
                 "time_from_start": _duration(float(motion.times[k] - motion.times[0]))}
                for k in range(motion.n_frames)
            ],
        }
    return out


def write_ros(motion: JointPath, path: str | Path) -> Path:
    doc = {"format": ROS_FORMAT, "version": 1, "robot": motion.robot, "source": motion.source,
           "trajectories": ros_trajectories(motion)}
    path = Path(path)
    write_atomic(path, json.dumps(doc, indent=1))
    return path


def read_ros(path: str | Path) -> JointPath:
    """Read :func:`write_ros` output back into one JointPath (``QT_JOINT_NAMES`` order)."""
    doc = _load_json(path, ROS_FORMAT)
    trajs = doc.get("trajectories", {})
    missing = [p for p in QT_PARTS if p not in trajs]
    if missing:
        raise InputError(f"missing parts {missing}; expected {list(QT_PARTS)}", file=str(path))
    cols: dict[str, np.ndarray] = {}
    times = None
    for part, tr in trajs.items():
        pts = tr["points"]
        t = np.array([p["time_from_start"]["secs"] + 1e-9 * p["time_from_start"]["nsecs"] for p in pts])
        if times is None:
            times = t
        elif t.shape != times.shape or np.max(np.abs(t - times)) > 1e-9:
            raise InputError(f"part {part} has different sample times", file=str(path))
        q = np.array([p["positions"] for p in pts])
        for j, name in enumerate(tr["joint_names"]):
            cols[name] = q[:, j]
    names = tuple(n for n in QT_JOINT_NAMES if n in cols)
    return JointPath(names, times, np.column_stack([cols[n] for n in names]), method="ros",
                     source=str(path), robot=str(doc.get("robot", "qtrobot-v1")))


# --------------------------------------------------------------------------- command stream
@dataclass(frozen=True)
class CommandStream:
    """Position commands in degrees at a fixed rate, per part.

    Attributes:
        rate_hz: commands per second.
        times: ``(K,)`` seconds from the start.
        commands: part -> ``(K, joints of the part)`` degrees, joint order of ``QT_PARTS``.
    """

    rate_hz: float
    times: np.ndarray
    commands: dict[str, np.ndarray]

    def messages(self) -> Iterator[tuple[float, dict[str, list[float]]]]:
        """``(t, {topic: data})`` for each tick, ready for ``Float64MultiArray(data=...)``."""
        for k, t in enumerate(self.times):
            yield float(t), {COMMAND_TOPICS[p]: c[k].tolist() for p, c in self.commands.items()}


def command_stream(motion: JointPath, rate_hz: float = 30.0) -> CommandStream:
    """Resample ``motion`` (linear between samples) at ``rate_hz``; last tick at the end."""
    if not (0 < rate_hz <= 1000):
        raise InputError(f"command rate must be in (0, 1000] Hz, got {rate_hz}")
    t0, T = float(motion.times[0]), motion.duration_s
    k = int(math.floor(T * rate_hz + 1e-9))
    ticks = np.arange(k + 1) / rate_hz
    if ticks[-1] < T - 1e-9:
        ticks = np.append(ticks, T)
    q = np.column_stack([np.interp(ticks + t0, motion.times, motion.positions[:, j])
                         for j in range(len(motion.joint_names))])
    cmds = {part: np.degrees(q[:, [motion.index(j) for j in joints]]) for part, joints in QT_PARTS.items()}
    return CommandStream(float(rate_hz), ticks, cmds)


def write_stream(motion: JointPath, path: str | Path, *, rate_hz: float = 30.0) -> Path:
    cs = command_stream(motion, rate_hz)
    doc = {"format": STREAM_FORMAT, "version": 1, "rate_hz": cs.rate_hz, "units": "deg",
           "times": cs.times.tolist(),
           "topics": {COMMAND_TOPICS[p]: {"joint_names": list(QT_PARTS[p]), "data": c.tolist()}
                      for p, c in cs.commands.items()}}
    path = Path(path)
    write_atomic(path, json.dumps(doc))
    return path


def read_stream(path: str | Path) -> JointPath:
    doc = _load_json(path, STREAM_FORMAT)
    cols: dict[str, np.ndarray] = {}
    for topic, body in doc["topics"].items():
        d = np.radians(np.asarray(body["data"], dtype=float))
        for j, name in enumerate(body["joint_names"]):
            cols[name] = d[:, j]
    names = tuple(n for n in QT_JOINT_NAMES if n in cols)
    return JointPath(names, np.asarray(doc["times"], dtype=float), np.column_stack([cols[n] for n in names]),
                     method="stream", source=str(path))


# --------------------------------------------------------------------------- dispatch
def _load_json(path: str | Path, fmt: str) -> dict[str, Any]:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=str(path)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON ({exc.msg})", file=str(path), line=exc.lineno) from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise InputError(f"not a {fmt} file", file=str(path))
    return doc


@dataclass(frozen=True)
class Exported:
    """What :func:`export` wrote: the file, the verdict on what was written (read back), and for a
    gesture the :class:`retarget.formats.gesture_export.GestureExport` (points, rate, deviation)."""

    path: Path
    verdict: Any
    gesture: Any = None


def export(robot: Robot, motion: JointPath, fmt: str, path: str | Path, *, units: str = "deg",
           rate_hz: float = 30.0, force: bool = False, overwrite: bool = False, gesture_name: str | None = None,
           gesture_rate_hz: float = 20.0, gesture_tolerance_deg: float | None = None) -> Exported:
    """Write ``motion`` in format ``fmt`` (one of :data:`FORMATS`) once the one verdict
    (:func:`retarget.checks.verdict.check` for ``robot``) passes on the motion *and* on what was
    written, read back (rounding and resampling must not break it); unless ``force``, a failing
    motion is refused (:class:`~retarget.errors.VerificationError` with the verdict's line) and
    nothing is written. An existing ``path`` is refused unless ``overwrite``.

    ``gesture_name``, ``gesture_rate_hz``, ``gesture_tolerance_deg``: the gesture's ``<name>``, first
    point rate and largest deviation of its points from the motion (``qtrobot-gesture``).
    """
    if fmt not in FORMATS:
        raise UnknownNameError("export format", fmt, FORMATS)
    if fmt in ("ros", "stream") and not motion.is_timed:
        raise InputError(f"export {fmt!r} needs a timed motion (run retarget time first)", file=motion.source or None)
    path = Path(path)
    if path.exists() and not overwrite:
        raise InputError(f"{path} already exists; pass --overwrite to replace it")
    verdict = check(robot, motion)
    verdict.refuse_unless(force, "export")
    if not verdict.ok:
        motion = verdict.mark(motion)
    tmp = path.with_name(f".{path.stem}.export-tmp{path.suffix}")  # same suffix: readers dispatch on it
    gesture = None
    try:
        if fmt == "qtrobot-gesture":
            from retarget.formats.gesture_export import DEFAULT_TOLERANCE_DEG, export_gesture

            tol = DEFAULT_TOLERANCE_DEG if gesture_tolerance_deg is None else gesture_tolerance_deg
            gesture = export_gesture(robot, motion, tmp, name=gesture_name or path.stem, rate_hz=gesture_rate_hz, force=force,
                                      tolerance_deg=tol)
        elif fmt == "json":
            motion.save(tmp)
        elif fmt == "csv":
            write_csv(motion, tmp, units=units)
        elif fmt == "ros":
            write_ros(motion, tmp)
        else:
            write_stream(motion, tmp, rate_hz=rate_hz)
        # a gesture file's speeds are judged robustly to the robot's reading resolution (0.1 deg), as
        # every gesture file is (`retarget check`, `gestures check`): its values are rounded
        back = read_export(robot, tmp, fmt)

        written = check(robot, back)
        if not written.ok and not force:
            raise VerificationError(f"export refused: as written to {fmt} (rounding, resampling): {written.line()}; "
                                    "pass --force to override (the result is marked failing)")
        if overwrite:
            tmp.replace(path)
        else:  # link in only if the name is still free: a file that appeared meanwhile is not replaced
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise InputError(f"{path} already exists; pass --overwrite to replace it") from None
    finally:
        tmp.unlink(missing_ok=True)
    return Exported(path, written, gesture)


def read_export(robot: Robot, path: str | Path, fmt: str) -> JointPath:
    """Read any export back into a JointPath (radians); a gesture file's readings become model
    angles under ``robot``'s calibration (and its home fills the parts it does not list)."""
    readers = {"json": JointPath.load, "csv": read_csv, "ros": read_ros, "stream": read_stream,
               "qtrobot-gesture": lambda p: JointPath.load(p, robot)}
    if fmt not in readers:
        raise UnknownNameError("export format", fmt, FORMATS)
    return readers[fmt](path)
