"""Speed of the optimised retargeting (both modes, collision constraints on) against
dex-retargeting's VectorOptimizer on the same frames and link vectors.

    python benchmarks/retarget_speed.py [--file REC] [--frames 600] [--solvers]

Prints ms/frame per method (min and median over ``--repeats`` runs, all methods in the same
run on the same frames; the machine may be shared, so both are shown), the speed-up over the peer against the
targets (issue 26: streaming >= 5x, trajectory >= 30x per frame), and the quality of each result
(mean arm direction error, collision frames). With ``--solvers`` it also times the
streaming QP under every CasADi conic plugin and the trajectory QP under the sparse
ones. The peer is optional (``pip install torch==2.13.0 dex-retargeting``, extra
``bench``); without it the peer rows are skipped with a message.

Measured (2 shared cores, three runs of three, min per run): MSRC-12 P1_1_1_p19 (600 frames):
trajectory 0.107-0.111 ms/frame, peer 1.73-1.94: 15.8-17.5x (min/min); streaming 0.53-0.60,
3.0-3.4x. The contact-heavy Kinect v2 clips (``CONTACT_CLIPS``, ~160 frames, where per-call
set-up and the exact checks weigh more): wave-hand trajectory 0.27-0.42 ms/frame, 4.8-6.1x;
chicken-wing 0.41-0.44, 5.5-6.0x (it used to need the SQP after the warm start: 1.8-1.9
ms/frame, 1.2x). Streaming ~3x on both.

After the optimisation-core redesign (terms with one protocol, one SQP driver; issue 11), on the
same clip with the machine loaded (load average 7-10, so absolute times 2-5x the above), four runs
of the new code: streaming 3.7-5.7x, trajectory 24-51x (min/min); the old code in the same window
2.3-3.7x and 15-29x; pose error and collision frames identical to the old code's.

With the best-pose seed (issue 12), same clip, seven runs of three on the otherwise idle machine,
min/min: trajectory 0.18-0.20 ms/frame against the peer's 3.30-3.47: 16.6-18.3x; streaming
0.90-0.93, 3.6-3.7x; one run in a moment of host contention (nothing else running here; our
NumPy-heavy code slowed by a quarter, the peer not) 13.6x and 3.3x. (Before this stop's changes: 13.5-16.2x and 2.5-3.0x: the seed's linear mapping, now only
its head; each offline streaming frame's own exact check, now one batch after the pass; and
the batch kinematics, now slot-major, 2x faster per call.)

Issue 26 (the seed's grid scores, continuity pass, step clamp and refinement as compiled C; a
live frame's seed in scalar arithmetic and one C call; each number once per frame; repair rounds
re-check only what they changed; outputs equal to 1e-13 on the shared clips):
``benchmarks/speed_table.py --repeats 3`` for the code before and after, alternating, twice, load
average 2.6-3.2 on 2 cores (the peer itself took 3.6-5.7 ms/frame from run to run), ms/frame min:
trajectory 0.32/0.26 -> 0.23/0.16 (11-14x -> 22-25x the peer), ``retarget run`` trajectory
0.66/0.50 -> 0.33/0.27 (5.5-7.5x -> 14-17x), live step 5.2/6.0 -> 2.8/1.8 (0.6-0.7x -> 2.1x),
wave-hand trajectory 0.91/0.86 -> 0.64/0.53 (4.8-6.6x -> 6.3-6.9x), streaming 0.55/0.70 ->
0.62/0.47 (5.4-6.7x -> 7.9-9.1x).

A second peer, pink's differential IK with a self-collision barrier on our collision body
(:mod:`benchmarks.pink_peer`, extra ``bench``), is timed and scored the same way.

The peer minimises the Huber distance between robot and human link vectors (here the
four arm links, human directions scaled to the robot's link lengths) with NLopt SLSQP,
one frame at a time from the previous result, inside the joint limits; it has no
collision model and no head term, so it solves a smaller problem than ours.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from retarget.robot import stock_robot

SHARED = Path(os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[2] / "shared")
DEFAULT_FILE = SHARED / "data" / "msrc12" / "P1_1_1_p19.csv"
#: contact-heavy clips (arms close to the body: many active collision rows), compared too
CONTACT_CLIPS = (SHARED / "data" / "laban_kinect_v2" / "Ges01_wavehand.csv",
                 SHARED / "data" / "laban_kinect_v2" / "Ges06_chickenwing.csv")


def _load(file: Path, frames: int):
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = clean(load(file))
    return demo.select_frames(slice(0, min(frames, demo.n_frames)))


def _quality(demo, path, model, collision) -> str:
    from retarget.metrics.pose import frame_clearance, pose_error_deg

    err = np.nanmean(pose_error_deg(demo, path, model=model))
    q = path.reordered(tuple(model.joint_names)).positions
    hits = int(np.sum(frame_clearance(q, collision) < 0))
    return f"pose error {err:5.2f} deg, collision frames {hits:4d}"


def _time_ours(demo, mode, model, collision, options=None, repeats=1):
    """Seconds of each of ``repeats`` runs and the last result."""
    from retarget.mapping.optimised import retarget_optimised

    times, path = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        path = retarget_optimised(stock_robot("v1"), demo, mode=mode, model=model, collision=collision, options=options)
        times.append(time.perf_counter() - t0)
    return times, path


def _time_live(demo, model, collision, repeats=1):
    """The live entry point fed frame by frame (includes the per-frame linear mapping)."""
    from retarget.mapping.optimised import live_retargeter

    times = []
    for _ in range(repeats):
        live = live_retargeter(stock_robot("v1"), model=model, collision=collision)
        t0 = time.perf_counter()
        for k in range(demo.n_frames):
            live.step(demo.positions[k], demo.joint_names, float(demo.times[k]))
        times.append(time.perf_counter() - t0)
    return times


def _fmt(times, n) -> str:
    ms = 1e3 * np.asarray(times) / n
    return f"{ms.min():7.3f} ms/frame min, {np.median(ms):7.3f} median ({len(ms)} runs)"


def _peer(demo, model, repeats=1):
    """dex-retargeting VectorOptimizer on the arm link vectors, or None if not installed."""
    try:
        from dex_retargeting.optimizer import VectorOptimizer
        from dex_retargeting.robot_wrapper import RobotWrapper
    except ImportError as exc:
        print(f"peer skipped: dex-retargeting not importable ({exc}); pip install torch==2.13.0 dex-retargeting")
        return None
    from retarget.mapping.links import ARM_LINKS, human_directions, prepare
    from retarget.motion.path import JointPath
    from retarget.robot import stock_robot, urdf_path

    robot = RobotWrapper(str(urdf_path()))
    opt = VectorOptimizer(robot, list(model.joint_names), [lk.robot_from for lk in ARM_LINKS],
                          [lk.robot_to for lk in ARM_LINKS], np.zeros((2, len(ARM_LINKS)), dtype=int))
    opt.set_joint_limit(np.stack([model.lower, model.upper], axis=1))
    dirs, valid = human_directions(prepare(demo), ARM_LINKS)
    lengths = []
    q0 = np.zeros(model.nq)
    for lk in ARM_LINKS:
        a, b = model.frame_position(q0, lk.robot_from), model.frame_position(q0, lk.robot_to)
        lengths.append(np.linalg.norm(b - a))
    vectors = np.nan_to_num(dirs) * np.array(lengths)[None, :, None]
    times = []
    for _ in range(repeats):
        last = stock_robot("v1").home.copy()
        out = np.empty((demo.n_frames, model.nq))
        t0 = time.perf_counter()
        for k in range(demo.n_frames):
            last = np.clip(np.asarray(opt.retarget(vectors[k], np.array([]), last), dtype=float),
                           model.lower, model.upper)
            out[k] = last
        times.append(time.perf_counter() - t0)
    return times, JointPath(tuple(model.joint_names), demo.times, out, method="dex-retargeting")


def _pink(demo, repeats=1):
    """pink's differential IK with a self-collision barrier (benchmarks/pink_peer.py), or None."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: benchmarks/ is no package
    from benchmarks.pink_peer import pink_peer

    return pink_peer(stock_robot("v1"), demo, repeats=repeats)


