"""Library storage: entries, names, hashes, crash-safe writes."""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from retarget.errors import InputError, RetargetError, UnknownNameError, VerificationError
from retarget.motion import JointPath, jsonable, write_atomic

ENTRY_FORMAT = "retarget.library-entry"
ENTRY_VERSION = 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def default_library_dir() -> Path:
    """``$RETARGET_LIBRARY``, else ``$XDG_DATA_HOME/retarget/library``, else ``~/.local/share/retarget/library``."""
    env = os.environ.get("RETARGET_LIBRARY")
    if env:
        return Path(env).expanduser()
    data = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data).expanduser() / "retarget" / "library"


def validate_name(name: str) -> str:
    """A motion name: 1-64 letters, digits, ``_ . -``, starting with a letter or digit."""
    if not isinstance(name, str) or not _NAME.match(name) or name.endswith(".tmp"):
        raise InputError(f"invalid motion name {name!r}: use 1-64 letters, digits, '_', '.', '-' "
                         "starting with a letter or digit")
    return name


def content_hash(motion: JointPath) -> str:
    """sha256 of the motion's canonical JSON (sorted keys, no whitespace)."""
    text = json.dumps(motion.to_dict(), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _file_hash(path: str) -> str | None:
    try:
        return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _read_demonstration(path: str | None) -> dict[str, Any] | None:
    """The recording at ``path`` in canonical form, or None if there is none or it can't be read."""
    if not path or not Path(path).is_file():
        return None
    from retarget.skeleton.readers import canonical, load

    try:
        return canonical.to_dict(load(path))
    except RetargetError:
        return None


@dataclass(frozen=True)
class LibraryEntry:
    """One stored motion.

    Attributes:
        name: library name.
        motion: the timed trajectory.
        source_demonstration: path of the recording it came from ("" if none) and,
            in ``source_hash``, that file's sha256 when it was added.
        demonstration: the recording itself in the canonical skeleton format (as read,
            before cleaning), so the entry stays complete when the file moves; None if
            the recording could not be read when the motion was added.
        method / parameters: how the motion was made.
        robot: robot variant; limits are in ``motion.velocity_limits`` etc.
        created: ISO 8601 UTC time of ``add``.
        content_hash: :func:`content_hash` of ``motion``.
    """

    name: str
    motion: JointPath
    source_demonstration: str = ""
    source_hash: str | None = None
    method: str = ""
    parameters: dict[str, Any] = field(default_factory=dict)
    robot: str = "qtrobot-v1"
    created: str = ""
    content_hash: str = ""
    demonstration: dict[str, Any] | None = None

    def source(self):  # noqa: ANN201 - Demonstration | None, imported lazily
        """The stored source demonstration, or None."""
        if self.demonstration is None:
            return None
        from retarget.skeleton.readers import canonical

        return canonical.from_dict(self.demonstration, file=f"library entry {self.name}")

    def to_dict(self) -> dict[str, Any]:
        m = self.motion
        return {
            "format": ENTRY_FORMAT, "version": ENTRY_VERSION, "name": self.name, "created": self.created,
            "source_demonstration": self.source_demonstration, "source_hash": self.source_hash,
            "method": self.method, "parameters": jsonable(self.parameters), "robot": self.robot,
            "limits": {"joint_names": list(m.joint_names),
                       "velocity": None if m.velocity_limits is None else m.velocity_limits.tolist(),
                       "acceleration": None if m.acceleration_limits is None else m.acceleration_limits.tolist()},
            "duration_s": m.duration_s, "content_hash": self.content_hash, "motion": m.to_dict(),
            "demonstration": self.demonstration,
        }

    def summary(self) -> dict[str, Any]:
        return {"name": self.name, "duration_s": self.motion.duration_s, "method": self.method,
                "robot": self.robot, "created": self.created, "content_hash": self.content_hash,
                "source_demonstration": self.source_demonstration}


class Library:
    """A folder of ``<name>.json`` entries.

    ``add`` writes to a temporary file in the same folder and renames it over
    the target, so a crash mid-write leaves the previous state; stray
    temporary files are ignored (and removed by :meth:`clean_temporaries`).
    """

    def __init__(self, root: str | os.PathLike[str] | None = None) -> None:
        self.root = Path(root) if root is not None else default_library_dir()

    def _file(self, name: str) -> Path:
        return self.root / f"{validate_name(name)}.json"

    def names(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.stem for p in self.root.glob("*.json") if not p.name.startswith(".") and _NAME.match(p.stem))

    def __contains__(self, name: str) -> bool:
        return name in self.names()

    def add(self, name: str, motion: JointPath, *, method: str | None = None,
            parameters: dict[str, Any] | None = None, source_demonstration: str | None = None,
            overwrite: bool = False, require_timed: bool = True) -> LibraryEntry:
        """Store ``motion`` under ``name``; it must be timed and pass its limit check."""
        target = self._file(name)
        if target.exists() and not overwrite:
            raise RetargetError(f"motion {name!r} already exists in {self.root}; remove it or pass --overwrite")
        if require_timed:
            if not motion.is_timed:
                raise InputError(f"motion {name!r} is not timed; run retarget time first")
            vel, acc = motion.velocity_limits, motion.acceleration_limits
            from solvers.timing import verify_samples

            chk = verify_samples(motion.times, motion.positions, vel, acc)
            if not chk.ok:
                from retarget.timing import verify_motion

                try:  # the message also says how far outside the profile's position limits it goes
                    chk = verify_motion(motion)
                except Exception:  # noqa: BLE001 - no profile limits: the stored-limit check alone
                    pass
                raise VerificationError(f"motion {name!r} exceeds its limits: {chk.describe(motion.joint_names)}")
        src = source_demonstration if source_demonstration is not None else motion.source
        entry = LibraryEntry(
            demonstration=_read_demonstration(src),
            name=name, motion=motion, source_demonstration=src or "",
            source_hash=_file_hash(src) if src else None,
            method=method if method is not None else str(motion.diagnostics.get("timing", {}).get("source_method", motion.method)),
            parameters=dict(parameters or {}), robot=motion.robot,
            created=datetime.now(timezone.utc).isoformat(timespec="seconds"), content_hash=content_hash(motion),
        )
        write_atomic(target, json.dumps(entry.to_dict(), indent=1))
        return entry

    def get(self, name: str) -> LibraryEntry:
        validate_name(name)
        path = self.root / f"{name}.json"
        if not path.exists():
            raise UnknownNameError("motion", name, self.names() or ["(library is empty)"])
        try:
            d = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"corrupt library entry ({exc.msg})", file=str(path), line=exc.lineno) from None
        if not isinstance(d, dict) or d.get("format") != ENTRY_FORMAT:
            raise InputError(f"not a library entry (expected format {ENTRY_FORMAT!r})", file=str(path))
        motion = JointPath.from_dict(d.get("motion"), file=str(path))
        h = content_hash(motion)
        if h != d.get("content_hash"):
            raise InputError("content hash mismatch: the entry was modified or damaged", file=str(path))
        return LibraryEntry(name=d["name"], motion=motion, source_demonstration=d.get("source_demonstration", ""),
                            source_hash=d.get("source_hash"), method=d.get("method", ""),
                            parameters=d.get("parameters", {}), robot=d.get("robot", motion.robot),
                            created=d.get("created", ""), content_hash=h,
                            demonstration=d.get("demonstration"))

    def list(self) -> list[dict[str, Any]]:
        """Summaries of every readable entry; unreadable ones carry an ``error``."""
        out = []
        for n in self.names():
            try:
                out.append(self.get(n).summary())
            except RetargetError as exc:
                out.append({"name": n, "error": str(exc)})
        return out

    def remove(self, name: str) -> None:
        self.get(name)  # raises with the valid names if absent
        (self.root / f"{name}.json").unlink()

    def clean_temporaries(self) -> int:
        """Delete leftovers of interrupted writes; returns how many."""
        n = 0
        for p in self.root.glob(".*.tmp") if self.root.is_dir() else []:
            p.unlink(missing_ok=True)
            n += 1
        return n

    def export(self, name: str, fmt: str, path: str | os.PathLike[str], **kwargs: Any) -> Path:
        from retarget.exports import export

        return export(self.get(name).motion, fmt, path, **kwargs)
