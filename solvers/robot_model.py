"""Kinematic robot model addressed by joint and frame NAME.

:class:`RobotModel` wraps a Pinocchio model built from a URDF. Joint vectors
are ordered as the caller's ``joint_names`` (radians); each name is mapped to
Pinocchio's ``idx_q``/``idx_v`` explicitly, so the parser's internal joint
order never leaks out. Positions are metres in the root frame of the URDF
(``base_link`` for QTrobot); Jacobians are LOCAL_WORLD_ALIGNED (velocities of
the frame origin expressed in the root frame).

:class:`JointLimits` holds position, velocity and acceleration limits (rad,
rad/s, rad/s^2) loaded from YAML files written in degrees; :class:`Calibration`
holds per-robot zero offsets and measured stops.

Data file formats (all keys lower-case, ``units`` defaults to ``degrees``)::

    # limits file (complete) or override file (partial, merged over the defaults)
    units: degrees            # degrees | radians (position, /s, /s^2 accordingly)
    joints:
      HeadYaw: {lower: -60, upper: 60, velocity: 45, acceleration: 100}

    # calibration file
    units: degrees
    joints:
      HeadYaw: {zero_offset: 1.5, lower: -58.0, upper: 61.0}   # every key optional

A zero offset means ``robot reading = model angle + zero_offset``. Calibration
``lower``/``upper`` are the robot's own readings at the mechanical stops (found
by driving each joint to its stop), so in model angles they become
``reading - zero_offset``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from solvers.derived import Derived
from solvers.errors import DescriptionError, UnknownNameError

_LIMIT_KEYS = ("lower", "upper", "velocity", "acceleration")
_CALIBRATION_KEYS = ("zero_offset", "lower", "upper")
_UNITS = ("degrees", "radians")


# --------------------------------------------------------------------------- YAML helpers


#: Largest limits/calibration/description YAML read (bytes): real ones are a few kB.
_MAX_DESCRIPTION_BYTES = 1_000_000


def _read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping, turning every failure into a DescriptionError naming the file."""
    import yaml

    import stat

    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block, a device never end
            raise DescriptionError(f"{path}: not a regular file")
        if st.st_size > _MAX_DESCRIPTION_BYTES:
            raise DescriptionError(f"{path}: {st.st_size} bytes, more than a description file "
                                   f"({_MAX_DESCRIPTION_BYTES} bytes) can be")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DescriptionError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError:
        raise DescriptionError(f"{path}: not UTF-8 text") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        # position only: the parser's snippet would echo the file's content into the message
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise DescriptionError(f"{path}: not valid YAML{where}") from None
    if data is None:
        raise DescriptionError(f"{path}: file is empty")
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def _names(keys: Any) -> str:
    """A few file keys for a message, shortened (a message must not reproduce a file)."""
    shown = sorted(str(k)[:32] for k in keys)
    return ", ".join(shown[:5]) + (f" and {len(shown) - 5} more" if len(shown) > 5 else "")


def _scale(units: Any, where: str) -> float:
    if units not in _UNITS:
        raise DescriptionError(f"{where}: key 'units' must be one of {', '.join(_UNITS)}, got {str(units)[:32]!r}")
    return math.pi / 180.0 if units == "degrees" else 1.0


