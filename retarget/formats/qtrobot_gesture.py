"""QTrobot's own gesture files (``~/robot/data/gestures/*.xml``): read, validate, write.

Layout (QTROBOT_FACTS.md §5-6; see docs/formats.md for what is assumed)::

    <?xml version="1.0" encoding="UTF-8" standalone="yes"?>
    <gesture>
        <name>QT/happy</name>                          <!-- folder/name, as played -->
        <parts><part>left_arm</part><part>right_arm</part></parts>
        <duration>4.80</duration>                      <!-- seconds, two decimals -->
        <waypoints count="97">
            <point time="1549893042577720547">         <!-- ns, recorder clock -->
                <LeftElbowRoll>-35.50</LeftElbowRoll>  <!-- degrees, robot reading, two decimals -->
                ...
            </point>
        </waypoints>
    </gesture>

Values are robot *readings* (degrees): ``reading = model angle + zero_offset`` of the active
robot profile's calibration; our motions are model angles (radians). Reading a gesture gives a
:class:`~retarget.motion.path.JointPath` of all eight joints at the file's points (joints of parts
the file does not list hold their home value), marked as timed under the chosen robot's
servo limits so that every consumer re-verifies it against them. Parsing uses defusedxml
(no DTD entity expansion, no external entities); the XML declaration (any encoding name,
``standalone``) and folder-qualified names (``QT/bye``) read as the robot writes them.
Written files carry what real ones carry: the declaration, a folder in ``<name>``
(:data:`DEFAULT_FOLDER` unless the name gives one) and two decimals (:data:`DECIMALS`).
"""

from __future__ import annotations

import math
import os
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.motion.path import JointPath, write_atomic
from retarget.robot import QT_JOINT_NAMES, QT_PARTS, Robot
from retarget.bounds import MAX_DURATION_S, MAX_FRAMES, check_times, read_bytes_bounded

FORMAT = "qtrobot-gesture"
#: Rate of QTrobot's gesture recorder (97 points over 4.80 s in the published example).
RECORDER_RATE_HZ = 20.0
#: Decimals written per joint value and for ``<duration>``, as in LuxAI's files (``-35.50``, ``4.80``).
DECIMALS = 2
#: Resolution of the values written, degrees (checks of written points allow for it,
#: :mod:`retarget.checks.quantised`).
WRITTEN_QUANTUM_DEG = 10.0 ** -DECIMALS
#: The declaration real gesture files start with.
XML_DECLARATION = '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>'
#: Folder of ``~/robot/data/gestures`` a written gesture belongs to when its name gives none (LuxAI's
#: own are under ``QT/``): the robot plays ``retarget/NAME`` from ``~/robot/data/gestures/retarget/NAME.xml``.
DEFAULT_FOLDER = "retarget"
#: A part is written when one of its joints leaves home (or moves) by more than this, degrees.
STILL_TOLERANCE_DEG = 0.05
#: Largest |value| read, degrees (one turn: QTrobot's joints span at most +-140 deg).
MAX_ABS_DEG = 360.0
INTERPOLATION = "linear between points (assumed for QTrobot's gesture player)"

_JOINT_PART = {j: part for part, joints in QT_PARTS.items() for j in joints}


def qualified_name(name: str) -> str:
    """``name`` with a folder (``FOLDER/NAME``; :data:`DEFAULT_FOLDER` when it has none).

    Raises:
        InputError: an empty part, ``.``/``..``, a backslash or one of ``<>&``.
    """
    name = name.strip()
    full = name if "/" in name else f"{DEFAULT_FOLDER}/{name}"
    parts = full.split("/")
    if any(not p.strip() or p in (".", "..") for p in parts) or any(c in full for c in "<>&\\"):
        raise InputError(f"gesture name {name!r} must be FOLDER/NAME (or NAME) of non-empty parts, "
                         "without '.', '..', '\\', <, >, &")
    return full


def looks_like(head: bytes | str) -> bool:
    """True if a file starts like XML (``<``): motion files are JSON, so this is the dispatch test."""
    s = head.decode("utf-8", "replace") if isinstance(head, bytes) else head
    return s.lstrip("\ufeff \t\r\n").startswith("<")


