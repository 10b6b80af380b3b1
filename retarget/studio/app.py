"""The studio's Starlette application: the page, its static modules, and the JSON API.

Every ``/api/`` call must carry the per-server random token (header ``X-Studio-Token``)
that only the served page knows, so another site open in the same browser cannot drive
the server; ``Host`` must name this server (no DNS rebinding) and a cross-site ``Origin``
is refused. Bodies are size-limited (uploads separately). Errors come back as
``{"error": "one line"}`` with a 4xx status (never a traceback). The routes and what they
take are listed by ``GET /api`` and documented in ``docs/studio.md``.
"""

from __future__ import annotations

import html
import json
import math
import os
import secrets
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from retarget.errors import InputError, RetargetError, UnknownNameError
from retarget.studio import payloads
from retarget.studio.jobs import JobRunner, error_message
from retarget.studio.paths import Roots, safe_upload_name
from retarget.studio.session import EDIT_OPS, Session
from retarget.formats.exports import FORMATS, export as export_motion
from retarget.formats.qtrobot_gesture import read_gesture, to_joint_path
from retarget.library import Library, validate_name
from retarget.mapping.linear import DEFAULT_PRESET, builtin_presets
from retarget.robot import stock_robot
from retarget.studio.checks import play_motion
from retarget.studio.persist import SessionStore
from solvers.errors import SolverError

STATIC = Path(__file__).parent / "static"
TOKEN_HEADER = "x-studio-token"
#: Sessions kept at most (the oldest is dropped beyond).
MAX_SESSIONS = 32
#: File name suffix of each export format (formats not listed: ``.<format>``).
EXPORT_SUFFIX: dict[str, str] = {"json": ".json", "csv": ".csv", "ros": ".ros.json", "stream": ".stream.json",
                                 "qtrobot-gesture": ".xml"}


@dataclass
class StudioConfig:
    """What one server may touch and accept.

    Attributes:
        roots: allowed folders (recordings read from, exports written to).
        library_dir: the motion library folder.
        token: per-server random secret embedded in the page.
        allowed_hosts: accepted ``Host`` header values (``host:port`` and bare host).
        max_upload_bytes / max_request_bytes: body limits of uploads / every other request.
        initial_files: ``(root, path)`` the page opens first (``retarget studio FILE``).
        robot: the robot every session works for (a :class:`retarget.robot.Robot`; the CLI passes the
            one chosen by ``retarget --robot-variant/--limits/--calibration``).
        state_dir: where sessions are autosaved (:mod:`retarget.studio.persist`); None: not kept.
        exports_root: index in ``roots`` of the export folder (the only writable root; exports
            default there and never go into a recordings root), or None.
    """

    roots: Roots
    library_dir: Path
    token: str = field(default_factory=lambda: secrets.token_urlsafe(32))
    allowed_hosts: tuple[str, ...] = ("127.0.0.1", "localhost")
    max_upload_bytes: int = 20 * 1024 * 1024
    max_request_bytes: int = 1024 * 1024
    initial_files: tuple[tuple[int, str], ...] = ()
    robot: Any = None
    state_dir: Path | None = None
    exports_root: int | None = None


#: Job kinds after which a session is autosaved (they change what a reload must show).
AUTOSAVED = ("open", "map", "edit", "time", "save", "export", "fix", "accept")