def _joint_table(
    data: Mapping[str, Any], where: str, allowed_keys: Sequence[str], valid_joints: Sequence[str] | None
) -> dict[str, dict[str, float]]:
    """Validate ``data['joints']`` as {joint: {key: finite number}} and return it in file units."""
    unknown_top = set(data) - {"units", "joints", "variant", "source", "notes", "robot", "date"}
    if unknown_top:
        raise DescriptionError(
            f"{where}: unknown top-level key(s) {_names(unknown_top)}; "
            "valid: units, joints, variant, source, notes, robot, date"
        )
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise DescriptionError(f"{where}: key 'joints' must be a non-empty mapping of joint name -> values")
    table: dict[str, dict[str, float]] = {}
    for name, entry in joints.items():
        if valid_joints is not None and name not in valid_joints:
            raise DescriptionError(
                f"{where}: joints.{str(name)[:32]}: unknown joint; valid: {', '.join(valid_joints)}"
            )
        if not isinstance(entry, dict):
            raise DescriptionError(f"{where}: joints.{name} must be a mapping of {', '.join(allowed_keys)}")
        row: dict[str, float] = {}
        for key, value in entry.items():
            if key not in allowed_keys:
                raise DescriptionError(
                    f"{where}: joints.{name}.{key}: unknown key; valid: {', '.join(allowed_keys)}"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DescriptionError(f"{where}: joints.{name}.{key} must be a finite number, got {type(value).__name__}")
            row[key] = float(value)
        table[str(name)] = row
    return table


def _frozen(values: Iterable[float]) -> np.ndarray:
    array = np.array(list(values), dtype=float)
    array.setflags(write=False)
    return array


# --------------------------------------------------------------------------- limits


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, in the order of ``names``.

    Attributes:
        names: joint names.
        lower, upper: position limits, rad.
        velocity: maximum |joint velocity|, rad/s.
        acceleration: maximum |joint acceleration|, rad/s^2.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(self.names)
        object.__setattr__(self, "names", names)
        if len(set(names)) != len(names):
            raise DescriptionError(f"joint limits: duplicate joint names in {names}")
        for key in _LIMIT_KEYS:
            array = _frozen(np.asarray(getattr(self, key), dtype=float).ravel())
            if array.shape != (len(names),):
                raise DescriptionError(f"joint limits: '{key}' has {array.size} values for {len(names)} joints")
            object.__setattr__(self, key, array)
        self._validate("joint limits")

    def _validate(self, where: str) -> None:
        for i, name in enumerate(self.names):
            for key in _LIMIT_KEYS:
                if not math.isfinite(getattr(self, key)[i]):
                    raise DescriptionError(f"{where}: joints.{name}.{key} is not finite")
            if not self.lower[i] < self.upper[i]:
                raise DescriptionError(
                    f"{where}: joints.{name}: lower ({math.degrees(self.lower[i]):.3f} deg) must be below "
                    f"upper ({math.degrees(self.upper[i]):.3f} deg)"
                )
            for key in ("velocity", "acceleration"):
                if not getattr(self, key)[i] > 0.0:
                    raise DescriptionError(f"{where}: joints.{name}.{key} must be > 0")

    # ---- construction
    @classmethod
    def from_mapping(
        cls,
        table: Mapping[str, Mapping[str, float]],
        names: Sequence[str] | None = None,
        where: str = "joint limits",
    ) -> JointLimits:
        """Build from {joint: {lower, upper, velocity, acceleration}} in SI units (rad, rad/s, rad/s^2).

        ``where`` (a file name) prefixes any validation error.
        """
        names = tuple(names) if names is not None else tuple(table)
        try:
            rows = {key: [float(table[n][key]) for n in names] for key in _LIMIT_KEYS}
        except KeyError as exc:
            raise DescriptionError(f"{where}: missing value {exc}") from None
        try:
            return cls(names, **rows)
        except DescriptionError as exc:
            message = str(exc)
            if message.startswith("joint limits:"):
                message = where + message[len("joint limits") :]
            raise DescriptionError(message) from None

    @classmethod
    def from_yaml(
        cls,
        path: str | Path,
        overrides: Sequence[str | Path | Mapping[str, Any]] | str | Path | Mapping[str, Any] | None = None,
        names: Sequence[str] | None = None,
    ) -> JointLimits:
        """Load a complete limits file, then merge override files/mappings over it, in order.

        Args:
            path: limits YAML (every joint, every key).
            overrides: one or several partial files (paths) or already-parsed mappings in the
                same format; a later override wins.
            names: joint order of the result (default: the file's order). Must match the file's joints.

        Raises:
            DescriptionError: naming the file and ``joints.<joint>.<key>`` at fault.
        """
        data = _read_yaml(path)
        where = str(path)
        table = _joint_table(data, where, _LIMIT_KEYS, names)
        factor = _scale(data.get("units", "degrees"), where)
        for name, row in table.items():
            missing = [k for k in _LIMIT_KEYS if k not in row]
            if missing:
                raise DescriptionError(f"{where}: joints.{name}: missing key(s) {', '.join(missing)}")
        if names is not None:
            absent = [n for n in names if n not in table]
            if absent:
                raise DescriptionError(f"{where}: missing joint(s) {', '.join(absent)}")
        si = {n: {k: v * factor for k, v in row.items()} for n, row in table.items()}
        limits = cls.from_mapping(si, names, where)
        if overrides is None:
            return limits
        if isinstance(overrides, (str, Path, Mapping)):
            overrides = [overrides]
        for override in overrides:
            limits = limits.merged(override)
        return limits

    def merged(self, override: str | Path | Mapping[str, Any]) -> JointLimits:
        """Return a copy with a partial override (file path or parsed mapping, same format) applied."""
        if isinstance(override, Mapping):
            data, where = dict(override), "limits override"
        else:
            data, where = _read_yaml(override), str(override)
        table = _joint_table(data, where, _LIMIT_KEYS, self.names)
        factor = _scale(data.get("units", "degrees"), where)
        merged = self.as_dict()
        for name, row in table.items():
            merged[name].update({k: v * factor for k, v in row.items()})
        return JointLimits.from_mapping(merged, self.names, where)

    # ---- access
    def as_dict(self) -> dict[str, dict[str, float]]:
        """{joint: {lower, upper, velocity, acceleration}} in SI units."""
        return {
            n: {k: float(getattr(self, k)[i]) for k in _LIMIT_KEYS} for i, n in enumerate(self.names)
        }

    def reordered(self, names: Sequence[str]) -> JointLimits:
        """The same limits in another joint order (every name must be present)."""
        index = {n: i for i, n in enumerate(self.names)}
        for n in names:
            if n not in index:
                raise UnknownNameError("joint", n, self.names)
        idx = [index[n] for n in names]
        return JointLimits(tuple(names), *(getattr(self, k)[idx] for k in _LIMIT_KEYS))

    def clip(self, q: np.ndarray) -> np.ndarray:
        """``q`` (rad, ``names`` order) clipped into [lower, upper]."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def violations(self, q: np.ndarray, tol: float = 1e-9) -> list[str]:
        """Names of the joints of ``q`` outside [lower - tol, upper + tol], or non-finite."""
        q = np.asarray(q, dtype=float)
        bad = ~np.isfinite(q) | (q < self.lower - tol) | (q > self.upper + tol)
        return [n for n, b in zip(self.names, bad) if b]


# --------------------------------------------------------------------------- calibration


#: Largest zero offset a calibration may give a joint, rad (10 deg: an encoder's zero error, not a new range).
MAX_ZERO_OFFSET_RAD = math.radians(10.0)
#: A measured stop may lie this far (rad) outside the variant's range (the rounding of a file in degrees).
STOP_TOLERANCE_RAD = math.radians(0.01)


@dataclass(frozen=True, eq=False)
class Calibration:
    """Per-robot calibration: zero offsets and measured stops.

    ``robot reading = model angle + zero_offset`` (rad). ``lower``/``upper`` are the
    readings at the mechanical stops (NaN where not measured).
    """

    names: tuple[str, ...]
    zero_offset: np.ndarray
    lower_reading: np.ndarray
    upper_reading: np.ndarray
    source: str = "calibration"

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        for key in ("zero_offset", "lower_reading", "upper_reading"):
            array = _frozen(np.asarray(getattr(self, key), dtype=float).ravel())
            if array.shape != (len(self.names),):
                raise DescriptionError(f"{self.source}: '{key}' has {array.size} values for {len(self.names)} joints")
            object.__setattr__(self, key, array)

    @classmethod
    def from_yaml(cls, path: str | Path, names: Sequence[str]) -> Calibration:
        """Load a calibration file; joints it omits get offset 0 and no measured stops."""
        data = _read_yaml(path)
        where = str(path)
        table = _joint_table(data, where, _CALIBRATION_KEYS, names)
        factor = _scale(data.get("units", "degrees"), where)
        offset = [table.get(n, {}).get("zero_offset", 0.0) * factor for n in names]
        lower = [table.get(n, {}).get("lower", math.nan) * factor for n in names]
        upper = [table.get(n, {}).get("upper", math.nan) * factor for n in names]
        for n, lo, hi, off in zip(names, lower, upper, offset):
            if math.isfinite(lo) and math.isfinite(hi) and not lo < hi:
                raise DescriptionError(f"{where}: joints.{n}: lower must be below upper")
            if not abs(off) <= MAX_ZERO_OFFSET_RAD:  # NaN fails too
                raise DescriptionError(f"{where}: joints.{n}: zero_offset {math.degrees(off):g} deg is not within "
                                       f"+-{math.degrees(MAX_ZERO_OFFSET_RAD):g} deg (a calibration corrects an "
                                       "encoder's zero, it does not move the joint's range)")
        return cls(tuple(names), offset, lower, upper, source=where)

    def _order(self, names: Sequence[str] | None) -> np.ndarray:
        if names is None or tuple(names) == self.names:
            return self.zero_offset
        index = {n: i for i, n in enumerate(self.names)}
        out = np.zeros(len(names))
        for j, n in enumerate(names):
            if n in index:
                out[j] = self.zero_offset[index[n]]
        return out

    def to_robot(self, q_model: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
        """Model angles (rad, order ``names`` or this calibration's) -> robot readings (rad).

        Works on a vector (nq,) or a path (T, nq).
        """
        return np.asarray(q_model, dtype=float) + self._order(names)

    def to_model(self, q_robot: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
        """Robot readings (rad) -> model angles (rad); inverse of :meth:`to_robot`."""
        return np.asarray(q_robot, dtype=float) - self._order(names)

    def apply_to_limits(self, limits: JointLimits) -> JointLimits:
        """Replace position limits by the measured stops, converted to model angles.

        A calibration only narrows: a stop (in model angles) outside ``limits``' range, or a zero
        offset beyond :data:`MAX_ZERO_OFFSET_RAD`, raises :class:`DescriptionError` naming the joint
        and the value (a typo such as ``upper: 250`` must not widen what the robot is sent)."""
        merged = limits.as_dict()
        index = {n: i for i, n in enumerate(self.names)}
        for n in limits.names:
            if n not in index:
                continue
            i = index[n]
            lo_v, hi_v = merged[n]["lower"], merged[n]["upper"]
            if not abs(self.zero_offset[i]) <= MAX_ZERO_OFFSET_RAD:
                raise DescriptionError(f"{self.source}: joints.{n}: zero_offset {math.degrees(self.zero_offset[i]):g} "
                                       f"deg is not within +-{math.degrees(MAX_ZERO_OFFSET_RAD):g} deg")
            for key, reading in (("lower", self.lower_reading[i]), ("upper", self.upper_reading[i])):
                if not math.isfinite(reading):
                    continue
                model = float(reading - self.zero_offset[i])
                if not lo_v - STOP_TOLERANCE_RAD <= model <= hi_v + STOP_TOLERANCE_RAD:
                    raise DescriptionError(
                        f"{self.source}: joints.{n}: {key} stop {math.degrees(reading):g} deg (model "
                        f"{math.degrees(model):g} deg) is outside the variant's range [{math.degrees(lo_v):g}, "
                        f"{math.degrees(hi_v):g}] deg; a calibration may only narrow the limits")
                merged[n][key] = min(max(model, lo_v), hi_v)
        return JointLimits.from_mapping(merged, limits.names, self.source)


# --------------------------------------------------------------------------- model


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class RobotModel(Derived):
    """Pinocchio model of a fixed-base robot with revolute joints, addressed by name.

    Args:
        urdf_path: URDF file.
        joint_names: order of every joint vector this object takes and returns
            (default: the URDF document order of its movable joints). Must name
            every movable joint exactly once.
        limits: position/velocity/acceleration limits (default: the URDF position
            limits with unit velocity/acceleration placeholders; see :meth:`with_limits`).

    Raises:
        DescriptionError: unreadable URDF, or joint_names not matching its joints.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        joint_names: Sequence[str] | None = None,
        limits: JointLimits | None = None,
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self.urdf_path = Path(urdf_path)
        if not self.urdf_path.is_file():
            raise DescriptionError(f"{self.urdf_path}: URDF file not found")
        document_order = _urdf_movable_joints(self.urdf_path)
        try:
            self._model = pin.buildModelFromUrdf(str(self.urdf_path))
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise DescriptionError(f"{self.urdf_path}: Pinocchio cannot parse it ({exc})") from exc
        self._data = self._model.createData()

        names = tuple(joint_names) if joint_names is not None else document_order
        pin_joints = [self._model.names[j] for j in range(1, self._model.njoints)]
        if sorted(names) != sorted(pin_joints) or len(set(names)) != len(names):
            raise DescriptionError(
                f"{self.urdf_path}: joint_names {list(names)} must list each movable joint once: {pin_joints}"
            )
        self._joint_names = names
        self._idx_q = np.array([self._model.joints[self._model.getJointId(n)].idx_q for n in names])
        self._idx_v = np.array([self._model.joints[self._model.getJointId(n)].idx_v for n in names])
        for n in names:
            if self._model.joints[self._model.getJointId(n)].nq != 1:
                raise DescriptionError(f"{self.urdf_path}: joint {n} is not a 1-DoF revolute/prismatic joint")

        self._frames: dict[str, int] = {}
        for fid, frame in enumerate(self._model.frames):
            if frame.type == pin.FrameType.BODY:
                self._frames[frame.name] = fid
        if limits is None:
            lower = self._model.lowerPositionLimit[self._idx_q]
            upper = self._model.upperPositionLimit[self._idx_q]
            n = len(names)
            limits = JointLimits(names, lower, upper, np.ones(n), np.ones(n))
        self._limits = limits.reordered(names)
        self._cached_q: np.ndarray | None = None

    # ---- description
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint order of every vector (radians)."""
        return self._joint_names

    @property
    def nq(self) -> int:
        return len(self._joint_names)

    @property
    def limits(self) -> JointLimits:
        return self._limits

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits, rad (joint_names order)."""
        return self._limits.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits, rad (joint_names order)."""
        return self._limits.upper

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Link frames (URDF link names)."""
        return tuple(self._frames)

    @property
    def pinocchio_model(self):  # noqa: ANN201 - pinocchio type
        """The wrapped pinocchio.Model (joint order is Pinocchio's, not ``joint_names``)."""
        return self._model

    def with_limits(self, limits: JointLimits) -> RobotModel:
        """A model sharing this URDF with other limits (matched by joint name)."""
        missing = [n for n in self._joint_names if n not in limits.names]
        if missing:
            raise DescriptionError(f"limits lack joint(s) {', '.join(missing)}")
        clone = object.__new__(RobotModel)
        clone.__dict__.update(self.__dict__)
        clone.forget_derived()  # grids and compiled functions depend on the limits
        clone._data = self._model.createData()
        clone._cached_q = None
        clone._limits = limits.reordered(self._joint_names)
        return clone

    def joint_index(self, name: str) -> int:
        """Position of joint ``name`` in every joint vector."""
        try:
            return self._joint_names.index(name)
        except ValueError:
            raise UnknownNameError("joint", name, self._joint_names) from None

    def frame_id(self, name: str) -> int:
        try:
            return self._frames[name]
        except KeyError:
            raise UnknownNameError("frame", name, self.frame_names) from None

    # ---- limits
    def clip(self, q: np.ndarray) -> np.ndarray:
        """q clipped into [lower, upper] (works on (nq,) or (T, nq))."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True if every joint (of a vector or of every row of a path) is within limits ± tol (rad)."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ---- kinematics
    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ValueError(f"q must have shape ({self.nq},) in order {self._joint_names}, got {q.shape}")
        return q

    def _pin_q(self, q: np.ndarray) -> np.ndarray:
        q_pin = np.zeros(self._model.nq)
        q_pin[self._idx_q] = q
        return q_pin

    def _forward(self, q: np.ndarray) -> None:
        q = self._check_q(q)
        if self._cached_q is not None and np.array_equal(q, self._cached_q):
            return
        pin = self._pin
        q_pin = self._pin_q(q)
        pin.forwardKinematics(self._model, self._data, q_pin)
        pin.updateFramePlacements(self._model, self._data)
        pin.computeJointJacobians(self._model, self._data, q_pin)
        self._cached_q = q.copy()

    def frame_pose(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3, 3) and position (3,) of ``frame`` in the root frame, metres."""
        fid = self.frame_id(frame)
        self._forward(q)
        placement = self._data.oMf[fid]
        return placement.rotation.copy(), placement.translation.copy()

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Position (3,) of ``frame`` in the root frame, metres."""
        fid = self.frame_id(frame)
        self._forward(q)
        return self._data.oMf[fid].translation.copy()

    def positions(self, q: np.ndarray, frames: Sequence[str]) -> np.ndarray:
        """Positions (len(frames), 3) of several frames, metres."""
        ids = [self.frame_id(f) for f in frames]
        self._forward(q)
        return np.array([self._data.oMf[i].translation for i in ids]).reshape(len(ids), 3)

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """(6, nq) Jacobian [linear; angular] of ``frame``'s origin, LOCAL_WORLD_ALIGNED."""
        fid = self.frame_id(frame)
        self._forward(q)
        pin = self._pin
        J = pin.getFrameJacobian(self._model, self._data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J[:, self._idx_v].copy()

    def point_jacobian(self, q: np.ndarray, frame: str, point_world: np.ndarray) -> np.ndarray:
        """(3, nq) linear Jacobian of a point rigidly attached to ``frame``.

        ``point_world`` is the point's current position in the root frame (metres).
        """
        J = self.frame_jacobian(q, frame)
        origin = self._data.oMf[self.frame_id(frame)].translation
        offset = np.asarray(point_world, dtype=float).reshape(3) - origin
        # v_point = v_origin + omega x offset = v_origin - [offset]x omega
        return J[:3] - _skew(offset) @ J[3:]

    def frame_placement(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Homogeneous 4x4 transform of ``frame`` in the root frame."""
        fid = self.frame_id(frame)
        self._forward(q)
        return self._data.oMf[fid].homogeneous.copy()

    def frame_placements(self, q: np.ndarray, frames: Sequence[str]) -> np.ndarray:
        """(len(frames), 4, 4) homogeneous transforms of several frames (one FK)."""
        ids = [self.frame_id(f) for f in frames]
        self._forward(q)
        return np.array([self._data.oMf[i].homogeneous for i in ids]).reshape(len(ids), 4, 4)

    def __repr__(self) -> str:
        return f"RobotModel({str(self.urdf_path)!r}, nq={self.nq})"


def _urdf_movable_joints(path: Path) -> tuple[str, ...]:
    """Movable joints in URDF document order."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise DescriptionError(f"{path}: not a readable URDF ({exc})") from exc
    names = tuple(
        j.get("name", "")
        for j in root.iter("joint")
        if j.get("type") in ("revolute", "continuous", "prismatic")
    )
    if not names:
        raise DescriptionError(f"{path}: no movable joints")
    return names