@dataclass(frozen=True)
class Gesture:
    """One gesture file's content, as written on the robot.

    Attributes:
        name: ``<name>``.
        parts: listed parts, among ``QT_PARTS``.
        duration_s: ``<duration>``, seconds.
        times_ns: ``(K,)`` point times, integer nanoseconds of the recorder's clock.
        joint_names: joints of the listed parts (``QT_PARTS`` order).
        readings_deg: ``(K, len(joint_names))`` robot readings, degrees.
        decimals: decimals :func:`to_xml` writes.
    """

    name: str
    parts: tuple[str, ...]
    duration_s: float
    times_ns: tuple[int, ...]
    joint_names: tuple[str, ...]
    readings_deg: np.ndarray
    decimals: int = DECIMALS

    @property
    def times_s(self) -> np.ndarray:
        """Seconds from the first point (differences taken in integers: no precision lost)."""
        t0 = self.times_ns[0]
        return np.array([(t - t0) for t in self.times_ns], dtype=float) * 1e-9

    @property
    def span_s(self) -> float:
        return (self.times_ns[-1] - self.times_ns[0]) * 1e-9


# --------------------------------------------------------------------------- parse
def _fail(msg: str, file: str | None) -> InputError:
    return InputError(msg, file=file)


def _number(text: str | None, what: str, file: str | None) -> float:
    try:
        v = float((text or "").strip())
    except ValueError:
        raise _fail(f"{what}: {(text or '').strip()!r} is not a number", file) from None
    if not math.isfinite(v):
        raise _fail(f"{what}: {(text or '').strip()!r} is not finite", file)
    return v


def _time_ns(text: str | None, where: str, file: str | None) -> int:
    s = (text or "").strip()
    if not s:
        raise _fail(f"{where}: no time attribute", file)
    try:
        return int(s)
    except ValueError:
        pass
    try:  # a decimal stamp is accepted (nanoseconds, rounded)
        v = float(s)
    except ValueError:
        raise _fail(f"{where}: time {s!r} is not a number", file) from None
    if not math.isfinite(v):
        raise _fail(f"{where}: time {s!r} is not finite", file)
    return int(round(v))


