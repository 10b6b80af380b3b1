"""Library storage: entries, names, hashes, crash-safe writes."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from retarget.errors import InputError, RetargetError, UnknownNameError
from retarget.motion.path import JointPath, jsonable, parse_json, write_atomic
from retarget.bounds import read_bytes_bounded
from retarget.checks.verdict import check
from retarget.formats.exports import export
from retarget.skeleton.readers import canonical, load

#: Temporary files older than this (seconds) are leftovers of a crashed write and are removed.
STALE_TEMPORARY_S = 600.0

ENTRY_FORMAT = "retarget.library-entry"
ENTRY_VERSION = 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_TAG = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")
#: Tags per entry at most, and the longest notes kept (characters).
MAX_TAGS = 16
MAX_NOTES = 4000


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


def validate_tags(tags: Any) -> list[str]:
    """Tags as a sorted list without repeats; each 1-32 letters, digits, ``_ -``; at most 16."""
    if isinstance(tags, str):
        tags = [t for t in re.split(r"[,\s]+", tags) if t]
    if not isinstance(tags, (list, tuple)):
        raise InputError("tags must be a list of words")
    out = sorted({str(t) for t in tags})
    bad = [t for t in out if not _TAG.match(t)]
    if bad:
        raise InputError(f"invalid tag {bad[0]!r}: use 1-32 letters, digits, '_' or '-'")
    if len(out) > MAX_TAGS:
        raise InputError(f"at most {MAX_TAGS} tags, got {len(out)}")
    return out


def content_hash(motion: JointPath) -> str:
    """sha256 of the motion's canonical JSON (sorted keys, no whitespace)."""
    text = json.dumps(motion.to_dict(), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _file_hash(raw: bytes) -> str:
    return "sha256:" + hashlib.sha256(raw).hexdigest()


def _read_source(path: str) -> tuple[str, dict[str, Any] | None]:
    """Hash and canonical form of the recording the user named with ``source``.

    Only a regular file within the size bound is opened (a FIFO would hang, a device never
    end); a file that is not a readable recording is refused rather than copied.
    """
    digest = _file_hash(read_bytes_bounded(path, what="source recording"))
    return digest, canonical.to_dict(load(path))


def _os_error(exc: OSError, root: Path) -> RetargetError:
    """One line for a library folder that cannot be written."""
    reason = {errno.EACCES: "is not writable (permission denied)", errno.EPERM: "is not writable (permission denied)",
              errno.EROFS: "is on a read-only file system", errno.ENOSPC: "is on a full disk (no space left)",
              errno.EDQUOT: "is over its disk quota", errno.ENOTDIR: "is not a folder (a file is in the way)",
              errno.EISDIR: "holds a folder where an entry should be"}.get(exc.errno)
    return RetargetError(f"library folder {root} {reason or f'cannot be written ({exc.strerror or exc})'}")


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
        verification: what ``add`` checked under which profile (``profile``, ``problems``,
            ``forced``: stored despite failures with ``--force``, ``notes``, speed ratios).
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
    verification: dict[str, Any] = field(default_factory=dict)

    def source(self):  # noqa: ANN201 - Demonstration | None, imported lazily
        """The stored source demonstration, or None."""
        if self.demonstration is None:
            return None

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
            "demonstration": self.demonstration, "verification": jsonable(self.verification),
        }

    def summary(self) -> dict[str, Any]:
        v = self.verification
        return {"name": self.name, "duration_s": self.motion.duration_s, "method": self.method,
                "robot": self.robot, "created": self.created, "content_hash": self.content_hash,
                "source_demonstration": self.source_demonstration,
                "forced": bool(v.get("forced")),
                "notes": str(self.parameters.get("notes") or ""), "tags": list(self.parameters.get("tags") or []),
                "profile": v.get("profile"), "verdict_ok": v.get("ok"), "verdict_line": v.get("line")}


