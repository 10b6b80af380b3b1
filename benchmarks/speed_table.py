"""Every row of issue 26's speed table in one run, peers side by side.

    python benchmarks/speed_table.py [--file REC] [--repeats 3] [--long]

Rows (ms/frame: min and median over ``--repeats`` runs, each method in the same run on the
same frames; ratios min/min and median/median against both peers: dex-retargeting's
VectorOptimizer (no collision model, :mod:`benchmarks.retarget_speed`) and pink's differential
IK with a self-collision barrier on our collision body (daqp, :mod:`benchmarks.pink_peer`);
a peer that is not installed is skipped with one line and its columns print ``-``; the
peers' and the in-process rows end with their quality: mean arm direction error, frames
with a clearance < 0 on our CollisionModel, and for pink its worst clearance):

* streaming, trajectory and the ``live`` step in-process on the MSRC-12 clip P1_1_1;
* ``retarget run`` end to end per frame: (wall of a 600-frame run − wall of a 30-frame run)
  / 570, the CLI's ``main`` called in this process (reading, cleaning, head, checks and
  writing included; interpreter start-up and imports left out);
* the contact-heavy Kinect v2 wave (many active collision rows), both modes;
* ``retarget demo`` on the bundled clip: its own stage timings;
* with ``--long``: the collision-checked transitions (benchmarks/timing_clips.py) and
  ``time`` of 10^4 / 10^5 frames (benchmarks/timing_long.py), as those scripts print them.

The machine may be shared: say its load (printed) with the figures, and compare ratios
from one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.pink_peer import pink_peer  # noqa: E402
from benchmarks.retarget_speed import (  # noqa: E402
    CONTACT_CLIPS,
    DEFAULT_FILE,
    _load,
    _peer,
    _quality,
    _time_live,
    _time_ours,
)

#: issue 26's targets over pink (ratio min/min); the rows without one print the ratio only
PINK_TARGETS = {"streaming": 4.0}


def _ms(times, n) -> np.ndarray:
    return 1e3 * np.asarray(times, dtype=float) / n


def _row(name: str, ours_ms: np.ndarray, peers: list[tuple[np.ndarray | None, float | None]],
         best_typical: tuple[float, float] | None = None, note: str = "") -> None:
    """``ours_ms`` per-run ms/frame, or with ``best_typical`` already (min, median); ``peers``:
    (per-run ms/frame or None when not measured, target ratio min/min or None) per peer column."""
    lo, mid = best_typical if best_typical is not None else (ours_ms.min(), np.median(ours_ms))
    text = f"{name:34s} {lo:8.3f} {mid:8.3f}"
    for peer_ms, target in peers:
        if peer_ms is None:
            text += f"   {'-':>5s} {'-':>5s}{'':16s}"
            continue
        best, typical = peer_ms.min() / lo, np.median(peer_ms) / mid
        verdict = "" if target is None else ("  meets" if best >= target else "  MISSES") + f" >= {target:g}x"
        text += f"   {best:5.1f}x {typical:5.1f}x{verdict:16s}"
    print(text + (f"  {note}" if note else ""), flush=True)


def _worst(path, model, collision) -> str:
    """The smallest clearance (distance - margin) along ``path``, mm (pink's linearised barrier
    may graze a margin by micrometres, which the collision-frame count alone would overstate),
    and the IK steps whose QP was infeasible (the frame then held its configuration)."""
    from retarget.metrics.pose import frame_clearance

    q = path.reordered(tuple(model.joint_names)).positions
    return (f", worst clearance {1e3 * float(np.min(frame_clearance(q, collision))):+.4f} mm, "
            f"infeasible QPs {path.diagnostics.get('qp_failures', 0)}")


def _cli_wall(args: list[str], repeats: int) -> list[float]:
    """Wall times of the CLI's ``main(args)`` in this process (imports warm: a fresh process's
    start-up varies by seconds on a loaded machine, more than a whole clip's work)."""
    import contextlib
    import io

    from retarget.cli.main import main as cli

    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = cli(args)
        walls.append(time.perf_counter() - t0)
        if code != 0:
            raise subprocess.CalledProcessError(code, ["retarget", *args])
    return walls