def parse(data: bytes | str, *, file: str | None = None) -> Gesture:
    """Parse and validate a gesture document; every problem is one :class:`InputError` line
    naming the file and, inside ``waypoints``, the point (1-based) and its time."""
    import defusedxml
    from defusedxml.ElementTree import fromstring

    try:
        root = fromstring(data)
    except ET.ParseError as exc:
        line = exc.position[0] if getattr(exc, "position", None) else None
        raise InputError(f"malformed XML ({exc})", file=file, line=line) from None
    except defusedxml.DefusedXmlException as exc:
        raise _fail(f"unsafe XML refused ({type(exc).__name__}: DTD entities and external references are "
                    "not allowed in gesture files)", file) from None
    if root.tag != "gesture":
        raise _fail(f"root element is <{root.tag}>, expected <gesture>", file)
    name_el = root.find("name")
    if name_el is None or not (name_el.text or "").strip():
        raise _fail("missing <name>", file)
    parts_el = root.find("parts")
    if parts_el is None:
        raise _fail("missing <parts>", file)
    parts: list[str] = []
    for p in parts_el.findall("part"):
        part = (p.text or "").strip()
        if part not in QT_PARTS:
            raise UnknownNameError(f"part in {file or 'gesture'}", part, QT_PARTS)
        if part in parts:
            raise _fail(f"part {part} listed twice", file)
        parts.append(part)
    if not parts:
        raise _fail("<parts> lists no part", file)
    dur_el = root.find("duration")
    if dur_el is None:
        raise _fail("missing <duration>", file)
    duration = _number(dur_el.text, "<duration>", file)
    if duration < 0:
        raise _fail(f"<duration> {duration} is negative", file)
    wp = root.find("waypoints")
    if wp is None:
        raise _fail("missing <waypoints>", file)
    points = wp.findall("point")
    if wp.get("count") is not None:
        count = _number(wp.get("count"), "waypoints count", file)
        if count != len(points):
            raise _fail(f"waypoints count=\"{wp.get('count')}\" but {len(points)} <point> elements "
                        "(truncated file?)", file)
    if len(points) < 2:
        raise _fail(f"{len(points)} point(s) in <waypoints>; a gesture needs at least 2", file)

    MAX_FRAMES.check(len(points), file=file)  # the work bounds, before the work (docs/safety.md)
    MAX_DURATION_S.check(duration, file=file)
    joints = tuple(j for part in QT_PARTS if part in parts for j in QT_PARTS[part])
    index = {j: i for i, j in enumerate(joints)}
    values = np.empty((len(points), len(joints)))
    times: list[int] = []
    for k, pt in enumerate(points, start=1):
        t = _time_ns(pt.get("time"), f"point {k}", file)
        where = f"point {k} (time {t})"
        if times and t <= times[-1]:
            raise _fail(f"{where}: time does not increase (previous point {times[-1]})", file)
        times.append(t)
        seen: set[str] = set()
        for el in pt:
            if el.tag not in _JOINT_PART:
                raise UnknownNameError(f"joint at {file or 'gesture'} {where}", el.tag, QT_JOINT_NAMES)
            if el.tag not in index:
                raise _fail(f"{where}: joint {el.tag} belongs to part {_JOINT_PART[el.tag]}, which <parts> "
                            f"does not list ({', '.join(parts)})", file)
            if el.tag in seen:
                raise _fail(f"{where}: joint {el.tag} given twice", file)
            seen.add(el.tag)
            v = _number(el.text, f"{where}: {el.tag}", file)
            if abs(v) > MAX_ABS_DEG:
                raise _fail(f"{where}: {el.tag} {v:g} is beyond one turn: values must be degrees", file)
            values[k - 1, index[el.tag]] = v
        missing = [j for j in joints if j not in seen]
        if missing:
            raise _fail(f"{where}: no value for {', '.join(missing)} (every point holds every joint of the "
                        "listed parts)", file)
    gaps = np.diff(np.asarray(times, dtype=float)) / 1e9
    check_times(times[0] / 1e9, times[-1] / 1e9, len(times), float(gaps.max()), file=file)
    return Gesture(name=(name_el.text or "").strip(), parts=tuple(parts), duration_s=duration,
                   times_ns=tuple(times), joint_names=joints, readings_deg=values)


def read_gesture(path: str | os.PathLike[str]) -> Gesture:

    p = Path(path)
    data = read_bytes_bounded(p, what="gesture file")  # a regular file within the size bound (docs/safety.md)
    if not data.strip():
        raise InputError("gesture file is empty", file=str(p))
    return parse(data, file=str(p))


# --------------------------------------------------------------------------- to / from JointPath
def to_joint_path(robot: Robot, g: Gesture, *, source: str = "") -> JointPath:
    """The gesture as a motion of all eight joints of ``robot`` (model radians, seconds from 0).

    Readings become model angles through ``robot``'s calibration; joints of unlisted parts
    hold its home value. The motion is marked timed under ``robot``'s servo limits, so
    ``execute``, ``library add`` and exports verify the gesture's own speeds against them.
    """
    profile = robot.profile
    q = np.tile(np.asarray(robot.home, dtype=float), (len(g.times_ns), 1))
    cols = [QT_JOINT_NAMES.index(j) for j in g.joint_names]
    reading = np.radians(g.readings_deg)
    cal = robot.calibration
    q[:, cols] = reading if cal is None else cal.to_model(reading, g.joint_names)
    lim = robot.limits
    span = g.span_s
    diag = {
        "gesture": {"name": g.name, "parts": list(g.parts), "points": len(g.times_ns),
                    "duration_s": g.duration_s, "span_s": span,
                    "duration_mismatch_s": g.duration_s - span, "first_time_ns": g.times_ns[0]},
        "observed_joints": list(g.joint_names),
        "timing": {"method": FORMAT, "interpolation": INTERPOLATION, "robot_profile": profile.describe(),
                   "note": "times from the gesture file; limits are the ones it is checked against"},
        "robot_profile": profile.describe(),
    }
    return JointPath(QT_JOINT_NAMES, g.times_s, q, method=FORMAT, diagnostics=diag, source=source,
                     robot=profile.name, velocity_limits=lim.velocity, acceleration_limits=lim.acceleration)


