"""One batch job from start to finish: check the output folder, write the manifest, skip
finished files on ``--resume``, run the rest on an engine with a progress bar, store each
outcome as it arrives, and read every entry back from the store in manifest order."""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from retarget.batch.store import JOB_FIELDS, Recording, ResultStore, public_entry, recording_keys
from retarget.errors import InputError
from retarget.batch.tasks import Outcome, Task, error_line, run_task
from retarget.batch.engines import LocalEngine
from retarget.evaluation.per_file import collect_items


@dataclass(frozen=True)
class BatchRun:
    """What :func:`run_batch` did.

    Attributes:
        files: every recording's entry, in manifest order (``"error"`` = failed).
        recordings: the recordings with their keys, same order.
        store: the output folder.
        engine: ``{"engine", "workers", "where"}`` of the engine that ran this time.
        computed: keys computed by this run (the others were finished before: ``--resume``).
        run_id: this run's id in the journal.
    """

    files: list[dict[str, Any]]
    recordings: list[Recording]
    store: ResultStore
    engine: dict[str, Any]
    computed: list[str]
    run_id: str


def recordings_of(inputs: Iterable[str | os.PathLike[str]], column_map: str | None = None) -> list[Recording]:
    """The recordings under ``inputs`` (see :func:`retarget.evaluation.per_file.collect_recordings`) with keys;
    ``column_map``: files no reader recognises are read through it."""
    items = collect_items(inputs, column_map)
    keys = recording_keys([rel for _, _, rel in items])
    return [Recording(str(path), dataset, key) for (path, dataset, _), key in zip(items, keys)]


def _check_job(store: ResultStore, job: Mapping[str, Any], *, resume: bool, overwrite: bool) -> None:
    """Refuse to mix runs: a resumed job must be the same job; a new one must not bury old results."""
    old = store.read_manifest()
    if resume:
        if old is not None:
            for k in JOB_FIELDS:
                if old.get(k) != job.get(k):
                    raise InputError(f"--resume: {store.root} holds a run with other {k} "
                                     f"({old.get(k)!r}, now {job.get(k)!r}); use the same options or another --out")
        return
    if store.has_results():
        if not overwrite:
            raise InputError(f"{store.root} holds results of an earlier run: --resume continues it, "
                             "--overwrite discards it")
        store.discard()


class _Idle:
    """Stands in for an engine when nothing is left to do (a finished run resumed)."""

    def __enter__(self) -> "_Idle":
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def run_batch(
    robot: Any,
    kind: str,
    inputs: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    methods: Sequence[str],
    settings: Mapping[str, Any],
    engine: Any,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    per_file: Callable[..., Any] | None = None,
    in_process_robot: bool = True,
) -> BatchRun:
    """Run ``kind`` (:data:`retarget.batch.tasks.KINDS`) on every recording of ``inputs``.

    Args:
        out_dir: the output folder (created here; ``retarget compare/batch`` check it before any work).
        settings: JSON-ready options of the job, recorded in the manifest and given to each task.
        engine: an unstarted :class:`retarget.batch.engines.Engine` (entered here).
        resume: keep the results of finished files of the same job; redo failed and missing ones.
        overwrite: discard an earlier run's results in ``out_dir`` (without it they are refused).
        robot: the :class:`retarget.robot.Robot` of the job; tasks carry its profile and each
            worker process builds its own once (an in-process run uses ``robot`` itself).
        in_process_robot: an in-process run (local engine, one worker) uses ``robot`` itself
            (its loaded models) rather than building one from the profile.

    Raises:
        InputError: ``out_dir`` is a file or holds another job; no recordings under ``inputs``.
    """
    store = ResultStore(out_dir).create()
    recordings = recordings_of(inputs, settings.get("column_map"))
    profile = robot.profile  # resolved here: a worker's environment must not choose the robot
    job = {"kind": kind, "methods": list(methods), "settings": dict(settings), "robot_profile": profile.describe()}
    _check_job(store, job, resume=resume, overwrite=overwrite)
    store.write_manifest({**job, "files": [r._asdict() for r in recordings]})
    todo = [r for r in recordings if not (resume and store.finished(r.key))]
    run_id = f"{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:6]}"
    tasks = (Task(kind, r.file, r.dataset, r.key, tuple(methods), dict(settings), profile, per_file) for r in todo)

    in_process = isinstance(engine, LocalEngine) and engine.workers == 1
    func = partial(run_task, robot=robot) if in_process_robot and in_process else run_task
    computed: list[str] = []
    failed = 0
    from tqdm import tqdm

    if hasattr(engine, "limit"):
        engine.limit(len(todo))  # no more local processes than files to do
    bar = tqdm(total=len(recordings), initial=len(recordings) - len(todo), desc=kind, unit="file",
               disable=not progress or not todo, dynamic_ncols=True, file=sys.stderr)
    description = engine.describe()
    try:
        with engine if todo else _Idle():
            description = engine.describe()
            bar.set_description(f"{kind} ({description['engine']}, {description['workers']} worker(s))")
            for task, res in (engine.map_unordered(func, tasks) if todo else ()):
                if not isinstance(res, Outcome):  # the engine gave up on it (a dying worker, ...)
                    res = Outcome(task.key, {"error": error_line(res), "file": task.file, "dataset": task.dataset})
                store.write_result(res.key, res.entry, res.arrays, res.motions)
                store.log({"run": run_id, "key": res.key, "ok": res.ok, "worker": res.worker,
                           "seconds": round(res.seconds, 4), "setups": res.setups, "at": time.time()})
                computed.append(res.key)
                failed += not res.ok
                bar.set_postfix(failed=failed, remaining=len(todo) - len(computed), refresh=False)
                bar.update(1)
    finally:
        bar.close()
    store.write_manifest({**job, "files": [r._asdict() for r in recordings],
                          "last_run": {"run": run_id, **description, "computed": len(computed),
                                       "kept": len(recordings) - len(todo), "failed_now": failed}})
    files = []
    for r in recordings:
        entry = store.read_entry(r.key)
        files.append(public_entry(entry) if entry is not None else
                     {"file": r.file, "dataset": r.dataset, "error": "no result (run interrupted)"})
    return BatchRun(files, recordings, store, description, computed, run_id)
