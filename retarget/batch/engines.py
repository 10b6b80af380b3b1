"""Where batch tasks run: this process, a process pool, or a Dask distributed cluster.

One protocol (:class:`Engine`): a context manager whose :meth:`~Engine.map_unordered`
takes an *iterable* of tasks and yields ``(task, outcome or exception)`` as tasks finish.
Tasks are submitted incrementally: at most :attr:`~Engine.window` are in flight, so the
client holds a bounded number of tasks and results whatever the dataset's size.

Retries cover a worker that dies (killed, out of memory), never a file that fails for
its own reasons (:func:`retarget.batch.tasks.run_task` returns those as outcomes):

* :class:`LocalEngine` rebuilds a broken process pool and reruns the tasks that were in
  it one at a time (a death then is that task's own), each at most ``max_attempts`` times.
* :class:`DaskEngine` leaves it to the scheduler: a task whose worker died is
  rescheduled on another worker; after ``max_attempts`` deaths it fails with
  ``KilledWorker`` (``distributed.scheduler.allowed-failures`` = ``max_attempts - 1``,
  set for a cluster it starts; an external scheduler keeps its own setting).
"""

from __future__ import annotations

import logging
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from retarget.errors import InputError
from retarget.batch.tasks import warm_or_defer

#: Engine names of ``--engine``.
ENGINES: tuple[str, ...] = ("local", "dask")
#: How many times a task may be started in all when workers die under it.
MAX_ATTEMPTS = 3
#: Tasks in flight per worker (enough to keep each busy while the client writes results).
WINDOW_PER_WORKER = 2
#: Seconds to wait for an external scheduler and its workers.
CONNECT_TIMEOUT_S = 60.0
CLUSTER_EXTRA = 'pip install "qt-retarget[cluster]"'

TaskFunc = Callable[[Any], Any]


class WorkerLost(RuntimeError):
    """A task's worker process died ``attempts`` times while running it."""


class Engine(Protocol):
    """Runs picklable ``func(task)`` calls (see the module docstring)."""

    name: str

    def __enter__(self) -> "Engine": ...

    def __exit__(self, *exc: object) -> None: ...

    @property
    def workers(self) -> int: ...

    @property
    def window(self) -> int: ...

    def describe(self) -> dict[str, Any]: ...

    def map_unordered(self, func: TaskFunc, tasks: Iterable[Any]) -> Iterator[tuple[Any, Any]]: ...


def require_distributed() -> Any:
    """The ``distributed`` module, or a one-line InputError telling how to install it."""
    try:
        import distributed
    except ImportError:
        raise InputError(f"--engine dask needs Dask distributed, which is not installed: {CLUSTER_EXTRA}") from None
    return distributed


def make_engine(name: str = "local", *, workers: int | None = None, scheduler: str | None = None,
                profile: Any = None, max_attempts: int = MAX_ATTEMPTS) -> Engine:
    """The engine ``--engine NAME [--scheduler ADDR] [--workers N]`` asks for (not started yet).

    Raises:
        InputError: an unknown engine, ``--scheduler`` without ``--engine dask``, bad ``workers``,
            or ``dask`` without distributed installed.
    """
    if name not in ENGINES:
        from retarget.errors import UnknownNameError

        raise UnknownNameError("engine", name, ENGINES)
    if workers is not None and workers < 1:
        raise InputError("--workers must be at least 1")
    if name == "local":
        if scheduler:
            raise InputError("--scheduler needs --engine dask")
        return LocalEngine(workers, profile=profile, max_attempts=max_attempts)
    require_distributed()
    return DaskEngine(scheduler, workers, profile=profile, max_attempts=max_attempts)


