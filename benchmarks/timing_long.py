"""Timing long recordings: duration grows with the path, memory stays bounded.

Run: python benchmarks/timing_long.py [MOTION.json] [--frames 10000 100000] [--policy optimal] [--cli]

One pass = the motion followed by its reverse (a closed path, so repeats join without a
jump). Prints, for the pass, the pass looped 4x, and the pass tiled to each ``--frames``
length: frames, timed duration, duration / (repeats x one pass), wall time, and the peak
resident-memory growth while timing and the process's peak resident memory (ru_maxrss, one
process per case). Target (issue 13): 4x loop <= 1.15 x 4.
Default motion: the bundled demo clip retargeted by the linear method.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def one_pass(path: str | None):
    from retarget.motion.path import JointPath

    if not path:  # the bundled clip, mapped by the paper's method
        import subprocess
        import sys
        import tempfile

        from retarget.demo.run import sample_recording

        path = str(Path(tempfile.mkdtemp()) / "linear.json")
        subprocess.run([sys.executable, "-m", "retarget.cli.main", "run", str(sample_recording()), "--method", "linear",
                        "--out", path], check=True, capture_output=True)
    m = JointPath.load(path)
    if m.diagnostics.get("one_pass"):
        return m
    q = np.vstack([m.positions, m.positions[-2::-1]])
    dt = float(np.median(np.diff(m.times))) if m.n_frames > 1 else 1 / 30
    return m.replace(times=np.arange(q.shape[0]) * dt, positions=q, diagnostics={"one_pass": True})


def tiled(m, repeats: float):
    n = m.n_frames - 1
    k = int(round(repeats * n)) + 1
    idx = np.arange(k) % n
    dt = float(m.times[1] - m.times[0])
    return m.replace(times=np.arange(k) * dt, positions=m.positions[idx])


def run(m, policy: str):
    """Time ``m``: (timed motion, wall s, peak resident-memory growth MB while timing)."""
    import resource

    from retarget.motion.timing import time_motion
    from retarget.robot import stock_robot

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    out = time_motion(m, policy=policy, limits=stock_robot("v1").limits)
    wall = time.perf_counter() - t0
    grew = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # kB on Linux
    return out, wall, grew / 1024


def case(motion: str | None, repeats: float, policy: str) -> str:
    """One line of figures, in a fresh process (so the memory peak is this case's own)."""
    import subprocess
    import sys

    code = ("import sys; sys.path.insert(0, %r); import timing_long as t; b = t.one_pass(%r); "
            "from retarget.motion.timing import time_motion; from retarget.robot import stock_robot; "
            "time_motion(t.tiled(b, 1.0), policy=%r, limits=stock_robot('v1').limits); "
            "r, w, p = t.run(b, %r); m = t.tiled(b, %r); o, w2, p2 = t.run(m, %r); "
            "import resource; print(m.n_frames, o.duration_s, o.duration_s / (%r * r.duration_s), w2, p2, "
            "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
            % (str(Path(__file__).parent), motion, policy, policy, repeats, policy, repeats))
    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()


def cli_case(base, k: float, work: Path) -> tuple[int, float, float]:
    """``retarget time`` (the CLI, checked by the verdict and written; ``--force``, as the demo clip's
    linear motion collides) of ``base`` tiled ``k`` times, in a fresh process: (frames, wall s, peak RSS MB)."""
    m = tiled(base, k)
    src, out = work / f"tiled_{m.n_frames}.json", work / f"timed_{m.n_frames}.json"
    m.save(src)
    code = ("import resource, sys, time; from retarget.cli.main import main; t = time.perf_counter(); "
            f"rc = main(['time', {str(src)!r}, '--out', {str(out)!r}, '--force', '--overwrite']); "
            "print(rc, time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    proc = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    rc, wall, rss = proc.stdout.split()[-3:]
    if rc not in ("0", "1") or not out.exists():  # 1: written with --force, marked failing (it collides)
        raise RuntimeError(f"retarget time exited {rc}: {proc.stderr.strip()[-300:]}")
    return m.n_frames, float(wall), float(rss)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("motion", nargs="?", help="untimed motion JSON (default: bundled demo clip, linear)")
    ap.add_argument("--frames", type=int, nargs="*", default=[10_000, 100_000])
    ap.add_argument("--policy", default="optimal", choices=("optimal", "demonstrated"))
    ap.add_argument("--cli", action="store_true",
                    help="also time each --frames case through the CLI (retarget time, verdict and file included)")
    args = ap.parse_args()
    motion = args.motion
    if motion is None:  # map once, share the file with the per-case processes
        motion = str(Path(__import__("tempfile").mkdtemp()) / "pass.json")
        one_pass(None).save(motion)
    base = one_pass(motion)
    ref, wall, peak = run(base, args.policy)
    print(f"policy {args.policy}; one pass: {base.n_frames} frames, {base.duration_s:.1f} s performed, "
          f"timed {ref.duration_s:.1f} s")
    print(f"{'case':>14} {'frames':>8} {'timed s':>10} {'/ (k x pass)':>12} {'wall s':>8} {'peak MB':>8} "
          f"{'RSS MB':>8}")
    cases = [("4x loop", 4.0)] + [(f"{f} frames", (f - 1) / (base.n_frames - 1)) for f in args.frames]
    for name, k in cases:
        frames, dur, ratio, wall, peak, rss = case(motion, k, args.policy)
        print(f"{name:>14} {frames:>8} {float(dur):>10.1f} {float(ratio):>12.3f} {float(wall):>8.1f} "
              f"{float(peak):>8.0f} {float(rss):>8.0f}", flush=True)
    if args.cli:
        work = Path(__import__("tempfile").mkdtemp())
        print(f"{'retarget time':>14} {'frames':>8} {'wall s':>8} {'RSS MB':>8}")
        for f in args.frames:
            frames, wall, rss = cli_case(base, (f - 1) / (base.n_frames - 1), work)
            print(f"{'':>14} {frames:>8} {wall:>8.1f} {rss:>8.0f}", flush=True)


if __name__ == "__main__":
    main()
