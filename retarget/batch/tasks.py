"""The per-file work of a batch run, as picklable top-level functions of small arguments.

A :class:`Task` names a recording by its path (the worker reads it: the client never
holds recordings), the job's settings and the robot profile the client resolved (a
worker's own environment does not decide the robot). :func:`run_task` returns an
:class:`Outcome` and raises only if the process itself is going down: a file that fails
for its own reasons (bad input, a solver that gives up) is an outcome with a one-line
``error``, so an engine never retries it.

The robot model, its collision model and the optimiser's compiled CasADi functions
(cached by :mod:`retarget.mapping.optimised.compiled` per model) are set up once per
process and profile (:func:`worker_robot`), not per file; engines warm it when a
worker starts.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from retarget.batch.store import encode_evaluations
from retarget.checks.playback import with_playback_check
from retarget.checks.verdict import check as check_verdict
from retarget.errors import RetargetError
from retarget.mapping import METHODS, get_method
from retarget.motion.timing import time_motion, verify_motion
from retarget.motion.transitions import with_transitions
from retarget.robot import Robot, RobotProfile
from solvers.errors import SolverError
from retarget.evaluation.per_file import compare_one, load_recording, split_result

#: What a batch task does with its recording.
KINDS: tuple[str, ...] = ("compare", "run", "time")
#: Longest error line kept for a failed file.
MAX_ERROR_CHARS = 500


@dataclass(frozen=True)
class Task:
    """One recording to process.

    Attributes:
        kind: one of :data:`KINDS`.
        file: the recording's path, as every worker can reach it.
        dataset: its dataset name (recorded in its entry).
        key: its key in the output folder (:func:`retarget.batch.store.recording_keys`).
        methods: mapping method names (``run``/``time``: the first one only).
        options: the job's settings (JSON-ready: mirror, mode, max_frames, timing options).
        profile: the :class:`retarget.robot.RobotProfile` to work under.
        per_file: ``compare`` only: replaces :func:`retarget.evaluation.per_file.compare_one`.
    """

    kind: str
    file: str
    dataset: str
    key: str
    methods: tuple[str, ...]
    options: Mapping[str, Any]
    profile: Any
    per_file: Callable[..., Any] | None = None


@dataclass(frozen=True)
class Outcome:
    """What a task produced (small: the recording itself never comes back).

    Attributes:
        key: the task's key.
        entry: JSON-ready per-file entry; ``"error"`` in it = the file failed.
        arrays: per-frame arrays for pooled summaries (``"<method>.<field>"``).
        motions: motion files to write, name relative to ``motions/`` -> JSON text.
        worker: ``host:pid`` of the process that ran it.
        seconds: wall time of the task, s.
        setups: robot model set-ups this process had made when the task ended (1 per profile
            when the per-process reuse works).
    """

    key: str
    entry: dict[str, Any]
    arrays: dict[str, Any] = field(default_factory=dict)
    motions: dict[str, str] = field(default_factory=dict)
    worker: str = ""
    seconds: float = 0.0
    setups: int = 0

    @property
    def ok(self) -> bool:
        return "error" not in self.entry


#: This process's robots, one per profile: built once per worker process (tasks carry the
#: picklable RobotProfile, never a Robot with its loaded models).
_ROBOTS: dict[Any, Any] = {}
_SETUPS = [0]  # model set-ups made by this process (a fact the journal records)


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def worker_robot(profile: Any = None) -> Any:
    """This process's :class:`retarget.robot.Robot` of ``profile`` (None: stock V1), built with
    its model and collision model on first use, then reused by every task of the profile."""
    profile = profile or RobotProfile()
    robot = _ROBOTS.get(profile)
    if robot is None:
        profile.check_files()  # a bad file fails here, naming it
        robot = Robot(profile)
        robot.collision_model  # noqa: B018 - load model and collision model now, once per process
        _ROBOTS[profile] = robot
        _SETUPS[0] += 1
    return robot


def warm(profile: Any = None) -> None:
    """Set this process up before its first task: robot models and the mapping modules."""
    worker_robot(profile)

    for name in METHODS:
        get_method(name)


def warm_or_defer(profile: Any = None) -> None:
    """:func:`warm`, leaving a failure (an unreadable limits file on this node...) to be
    reported by each task for its file instead of killing the worker at start."""
    try:
        warm(profile)
    except Exception:  # noqa: BLE001 - run_task meets the same error and records it per file
        pass


def error_line(exc: BaseException) -> str:
    """One line naming what went wrong (the library's errors already name file/frame/joint)."""
    text = str(exc) if isinstance(exc, (RetargetError, SolverError)) else f"{type(exc).__name__}: {exc}"
    line = " ".join(text.split()) or type(exc).__name__
    return line if len(line) <= MAX_ERROR_CHARS else line[: MAX_ERROR_CHARS - 3] + "..."


def run_task(task: Task, robot: Any = None) -> Outcome:
    """Do ``task`` (see the module docstring) for ``robot`` (in-process runs: the caller's
    :class:`retarget.robot.Robot`; default: this process's of ``task.profile``)."""
    t0 = time.perf_counter()
    arrays: dict[str, Any] = {}
    motions: dict[str, str] = {}
    try:
        robot = robot if robot is not None else worker_robot(task.profile)
        work = {"compare": _compare, "run": _retarget, "time": _retarget_and_time}[task.kind]
        entry, arrays, motions = work(task, robot)
    except Exception as exc:  # noqa: BLE001 - a file's own failure is its result, not the run's
        entry = {"error": error_line(exc)}
    entry = {**entry, "file": task.file, "dataset": task.dataset}
    return Outcome(task.key, entry, arrays, motions, worker_id(), time.perf_counter() - t0, _SETUPS[0])


# ----------------------------------------------------------------------------- kinds
def _compare(task: Task, robot: Any) -> tuple[dict[str, Any], dict[str, Any], dict[str, str]]:

    options = dict(task.options)
    if task.per_file is None:
        result = compare_one(robot, task.file, task.methods, options)
    else:
        result = task.per_file(task.file, task.methods, options)
    entry, evaluations = split_result(result, task.file)
    return entry, encode_evaluations(evaluations), {}


def _map(task: Task, robot: Any) -> tuple[Any, Any]:
    """The recording (cleaned, cut to ``max_frames``) and its mapped motion, stamped with the profile."""
    opts = task.options
    demo = load_recording(task.file, opts.get("max_frames"))
    method = task.methods[0]
    options: dict[str, Any] = {"mirror": bool(opts.get("mirror"))}
    if opts.get("neutral_head") is not None:
        options["neutral_head"] = opts["neutral_head"]
    if method == "optimised":
        options.update(mode=opts.get("mode") or "trajectory")
    return demo, robot.stamp(get_method(method)(robot, demo, **options))


def _motion_text(path: Any) -> str:
    import json

    return json.dumps(path.to_dict(), indent=1)


def _retarget(task: Task, robot: Any) -> tuple[dict[str, Any], dict[str, Any], dict[str, str]]:
    demo, path = _map(task, robot)
    diag = path.diagnostics
    entry = {"motion": f"motions/{task.key}.json", "method": path.method, "frames": path.n_frames,
             "duration_s": path.duration_s, "repairs": len(demo.repairs), "kind": demo.kind,
             "clipped_total": diag.get("clipped_total"), "fallback_frames": len(diag.get("fallbacks", []) or []),
             "robot": path.robot}
    return entry, {}, {f"{task.key}.json": _motion_text(path)}


def _retarget_and_time(task: Task, robot: Any) -> tuple[dict[str, Any], dict[str, Any], dict[str, str]]:
    """Map, time under the profile's servo limits, verify on the samples, check playback (5 ms)."""
    opts = task.options
    demo, path = _map(task, robot)
    limits = robot.limits.reordered(path.joint_names)  # the robot's, never the motion's own
    cm = None if opts.get("no_collision_check") else robot.collision_model
    timed = time_motion(path, policy=opts.get("policy") or "optimal", limits=limits, dt=float(opts.get("dt", 0.005)),
                        smooth_sigma=float(opts.get("smooth", 2.0)), collision_model=cm)
    if opts.get("transitions"):
        timed = with_transitions(timed, limits=limits, collision_model=cm)
    timed = robot.stamp(timed, timed=True)
    check = verify_motion(timed, limits)
    playback = verdict = None
    if cm is not None:
        timed, report = with_playback_check(timed, cm)
        playback = report.summary()
        # the one verdict, as `retarget time` judges it; a failing motion is written marked
        # (a batch records every file's result rather than stopping the run)
        verdict = check_verdict(robot, timed)
        if not verdict.ok:
            timed = verdict.mark(timed)
    entry = {"motion": f"motions/{task.key}.json", "method": path.method, "frames": path.n_frames,
             "source_duration_s": path.duration_s, "duration_s": timed.duration_s, "samples": timed.n_frames,
             "policy": opts.get("policy") or "optimal", "repairs": len(demo.repairs), "kind": demo.kind,
             "timing_report": list(timed.diagnostics.get("timing", {}).get("report", [])),
             **check.as_dict(), "playback": playback, "robot": timed.robot,
             "verdict": None if verdict is None else verdict.as_dict()}
    entry["ok"] = bool(check.ok and (verdict is None or verdict.ok))  # timed within the limits, and judged safe
    return entry, {}, {f"{task.key}.json": _motion_text(timed)}