def _solver_sweep(demo, model, collision) -> None:
    print("\nQP solver sweep (same problem, collision constraints on):")
    short = demo.select_frames(slice(0, min(150, demo.n_frames)))
    for solver in ("daqp", "qpoases", "osqp", "proxqp", "qrqp", "highs"):
        try:
            s, _p = _time_ours(short, "streaming", model, collision, {"streaming_solver": solver})
            print(f"  streaming  {solver:8s} {1e3 * min(s) / short.n_frames:7.3f} ms/frame")
        except Exception as exc:  # noqa: BLE001 - a solver failing is a result here
            print(f"  streaming  {solver:8s} failed: {str(exc).splitlines()[0][:80]}")
    for solver in ("osqp", "proxqp", "highs"):
        n = short.n_frames if solver == "osqp" else min(40, short.n_frames)
        clip = short.select_frames(slice(0, n))
        try:
            s, _p = _time_ours(clip, "trajectory", model, collision, {"trajectory_solver": solver})
            print(f"  trajectory {solver:8s} {1e3 * min(s) / n:7.3f} ms/frame ({n} frames)")
        except Exception as exc:  # noqa: BLE001
            print(f"  trajectory {solver:8s} failed: {str(exc).splitlines()[0][:80]}")


def _compare_clip(file: Path, frames: int, model, collision, repeats: int) -> None:
    """Both modes and the peer on one more clip: ms/frame, speed-ups, quality."""
    demo = _load(file, frames)
    n = demo.n_frames
    print(f"\n{file.name}: {n} frames, {demo.fps:.0f} Hz")
    peer = _peer(demo, model, repeats=repeats)
    pink = _pink(demo, repeats)
    rows = {}
    for mode in ("streaming", "trajectory"):
        times, path = _time_ours(demo, mode, model, collision, repeats=repeats)
        rows[mode] = times
        d = path.diagnostics
        extra = (f", SQP iterations {d.get('sqp_iterations')} (warm-start steps {d.get('warm_start_steps')})"
                 if mode == "trajectory" else "")
        print(f"  optimised {mode:10s} {_fmt(times, n)}  {_quality(demo, path, model, collision)}{extra}")
    for name, result in (("dex-retargeting", peer), ("pink", pink)):
        if result is None:
            continue
        times, path = result
        print(f"  {name:15s}  {_fmt(times, n)}  {_quality(demo, path, model, collision)}")
        for mode in ("streaming", "trajectory"):
            print(f"  {mode:10s} speed-up over {name}: {min(times) / min(rows[mode]):5.1f}x (min/min), "
                  f"{float(np.median(times) / np.median(rows[mode])):5.1f}x (median/median)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path, default=DEFAULT_FILE, help="recording (default: an MSRC-12 file)")
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3, help="runs of each method (min and median reported)")
    parser.add_argument("--solvers", action="store_true", help="also sweep the QP solvers")
    parser.add_argument("--no-contact-clips", action="store_true",
                        help="skip the contact-heavy Kinect v2 clips (wave-hand, chicken-wing)")
    args = parser.parse_args(argv)
    if not args.file.exists():
        print(f"recording not found: {args.file} (set RETARGET_SHARED or pass --file)")
        return 1
    from retarget.robot import stock_robot

    robot = stock_robot("v1")
    model, collision = robot.model, robot.collision_model
    demo = _load(args.file, args.frames)
    n = demo.n_frames
    print(f"{args.file.name}: {n} frames, {demo.fps:.0f} Hz; collision pairs: {len(collision.pairs)}")
    _time_ours(demo.select_frames(slice(0, 10)), "trajectory", model, collision)  # imports, first calls

    peer = _peer(demo, model, repeats=args.repeats)
    rows = {}
    for mode in ("streaming", "trajectory"):
        times, path = _time_ours(demo, mode, model, collision, repeats=args.repeats)
        rows[mode] = times
        d = path.diagnostics
        extra = (f", SQP iterations {d.get('sqp_iterations')} (warm-start steps {d.get('warm_start_steps')})"
                 if mode == "trajectory" else "")
        print(f"optimised {mode:10s} {_fmt(times, n)}  {_quality(demo, path, model, collision)}, "
              f"fallbacks {len(d['fallbacks'])}{extra}")
    times = _time_live(demo, model, collision, repeats=args.repeats)
    print(f"optimised live step  {_fmt(times, n)}  (live_retargeter().step per frame: + the linear mapping)")
    times, path = _time_ours(demo, "streaming", model, collision, {"respect_velocity": False})
    print(f"optimised streaming without servo velocity bounds {_fmt(times, n)}  "
          f"{_quality(demo, path, model, collision)} (the bounds make fast gestures lag)")
    if peer is not None:
        times, path = peer
        print(f"dex-retargeting VectorOptimizer {_fmt(times, n)}  "
              f"{_quality(demo, path, model, collision)} (no collision model)")
        for mode, target in (("streaming", 5.0), ("trajectory", 30.0)):  # issue 26's targets
            best = min(times) / min(rows[mode])
            typical = float(np.median(times) / np.median(rows[mode]))
            verdict = "meets" if best >= target else "MISSES"
            print(f"  {mode:10s} speed-up over peer: {best:5.1f}x per frame (min/min), {typical:5.1f}x "
                  f"(median/median); {verdict} the {target:.0f}x target")
    pink = _pink(demo, repeats=args.repeats)
    if pink is not None:
        times, path = pink
        print(f"pink + self-collision barrier {_fmt(times, n)}  {_quality(demo, path, model, collision)}")
        for mode in ("streaming", "trajectory"):
            target = 4.0 if mode == "streaming" else None  # issue 26: streaming >= 4x pink
            best = min(times) / min(rows[mode])
            verdict = "" if target is None else (
                ("; meets" if best >= target else "; MISSES") + f" the {target:.0f}x target")
            print(f"  {mode:10s} speed-up over pink: {best:5.1f}x per frame (min/min), "
                  f"{float(np.median(times) / np.median(rows[mode])):5.1f}x (median/median){verdict}")
    if not args.no_contact_clips:
        for clip in CONTACT_CLIPS:
            if clip.exists():
                _compare_clip(clip, args.frames, model, collision, args.repeats)
    if args.solvers:
        _solver_sweep(demo, model, collision)
    return 0


if __name__ == "__main__":
    sys.exit(main())
