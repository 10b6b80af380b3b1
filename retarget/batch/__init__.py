"""Batch work over whole datasets: one task per recording, on a process pool or a Dask cluster.

Layers (each a small module):

* :mod:`.store` - the output folder: ``manifest.json`` (the job: kind, settings, robot
  profile, every file with its key), ``results/<key>.json`` (one deterministic JSON per
  file, written atomically when it finishes) and ``results/<key>.npz`` (the per-frame
  arrays a pooled summary needs), ``motions/`` (``retarget batch``), ``journal.jsonl``
  (which run and which worker computed what, when). Resuming = skipping keys whose
  result says ``ok``.
* :mod:`.tasks` - :class:`~.tasks.Task` and :func:`~.tasks.run_task`, the picklable
  per-file work (compare, retarget, retarget + time + playback check). Workers read the
  recording from its path and set the robot model up once per process
  (:func:`~.tasks.worker_context`).
* :mod:`.engines` - where tasks run: :class:`~.engines.LocalEngine` (this process or a
  process pool) and :class:`~.engines.DaskEngine` (a ``distributed.LocalCluster`` or an
  existing scheduler); both submit incrementally (a bounded window in flight) and retry a
  task whose worker died, a bounded number of times.
* :mod:`.runner` - :func:`~.runner.run_batch`: folder check, manifest, resume, engine,
  progress bar (done / failed / remaining, files/s), results as they finish, and the
  file entries read back from the store in manifest order.

The answers do not depend on the engine: a file's result is a pure function of the file,
the settings and the robot profile, written with sorted keys and Python's shortest
round-trip float repr; summaries are computed afterwards from the stored results in the
manifest's order. The only exception is measured wall time (``ms_per_frame``, see
:data:`.store.MEASURED_KEYS`).
"""
