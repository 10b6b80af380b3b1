"""Sessions that survive a reload or a server restart: each tab's work autosaved as JSON.

One file ``<session id>.json`` per session in the state folder (default
``$XDG_STATE_HOME/retarget/studio-sessions``): the recording it works on (the cleaned
performer in the canonical skeleton format, with where it came from), the mapped motions and
their evaluations, and the history of working motions (motion JSON, label, check, timing),
so that undo/redo and the view come back as they were. Scenes are rebuilt on demand.

Bounded: at most :data:`MAX_SAVED_HISTORY` history states per file, and the folder keeps the
:data:`MAX_SESSIONS_KEPT` most recently saved sessions within :data:`MAX_FOLDER_BYTES` (the
oldest files are removed first). A file that cannot be read back is ignored (a new session
starts), never trusted beyond what the readers validate.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from retarget.errors import InputError, RetargetError
from retarget.motion.path import JointPath, jsonable, write_atomic
from retarget.bounds import read_bytes_bounded
from retarget.skeleton.readers import canonical

#: History states written per session (the newest; undo goes at most this far back after a restore).
MAX_SAVED_HISTORY = 30
#: Sessions kept in the folder, and their total size, bytes.
MAX_SESSIONS_KEPT = 64
MAX_FOLDER_BYTES = 256 * 1024 * 1024
SNAPSHOT_FORMAT = "retarget.studio-session"
_SID = re.compile(r"^[0-9a-f]{16}$")


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/retarget/studio-sessions`` (default ``~/.local/state/...``)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base).expanduser() / "retarget" / "studio-sessions"


def valid_session_id(sid: str) -> bool:
    """Session ids are 16 hex digits (what :class:`~retarget.studio.session.Session` makes)."""
    return isinstance(sid, str) and bool(_SID.match(sid))


class SessionStore:
    """Reads and writes session snapshots in one folder (bounded, oldest dropped first)."""

    def __init__(self, folder: str | os.PathLike[str], *, max_sessions: int = MAX_SESSIONS_KEPT,
                 max_bytes: int = MAX_FOLDER_BYTES) -> None:
        self.folder = Path(folder)
        self.max_sessions, self.max_bytes = max_sessions, max_bytes

    def path(self, sid: str) -> Path:
        if not valid_session_id(sid):
            raise InputError(f"invalid session id {sid!r}")
        return self.folder / f"{sid}.json"

    def files_dir(self, sid: str) -> Path:
        """Where a session keeps its uploads (survives with the snapshot)."""
        return self.folder / f"{self.path(sid).stem}.files"

    def save(self, session: Any) -> Path:
        """Write ``session``'s snapshot atomically, then trim the folder."""
        self.folder.mkdir(parents=True, exist_ok=True)
        target = self.path(session.id)
        write_atomic(target, json.dumps(snapshot(session), separators=(",", ":")))
        self._trim(keep=target)
        return target

    def load(self, sid: str, robot: Any) -> Any | None:
        """The session saved as ``sid``, or None when there is none (or it cannot be read)."""
        path = self.path(sid)
        if not path.is_file():
            return None
        try:
            data = json.loads(read_bytes_bounded(path, what="studio session"))
            return restore(data, robot, sid)
        except (RetargetError, ValueError, KeyError, TypeError, IndexError):
            return None  # a damaged or foreign file: start afresh rather than half-restore

    def remove(self, sid: str) -> None:
        import shutil

        self.path(sid).unlink(missing_ok=True)
        shutil.rmtree(self.files_dir(sid), ignore_errors=True)

    def _trim(self, keep: Path) -> None:
        import shutil

        files = sorted((p for p in self.folder.glob("*.json") if _SID.match(p.stem)),
                       key=lambda p: p.stat().st_mtime, reverse=True)
        total = 0
        for k, p in enumerate(files):
            total += p.stat().st_size
            if p != keep and (k >= self.max_sessions or total > self.max_bytes):
                p.unlink(missing_ok=True)
                shutil.rmtree(self.folder / f"{p.stem}.files", ignore_errors=True)


# ---------------------------------------------------------------------- snapshot <-> session
def snapshot(session: Any) -> dict[str, Any]:
    """The JSON-ready state of ``session`` (see the module docstring)."""
    with session.lock:
        demos: dict[str, Any] = {}

        def demo_key(demo: Any) -> str | None:
            if demo is None:
                return None
            key = str(id(demo))
            if key not in demos:
                demos[key] = canonical.to_dict(demo)
            return key

        first = max(0, len(session.history) - MAX_SAVED_HISTORY)
        history = [{"label": w.label, "motion": w.motion.to_dict(), "demo": demo_key(w.demo),
                    "pieces": [p.to_dict() for p in w.pieces],
                    "piece_demos": [demo_key(d) for d in w.piece_demos],
                    "check": w.check, "timing": w.timing} for w in session.history[first:]]
        return jsonable({
            "format": SNAPSHOT_FORMAT, "version": 1, "session": session.id,
            "recording": session.recording, "demo": demo_key(session.demo),
            "recording_path": None if session.recording_path is None else str(session.recording_path),
            "recording_source": session.recording_source,
            "mapped": {k: m.to_dict() for k, m in session.mapped.items()},
            "evaluations": session.evaluations, "history": history,
            "position": session.position - first if session.position >= 0 else -1,
            "dirty": bool(getattr(session, "dirty", False)), "demos": demos,
        })


def restore(data: dict[str, Any], robot: Any, sid: str) -> Any:
    """A :class:`~retarget.studio.session.Session` from :func:`snapshot`'s output."""
    from retarget.studio.session import Session, Working

    if data.get("format") != SNAPSHOT_FORMAT or data.get("session") != sid:
        raise InputError("not this session's snapshot")
    what = f"studio session {sid}"
    demos = {k: canonical.from_dict(v, file=what) for k, v in (data.get("demos") or {}).items()}
    s = Session(robot, sid)
    s.recording = data.get("recording")
    s.demo = demos.get(data.get("demo")) if data.get("demo") else None
    path = data.get("recording_path")
    s.recording_path = Path(path) if path and Path(path).is_file() else None
    s.recording_source = data.get("recording_source")
    s.mapped = {k: JointPath.from_dict(v, file=what) for k, v in (data.get("mapped") or {}).items()}
    s.evaluations = dict(data.get("evaluations") or {})
    for h in data.get("history") or []:
        s.history.append(Working(
            str(h["label"]), JointPath.from_dict(h["motion"], file=what),
            demos.get(h.get("demo")) if h.get("demo") else None,
            tuple(JointPath.from_dict(p, file=what) for p in h.get("pieces") or []),
            dict(h.get("check") or {}), h.get("timing"),
            tuple(demos.get(k) if k else None for k in h.get("piece_demos") or [])))
    s.position = int(data.get("position", -1))
    if not -1 <= s.position < len(s.history) or (s.history and s.position < 0):
        raise InputError("history position out of range")
    s.dirty = bool(data.get("dirty"))
    return s
