"""Robot motions in joint space: :class:`JointPath` and its JSON file format.

A motion file is one JSON object::

    {"format": "retarget.motion", "version": 1,
     "joint_names": [...8 names...], "times": [s...], "positions": [[rad x 8]...],
     "method": "linear", "source": "path/to/recording", "robot": "qtrobot-v1",
     "diagnostics": {...},
     # present once timed (see retarget time):
     "velocity_limits": [rad/s x 8], "acceleration_limits": [rad/s^2 x 8]}

Positions are radians in ``joint_names`` order; times are seconds from 0.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError

from retarget.motion.schema import MAX_ABS_POSITION_RAD, MOTION_FORMAT, MOTION_VERSION, validate_motion_dict

__all__ = ["MAX_ABS_POSITION_RAD", "MOTION_FORMAT", "MOTION_VERSION", "JointPath", "jsonable", "load_robot_motion",
           "parse_json", "write_atomic"]


@dataclass(frozen=True)
class JointPath:
    """A sequence of robot joint configurations.

    Attributes:
        joint_names: robot joint names, the column order of ``positions``.
        times: ``(frames,)`` seconds from the start.
        positions: ``(frames, joints)`` radians.
        method: how it was made (``"linear"``, ``"optimised"``, ``"timed"``...).
        diagnostics: per-method facts (clipped values, solve status per frame...),
            JSON-serialisable.
        source: recording the motion came from ("" if none).
        robot: name of the robot the motion was made for, e.g. ``"qtrobot-v2"`` (a record:
            what a Robot writes is stamped with its name; files without the key are V1).
        velocity_limits / acceleration_limits: per joint (rad/s, rad/s^2) the
            motion was timed under, or None if it has not been timed.
        labels: per-frame labels (e.g. key poses), or None.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    method: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    robot: str = "qtrobot-v1"  # a record; what a Robot writes is stamped with its name (Robot.stamp)
    velocity_limits: np.ndarray | None = None
    acceleration_limits: np.ndarray | None = None
    labels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.positions, dtype=float)
        if q.ndim != 2 or q.shape[1] != len(self.joint_names):
            raise ValueError(f"positions must be (frames, {len(self.joint_names)}), got {q.shape}")
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "positions", q)
        object.__setattr__(self, "times", np.asarray(self.times, dtype=float).reshape(q.shape[0]))
        for name in ("velocity_limits", "acceleration_limits"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, np.asarray(v, dtype=float).reshape(q.shape[1]))

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.n_frames > 1 else 0.0

    @property
    def is_timed(self) -> bool:
        return self.velocity_limits is not None and self.acceleration_limits is not None

    def index(self, joint: str) -> int:
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise UnknownNameError("joint", joint, self.joint_names) from None

    def column(self, joint: str) -> np.ndarray:
        return self.positions[:, self.index(joint)]

    def replace(self, **changes: Any) -> "JointPath":
        return dataclasses.replace(self, **changes)

    def reordered(self, joint_names: tuple[str, ...] | list[str]) -> "JointPath":
        """The same motion with columns in another joint order."""
        cols = [self.index(n) for n in joint_names]
        pick = (lambda v: None if v is None else v[cols])
        return self.replace(
            joint_names=tuple(joint_names),
            positions=self.positions[:, cols],
            velocity_limits=pick(self.velocity_limits),
            acceleration_limits=pick(self.acceleration_limits),
        )

    # ------------------------------------------------------------------ JSON
    def to_dict(self, *, array_keys: tuple[str, ...] = ("times", "positions")) -> dict[str, Any]:
        """The file's fields (``array_keys``: the sample arrays to include, as lists)."""
        d: dict[str, Any] = {
            "format": MOTION_FORMAT,
            "version": MOTION_VERSION,
            "joint_names": list(self.joint_names),
            **({"times": self.times.tolist()} if "times" in array_keys else {}),
            **({"positions": self.positions.tolist()} if "positions" in array_keys else {}),
            "method": self.method,
            "source": self.source,
            "robot": self.robot,
            "diagnostics": jsonable(self.diagnostics),
        }
        if self.velocity_limits is not None:
            d["velocity_limits"] = self.velocity_limits.tolist()
        if self.acceleration_limits is not None:
            d["acceleration_limits"] = self.acceleration_limits.tolist()
        if self.labels is not None:
            d["labels"] = list(self.labels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], *, file: str | None = None) -> "JointPath":
        """A motion from its parsed JSON, validated field by field (see :func:`validate_motion_dict`)."""
        v = validate_motion_dict(d, file=file)
        return cls(
            joint_names=v["joint_names"],
            times=v["times"],
            positions=v["positions"],
            method=v["method"],
            diagnostics=v["diagnostics"],
            source=v["source"],
            robot=v["robot"],
            velocity_limits=v["velocity_limits"],
            acceleration_limits=v["acceleration_limits"],
            labels=v["labels"],
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically (temporary file, then rename) and return the path.

        The text is ``json.dumps(self.to_dict(), indent=1)``, written in pieces
        (:func:`_json_pieces`): a 10^5-frame motion timed at 5 ms is ~1.5 M samples, whose
        text and Python lists at once took ~2.7 GB.
        """
        path = Path(path)
        write_atomic(path, _json_pieces(self))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str], robot: Any = None) -> "JointPath":
        """Read a motion file: a regular file within the size bound, JSON, validated on load.

        A QTrobot gesture XML is read for ``robot`` (a :class:`retarget.robot.Robot`: its
        calibration turns readings into model angles, its home fills unlisted parts).

        Raises:
            InputError: one line naming the file and the field (and frame/joint) at fault.
        """
        path = Path(path)
        from retarget.bounds import read_bytes_bounded

        raw = read_bytes_bounded(path, what="motion file")
        if not raw.strip():
            raise InputError("motion file is empty", file=str(path))
        if raw.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"<"):  # QTrobot gesture XML (retarget.formats.qtrobot_gesture)
            from retarget.formats.qtrobot_gesture import load_gesture_motion

            if robot is None:  # its readings mean model angles only under one robot's calibration
                raise InputError("a QTrobot gesture XML is read for a chosen robot (its calibration and home): "
                                 "pass robot=", file=str(path))
            return load_gesture_motion(robot, path)
        d = parse_json(raw, file=str(path))
        return cls.from_dict(d, file=str(path))


def parse_json(raw: bytes | str, *, file: str | None = None) -> Any:
    """JSON text -> Python, with one-line errors (bad UTF-8, syntax, nesting beyond the bound)."""
    from retarget.bounds import MAX_JSON_DEPTH, json_depth

    try:
        text = raw.decode("utf-8") if isinstance(raw, bytes) else raw
        d = json.loads(text)
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", file=file) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON ({exc.msg})", file=file, line=exc.lineno) from None
    except RecursionError:
        raise InputError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels", file=file) from None
    if json_depth(d) > MAX_JSON_DEPTH:
        raise InputError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels", file=file)
    return d


def load_robot_motion(file: str | os.PathLike[str], joint_names: tuple[str, ...] | None = None, *,
                      robot: Any = None) -> JointPath:
    """:meth:`JointPath.load` and check the motion has every robot joint (consumers reorder by name).

    Args:
        file: motion JSON (or gesture XML, read for ``robot``).
        joint_names: the joints required (default ``retarget.robot.QT_JOINT_NAMES``).

    Raises:
        InputError: unreadable file, or a robot joint the motion lacks; the message names the
            file and the first missing joint, and lists the joints the file has instead.
    """
    if joint_names is None:
        from retarget.robot import QT_JOINT_NAMES as joint_names
    path = JointPath.load(file, robot)
    missing = [n for n in joint_names if n not in path.joint_names]
    if missing:
        raise InputError(f"motion lacks QTrobot joint(s) {', '.join(missing)}; its joints: "
                         f"{', '.join(path.joint_names)}", file=str(file), joint=missing[0])
    return path


#: Samples per piece of a motion file's ``times`` / ``positions`` text (:func:`_json_pieces`).
JSON_CHUNK_ROWS = 8192


def _json_pieces(m: "JointPath") -> Iterator[str]:
    """The text of ``json.dumps(m.to_dict(), indent=1)``, in pieces: the samples
    :data:`JSON_CHUNK_ROWS` rows at a time (each piece the same text the whole list gives:
    one value per line, one level deeper than a top-level value)."""
    big = {"times": m.times, "positions": m.positions}
    d: dict[str, Any] = {}
    for k, v in m.to_dict(array_keys=()).items():  # the arrays marked where to_dict puts them
        d[k] = v
        if k == "joint_names":
            d.update({name: f"\x00{name}\x00" for name in big})
    marks = {json.dumps(f"\x00{name}\x00"): name for name in big}
    for piece in _indent_pieces(d, 0):
        mark = next((e for e in marks if piece.endswith(e)), None) if piece.endswith('000"') else None
        if mark is None:
            yield piece
            continue
        yield piece[:-len(mark)]
        key = marks[mark]
        arr = big[key]
        if arr.shape[0] == 0:
            yield "[]"
            continue
        for lo in range(0, arr.shape[0], JSON_CHUNK_ROWS):
            chunk = arr[lo:lo + JSON_CHUNK_ROWS]
            yield ("[" if lo == 0 else ",") + _indented_rows(chunk)
        yield "\n ]"


#: json's own string escaping (ASCII, as ``json.dumps`` writes by default; the C version)
_encode_str = json.encoder.encode_basestring_ascii


def _scalar_json(x: Any) -> str:
    """One JSON scalar exactly as :mod:`json`'s encoder writes it (``allow_nan``: NaN, Infinity)."""
    if isinstance(x, str):
        return _encode_str(x)
    if x is None:
        return "null"
    if isinstance(x, (list, tuple, dict)):  # empty (see _flat)
        return "{}" if isinstance(x, dict) else "[]"
    if x is True:
        return "true"
    if x is False:
        return "false"
    if isinstance(x, int):
        return int.__repr__(x)
    if isinstance(x, float):
        if x != x:
            return "NaN"
        if x in (float("inf"), float("-inf")):
            return "Infinity" if x > 0 else "-Infinity"
        return float.__repr__(x)
    raise TypeError(f"Object of type {type(x).__name__} is not JSON serializable")


def _flat(x: Any) -> bool:
    """A scalar or an empty container: written on one line, inside its parent's piece."""
    return not isinstance(x, (dict, list, tuple)) or not x


def _indent_pieces(x: Any, level: int) -> Iterator[str]:
    """The text of ``json.dumps(x, indent=1)`` at nesting ``level``, as few pieces as the
    structure allows: a container of scalars is one piece (the standard encoder yields
    every separator and value apart, and its generators were most of the time to write a
    motion's per-frame diagnostics). Byte-identical to the standard encoder (tested)."""
    if isinstance(x, dict):
        if not x:
            yield "{}"
            return
        pad = "\n" + " " * (level + 1)
        keys = [k if isinstance(k, str) else _key_json(k) for k in x]
        if all(_flat(v) for v in x.values()):
            yield "{" + ",".join(pad + _encode_str(k) + ": " + _scalar_json(v) for k, v in zip(keys, x.values())) \
                + "\n" + " " * level + "}"
            return
        yield "{"
        for i, (k, v) in enumerate(zip(keys, x.values())):
            yield ("," if i else "") + pad + _encode_str(k) + ": "
            yield from _indent_pieces(v, level + 1)
        yield "\n" + " " * level + "}"
    elif isinstance(x, (list, tuple)):
        if not x:
            yield "[]"
            return
        pad = "\n" + " " * (level + 1)
        if all(_flat(v) for v in x):
            yield "[" + ",".join(pad + _scalar_json(v) for v in x) + "\n" + " " * level + "]"
            return
        yield "["
        for i, v in enumerate(x):
            yield "," + pad if i else pad
            yield from _indent_pieces(v, level + 1)
        yield "\n" + " " * level + "]"
    else:
        yield _scalar_json(x)


def _key_json(k: Any) -> str:
    """A non-string dict key as :mod:`json` turns it into a string (numbers, booleans, None)."""
    if isinstance(k, bool) or k is None:
        return {True: "true", False: "false", None: "null"}[k]
    if isinstance(k, (int, float)):
        return _scalar_json(k)
    raise TypeError(f"keys must be str, int, float, bool or None, not {type(k).__name__}")


def _indented_rows(chunk: np.ndarray) -> str:
    """``chunk``'s rows as ``json.dumps(whole array, indent=1)`` writes them inside a top-level
    object, without the brackets: finite floats are written by ``float.__repr__`` as the encoder
    does, joined here directly (the encoder's generic per-value path was ~0.2 s of each demo motion)."""
    if not np.all(np.isfinite(chunk)) or chunk.dtype.kind != "f":  # NaN / ints: the encoder's own spelling
        return json.dumps(chunk.tolist(), indent=1).replace("\n", "\n ")[1:-3]
    if chunk.ndim == 1:
        return "\n  " + ",\n  ".join(map(float.__repr__, chunk.tolist()))
    return ",".join("\n  [\n   " + ",\n   ".join(map(float.__repr__, row)) + "\n  ]" for row in chunk.tolist())


def write_atomic(path: Path, text: str | Iterable[str], *, exclusive: bool = False) -> None:
    """Write ``text`` (or its pieces, in order) to ``path`` so that a crash leaves either the old or the new file.

    With ``exclusive`` the new file is hard-linked to ``path``, which fails with
    :class:`FileExistsError` if ``path`` exists (also when another process took it meanwhile).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates 0600; give the file the permissions an ordinary open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "w") as fh:
            for piece in ((text,) if isinstance(text, str) else text):
                fh.write(piece)
            fh.flush()
            os.fsync(fh.fileno())
        if exclusive:
            os.link(tmp, path)
            Path(tmp).unlink()
        else:
            os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays and NaN/inf inside nested containers for JSON."""
    kind = type(x)
    if kind is str or kind is int or kind is bool or x is None:  # most leaves (diagnostics per frame)
        return x
    if kind is float:
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


#: former private name, kept for code written against it
_jsonable = jsonable