class Studio:
    """Server state: config, sessions, the job runner, the library lock."""

    def __init__(self, config: StudioConfig) -> None:


        self.config = config
        #: explicit: the configured robot, else the stock QTrobot V1 (said in /api/info)
        self.robot = config.robot if config.robot is not None else stock_robot("v1")
        self.library = Library(config.library_dir)
        self.sessions: dict[str, Session] = {}
        self.jobs = JobRunner(log=lambda text: print(text, file=sys.stderr))
        self.library_lock = threading.Lock()  # check-then-write of a name is one step

        self.store = SessionStore(config.state_dir) if config.state_dir is not None else None

    def session(self, sid: str) -> Session:
        s = self.sessions.get(sid)
        if s is None and self.store is not None:
            from retarget.studio.persist import valid_session_id

            if valid_session_id(sid):  # not in memory (server restarted, or dropped): from its file
                s = self.store.load(sid, self.robot)
                if s is not None:
                    self._trust_recording(s)
                    self._register(s)
        if s is None:
            raise HTTPException(404, f"unknown session {sid!r} (the server may have restarted: reload the page)")
        return s

    def _trust_recording(self, s: Session) -> None:
        """A restored session names its recording file; only one inside a root or the session's own
        uploads is read again (a saved motion copies it into the library)."""
        p = s.recording_path
        if p is None:
            return
        uploads = self.uploads_dir(s).resolve()
        inside_uploads = p.resolve().parent == uploads
        if not inside_uploads and self.config.roots.locate(p) is None:
            s.recording_path = None

    def new_session(self, restore: str | None = None) -> tuple[Session, bool]:
        """A session for a tab: the one it had (``restore``: in memory or autosaved), else a new one.
        Returns it and whether it was restored."""
        if restore:
            try:
                return self.session(str(restore)), True
            except HTTPException:
                pass
        s = Session(self.robot)
        self._register(s)
        return s, False

    def _register(self, s: Session) -> None:
        self.sessions[s.id] = s
        while len(self.sessions) > MAX_SESSIONS:  # memory only: the autosaved file stays
            oldest = min(self.sessions.values(), key=lambda x: x.created)
            self.sessions.pop(oldest.id).close()

    def autosave(self, s: Session) -> None:
        """Write ``s``'s snapshot (a failure to write is logged, never fails the user's action)."""
        if self.store is None:
            return
        try:
            self.store.save(s)
        except (OSError, RetargetError, TypeError, ValueError) as exc:
            print(f"retarget studio: session {s.id} not autosaved ({exc})", file=sys.stderr)

    def uploads_dir(self, s: Session) -> Path:
        """Uploads are kept with the session's autosave (a restored session still has its file)."""
        return (self.store.files_dir(s.id) if self.store is not None else s.tmp) / "uploads"

    def submit(self, s: Session, kind: str, work) -> JSONResponse:  # noqa: ANN001 - callable(job)
        # jobs run one at a time on the worker; the session lock is only taken for short
        # state changes inside, so polling stays answered while a job runs
        def run(j):  # noqa: ANN001, ANN202
            try:
                out = work(j.report)
            except RetargetError as exc:  # frame numbers of the working motion said in seconds
                from retarget.studio.wording import frames_to_seconds

                said = str(exc)
                if s.position >= 0 and "frame" in said:
                    said = frames_to_seconds(said, s.history[s.position].motion.times)
                if said != str(exc):
                    raise RetargetError(said) from None
                raise
            if kind in AUTOSAVED:
                self.autosave(s)
            return out

        job = self.jobs.submit(s.id, kind, run)
        return JSONResponse({"job": job.id, "kind": kind, "state": job.state}, status_code=202)


# ---------------------------------------------------------------------- middleware
class Guard:
    """ASGI middleware: Host/Origin checks, token on ``/api/``, body size limits."""

    def __init__(self, app: Any, studio: Studio) -> None:
        self.app, self.studio = app, studio

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        cfg = self.studio.config
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        host = headers.get("host", "")
        if host not in cfg.allowed_hosts and host.rsplit(":", 1)[0] not in cfg.allowed_hosts:
            return await _refuse(send, 403, f"host {host!r} refused: open the studio at the address it printed")
        origin = headers.get("origin")
        if origin is not None and origin.split("://", 1)[-1] not in (host,):
            return await _refuse(send, 403, f"cross-origin request from {origin!r} refused")
        path = scope.get("path", "")
        if path.startswith("/api/") and path != "/api/":
            if not secrets.compare_digest(headers.get(TOKEN_HEADER, ""), cfg.token):
                return await _refuse(send, 403, "missing or wrong studio token: reload the page")
        limit = cfg.max_upload_bytes if path.endswith("/upload") else cfg.max_request_bytes
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            return await _refuse(send, 413, f"request body too large (limit {limit // 1024} KiB)")
        seen = 0

        async def limited_receive() -> dict:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise _TooLarge(limit)
            return message

        try:
            await self.app(scope, limited_receive, send)
        except _TooLarge as exc:
            await _refuse(send, 413, f"request body too large (limit {exc.limit // 1024} KiB)")


