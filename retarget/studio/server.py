"""Run the studio: uvicorn on 127.0.0.1 (another address only when asked), browser opened."""

from __future__ import annotations

import os
import threading
import webbrowser
from collections.abc import Sequence
from pathlib import Path

from retarget.errors import InputError
from retarget.studio.paths import Root, Roots, make_roots
from retarget.library import default_library_dir
from retarget.studio.app import StudioConfig, create_app
from retarget.studio.persist import default_state_dir

#: Hosts that mean "this machine only".
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def sample_dir() -> Path:
    """The bundled sample recordings (a read-only root)."""
    return Path(__file__).resolve().parents[1] / "data" / "samples"


def build_config(*, roots: Sequence[str] = (), library: str | None = None, files: Sequence[str] = (),
                 host: str = "127.0.0.1", port: int = 8765, max_upload_mb: float = 20.0,
                 robot=None, exports: str | None = None,  # noqa: ANN001 - robot: retarget.robot.Robot
                 sessions: str | None | bool = None):  # noqa: ANN201
    """A :class:`~retarget.studio.app.StudioConfig` from command-line values.

    Roots: the ``roots`` given (default: the current folder) and each FILE's folder, read-only
    (the studio never writes into a recordings folder), the bundled samples (read-only), and the
    export folder ``exports`` (default ``./retarget-exports``, created; the one writable root).
    The library folder is created if missing. ``sessions``: the autosave folder (default
    :func:`retarget.studio.persist.default_state_dir`; False: sessions are not kept).
    """
    folders = [str(Path(r)) for r in roots] or [os.getcwd()]
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise InputError("no such file", file=str(f))
        folders.append(str(p.resolve().parent))
    out = Path(exports).expanduser() if exports else Path(os.getcwd()) / "retarget-exports"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the export folder ({exc.strerror})", file=str(out)) from None
    readable = make_roots([], read_only=[*folders, sample_dir()])
    out = out.resolve()
    if out in {r.path for r in readable}:  # named as a root too: that root is the export folder
        all_roots = tuple(Root(r.label, r.path, r.path == out) for r in readable)
    else:
        taken = {r.label for r in readable}
        label = "exports" if "exports" not in taken else f"exports ({out.name})"
        all_roots = (*readable, Root(label, out, True))
    exports_root = next(i for i, r in enumerate(all_roots) if r.writable)
    lib = Path(library).expanduser() if library else default_library_dir()
    try:
        lib.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the library folder ({exc.strerror})", file=str(lib)) from None
    r = Roots(all_roots)
    initial = tuple(loc for loc in (r.locate(f) for f in files) if loc is not None)
    hosts = {"127.0.0.1", "localhost", "[::1]", host}
    if not (1 <= max_upload_mb <= 2048):
        raise InputError(f"--max-upload-mb must be in [1, 2048], got {max_upload_mb}")
    state = None if sessions is False else (Path(str(sessions)).expanduser() if sessions else default_state_dir())
    return StudioConfig(roots=r, library_dir=lib.resolve(), allowed_hosts=tuple(sorted(hosts)),
                        max_upload_bytes=int(max_upload_mb * 1024 * 1024), initial_files=initial, robot=robot,
                        state_dir=state, exports_root=exports_root)


def serve(config, *, host: str = "127.0.0.1", port: int = 8765, open_browser: bool = True,  # noqa: ANN001
          log_level: str = "warning") -> None:
    """Serve until Ctrl-C; prints the URL, opens it unless ``open_browser`` is False."""
    import uvicorn


    app = create_app(config)
    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}/"
    if host not in LOOPBACK:
        print(f"retarget studio: WARNING listening on {host}: other machines can reach it (token still required)")
    print(f"retarget studio: {url}  (library {config.library_dir}; Ctrl-C to stop)", flush=True)
    if open_browser:
        threading.Timer(0.8, lambda: webbrowser.open(url)).start()
    try:
        uvicorn.run(app, host=host, port=port, log_level=log_level, access_log=False)
    finally:
        studio = app.state.studio
        studio.jobs.shutdown()
        for session in list(studio.sessions.values()):
            session.close()


class ServerThread:
    """A uvicorn server on a background thread (tests, benchmarks, scripts).

    ``port=0`` takes a free port; :attr:`url` and :attr:`bound` tell where it listens.
    """

    def __init__(self, config, *, host: str = "127.0.0.1", port: int = 0) -> None:  # noqa: ANN001
        import uvicorn


        self.app = create_app(config)
        self.server = uvicorn.Server(uvicorn.Config(self.app, host=host, port=port, log_level="warning",
                                                    access_log=False, lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, name="studio-server", daemon=True)

    def __enter__(self) -> "ServerThread":
        import time

        self.thread.start()
        end = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > end or not self.thread.is_alive():
                raise RuntimeError("studio server did not start")
            time.sleep(0.02)
        sock = self.server.servers[0].sockets[0]
        self.bound = sock.getsockname()[:2]
        self.url = f"http://{self.bound[0]}:{self.bound[1]}/"
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(10)
        studio = self.app.state.studio
        studio.jobs.shutdown()
        for session in list(studio.sessions.values()):
            session.close()