#: Types of a library entry's top-level fields (checked on load).
_ENTRY_FIELDS: dict[str, type | tuple[type, ...]] = {
    "name": str, "created": str, "source_demonstration": str, "source_hash": str, "method": str,
    "parameters": dict, "robot": str, "content_hash": str, "motion": dict, "demonstration": dict,
    "verification": dict,
}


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

    def add(self, robot: Any, name: str, motion: JointPath, *, method: str | None = None,
            parameters: dict[str, Any] | None = None, source_demonstration: str | None = None,
            source_label: str | None = None, overwrite: bool = False, require_timed: bool = True,
            force: bool = False) -> LibraryEntry:
        """Store ``motion`` under ``name`` once the one verdict for ``robot`` passes.

        The verdict (:func:`retarget.checks.verdict.check`): every QTrobot joint and no other, position
        limits, velocity and acceleration of the samples, clearance >= margin at <= 5 ms along the
        motion and the move from home, all for ``robot`` (a :class:`retarget.robot.Robot`), never under
        limits the motion claims. ``force`` stores a failing motion and records the verdict in the
        entry's ``verification`` (``forced: true``). A recording is copied into the entry only when
        named by ``source_demonstration``; the motion's own ``source`` is kept as text.
        ``source_label``: what the entry (and its copy of the recording) records as the
        recording instead of the path it was read from (the studio's uploads: the user's file
        name, not the server's temporary copy).

        Concurrent adds of one new name store exactly one; the others raise RetargetError.
        """
        target = self._file(name)
        self._check_root()
        if target.exists() and not overwrite:
            raise RetargetError(f"motion {name!r} already exists in {self.root}; remove it or pass --overwrite")
        if require_timed and not motion.is_timed:
            raise InputError(f"motion {name!r} is not timed; run retarget time first")
        digest = demo = None
        recorded = source_demonstration or motion.source or ""
        if source_demonstration:  # first: a bad source fails fast, before the 5 ms check
            digest, demo = _read_source(source_demonstration)
            if source_label is not None:
                demo["source"] = recorded = source_label

        # a gesture file's values are rounded readings: speeds judged robustly to the robot's 0.1 deg
        verdict = check(robot, motion)
        verdict.refuse_unless(force, f"library add of {name!r}")
        verification = {**verdict.as_dict(), "profile": verdict.robot, "forced": not verdict.ok}
        if not verdict.ok:
            motion = verdict.mark(motion)
        timing = motion.diagnostics.get("timing")
        made_by = timing.get("source_method") if isinstance(timing, dict) else None
        entry = LibraryEntry(
            demonstration=demo,
            name=name, motion=motion, source_demonstration=recorded,
            source_hash=digest,
            method=method if method is not None else str(made_by or motion.method),
            parameters=dict(parameters or {}), robot=motion.robot, verification=verification,
            created=datetime.now(timezone.utc).isoformat(timespec="seconds"), content_hash=content_hash(motion),
        )
        self._write(target, json.dumps(entry.to_dict(), indent=1), overwrite=overwrite, name=name)
        self.clean_temporaries(older_than_s=STALE_TEMPORARY_S)
        return entry

    def _check_root(self) -> None:
        """Create the folder if needed; a file in its place or an unwritable one gets one line."""
        if self.root.exists() and not self.root.is_dir():
            raise RetargetError(f"library folder {self.root} is a file, not a folder")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            if not os.access(self.root, os.W_OK | os.X_OK):
                raise PermissionError(errno.EACCES, "permission denied", str(self.root))
        except OSError as exc:
            raise _os_error(exc, self.root) from None

    def _write(self, target: Path, text: str, *, overwrite: bool, name: str) -> None:
        """Write through a temporary file; without ``overwrite``, link it in only if the name is free."""
        try:
            write_atomic(target, text, exclusive=not overwrite)
        except FileExistsError:
            raise RetargetError(f"motion {name!r} was added to {self.root} by someone else meanwhile; "
                                "not stored (remove it or overwrite)") from None
        except OSError as exc:
            raise _os_error(exc, self.root) from None

    def get(self, name: str) -> LibraryEntry:
        """The entry ``name``, validated (schema, motion, content hash)."""
        validate_name(name)
        path = self.root / f"{name}.json"
        if not path.exists():
            raise UnknownNameError("motion", name, self.names() or ["(library is empty)"])
        d = parse_json(read_bytes_bounded(path, what="library entry"), file=str(path))
        if not isinstance(d, dict) or d.get("format") != ENTRY_FORMAT:
            raise InputError(f"not a library entry (expected format {ENTRY_FORMAT!r})", file=str(path))
        for key, kinds in _ENTRY_FIELDS.items():
            if key in d and d[key] is not None and not isinstance(d[key], kinds):
                raise InputError(f"field {key!r} has the wrong type ({type(d[key]).__name__})", file=str(path))
        if not isinstance(d.get("motion"), dict):
            raise InputError("field 'motion' must be an object", file=str(path))
        motion = JointPath.from_dict(d["motion"], file=str(path))
        h = content_hash(motion)
        if h != d.get("content_hash"):
            raise InputError("content hash mismatch: the entry was modified or damaged", file=str(path))
        return LibraryEntry(name=str(d.get("name") or name), motion=motion,
                            source_demonstration=d.get("source_demonstration") or "",
                            source_hash=d.get("source_hash"), method=d.get("method") or "",
                            parameters=d.get("parameters") or {}, robot=d.get("robot") or motion.robot,
                            created=d.get("created") or "", content_hash=h,
                            demonstration=d.get("demonstration"), verification=d.get("verification") or {})

    def list(self) -> list[dict[str, Any]]:
        """Summaries of every readable entry; unreadable ones carry an ``error``."""
        out = []
        for n in self.names():
            try:
                out.append(self.get(n).summary())
            except RetargetError as exc:
                out.append({"name": n, "error": str(exc)})
        return out

    def rename(self, name: str, new_name: str) -> LibraryEntry:
        """Entry ``name`` stored as ``new_name`` (which must be free); the old file goes after the new
        one is written, so a crash leaves at least one of them."""
        import dataclasses

        entry = self.get(name)
        target = self._file(new_name)
        if new_name == name:
            return entry
        if target.exists():
            raise RetargetError(f"motion {new_name!r} already exists in {self.root}; choose another name")
        renamed = dataclasses.replace(entry, name=new_name)
        self._write(target, json.dumps(renamed.to_dict(), indent=1), overwrite=False, name=new_name)
        (self.root / f"{name}.json").unlink()
        return renamed

    def annotate(self, name: str, *, notes: str | None = None, tags: Any = None) -> LibraryEntry:
        """Entry ``name`` with new ``notes`` and/or ``tags`` (kept in its ``parameters``; the motion and
        its content hash are untouched). Tags: up to 16 of 1-32 letters, digits, ``_ -``."""
        import dataclasses

        entry = self.get(name)
        params = dict(entry.parameters)
        if notes is not None:
            params["notes"] = str(notes)[:MAX_NOTES]
        if tags is not None:
            params["tags"] = validate_tags(tags)
        updated = dataclasses.replace(entry, parameters=params)
        self._write(self._file(name), json.dumps(updated.to_dict(), indent=1), overwrite=True, name=name)
        return updated

    def search(self, query: str = "") -> list[dict[str, Any]]:
        """Summaries whose name, notes, tags or source recording contain every word of ``query``
        (case-insensitive); all of them for an empty query."""
        words = str(query).lower().split()
        out = []
        for summary in self.list():
            text = " ".join([summary.get("name", ""), summary.get("notes", ""), " ".join(summary.get("tags", [])),
                             str(summary.get("source_demonstration", ""))]).lower()
            if all(w in text for w in words):
                out.append(summary)
        return out

    def remove(self, name: str) -> None:
        self.get(name)  # raises with the valid names if absent
        (self.root / f"{name}.json").unlink()

    def clean_temporaries(self, older_than_s: float = 0.0) -> int:
        """Delete leftovers of interrupted writes (older than ``older_than_s``: a concurrent
        writer's file is younger); returns how many."""
        n = 0
        now = time.time()
        for p in self.root.glob(".*.tmp") if self.root.is_dir() else []:
            try:
                if now - p.lstat().st_mtime >= older_than_s:
                    p.unlink()
                    n += 1
            except OSError:
                continue
        return n

    def export(self, robot: Any, name: str, fmt: str, path: str | os.PathLike[str], **kwargs: Any) -> Any:
        """Entry ``name`` written by :func:`retarget.formats.exports.export` (judged again for ``robot``):
        its :class:`~retarget.formats.exports.Exported`."""
        return export(robot, self.get(name).motion, fmt, path, **kwargs)
