"""Background jobs: long work runs off the event loop; the page polls progress.

One worker thread runs jobs in submission order. The collision model, the optimiser's
compiled problems and Pinocchio's data are not safe to share between threads, so one
worker serialises every use of them while the server (event loop) keeps answering.
"""

from __future__ import annotations

import itertools
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from retarget.errors import RetargetError
from retarget.studio.wording import page_terms
from solvers.errors import SolverError

#: Finished jobs kept for polling.
KEEP_FINISHED = 200


@dataclass
class Job:
    """One unit of background work.

    Attributes:
        id: ``"j<n>"``.
        session: id of the session it belongs to (a tab may only poll its own).
        kind: what it does ("map", "time", ...).
        state: ``queued`` | ``running`` | ``done`` | ``error``.
        progress: 0..1 (stage-wise: the library's solvers report no finer progress).
        stage: one line on what runs now.
        result: JSON-ready result when done; ``error``: one-line message when failed.
    """

    id: str
    session: str
    kind: str
    state: str = "queued"
    progress: float = 0.0
    stage: str = "queued"
    result: Any = None
    error: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None

    def report(self, progress: float, stage: str) -> None:
        """Called by the work itself as it passes a stage."""
        self.progress = max(self.progress, min(max(float(progress), 0.0), 1.0))
        self.stage = stage

    def to_dict(self) -> dict[str, Any]:
        now = time.time()
        return {"id": self.id, "session": self.session, "kind": self.kind, "state": self.state,
                "progress": round(self.progress, 3), "stage": self.stage, "result": self.result,
                "error": self.error,
                "elapsed_s": round((self.finished or now) - (self.started or now), 3)}


def error_message(exc: BaseException) -> str:
    """One line for the page: the library's own message, else the type and text (never a traceback)."""

    if isinstance(exc, (RetargetError, SolverError)):
        return page_terms(str(exc))
    if isinstance(exc, (OSError,)):
        return f"{exc.strerror or exc}" + (f" ({exc.filename})" if getattr(exc, "filename", None) else "")
    return f"unexpected {type(exc).__name__}: {exc}"


class JobRunner:
    """Runs ``work(job)`` callables on one worker thread and keeps their state."""

    def __init__(self, log: Callable[[str], None] | None = None) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="studio-job")
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._log = log

    def submit(self, session: str, kind: str, work: Callable[[Job], Any]) -> Job:
        job = Job(id=f"j{next(self._ids)}", session=session, kind=kind)
        with self._lock:
            self._jobs[job.id] = job
            self._trim()
        self._pool.submit(self._run, job, work)
        return job

    def _run(self, job: Job, work: Callable[[Job], Any]) -> None:
        job.state, job.started, job.stage = "running", time.time(), "started"
        try:
            job.result = work(job)
            job.progress, job.stage, job.state = 1.0, "done", "done"
        except Exception as exc:  # noqa: BLE001 - every failure becomes one line in the page
            job.error, job.state, job.stage = error_message(exc), "error", "failed"
            if self._log is not None and not isinstance(exc, RetargetError):
                self._log("".join(traceback.format_exception(exc)))
        finally:
            job.finished = time.time()

    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def _trim(self) -> None:
        done = [j for j in self._jobs.values() if j.finished is not None]
        for j in sorted(done, key=lambda j: j.finished or 0)[:-KEEP_FINISHED]:
            self._jobs.pop(j.id, None)

    def wait(self, job: Job, timeout_s: float = 600.0) -> Job:
        """Block until ``job`` finishes (tests, scripts)."""
        end = time.time() + timeout_s
        while job.finished is None and time.time() < end:
            time.sleep(0.01)
        return job

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