class _TooLarge(Exception):
    def __init__(self, limit: int) -> None:
        self.limit = limit


async def _refuse(send: Any, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


# ---------------------------------------------------------------------- helpers
async def _json(request: Request) -> dict[str, Any]:
    raw = await request.body()
    if not raw:
        return {}
    try:
        data = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"request body is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError("request body must be a JSON object")
    return data


def _number_field(body: dict[str, Any], key: str, default: float, lo: float, hi: float) -> float:
    """``body[key]`` as a finite number in ``[lo, hi]`` (``default`` when absent); InputError naming it."""
    value = body.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise InputError(f"{key} must be a number in [{lo:g}, {hi:g}], got {json.dumps(value)[:40]}")
    return float(value)


def _studio(request: Request) -> Studio:
    return request.app.state.studio


def _session(request: Request) -> tuple[Studio, Session]:
    st = _studio(request)
    return st, st.session(request.path_params["sid"])


def _is_motion_file(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", errors="replace")
    except OSError:
        return False
    return '"retarget.motion"' in head


# ---------------------------------------------------------------------- routes
async def index(request: Request) -> Response:
    """The page (token embedded)."""
    st = _studio(request)
    page = (STATIC / "index.html").read_text(encoding="utf-8")
    page = page.replace("{{TOKEN}}", html.escape(st.config.token))
    return HTMLResponse(page, headers={"cache-control": "no-store", "x-frame-options": "DENY",
                                       "content-security-policy": "default-src 'self'; script-src 'self'; "
                                       "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
                                       "connect-src 'self'; frame-ancestors 'none'"})


async def meshcat_js(request: Request) -> Response:
    """MeshCat's viewer bundle, from the installed meshcat package (nothing vendored)."""
    import meshcat

    return FileResponse(Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js",
                        media_type="text/javascript", headers={"cache-control": "max-age=3600"})


async def api_routes(request: Request) -> Response:
    """This list: every API route, its methods and what it does."""
    out = []
    for r in request.app.routes:
        if isinstance(r, Route) and r.path.startswith("/api"):
            doc = (r.endpoint.__doc__ or "").strip().splitlines()
            out.append({"path": r.path, "methods": sorted(m for m in (r.methods or ()) if m != "HEAD"),
                        "doc": doc[0] if doc else ""})
    return JSONResponse({"routes": out, "token_header": "X-Studio-Token", "docs": "docs/studio.md"})


async def info(request: Request) -> Response:
    """Roots, library, mapping methods/presets/modes, timing policies, export formats, edit ops, ROS status."""
    st = _studio(request)
    return JSONResponse({
        "roots": st.config.roots.describe(), "library": str(st.library.root),
        "presets": sorted(builtin_presets()), "default_preset": DEFAULT_PRESET,
        "modes": ["trajectory", "streaming"], "policies": ["optimal", "demonstrated"],
        "export_formats": list(FORMATS), "export_suffix": {f: EXPORT_SUFFIX.get(f, "." + f) for f in FORMATS},
        "edit_ops": list(EDIT_OPS), "robot": st.robot.profile.label(),
        "ros_master": os.environ.get("ROS_MASTER_URI") or None,
        "max_upload_bytes": st.config.max_upload_bytes, "exports_root": st.config.exports_root,
        "sessions_kept": st.store is not None,
        "initial_files": [{"root": r, "path": p} for r, p in st.config.initial_files]})


async def files(request: Request) -> Response:
    """Folders and files of ``?root=N&path=REL`` (inside the allowed roots only)."""
    st = _studio(request)
    try:
        root = int(request.query_params.get("root", "0"))
    except ValueError:
        raise InputError("root must be an integer") from None
    return JSONResponse(st.config.roots.listing(root, request.query_params.get("path", "")))


async def library_list(request: Request) -> Response:
    """Summaries of the library motions (``?q=words``: those whose name, notes, tags or source hold every word)."""
    st = _studio(request)
    return JSONResponse({"library": str(st.library.root), "motions": st.library.search(request.query_params.get("q", ""))})


def _library_name(body: dict[str, Any], key: str = "name") -> str:

    return validate_name(str(body.get(key, "")))


async def library_rename(request: Request) -> Response:
    """Rename a library motion ``{"name", "new_name"}`` (the new name must be free)."""
    st = _studio(request)
    body = await _json(request)
    name, new = _library_name(body), _library_name(body, "new_name")
    with st.library_lock:
        entry = st.library.rename(name, new)
    return JSONResponse({"renamed": name, "motion": entry.summary()})


async def library_annotate(request: Request) -> Response:
    """Notes and tags of a library motion ``{"name", "notes", "tags": [..] | "a, b"}``."""
    st = _studio(request)
    body = await _json(request)
    name = _library_name(body)
    with st.library_lock:
        entry = st.library.annotate(name, notes=body.get("notes"), tags=body.get("tags"))
    return JSONResponse({"motion": entry.summary()})


async def library_delete(request: Request) -> Response:
    """Delete a library motion ``{"name"}``."""
    st = _studio(request)
    body = await _json(request)
    name = _library_name(body)
    with st.library_lock:
        st.library.remove(name)
    return JSONResponse({"deleted": name})


def _gesture_motion(robot: Any, path: Path, label: str) -> Any:

    return to_joint_path(robot, read_gesture(path), source=label)


async def library_import(request: Request) -> Response:
    """Import a QTrobot gesture XML ``{"root", "path", "name", "force"}`` into the library (judged by the verdict). Job."""
    st, s = _session(request)
    body = await _json(request)
    path = st.config.roots.resolve(body.get("root", 0), str(body.get("path", "")))
    if not path.is_file() or path.suffix.lower() != ".xml":
        raise InputError(f"not a gesture XML file: {body.get('path')}")
    name = _library_name(body) if body.get("name") else None
    force = bool(body.get("force", False))

    def work(report):  # noqa: ANN001, ANN202

        motion = _gesture_motion(s.robot, path, path.name)
        target = name or validate_name("".join(c if c.isalnum() or c in "_.-" else "_" for c in path.stem)[:64])
        report(0.3, "judging the gesture by the verdict")
        with st.library_lock:
            entry = st.library.add(s.robot, target, motion, parameters={"notes": f"imported from {path.name}",
                                                                         "imported": path.name}, force=force)
        return {"imported": entry.summary(), "library": str(st.library.root)}
    return st.submit(s, "import", work)


async def library_export(request: Request) -> Response:
    """Library motions ``{"names": [...], "folder", "overwrite", "force"}`` written as gesture XML files
    into a folder of the export folder; per motion what was written or why not. Job."""
    st, s = _session(request)
    body = await _json(request)
    names = body.get("names")
    if not isinstance(names, list) or not names or len(names) > 500:
        raise InputError("names must be a list of 1-500 library motion names")

    names = [validate_name(str(n)) for n in names]
    folder = str(body.get("folder") or "gestures").strip("/")
    root_index = st.config.exports_root if st.config.exports_root is not None else 0
    targets = {n: st.config.roots.writable(root_index, f"{folder}/{n}.xml") for n in names}
    overwrite, force = bool(body.get("overwrite", False)), bool(body.get("force", False))

    def work(report):  # noqa: ANN001, ANN202
        out = []
        for k, n in enumerate(names):
            report(k / len(names), f"writing {n}.xml")
            try:
                st.library.export(s.robot, n, "qtrobot-gesture", targets[n], overwrite=overwrite, force=force,
                                  gesture_name=n)
                out.append({"name": n, "path": f"{folder}/{n}.xml", "written": True})
            except RetargetError as exc:
                out.append({"name": n, "path": f"{folder}/{n}.xml", "written": False, "error": error_message(exc)})
        return {"folder": folder, "root": root_index, "results": out,
                "written": sum(r["written"] for r in out)}
    return st.submit(s, "export", work)


async def session_new(request: Request) -> Response:
    """Create a session (one per tab), or ``{"restore": id}``: the tab's own session back (autosaved)."""
    body = await _json(request)
    s, restored = _studio(request).new_session(body.get("restore"))
    return JSONResponse({**s.state(), "restored": restored}, status_code=200 if restored else 201)


async def session_get(request: Request) -> Response:
    """The session's state: recording, mappings, working motion, history."""
    _, s = _session(request)
    return JSONResponse(s.state())


async def session_delete(request: Request) -> Response:
    """Close a session (its temporary files are removed)."""
    st, s = _session(request)
    st.sessions.pop(s.id, None)
    s.close()
    if st.store is not None:  # closed on purpose: nothing to restore
        st.store.remove(s.id)
    return JSONResponse({"closed": s.id})


async def open_file(request: Request) -> Response:
    """Open ``{"root": N, "path": REL}`` (a recording or a motion JSON) or ``{"library": NAME}``. Job."""
    st, s = _session(request)
    body = await _json(request)
    if body.get("library"):
        name = str(body["library"])
        entry = st.library.get(name)  # clear message now if absent
        return st.submit(s, "open", lambda report: s.open_motion(entry.motion, name, entry.source()))
    if "root" not in body or "path" not in body:
        raise InputError("open needs {'root': N, 'path': 'relative/path'} or {'library': name}")
    path = st.config.roots.resolve(body["root"], body["path"])
    if not path.is_file():
        raise InputError(f"not a file: {body['path']}")
    if path.suffix.lower() == ".xml":  # QTrobot's gesture file: the working motion, judged as it is
        return st.submit(s, "open", lambda report: s.open_motion(_gesture_motion(s.robot, path, path.name), path.name))
    if _is_motion_file(path):
        from retarget.motion.path import JointPath

        return st.submit(s, "open", lambda report: s.open_motion(JointPath.load(path, s.robot), path.name))
    return st.submit(s, "open", lambda report: s.open_recording(path, path.name, report))


async def upload(request: Request) -> Response:
    """Upload a recording: raw bytes as the body, ``?name=FILE.ext`` (size-limited). Job."""
    st, s = _session(request)
    name = safe_upload_name(request.query_params.get("name", ""))
    data = await request.body()
    if not data:
        raise InputError("empty upload")
    folder = st.uploads_dir(s)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_bytes(data)
    # the user's file name, not the temporary copy, is what motions and the library record
    return st.submit(s, "open", lambda report: s.open_recording(path, name, report, source=name))


async def map_motion(request: Request) -> Response:
    """Map with ``{"linear": {"preset", "mirror"} | null, "optimised": {"mode", "mirror"} | null}``. Job."""
    st, s = _session(request)
    body = await _json(request)
    lin, opt = body.get("linear"), body.get("optimised")
    for key, v in (("linear", lin), ("optimised", opt)):
        if v is not None and not isinstance(v, dict):
            raise InputError(f"{key} must be an object or null")
    return st.submit(s, "map", lambda report: s.map(lin, opt, report))


async def edit(request: Request) -> Response:
    """Authoring edit ``{"op": trim|segment|piece|loop|join|speed|mirror|use, ...}``; re-checked, undoable. Job."""
    st, s = _session(request)
    body = await _json(request)
    op = str(body.pop("op", ""))
    if op not in EDIT_OPS:
        raise UnknownNameError("edit operation", op, EDIT_OPS)
    return st.submit(s, "edit", lambda report: s.edit(op, body, st.library, report))


async def fix(request: Request) -> Response:
    """Preview a repair of the working motion ``{"repair": resolve|slow|retime, "start_s", "end_s"}``. Job."""
    st, s = _session(request)
    body = await _json(request)
    which = str(body.pop("repair", ""))
    return st.submit(s, "fix", lambda report: s.fix(which, body, report))


async def fix_accept(request: Request) -> Response:
    """The previewed repair becomes the working motion (undoable). Job (checked scene)."""
    st, s = _session(request)
    return st.submit(s, "accept", lambda report: s.accept())


async def fix_reject(request: Request) -> Response:
    """Drop the previewed repair."""
    _, s = _session(request)
    return JSONResponse(s.reject())


async def undo(request: Request) -> Response:
    """Step back one edit."""
    return _step(request, "undo")


async def redo(request: Request) -> Response:
    """Step forward one edit."""
    return _step(request, "redo")


def _step(request: Request, direction: str) -> Response:
    st, s = _session(request)
    with s.lock:
        getattr(s, direction)()
        state = s.state()
    st.autosave(s)
    return JSONResponse(state)


async def time_motion(request: Request) -> Response:
    """Time ``{"policy": optimal|demonstrated, "transitions": bool}``; executed on the simulated servo. Job."""
    st, s = _session(request)
    body = await _json(request)
    policy = str(body.get("policy", "optimal"))
    transitions = bool(body.get("transitions", False))
    return st.submit(s, "time", lambda report: s.time(policy, transitions, report))


async def scene(request: Request) -> Response:
    """``?view=mapping|working``: the MeshCat commands; 202 + job while it is being built."""
    st, s = _session(request)
    view = request.query_params.get("view", "working")
    if view not in ("mapping", "working"):
        raise UnknownNameError("scene view", view, ("mapping", "working"))
    cached = s.mapping_scene if view == "mapping" else (s.working.cache.get("scene") if s.position >= 0 else None)
    if cached is not None:
        return JSONResponse(cached)
    build = payloads.mapping_scene if view == "mapping" else payloads.working_scene
    s.working if view == "working" else None  # noqa: B018 - raises the clear message if there is none
    return st.submit(s, "scene", lambda report: build(s))


async def plots(request: Request) -> Response:
    """``?view=mapping|working``: curves for the plots under the scene."""
    _, s = _session(request)
    view = request.query_params.get("view", "working")
    if view not in ("mapping", "working"):
        raise UnknownNameError("plot view", view, ("mapping", "working"))
    with s.lock:
        return JSONResponse(payloads.mapping_plots(s) if view == "mapping" else payloads.working_plots(s))


async def save(request: Request) -> Response:
    """Save the working motion to the library: ``{"name", "notes", "overwrite"}`` (timed motions only). Job."""
    st, s = _session(request)
    body = await _json(request)

    name = validate_name(str(body.get("name", "")))
    notes = str(body.get("notes", ""))[:4000]
    overwrite = bool(body.get("overwrite", False))
    force = bool(body.get("force", False))

    def work(report):  # noqa: ANN001, ANN202
        w = s.working
        params = {"notes": notes, "authoring": w.motion.diagnostics.get("authoring", []),
                  "recording": (s.recording or {}).get("name")}
        with st.library_lock:
            # the library copies a recording only when named: the one this session opened
            source = str(s.recording_path) if s.recording_path is not None else None
            # the one verdict decides (library.add judges it again); a failing motion is saved only
            # when the author forces it, and the entry is marked failing
            entry = st.library.add(s.robot, name, w.motion, parameters=params, overwrite=overwrite,
                                   source_demonstration=source, source_label=s.recording_source, force=force)
        s.dirty = False
        return {"saved": entry.summary(), "library": str(st.library.root)}
    return st.submit(s, "save", work)


async def export(request: Request) -> Response:
    """Export the working motion ``{"format", "root", "path", "units", "rate_hz", "force", "gesture_name"}`` into a root. Job."""
    st, s = _session(request)
    body = await _json(request)
    fmt = str(body.get("format", "json"))
    if fmt not in FORMATS:
        raise UnknownNameError("export format", fmt, FORMATS)
    root_index = body.get("root", st.config.exports_root if st.config.exports_root is not None else 0)
    target = st.config.roots.writable(root_index, str(body.get("path", "")))
    units = str(body.get("units", "deg"))
    rate = _number_field(body, "rate_hz", 30.0, 1.0, 200.0)
    force = bool(body.get("force", False))
    extra = {}
    if fmt == "qtrobot-gesture":  # the gesture's <name>: given, else the file name (exports' default)
        extra["gesture_name"] = str(body["gesture_name"]) if body.get("gesture_name") else None

    overwrite = bool(body.get("overwrite", False))

    def work(report):  # noqa: ANN001, ANN202
        report(0.2, "judging and writing")
        # the one verdict, on the motion and on what is written; an existing file only with overwrite
        out = export_motion(s.robot, s.working.motion, fmt, target, units=units, rate_hz=rate, force=force,
                            overwrite=overwrite, **extra).path
        root = st.config.roots.root(root_index)
        s.dirty = False
        return {"format": fmt, "root": root_index, "path": Path(out).relative_to(root.path).as_posix(),
                "bytes": Path(out).stat().st_size}
    return st.submit(s, "export", work)


async def play(request: Request) -> Response:
    """Play the working motion: on the robot if a ROS master answers, else a dry run. Job."""
    st, s = _session(request)
    s.stop_event = threading.Event()
    return st.submit(s, "play", lambda report: play_motion(s.robot, s.working.motion, report, stop=s.stop_event))


async def stop(request: Request) -> Response:
    """Stop the motion playing on the robot: it holds its pose (not a job: answered while play runs)."""
    _, s = _session(request)
    event = getattr(s, "stop_event", None)
    if event is not None:
        event.set()
    return JSONResponse({"stopping": event is not None})


async def job(request: Request) -> Response:
    """A job's state and progress (``?session=ID``: only the session that started it)."""
    st = _studio(request)
    j = st.jobs.get(request.path_params["jid"])
    if j is None or j.session != request.query_params.get("session"):
        raise HTTPException(404, f"unknown job {request.path_params['jid']!r}")
    return JSONResponse(j.to_dict())


# ---------------------------------------------------------------------- errors
async def _retarget_error(request: Request, exc: Exception) -> Response:
    status = 404 if isinstance(exc, UnknownNameError) and "session" in str(exc) else 400
    return JSONResponse({"error": error_message(exc)}, status_code=status)


async def _http_error(request: Request, exc: HTTPException) -> Response:
    return JSONResponse({"error": exc.detail}, status_code=exc.status_code)


async def _unexpected(request: Request, exc: Exception) -> Response:
    if isinstance(exc, _TooLarge):  # a chunked body over the limit, met while an endpoint read it
        return JSONResponse({"error": f"request body too large (limit {exc.limit // 1024} KiB)"}, status_code=413)
    return JSONResponse({"error": error_message(exc)}, status_code=500)


def create_app(config: StudioConfig) -> Starlette:
    """The ASGI application for ``config`` (wrapped in :class:`Guard`; ``app.state.studio`` holds the state)."""
    sid = "/api/sessions/{sid}"
    routes = [
        Route("/", index), Route("/vendor/meshcat.js", meshcat_js),
        Route("/api", api_routes), Route("/api/info", info), Route("/api/files", files),
        Route("/api/library", library_list),
        Route("/api/library/rename", library_rename, methods=["POST"]),
        Route("/api/library/annotate", library_annotate, methods=["POST"]),
        Route("/api/library/delete", library_delete, methods=["POST"]),
        Route(sid + "/library/import", library_import, methods=["POST"]),
        Route(sid + "/library/export", library_export, methods=["POST"]),
        Route("/api/sessions", session_new, methods=["POST"]),
        Route(sid, session_get), Route(sid, session_delete, methods=["DELETE"]),
        Route(sid + "/open", open_file, methods=["POST"]), Route(sid + "/upload", upload, methods=["POST"]),
        Route(sid + "/map", map_motion, methods=["POST"]), Route(sid + "/edit", edit, methods=["POST"]),
        Route(sid + "/fix", fix, methods=["POST"]), Route(sid + "/fix/accept", fix_accept, methods=["POST"]),
        Route(sid + "/fix/reject", fix_reject, methods=["POST"]),
        Route(sid + "/undo", undo, methods=["POST"]), Route(sid + "/redo", redo, methods=["POST"]),
        Route(sid + "/time", time_motion, methods=["POST"]), Route(sid + "/scene", scene),
        Route(sid + "/plots", plots), Route(sid + "/save", save, methods=["POST"]),
        Route(sid + "/export", export, methods=["POST"]), Route(sid + "/play", play, methods=["POST"]),
        Route(sid + "/stop", stop, methods=["POST"]),
        Route("/api/jobs/{jid}", job),
        Mount("/static", app=StaticFiles(directory=STATIC), name="static"),
    ]
    handlers = {RetargetError: _retarget_error, SolverError: _retarget_error, HTTPException: _http_error,
                ValueError: _retarget_error, Exception: _unexpected}
    app = Starlette(routes=routes, exception_handlers=handlers)
    studio = Studio(config)
    app.state.studio = studio
    guarded = Guard(app, studio)
    guarded.state = app.state  # type: ignore[attr-defined]
    return guarded  # type: ignore[return-value]
