"""Dask worker preload for tests/test_batch_dask.py: holds one task mid-run on request.

When ``$RETARGET_TEST_HOLD/armed`` exists, a worker starting the task of the file key in
``armed`` writes its pid to ``holding`` and waits (at most 120 s) until ``released``
exists, so the test can kill the worker, or the client, while that task is certainly
running - no race with the task's own duration. Test scaffolding only: it replaces
``retarget.batch.tasks.run_task`` in the worker processes the test starts.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import retarget.batch.tasks as tasks

# a preload may be executed more than once in a worker process: wrap the original only
_run_task = getattr(tasks, "_run_task_unheld", tasks.run_task)
tasks._run_task_unheld = _run_task


def _held(task, context=None):  # noqa: ANN001, ANN202 - same signature as run_task
    hold = Path(os.environ.get("RETARGET_TEST_HOLD", "/nonexistent"))
    armed = hold / "armed"
    if armed.is_file() and armed.read_text().strip() == task.key and not (hold / "released").exists():
        (hold / f"holding.{os.getpid()}").write_text(str(os.getpid()))
        t0 = time.monotonic()
        while not (hold / "released").exists() and time.monotonic() - t0 < 120:
            time.sleep(0.02)
    return _run_task(task, context)


tasks.run_task = _held
