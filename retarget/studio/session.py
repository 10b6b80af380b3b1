"""Per-tab authoring state: the opened recording, its mappings, and an undoable history.

A :class:`Session` belongs to one browser tab (the page creates it and sends its id
with every call), so two tabs never see each other's work. Every state of the working
motion is a frozen :class:`Working`; edits push a new one (``undo``/``redo`` move along
the list). Heavy work runs in :mod:`.jobs` (one worker): the methods here are called from
that worker, never from the event loop.
"""

from __future__ import annotations

import re
import secrets
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError, RetargetError, UnknownNameError
from retarget.motion.path import JointPath
from retarget.studio import checks
from retarget.motion import authoring
from retarget.motion.timed import binding_limit, timing_of
from retarget.skeleton.cleaning import clean, summarise
from retarget.skeleton.readers import detect_format, load
from retarget.studio.wording import frames_to_seconds, page_terms

#: Undo depth per session.
MAX_HISTORY = 50
#: Edit operations and what they need (see :meth:`Session.edit`).
EDIT_OPS: tuple[str, ...] = ("trim", "segment", "piece", "loop", "join", "speed", "mirror", "use", "keys")


@dataclass(frozen=True)
class Working:
    """One state of the working motion.

    Attributes:
        label: what made it ("map: optimised", "trim 1.00-2.50 s", ...).
        motion: the motion (untimed right after mapping; timed after "time").
        demo: the performer on the motion's clock (mapping output and frame-slices of it),
            or None once the clock is the robot's (timed) and no longer the performer's.
        pieces: the segments of the last cut (pick one with the "piece" edit), and
            ``piece_demos`` the performer of each (untimed cuts) or nothing.
        check: :func:`checks.check_motion` of ``motion``.
        timing: the timing summary when this state came from "time" (else None).
        cache: built scene payloads (filled lazily, by the job worker).
    """

    label: str
    motion: JointPath
    demo: Any = None
    pieces: tuple[JointPath, ...] = ()
    check: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] | None = None
    piece_demos: tuple[Any, ...] = ()
    cache: dict[str, Any] = field(default_factory=dict, compare=False)

    def summary(self) -> dict[str, Any]:
        m = self.motion
        return {"label": self.label, "frames": m.n_frames, "duration_s": m.duration_s, "timed": m.is_timed,
                "method": m.method, "pieces": [{"index": i, "duration_s": p.duration_s}
                                               for i, p in enumerate(self.pieces)],
                "performer_aligned": self.demo is not None,
                "authoring": list(m.diagnostics.get("authoring", [])), "check": self.check,
                "timing": self.timing}


def recording_info(demo: Any, label: str, fmt: str | None) -> dict[str, Any]:
    """Frames, rate, duration, cleaning repairs and segments of a cleaned demonstration."""
    dt = np.diff(demo.times)
    rate = float(1.0 / np.median(dt)) if dt.size and np.median(dt) > 0 else None
    segs = list(demo.segments)
    if not segs and demo.kind == "motion" and demo.n_frames > 3:
        try:
            from retarget.skeleton.segmentation import segment

            segs = list(segment(demo).segments)
        except Exception:  # noqa: BLE001 - segments are informative; a recording without any is fine
            segs = []
    t = demo.times - demo.times[0]
    repairs = summarise(demo.repairs)
    return {"name": label, "format": fmt, "kind": demo.kind, "frames": demo.n_frames, "rate_hz": rate,
            "duration_s": float(t[-1]) if t.size else 0.0, "joints": len(demo.joint_names),
            "repairs": {k: v for k, v in repairs.items() if k != "frames"},
            "repaired_frames": list(repairs.get("frames", []))[:500],
            "segments": [{"label": s.label, "start_s": float(t[s.start]), "end_s": float(t[min(s.stop, len(t)) - 1])}
                         for s in segs if 0 <= s.start < len(t)]}