def load_gesture_motion(robot: Robot, path: str | os.PathLike[str]) -> JointPath:
    """:func:`read_gesture` + :func:`to_joint_path` (what :meth:`JointPath.load` calls for XML)."""
    return to_joint_path(robot, read_gesture(path), source=str(path))


# --------------------------------------------------------------------------- write
def moving_parts(robot: Robot, motion: JointPath, tolerance_deg: float = STILL_TOLERANCE_DEG) -> tuple[str, ...]:
    """Parts with a joint that moves or leaves ``robot``'s home by more than ``tolerance_deg``.

    A part held still away from home is kept too: the gesture player leaves unlisted parts
    where they are, and a reader (ours) puts them at home.
    """
    home = dict(zip(QT_JOINT_NAMES, np.asarray(robot.home, dtype=float)))
    tol = math.radians(tolerance_deg)
    out = []
    for part, joints in QT_PARTS.items():
        q = np.column_stack([motion.column(j) for j in joints])
        h = np.array([home[j] for j in joints])
        if np.ptp(q, axis=0).max() > tol or np.abs(q - h).max() > tol:
            out.append(part)
    return tuple(out) or tuple(QT_PARTS)


def gesture_from_motion(robot: Robot, motion: JointPath, name: str, *, parts: tuple[str, ...] | None = None,
                        start_ns: int | None = None, decimals: int = DECIMALS) -> Gesture:
    """The motion's samples as gesture points for ``robot``: readings (its calibration; deg,
    rounded to ``decimals``, rounded inward where rounding would cross its limits), parts that
    move, ns times from ``start_ns`` (default: now, like the recorder's clock), ``name`` as given
    (see :func:`qualified_name`)."""
    parts = parts or moving_parts(robot, motion)
    joints = tuple(j for part in QT_PARTS if part in parts for j in QT_PARTS[part])
    q = np.column_stack([motion.column(j) for j in joints])
    cal = robot.calibration
    lim = robot.limits.reordered(joints)
    lower, upper = lim.lower, lim.upper
    if cal is not None:
        q, lower, upper = cal.to_robot(q, joints), cal.to_robot(lower, joints), cal.to_robot(upper, joints)
    deg = np.round(np.degrees(q), decimals)
    step = 10.0 ** -decimals
    lo, hi = np.degrees(lower), np.degrees(upper)
    deg = np.where(deg < lo, np.ceil(lo / step - 1e-9) * step, deg)
    deg = np.where(deg > hi, np.floor(hi / step + 1e-9) * step, deg)
    t0 = time.time_ns() if start_ns is None else int(start_ns)
    rel = np.round((motion.times - motion.times[0]) * 1e9).astype(np.int64)
    return Gesture(name=name, parts=tuple(p for p in QT_PARTS if p in parts),
                   duration_s=float(rel[-1]) * 1e-9, times_ns=tuple(int(t0 + r) for r in rel),
                   joint_names=joints, readings_deg=deg, decimals=decimals)


def to_xml(g: Gesture) -> str:
    """The gesture document as real ones are: the declaration, ``<duration>`` and values with
    ``g.decimals`` decimals, joints alphabetical in each point (as the published examples)."""
    root = ET.Element("gesture")
    ET.SubElement(root, "name").text = g.name
    parts = ET.SubElement(root, "parts")
    for p in sorted(g.parts):
        ET.SubElement(parts, "part").text = p
    ET.SubElement(root, "duration").text = f"{g.duration_s:.{DECIMALS}f}"
    wp = ET.SubElement(root, "waypoints", count=str(len(g.times_ns)))
    order = sorted(range(len(g.joint_names)), key=lambda i: g.joint_names[i])
    for t, row in zip(g.times_ns, g.readings_deg):
        pt = ET.SubElement(wp, "point", time=str(int(t)))
        for i in order:
            ET.SubElement(pt, g.joint_names[i]).text = f"{row[i] + 0.0:.{g.decimals}f}"
    ET.indent(root, space="    ")
    return XML_DECLARATION + "\n" + ET.tostring(root, encoding="unicode") + "\n"


def write_gesture(g: Gesture, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    write_atomic(path, to_xml(g))
    return path
