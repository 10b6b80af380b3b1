"""QTrobot's ROS message types and the conversions to and from them.

``qt_nuitrack_app/{Skeletons,SkeletonInfo,JointInfo}`` and the
``qt_motors_controller`` services are generated at run time from our own
``.msg``/``.srv`` definitions (written from QTROBOT_FACTS.md §2 and §4) with
genpy, exactly as catkin would, so their md5sums match the robot's. When the
real packages are importable (on the robot) they are used instead.

Units and frames
----------------
* Commands and joint states in QTrobot's standard motor setup are DEGREES;
  everything inside :mod:`retarget` is radians in ``QT_JOINT_NAMES`` order.
* Nuitrack ``JointInfo.real`` is millimetres in the depth sensor frame
  (+x image right, +y up, +z away from the sensor). The performer frame of
  :class:`~retarget.skeleton.demonstration.Demonstration` (x forward, y the
  performer's left, z up, metres) is ``(-z, x, y) / 1000`` for a performer
  facing the sensor (a reflection, because Nuitrack's triad is left-handed).
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.robot import QT_JOINT_NAMES, QT_PARTS
from retarget.skeleton.readers.nuitrack import (
    NUITRACK_JOINT_TYPES,
    NUITRACK_RAW_TO_PERFORMER,
    NUITRACK_TO_CANONICAL,
)
from retarget.backends.ros.env import RosUnavailableError, import_rospy

HERE = Path(__file__).resolve().parent
MSG_DIR = HERE / "msg"
SRV_DIR = HERE / "srv"

# --------------------------------------------------------------------- topics
JOINT_STATE_TOPIC = "/qt_robot/joints/state"
COMMAND_TOPICS: dict[str, str] = {part: f"/qt_robot/{part}_position/command" for part in QT_PARTS}
SKELETONS_TOPIC = "/qt_nuitrack_app/skeletons"
HOME_SERVICE = "/qt_robot/motors/home"
CONTROL_MODE_SERVICE = "/qt_robot/motors/setControlMode"
VELOCITY_SERVICE = "/qt_robot/motors/setVelocity"

#: Name order of ``/qt_robot/joints/state`` as the robot publishes it (we parse by name anyway).
JOINT_STATE_ORDER: tuple[str, ...] = (
    "HeadPitch",
    "HeadYaw",
    "LeftElbowRoll",
    "LeftShoulderPitch",
    "LeftShoulderRoll",
    "RightElbowRoll",
    "RightShoulderPitch",
    "RightShoulderRoll",
)

#: Nuitrack ``JointType`` value -> canonical joint name (from the Nuitrack reader's tables).
NUITRACK_JOINTS: dict[int, str] = {
    t: NUITRACK_TO_CANONICAL[name] for t, name in enumerate(NUITRACK_JOINT_TYPES) if name in NUITRACK_TO_CANONICAL
}
NUITRACK_TYPES: dict[str, int] = {name: t for t, name in NUITRACK_JOINTS.items()}

#: performer = SENSOR_TO_PERFORMER @ sensor (both in the same length unit).
SENSOR_TO_PERFORMER = NUITRACK_RAW_TO_PERFORMER

_GENERATED: dict[str, types.ModuleType] = {}


# ----------------------------------------------------------- code generation
def generate_package(
    package: str,
    msg_dir: Path | None = None,
    srv_dir: Path | None = None,
    *,
    register: bool = True,
) -> dict[str, type]:
    """Python classes for every ``.msg``/``.srv`` of one package, made by genpy.

    Args:
        package: ROS package name (the ``_type`` prefix, e.g. ``"qt_nuitrack_app"``).
        msg_dir: folder of ``<Name>.msg`` files (messages of the same package may
            refer to each other; other packages' types are not supported).
        srv_dir: folder of ``<name>.srv`` files.
        register: install ``<package>.msg`` / ``<package>.srv`` in ``sys.modules``
            (needed by the generated code of nested messages and by rospy tools).

    Returns:
        ``{"Skeletons": class, ...}`` for messages, ``{"home": class, "homeRequest": ...}``
        for services.
    """
    import_rospy()
    import genmsg
    import genmsg.msg_loader
    from genpy.generator import msg_generator, srv_generator

    ctx = genmsg.MsgContext.create_default()
    search = {package: [str(msg_dir)]} if msg_dir is not None else {}
    out: dict[str, type] = {}
    jobs: list[tuple[str, list[Path]]] = []
    if msg_dir is not None:
        jobs.append(("msg", sorted(Path(msg_dir).glob("*.msg"))))
    if srv_dir is not None:
        jobs.append(("srv", sorted(Path(srv_dir).glob("*.srv"))))

    root = sys.modules.get(package) if register else None
    if root is None:
        root = types.ModuleType(package)
        root.__path__ = []  # a package, so "import <package>.msg" works
        if register:
            sys.modules[package] = root
    for kind, files in jobs:
        sub = types.ModuleType(f"{package}.{kind}")
        if register:
            sys.modules[sub.__name__] = sub
            setattr(root, kind, sub)
        for f in files:
            full = f"{package}/{f.stem}"
            if kind == "msg":
                spec = genmsg.msg_loader.load_msg_from_file(ctx, str(f), full)
                code = "\n".join(msg_generator(ctx, spec, search))
                names = [f.stem]
            else:
                spec = genmsg.msg_loader.load_srv_from_file(ctx, str(f), full)
                code = "\n".join(srv_generator(ctx, spec, search))
                names = [f.stem, f"{f.stem}Request", f"{f.stem}Response"]
            mod = types.ModuleType(f"{sub.__name__}._{f.stem}")
            exec(compile(code, f"<genpy {full}>", "exec"), mod.__dict__)  # noqa: S102 - genpy output
            for n in names:
                setattr(sub, n, getattr(mod, n))
                out[n] = getattr(mod, n)
    return out


def _package(package: str, kind: str, msg_dir: Path | None, srv_dir: Path | None) -> types.ModuleType:
    key = f"{package}.{kind}"
    if key in _GENERATED:
        return _GENERATED[key]
    import_rospy()
    try:  # the real, catkin-built package (on the robot)
        mod = importlib.import_module(key)
        if getattr(mod, "__file__", None):
            _GENERATED[key] = mod
            return mod
    except ImportError:
        pass
    generate_package(package, msg_dir, srv_dir)
    _GENERATED[key] = sys.modules[key]
    return _GENERATED[key]


def nuitrack_msgs() -> types.ModuleType:
    """The ``qt_nuitrack_app.msg`` module (``Skeletons``, ``SkeletonInfo``, ``JointInfo``)."""
    return _package("qt_nuitrack_app", "msg", MSG_DIR, None)


def motor_srvs() -> types.ModuleType:
    """The ``qt_motors_controller.srv`` module (``home``, ``set_control_mode``, ``set_velocity``)."""
    return _package("qt_motors_controller", "srv", None, SRV_DIR)


def std_msgs() -> tuple[type, type]:
    """``(Float64MultiArray, JointState)``."""
    import_rospy()
    try:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
    except ImportError as exc:  # pragma: no cover - import_rospy checked these
        raise RosUnavailableError(str(exc)) from None
    return Float64MultiArray, JointState


# ---------------------------------------------------------------- joint data
def part_commands_deg(q: Sequence[float]) -> dict[str, list[float]]:
    """Whole-part command arrays in degrees from ``q`` (radians, ``QT_JOINT_NAMES`` order)."""
    q = np.asarray(q, dtype=float).reshape(len(QT_JOINT_NAMES))
    deg = dict(zip(QT_JOINT_NAMES, np.degrees(q)))
    return {part: [float(deg[j]) for j in joints] for part, joints in QT_PARTS.items()}


def parse_joint_state(
    names: Sequence[str], positions_deg: Sequence[float], *, previous: np.ndarray | None = None
) -> np.ndarray:
    """Radians in ``QT_JOINT_NAMES`` order from a joint state message's names and degrees.

    Parsed by name, never by index. Joints missing from the message keep their
    ``previous`` value (NaN without one).

    Raises:
        InputError: a non-finite position, or names and positions of unequal length.
    """
    if len(names) != len(positions_deg):
        raise InputError(f"joint state has {len(names)} names but {len(positions_deg)} positions")
    out = np.full(len(QT_JOINT_NAMES), np.nan) if previous is None else np.array(previous, dtype=float)
    index = {n: i for i, n in enumerate(QT_JOINT_NAMES)}
    for name, value in zip(names, positions_deg):
        i = index.get(name)
        if i is None:
            continue  # e.g. extra joints on other robot versions
        if not np.isfinite(value):
            raise InputError("non-finite joint state", joint=name)
        out[i] = np.radians(float(value))
    return out


def joint_state_message(q: Sequence[float], stamp: Any = None, velocity: Sequence[float] | None = None) -> Any:
    """A ``sensor_msgs/JointState`` as the robot publishes it (degrees, robot name order)."""
    _, JointState = std_msgs()
    q = np.asarray(q, dtype=float)
    msg = JointState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.name = list(JOINT_STATE_ORDER)
    deg = dict(zip(QT_JOINT_NAMES, np.degrees(q)))
    msg.position = [float(deg[n]) for n in JOINT_STATE_ORDER]
    if velocity is not None:
        vdeg = dict(zip(QT_JOINT_NAMES, np.degrees(np.asarray(velocity, dtype=float))))
        msg.velocity = [float(vdeg[n]) for n in JOINT_STATE_ORDER]
    msg.effort = [0.0] * len(JOINT_STATE_ORDER)
    return msg


# ------------------------------------------------------------------ skeletons
def skeleton_message(
    positions_m: np.ndarray,
    joint_names: Sequence[str],
    *,
    valid: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    person_id: int = 1,
) -> Any:
    """A ``qt_nuitrack_app/Skeletons`` with one person from performer-frame metres.

    Joints without a Nuitrack type, or not ``valid``, are left out; ``confidence``
    defaults to 1 (Nuitrack reports 0 for untracked joints).
    """
    m = nuitrack_msgs()
    positions_m = np.asarray(positions_m, dtype=float)
    sensor_mm = positions_m @ SENSOR_TO_PERFORMER * 1000.0  # inverse of an orthogonal map = transpose
    info = m.SkeletonInfo(id=int(person_id), joints=[])
    for j, name in enumerate(joint_names):
        if name == "collar":  # Nuitrack has no centre collar: both its collars sit at the neck base
            types_ = [NUITRACK_TYPES[s] for s in ("left_collar", "right_collar") if s not in joint_names]
        else:
            types_ = [NUITRACK_TYPES[name]] if name in NUITRACK_TYPES else []
        if not types_ or (valid is not None and not valid[j]) or not np.all(np.isfinite(sensor_mm[j])):
            continue
        c = 1.0 if confidence is None else float(confidence[j])
        for t in types_:
            info.joints.append(
                m.JointInfo(
                    type=t,
                    confidence=c,
                    real=[float(v) for v in sensor_mm[j]],
                    projection=[0.0, 0.0, float(sensor_mm[j, 2])],
                    orientation=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                )
            )
    return m.Skeletons(skeletons=[info])


class SkeletonFrame:
    """One person's joints from one ``Skeletons`` message, performer frame, metres.

    Attributes:
        person_id: Nuitrack's id of the person.
        positions: ``(joints, 3)`` metres in the order of ``joint_names``
            (NaN for joints the message lacks).
        joint_names: canonical names.
        confidence: ``(joints,)`` in [0, 1] (0 where missing).
    """

    __slots__ = ("person_id", "positions", "joint_names", "confidence")

    def __init__(self, person_id: int, positions: np.ndarray, joint_names: tuple[str, ...], confidence: np.ndarray):
        self.person_id = person_id
        self.positions = positions
        self.joint_names = joint_names
        self.confidence = confidence

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.positions).all(axis=1) & (self.confidence > 0)


def skeleton_frames(
    msg: Any, joint_names: Iterable[str] = tuple(NUITRACK_JOINTS.values())
) -> list[SkeletonFrame]:
    """Every person in a ``Skeletons`` message, converted to the performer frame in metres.

    Raises:
        InputError: a joint whose ``real`` does not have 3 values.
    """
    names = tuple(joint_names)
    col = {n: i for i, n in enumerate(names)}
    frames = []
    for person in msg.skeletons:
        pos = np.full((len(names), 3), np.nan)
        conf = np.zeros(len(names))
        collars: list[tuple[np.ndarray, float]] = []
        for joint in person.joints:
            name = NUITRACK_JOINTS.get(int(joint.type))
            if name is None:
                continue
            real = np.asarray(joint.real, dtype=float)
            if real.shape != (3,):
                raise InputError(f"JointInfo.real has {real.size} values, expected 3", joint=name)
            p = SENSOR_TO_PERFORMER @ real / 1000.0
            if name in ("left_collar", "right_collar") and joint.confidence > 0:
                collars.append((p, float(joint.confidence)))
            if name in col:
                pos[col[name]] = p
                conf[col[name]] = float(joint.confidence)
        if "collar" in col and collars:  # the centre collar is the mean of Nuitrack's two
            pos[col["collar"]] = np.mean([p for p, _ in collars], axis=0)
            conf[col["collar"]] = min(c for _, c in collars)
        frames.append(SkeletonFrame(int(person.id), pos, names, conf))
    return frames


def performer_from_sensor_mm(points_mm: np.ndarray) -> np.ndarray:
    """Nuitrack sensor-frame millimetres ``(..., 3)`` -> performer-frame metres."""
    return np.asarray(points_mm, dtype=float) @ SENSOR_TO_PERFORMER.T / 1000.0


def require_joints(frame: SkeletonFrame, needed: Iterable[str]) -> None:
    """Raise :class:`InputError` naming the first needed joint the frame lacks."""
    ok = dict(zip(frame.joint_names, frame.valid))
    for name in needed:
        if not ok.get(name, False):
            raise InputError("joint missing from the skeleton message", joint=name)


class PartPublishers:
    """One publisher per command part (queue 10), with what every command wire reports: the topics
    no one subscribes to yet (:meth:`missing`) and the last command put on the wire (:meth:`last`,
    robot readings). A wire subclasses it and sets ``_last`` in its ``send_raw``."""

    def __init__(self, rospy: Any, message_type: type, topics: Mapping[str, str]) -> None:
        # queue 10, not 1: a busy publisher thread must not drop a command (the robot would see two
        # ticks' step in one message: a speed the gate never sent)
        self._pubs = {part: rospy.Publisher(topic, message_type, queue_size=10) for part, topic in topics.items()}
        self.names = [p.name for p in self._pubs.values()]
        self._last: np.ndarray | None = None

    def missing(self) -> list[str]:
        return [p.name for p in self._pubs.values() if p.get_num_connections() == 0]

    def last(self) -> np.ndarray | None:
        return None if self._last is None else self._last.copy()

    def unregister(self) -> None:
        for p in self._pubs.values():
            p.unregister()


__all__ = [
    "COMMAND_TOPICS",
    "PartPublishers",
    "JOINT_STATE_ORDER",
    "JOINT_STATE_TOPIC",
    "NUITRACK_JOINTS",
    "SKELETONS_TOPIC",
    "SkeletonFrame",
    "generate_package",
    "joint_state_message",
    "motor_srvs",
    "nuitrack_msgs",
    "parse_joint_state",
    "part_commands_deg",
    "performer_from_sensor_mm",
    "skeleton_frames",
    "skeleton_message",
]
