"""``retarget batch run|time``: every recording of a dataset into motion files, on a pool or a cluster."""

from __future__ import annotations

import argparse
import json

from retarget.cli import _numbers as num
from retarget.cli._batch_args import add_engine_arguments, check_engine_arguments, engine_note
from retarget.cli._mapping_args import add_neutral_head_argument, neutral_head_options

METHOD_CHOICES = ("linear", "volumetric", "optimised")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings (a directory = its recordings, recursively)")
    p.add_argument("--method", choices=METHOD_CHOICES, default="linear",
                   help="mapping method (default: linear, as retarget run)")
    p.add_argument("--mode", choices=("trajectory", "streaming"), default="trajectory",
                   help="optimised method only (default: trajectory)")
    p.add_argument("--mirror", action="store_true", help="the robot mirrors the performer")
    add_neutral_head_argument(p)
    p.add_argument("--max-frames", type=num.count(1), default=None, metavar="N", help="use only the first N frames of each file")
    p.add_argument("--json", action="store_true", help="print the run's summary as JSON")
    add_engine_arguments(p, out_required=True)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("batch", help="retarget (and time) every recording of a dataset, resumable",
                       description="Retarget every recording of a dataset into motion files (OUT/motions/), "
                                   "on a process pool or a Dask cluster; each file's result is kept as it "
                                   "finishes (OUT/results/, OUT/manifest.json) and --resume continues an "
                                   "interrupted run.")
    verbs = p.add_subparsers(dest="batch_command", metavar="VERB", required=True)
    run_p = verbs.add_parser("run", help="clean and map each recording (as retarget run)")
    _common(run_p)
    run_p.set_defaults(func=run)
    time_p = verbs.add_parser("time", help="map, time under the servo limits, verify and playback-check each "
                                           "recording (as retarget run + retarget time)")
    _common(time_p)
    time_p.add_argument("--policy", choices=("optimal", "demonstrated"), default="optimal",
                        help="timing policy (default: optimal)")
    time_p.add_argument("--dt", type=num.number(1e-4, 0.1), default=0.005, help="sample step of the timed motions, s (default 0.005)")
    time_p.add_argument("--smooth", type=num.number(0.0, 100.0), default=2.0, metavar="SIGMA",
                        help="Gaussian smoothing before timing, frames (default 2; 0: off)")
    time_p.add_argument("--transitions", action="store_true", help="add timed moves from home and back home")
    time_p.add_argument("--no-collision-check", action="store_true",
                        help="skip the collision-checked playback (5 ms) and collision-safe smoothing")
    time_p.set_defaults(func=run)


def _settings(args: argparse.Namespace) -> dict:
    from retarget.errors import InputError

    if args.max_frames is not None and args.max_frames < 1:
        raise InputError("--max-frames must be at least 1")
    settings = {"mirror": bool(args.mirror), "mode": args.mode if args.method == "optimised" else None,
                "max_frames": args.max_frames, **neutral_head_options(args)}
    if args.batch_command == "time":
        if not (0 < args.dt <= 0.05):
            raise InputError(f"--dt must be in (0, 0.05] s, got {args.dt}")
        settings.update(policy=args.policy, dt=args.dt, smooth=args.smooth, transitions=bool(args.transitions),
                        no_collision_check=bool(args.no_collision_check))
    return settings


def summarise_run(files: list[dict], engine: dict) -> dict:
    """Counts over a batch run's entries: done, failed, and (timed) unsafe ones."""
    failed = [{"file": f["file"], "error": f["error"]} for f in files if "error" in f]
    unsafe = [f["file"] for f in files if "error" not in f and (
        f.get("ok") is False or (f.get("playback") or {}).get("collision_samples"))]
    return {"files": len(files), "done": len(files) - len(failed), "failed": failed, "unsafe": unsafe,
            "engine": engine}


def run(args: argparse.Namespace) -> int:
    from retarget.batch.engines import make_engine
    from retarget.batch.runner import run_batch
    from retarget.batch.store import stable_json
    from retarget.motion.path import write_atomic
    engine_name = check_engine_arguments(args)
    settings = _settings(args)
    robot = args.chosen_robot  # workers rebuild it from its (picklable) profile
    engine = make_engine(engine_name, workers=args.workers, scheduler=args.scheduler, profile=robot.profile)
    done = run_batch(robot, args.batch_command, args.files, args.out, methods=(args.method,), settings=settings,
                     engine=engine, resume=args.resume, overwrite=args.overwrite, progress=not args.json)
    summary = summarise_run(done.files, done.engine)
    write_atomic(done.store.root / "summary.json", stable_json({**summary, "entries": done.files}))
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"{args.out}: {summary['done']} of {summary['files']} file(s) done, {len(summary['failed'])} failed"
              + (f", {len(summary['unsafe'])} not safe to play (see results/)" if summary["unsafe"] else "")
              + f"; motions in {done.store.motions_dir}; {engine_note(done.engine)}")
        for f in summary["failed"]:
            print(f"  failed {f['file']}: {f['error']}")
    return 0 if not summary["failed"] else 1