# ----------------------------------------------------------------------------- local
class LocalEngine:
    """This process (``workers=1``) or a pool of worker processes (``workers=None``: one per core).

    Each pool process is warmed once (:func:`retarget.batch.tasks.warm`) and keeps its
    robot model for every task it runs.
    """

    name = "local"

    def __init__(self, workers: int | None = None, *, profile: Any = None, max_attempts: int = MAX_ATTEMPTS) -> None:
        self._workers = max(1, int(workers or os.cpu_count() or 1))
        self.profile = profile
        self.max_attempts = max_attempts
        self._pool: Any = None

    @property
    def workers(self) -> int:
        return self._workers

    @property
    def window(self) -> int:
        return WINDOW_PER_WORKER * self._workers

    def limit(self, n_tasks: int) -> None:
        """Use no more processes than there are tasks."""
        self._workers = max(1, min(self._workers, n_tasks))

    def describe(self) -> dict[str, Any]:
        return {"engine": "local", "workers": self._workers,
                "where": "this process" if self._workers == 1 else "process pool"}

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc: object) -> None:
        self._shutdown()

    def _start(self) -> Any:
        from concurrent.futures import ProcessPoolExecutor


        self._pool = ProcessPoolExecutor(max_workers=self._workers, initializer=warm_or_defer,
                                         initargs=(self.profile,))
        return self._pool

    def _shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def map_unordered(self, func: TaskFunc, tasks: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        if self._workers == 1:
            for task in tasks:
                yield task, func(task)
            return
        yield from self._pooled(func, iter(tasks))

    def _pooled(self, func: TaskFunc, tasks: Iterator[Any]) -> Iterator[tuple[Any, Any]]:
        """A window of tasks on the pool. A dead worker breaks the whole pool and fails every
        task in it, so those tasks are then run one at a time on a fresh pool: a death while
        alone is that task's own, and a task that dies ``max_attempts`` times in all is lost."""
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pool = self._start()
        pending: dict[Any, Any] = {}
        suspects: deque[tuple[Any, int]] = deque()  # (task, deaths so far)
        exhausted = False
        try:
            while True:
                if suspects:
                    task, deaths = suspects.popleft()
                    try:
                        yield task, pool.submit(func, task).result()
                    except BrokenProcessPool:
                        pool = self._restart()
                        if deaths + 1 < self.max_attempts:
                            suspects.appendleft((task, deaths + 1))
                        else:
                            yield task, WorkerLost(f"its worker process died {deaths + 1} times while running it")
                    except Exception as exc:  # noqa: BLE001 - the task's failure is reported, not raised
                        yield task, exc
                    continue
                while not exhausted and len(pending) < self.window:
                    task = next(tasks, None)
                    if task is None:
                        exhausted = True
                    else:
                        pending[pool.submit(func, task)] = task
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                broken = False
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        yield task, fut.result()
                    except BrokenProcessPool:
                        broken = True
                        suspects.append((task, 1))
                    except Exception as exc:  # noqa: BLE001
                        yield task, exc
                if broken:  # the rest of the pool's tasks fail with it: run them alone
                    suspects.extend((task, 1) for task in pending.values())
                    pending.clear()
                    pool = self._restart()
        finally:
            self._shutdown()

    def _restart(self) -> Any:
        self._shutdown()
        return self._start()


# ----------------------------------------------------------------------------- dask
class DaskEngine:
    """Dask distributed: a ``LocalCluster`` started here (``scheduler=None``: ``workers``
    processes, one thread each, on 127.0.0.1) or the cluster at ``scheduler``
    (``tcp://HOST:PORT``; with ``workers``, wait until that many have joined)."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *, profile: Any = None,
                 max_attempts: int = MAX_ATTEMPTS) -> None:
        self.scheduler = scheduler
        self.requested = workers
        self.profile = profile
        self.max_attempts = max_attempts
        self.client: Any = None
        self.cluster: Any = None
        self._config: Any = None

    @property
    def workers(self) -> int:
        return len(self.client.nthreads()) if self.client is not None else int(self.requested or 0)

    @property
    def window(self) -> int:
        threads = sum(self.client.nthreads().values()) if self.client is not None else 1
        return WINDOW_PER_WORKER * max(1, threads)

    def describe(self) -> dict[str, Any]:
        return {"engine": "dask", "workers": self.workers,
                "where": self.scheduler or "LocalCluster on 127.0.0.1"}

    def __enter__(self) -> "DaskEngine":
        import dask

        distributed = require_distributed()
        self._config = dask.config.set({"distributed.scheduler.allowed-failures": self.max_attempts - 1})
        self._config.__enter__()
        try:
            if self.scheduler is None:
                n = max(1, int(self.requested or os.cpu_count() or 1))
                self.cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                        host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                                        silence_logs=logging.ERROR)
                self.client = distributed.Client(self.cluster)
            else:
                try:
                    self.client = distributed.Client(self.scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
                except (OSError, TimeoutError, ValueError) as exc:
                    raise InputError(f"--scheduler {self.scheduler}: cannot connect ({exc})") from None
            try:
                self.client.wait_for_workers(self.requested or 1, timeout=CONNECT_TIMEOUT_S)
            except (TimeoutError, OSError) as exc:
                raise InputError(f"--scheduler {self.scheduler}: fewer than {self.requested or 1} worker(s) "
                                 f"joined within {CONNECT_TIMEOUT_S:.0f} s ({exc})") from None
            from retarget.batch._dask_plugin import WarmUp

            self.client.register_plugin(WarmUp(self.profile), name="retarget-warm-up")
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for thing in (self.client, self.cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # noqa: BLE001 - closing a dead cluster must not hide the real error
                    pass
        self.client = self.cluster = None
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None

    def map_unordered(self, func: TaskFunc, tasks: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        distributed = require_distributed()
        tasks = iter(tasks)
        by_key: dict[str, Any] = {}
        running = distributed.as_completed()

        def submit_next() -> bool:
            task = next(tasks, None)
            if task is None:
                return False
            # the key names the file, so a cluster's dashboard and logs say which file a task is
            key = f"retarget-{getattr(task, 'kind', 'task')}-{getattr(task, 'key', '')}-{uuid.uuid4().hex[:8]}"
            by_key[key] = task
            running.add(self.client.submit(func, task, key=key, pure=False, retries=1))
            return True

        for _ in range(self.window):
            if not submit_next():
                break
        for fut in running:
            task = by_key.pop(fut.key)
            try:
                result: Any = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker and task errors become the file's error
                result = exc
            fut.release()
            yield task, result
            submit_next()