class Session:
    """The state of one tab. Methods that compute take ``report(progress, stage)``."""

    def __init__(self, robot: Any, sid: str | None = None) -> None:
        #: the robot this studio works for (a :class:`retarget.robot.Robot`), chosen when the server started
        self.robot = robot
        self.id = sid or secrets.token_hex(8)
        self.lock = threading.RLock()
        self.created = time.time()
        self.recording: dict[str, Any] | None = None
        #: the opened recording file (a root's file or the upload's copy): stored with a saved motion
        self.recording_path: Path | None = None
        #: what motions and library entries record as that recording: a root file's path, an
        #: upload's own file name (never the server's temporary copy)
        self.recording_source: str | None = None
        self.demo: Any = None
        self.mapped: dict[str, JointPath] = {}
        self.evaluations: dict[str, Any] = {}
        self.history: list[Working] = []
        self.position = -1
        self.mapping_scene: dict[str, Any] | None = None
        #: the working motion changed since it was last saved or exported (the page warns before
        #: discarding it)
        self.dirty = False
        #: set by the page's Stop while a play runs (the robot holds its pose)
        self.stop_event: threading.Event | None = None
        #: a repair shown against the working motion, not yet accepted (see :meth:`fix`)
        self.preview: Working | None = None
        self.tmp = Path(tempfile.mkdtemp(prefix="retarget-studio-"))

    def close(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    # ------------------------------------------------------------------ state
    @property
    def working(self) -> Working:
        if self.position < 0:
            raise InputError("nothing to work on yet: open a recording and map it, or open a motion")
        return self.history[self.position]

    def push(self, state: Working) -> Working:
        with self.lock:
            del self.history[self.position + 1:]
            self.history.append(state)
            if len(self.history) > MAX_HISTORY:
                del self.history[0]
            self.position = len(self.history) - 1
            self.dirty = True
        return state

    def undo(self) -> Working:
        with self.lock:
            if self.position <= 0:
                raise InputError("nothing to undo")
            self.position -= 1
            self.preview = None
            return self.history[self.position]

    def redo(self) -> Working:
        with self.lock:
            if self.position >= len(self.history) - 1:
                raise InputError("nothing to redo")
            self.position += 1
            self.preview = None
            return self.history[self.position]

    def state(self) -> dict[str, Any]:
        with self.lock:
            return {"session": self.id, "recording": self.recording,
                    "mapped": {k: {"frames": m.n_frames, "duration_s": m.duration_s} for k, m in self.mapped.items()},
                    "evaluations": {k: {"summary": v["summary"], "options": v["options"]}
                                    for k, v in self.evaluations.items()},
                    "working": self.working.summary() if self.position >= 0 else None,
                    "history": [{"index": i, "label": w.label, "current": i == self.position}
                                for i, w in enumerate(self.history)],
                    "can_undo": self.position > 0, "can_redo": 0 <= self.position < len(self.history) - 1,
                    "dirty": self.dirty, "fixes": self.fixes()}

    def _reset(self) -> None:
        self.recording, self.demo, self.mapped, self.evaluations = None, None, {}, {}
        self.recording_path = self.recording_source = None
        self.history, self.position, self.mapping_scene = [], -1, None
        self.dirty, self.preview = False, None

    # ------------------------------------------------------------------ open
    def open_recording(self, path: Path, label: str, report: Any, *, source: str | None = None) -> dict[str, Any]:
        """Read (format detected from the content) and clean a recording; mapping comes next.

        ``source``: what the demonstration, its motions and a saved entry record as the
        recording (default: ``path``); an upload gives the user's file name.
        """
        import dataclasses


        source = str(path) if source is None else source
        report(0.1, f"reading {label}")
        try:
            fmt = detect_format(path)
            demo = dataclasses.replace(load(path, format=fmt), source=source)
            if demo.kind == "motion":
                report(0.5, "cleaning")
                demo = clean(demo)
        except RetargetError as exc:  # name the file as the user knows it, not the server's copy
            raise InputError(str(exc).replace(str(path), label)) from None
        if demo.n_frames < 2:
            raise InputError(f"only {demo.n_frames} usable frame(s)", file=label)
        info = recording_info(demo, label, fmt)
        with self.lock:
            self._reset()
            self.demo, self.recording, self.recording_path = demo, info, path
            self.recording_source = source
        return info

    def open_motion(self, motion: JointPath, label: str, demo: Any = None) -> dict[str, Any]:
        """A motion file or library motion becomes the working motion (checked now)."""
        state = _checked(self.robot, Working(f"open {label}", motion, demo=None))
        with self.lock:
            self._reset()
            if demo is not None:
                self.recording = recording_info(demo, f"{label} (stored recording)", "canonical")
                self.demo = demo
            self.push(state)
            self.dirty = False  # as stored: nothing to lose yet
        return state.summary()

    # ------------------------------------------------------------------ map
    def map(self, linear: dict | None, optimised: dict | None, report: Any) -> dict[str, Any]:
        if self.demo is None:
            raise InputError("open a recording first")
        out = checks.map_demonstration(self.robot, self.demo, linear, optimised, report)
        report(0.9, "checking the working motion")
        first = "optimised" if "optimised" in out["motions"] else "linear"
        motion = out["motions"][first]
        state = _checked(self.robot, Working(f"map: {first}", motion, demo=self.demo))
        with self.lock:
            self.mapped, self.evaluations, self.mapping_scene = out["motions"], out["evaluations"], None
            self.push(state)
        return self.state()

    # ------------------------------------------------------------------ edit
    def edit(self, op: str, params: dict[str, Any], library: Any, report: Any) -> dict[str, Any]:
        """Apply one authoring operation to the working motion; the result is checked and pushed."""
        if op not in EDIT_OPS:
            raise UnknownNameError("edit operation", op, EDIT_OPS)
        cur = self.working
        report(0.1, f"{op}")
        new = _EDITS[op](self, cur, params, library)
        report(0.7, "checking limits and collisions (every frame and between frames)")
        self.push(_checked(self.robot, new))
        self.preview = None
        return self.state()

    # ------------------------------------------------------------------ fix it
    def fixes(self) -> dict[str, Any] | None:
        """The failing stretches of the working motion and the repairs that exist for them."""
        from retarget.studio import editing

        if self.position < 0:
            return None
        w = self.history[self.position]
        if (w.check or {}).get("ok", True):
            return None
        return {"stretches": editing.failing_stretches(w.check, w.motion.duration_s),
                "repairs": editing.offered(self, w)}

    def fix(self, which: str, params: dict[str, Any], report: Any) -> dict[str, Any]:
        """Compute repair ``which`` of the working motion as a preview (checked, not yet in the
        history): what it changes against the original, and its verdict."""
        from retarget.studio import editing, payloads

        cur = self.working
        new = _checked(self.robot, editing.repair(self, cur, which, params, report))
        with self.lock:
            self.preview = new
        return payloads.preview(self, cur, new)

    def accept(self) -> dict[str, Any]:
        """The previewed repair becomes the working motion (undoable)."""
        with self.lock:
            if self.preview is None:
                raise InputError("no repair to accept: choose one under Fix it first")
            self.push(self.preview)
            self.preview = None
        return self.state()

    def reject(self) -> dict[str, Any]:
        with self.lock:
            self.preview = None
        return self.state()

    def time(self, policy: str, transitions: bool, report: Any) -> dict[str, Any]:
        cur = self.working
        source, note = _timing_source(cur.motion)
        timed, info = checks.time_path(self.robot, source, policy, transitions, report)
        report(0.9, "collision-checked playback of the timed motion (5 ms)")
        label = f"time ({policy}{', transitions' if transitions else ''}): {timed.duration_s:.2f} s{note}"
        # the performer stays beside the robot: its frames placed on the timed motion's clock
        demo = None
        if source is cur.motion and cur.demo is not None and cur.demo.n_frames == cur.motion.n_frames:
            from retarget.motion.timed import demonstration_on_clock_of

            try:
                demo = demonstration_on_clock_of(timed, cur.demo)
            except (ValueError, RetargetError):
                demo = None
        self.push(_checked(self.robot, Working(label, timed, demo=demo, timing=info)))
        return self.state()


def _timing_source(motion: JointPath) -> tuple[JointPath, str]:
    """What Time times: an untimed motion itself; a timed one's source (the untimed path its
    timing record keeps), so timing twice does not time the timed result again (its rests,
    transitions and slow-downs would become part of the path). Returns ``(path, label note)``."""
    if not motion.is_timed:
        return motion, ""
    rec = timing_of(motion)
    source = rec.source_path(motion) if rec is not None else None
    if source is None or source.n_frames < 2:
        return motion, " (re-timed from its samples: no source kept)"
    return source, f" (from its source, {source.n_frames} frames, {source.duration_s:.2f} s)"


def _checked(robot: Any, w: Working) -> Working:
    """``w`` with its check; the motion carries its own 5 ms playback record, as ``retarget time``
    writes it (exports and the library read it)."""
    check = _in_page_terms(checks.check_motion(robot, w.motion), w.motion)
    motion = w.motion.replace(diagnostics={**w.motion.diagnostics, "playback": check["playback"]})
    return Working(w.label, motion, w.demo, w.pieces, check, w.timing, w.piece_demos)


def _in_page_terms(check: dict[str, Any], motion: JointPath) -> dict[str, Any]:
    """The verdict's sentences as the page words them (seconds, its buttons); its meaning unchanged."""
    v = dict(check.get("verdict") or {})
    if not v:
        return check
    say = (lambda text: page_terms(frames_to_seconds(text, motion.times)))
    v["line"] = say(v.get("line", ""))
    # where each problem is, for the timeline's red marks (seconds from the start)
    marks = []
    for p in v.get("problems", []):
        found = re.search(r"(?:near|at) (-?[0-9]+\.[0-9]+) s", p)
        if found:
            marks.append({"t": float(found.group(1)), "problem": say(p)})
    v["problems"] = [say(p) for p in v.get("problems", [])]
    return {**check, "verdict": v, "problem_marks": marks}


# ---------------------------------------------------------------------- edit operations
def _number(params: dict[str, Any], key: str, default: float | None = None) -> float:
    value = params.get(key, default)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{key} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise InputError(f"{key} must be finite, got {value!r}")
    return x


def _frame_slice(cur: Working, start_s: float, end_s: float) -> Working:
    """Untimed motion: keep the frames in ``[start_s, end_s]`` (and the performer's same frames)."""
    m = cur.motion
    t = m.times - m.times[0]
    if not (0 <= start_s < end_s) or start_s > t[-1]:
        raise InputError(f"range [{start_s:.3f}, {end_s:.3f}] s must be non-empty and inside [0, {t[-1]:.3f}] s")
    idx = np.flatnonzero((t >= start_s - 1e-9) & (t <= end_s + 1e-9))
    if idx.size < 2:
        raise InputError(f"range [{start_s:.3f}, {end_s:.3f}] s holds fewer than 2 frames")
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    diag = {**m.diagnostics, "authoring": list(m.diagnostics.get("authoring", []))
            + [{"op": "trim", "start_s": start_s, "end_s": end_s, "frames": [sl.start, sl.stop]}]}
    motion = m.replace(times=m.times[sl] - m.times[sl.start], positions=m.positions[sl], diagnostics=diag)
    demo = cur.demo.select_frames(sl) if cur.demo is not None and cur.demo.n_frames == m.n_frames else None
    return Working(f"trim {start_s:.2f}-{end_s:.2f} s", motion, demo)


def _trim(session: Session, cur: Working, p: dict, library: Any) -> Working:

    a, b = _number(p, "start_s", 0.0), _number(p, "end_s")
    if not cur.motion.is_timed:
        return _frame_slice(cur, a, b)
    # limits verified by authoring; collisions by Session.edit's check (once, with the curve)
    out = authoring.trim(cur.motion, a, min(b, cur.motion.duration_s), limits=session.robot.limits)
    return Working(f"trim {a:.2f}-{b:.2f} s", out, _carried(cur, out, lambda t: t - a))


def _segment(session: Session, cur: Working, p: dict, library: Any) -> Working:

    cuts = p.get("cuts")
    if not isinstance(cuts, list) or not cuts:
        raise InputError("segment needs 'cuts': a list of times in seconds")
    times = sorted(_number({"cut": c}, "cut") for c in cuts)
    T = cur.motion.duration_s
    edges = [0.0] + [c for c in times if 0 < c < T] + [T]
    if cur.motion.is_timed:
        pieces = authoring.segment(cur.motion, times, limits=session.robot.limits)
        first = pieces[0]
        return Working(f"cut into {len(pieces)} pieces", first, None, tuple(pieces))
    parts = [_frame_slice(cur, a, b) for a, b in zip(edges[:-1], edges[1:]) if b - a > 1e-6]
    return Working(f"cut into {len(parts)} pieces", parts[0].motion, parts[0].demo,
                   tuple(w.motion for w in parts), piece_demos=tuple(w.demo for w in parts))


def _piece(session: Session, cur: Working, p: dict, library: Any) -> Working:
    k = int(_number(p, "index", 0))
    if not 0 <= k < len(cur.pieces):
        raise InputError(f"piece {k} does not exist: the last cut made {len(cur.pieces)} piece(s)")
    demo = cur.piece_demos[k] if k < len(cur.piece_demos) else None
    return Working(f"piece {k + 1} of {len(cur.pieces)}", cur.pieces[k], demo, cur.pieces,
                   piece_demos=cur.piece_demos)


def _carried(cur: Working, out: JointPath, to_source: Any) -> Any:
    """The performer kept beside the robot across a re-timing (None when it cannot be placed)."""
    from retarget.studio.editing import carry_performer

    return carry_performer(cur.demo, cur.motion, out, to_source) if cur.demo is not None else None


def _timed(cur: Working, op: str) -> JointPath:
    if not cur.motion.is_timed:
        raise InputError(f"{op} works on a timed motion: time it first (Time panel)")
    return cur.motion


def _loop(session: Session, cur: Working, p: dict, library: Any) -> Working:

    n = int(_number(p, "repeats", 2))
    if not 1 <= n <= 20:
        raise InputError(f"repeats must be in 1..20, got {n}")
    cm = session.robot.collision_model  # the transitions back to the start are collision-checked
    return Working(f"loop x{n}", authoring.loop(_timed(cur, "loop"), n, limits=session.robot.limits, collision_model=cm, allow_collision=True))


def _join(session: Session, cur: Working, p: dict, library: Any) -> Working:

    first = _timed(cur, "join")
    if p.get("library"):
        second, what = library.get(str(p["library"])).motion, f"library {p['library']}"
    else:
        k = int(_number(p, "piece", 0))
        if not 0 <= k < len(cur.pieces):
            raise InputError("join needs 'library' (a motion name) or 'piece' (a piece of the last cut)")
        second, what = cur.pieces[k], f"piece {k + 1}"
    if not second.is_timed:
        raise InputError(f"{what} is not timed")
    cm = session.robot.collision_model
    return Working(f"join {what}", authoring.join(first, second, limits=session.robot.limits, collision_model=cm, allow_collision=True),
                   None, cur.pieces)


def _speed(session: Session, cur: Working, p: dict, library: Any) -> Working:

    f = _number(p, "factor")
    if not 0.1 <= f <= 10:
        raise InputError(f"speed factor must be in [0.1, 10], got {f}")
    out = authoring.speed_scale(_timed(cur, "speed"), f, limits=session.robot.limits)
    return Working(_speed_label(f, out), out, _carried(cur, out, lambda t: t / f))


def _speed_label(factor: float, out: JointPath) -> str:
    """``speed xF``, and when the limits capped it, by how much and which limit."""
    op = next((h for h in reversed(out.diagnostics.get("authoring") or []) if h.get("op") == "speed_scale"), {})
    achieved = float(op.get("achieved_factor", factor))
    if achieved >= factor * 0.99:
        return f"speed x{factor:g}"

    b = binding_limit(out)
    what = f"the {b.joint} {b.limit} limit" if b is not None else "the servo limits"
    return (f"speed x{factor:g} capped at x{achieved:.2f} by the limits ({100 * (1 - achieved / factor):.0f} % "
            f"short): faster would exceed {what}")


def _mirror(session: Session, cur: Working, p: dict, library: Any) -> Working:

    m = cur.motion
    if m.is_timed:
        out = authoring.mirror(m, limits=session.robot.limits)
        same_clock = out.n_frames == m.n_frames and np.allclose(out.times, m.times)
        return Working("mirror", out, cur.demo if same_clock else _carried(cur, out, lambda t: t))
    names = m.joint_names
    missing = [n for n in names if n not in authoring.MIRROR]
    if missing:
        raise InputError(f"cannot mirror joints {missing}")
    cols = [names.index(authoring.MIRROR[n][0]) for n in names]
    signs = np.array([authoring.MIRROR[n][1] for n in names])
    diag = {**m.diagnostics, "authoring": list(m.diagnostics.get("authoring", [])) + [{"op": "mirror"}]}
    return Working("mirror", m.replace(positions=m.positions[:, cols] * signs, diagnostics=diag))


def _use(session: Session, cur: Working, p: dict, library: Any) -> Working:
    name = str(p.get("method", ""))
    if name not in session.mapped:
        raise UnknownNameError("mapped motion", name, tuple(session.mapped) or ("(map first)",))
    return Working(f"use {name}", session.mapped[name], session.demo)


def _keys(session: Session, cur: Working, p: dict, library: Any) -> Working:
    from retarget.studio import editing

    return editing.keys(session.robot, cur, p)


_EDITS = {"keys": _keys, "trim": _trim, "segment": _segment, "piece": _piece, "loop": _loop, "join": _join,
          "speed": _speed, "mirror": _mirror, "use": _use}