def _end_to_end(file: Path, frames: int, repeats: int, work: Path) -> dict[str, np.ndarray]:
    """``retarget run`` per frame of each mode: (600-frame − 30-frame wall) / 570."""
    from retarget.skeleton.readers import canonical, load

    raw = load(file)  # as recorded: the CLI reads and cleans it
    demo = raw.select_frames(slice(0, min(frames, raw.n_frames)))
    short = demo.select_frames(slice(0, 30))
    files = {}
    for name, d in (("long", demo), ("short", short)):
        files[name] = canonical.write(d, work / f"{name}.skel.json")
    out = {}
    for mode in ("streaming", "trajectory"):
        walls = {}
        for name in ("long", "short"):
            walls[name] = np.array(_cli_wall(["run", str(files[name]), "--method", "optimised", "--mode", mode,
                                              "--out", str(work / f"{mode}_{name}.json"), "--overwrite"], repeats))
        # min of each minus min of each (and median - median): run-to-run noise of the start-up
        # (~seconds on a loaded machine) must not pair one run's luck with another's
        out[mode] = 1e3 * np.array([walls["long"].min() - walls["short"].min(),
                                    np.median(walls["long"]) - np.median(walls["short"])]) / (
            demo.n_frames - short.n_frames)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", type=Path, default=DEFAULT_FILE)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long", action="store_true", help="also the transitions and 10^5-frame timing rows")
    ap.add_argument("--pink-pairs", type=int, default=None,
                    help="pink's barrier on only this many closest pairs per step (default: all checked pairs)")
    args = ap.parse_args(argv)
    if not args.file.exists():
        print(f"recording not found: {args.file} (set RETARGET_SHARED or pass --file)")
        return 1
    from retarget.robot import stock_robot
    from solvers import codegen

    robot = stock_robot("v1")
    model, collision = robot.model, robot.collision_model
    demo = _load(args.file, args.frames)
    n = demo.n_frames
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {args.file.name}: {n} frames; "
          f"collision pairs {len(collision.pairs)}; generated C {'on' if codegen.enabled() else 'off'}")
    # first calls (imports, compiled functions built; a fresh cache compiles them now)
    for mode in ("streaming", "trajectory"):
        _time_ours(demo.select_frames(slice(0, 10)), mode, model, collision)
    codegen.wait_all()
    print(f"{'row':34s} {'min':>8s} {'median':>8s}   vs dex (min/min, median/median)   "
          f"vs pink (min/min, median/median)")
    peer = _peer(demo, model, repeats=args.repeats)
    peer_ms = None if peer is None else _ms(peer[0], n)
    pink = pink_peer(robot, demo, repeats=args.repeats, barrier_pairs=args.pink_pairs)
    pink_ms = None if pink is None else _ms(pink[0], n)
    if peer is not None:
        _row("dex-retargeting VectorOptimizer", peer_ms, [], note=_quality(demo, peer[1], model, collision))
    if pink is not None:
        _row(f"pink + barrier ({args.pink_pairs or len(collision.pairs)} pairs)", pink_ms, [],
             note=_quality(demo, pink[1], model, collision) + _worst(pink[1], model, collision))
    for mode, target in (("streaming", 5.0), ("trajectory", 30.0)):
        times, path = _time_ours(demo, mode, model, collision, repeats=args.repeats)
        _row(f"{mode}, in-process", _ms(times, n), [(peer_ms, target), (pink_ms, PINK_TARGETS.get(mode))],
             note=_quality(demo, path, model, collision))
    _row("live step", _ms(_time_live(demo, model, collision, repeats=args.repeats), n),
         [(peer_ms, 2.0), (pink_ms, None)])
    with tempfile.TemporaryDirectory() as tmp:
        try:
            e2e = _end_to_end(args.file, args.frames, args.repeats, Path(tmp))
        except (ImportError, subprocess.CalledProcessError) as exc:
            print(f"retarget run end to end: skipped ({exc})")
        else:
            for mode, target in (("streaming", 5.0), ("trajectory", 15.0)):
                _row(f"retarget run {mode}, end to end", e2e[mode], [(peer_ms, target), (pink_ms, None)],
                     tuple(e2e[mode]))
    wave = CONTACT_CLIPS[0]
    if wave.exists():
        clip = _load(wave, args.frames)
        wpeer = _peer(clip, model, repeats=args.repeats)
        wpeer_ms = None if wpeer is None else _ms(wpeer[0], clip.n_frames)
        wpink = pink_peer(robot, clip, repeats=args.repeats, barrier_pairs=args.pink_pairs)
        wpink_ms = None if wpink is None else _ms(wpink[0], clip.n_frames)
        if wpink is not None:
            _row(f"wave ({clip.n_frames} frames) pink", wpink_ms, [],
                 note=_quality(clip, wpink[1], model, collision) + _worst(wpink[1], model, collision))
        for mode, target in (("streaming", 3.0), ("trajectory", 10.0)):
            times, path = _time_ours(clip, mode, model, collision, repeats=args.repeats)
            _row(f"wave ({clip.n_frames} frames) {mode}", _ms(times, clip.n_frames),
                 [(wpeer_ms, target), (wpink_ms, None)], note=_quality(clip, path, model, collision))
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-m", "retarget.cli.main", "demo", "--out", tmp], cwd=HERE.parent,
                              capture_output=True, text=True)
        line = next((x for x in proc.stdout.splitlines() if x.startswith("report folder")), "no stage line")
        print("retarget demo: " + line.split("(", 1)[-1].rstrip(")") + "  (target < 5 s on an idle 2-core machine)")
    if args.long:
        for script, extra in (("timing_clips.py", []), ("timing_long.py", ["--frames", "10000", "100000"])):
            print(f"\n{script}:", flush=True)
            subprocess.run([sys.executable, str(HERE / script), *extra], cwd=HERE.parent)
    return 0


if __name__ == "__main__":
    sys.exit(main())
