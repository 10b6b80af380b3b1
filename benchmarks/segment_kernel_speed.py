"""Speed of the segment certificate (``CollisionChecker.segments_clearance``) in the trajectory mode.

    PYTHONPATH=. python benchmarks/segment_kernel_speed.py [--file REC] [--frames 600] [--repeats 3] [--numpy]

Runs the trajectory mode on the clip ``--repeats`` times and prints the run time (min,
median) and the single-segment calls made during the last run (count, total, per call).
Then replays those single segments (their ends remembered, as the linearisation leaves
them) through the compiled certificate (:mod:`solvers.segment_kernel`) and the NumPy
bisection, and prints the time per call of each and the largest difference of their
answers. ``--numpy`` runs the trajectory mode with the NumPy bisection (the code before
the compiled certificate), for the before/after comparison in one checkout.

Measured (2 cores shared with two other workers, load ~0.9; the code before: this script run
with ``PYTHONPATH`` on main at ff08af2, without :mod:`solvers.segment_kernel`), MSRC-12
P1_1_1_p19, 600 frames, min of 3 runs, five alternating pairs: trajectory 83-90 ms (one
outlier 128) -> 70-74 ms; its 51 single-segment calls 16-17 ms in all -> 2.0-2.3 ms (315-339
-> 40-45 us a call inside the run, where the code is cold). Replayed with the ends remembered,
best of 20 per call: 2 levels (3 midpoints, 21 of the calls) 280 -> 21 us, one midpoint 175 ->
17.5 us, none 35 -> 14.5 us; the answers equal. The whole path's certificate (K = 600, its
bounds given): NumPy bisection 2.2 ms, compiled 0.7 ms.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks.retarget_speed import DEFAULT_FILE, _load
from retarget.robot import stock_robot


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", type=Path, default=DEFAULT_FILE)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy", action="store_true", help="the NumPy bisection in the trajectory runs")
    args = ap.parse_args(argv)

    from retarget.mapping.optimised import retarget_optimised
    from retarget.mapping.optimised.constraints import CollisionChecker
    from solvers import codegen

    try:
        from solvers import segment_kernel
    except ImportError:  # the code before the compiled certificate (a checkout of it)
        segment_kernel = None

    robot = stock_robot("v1")
    demo = _load(args.file, args.frames)
    retarget_optimised(robot, demo, mode="trajectory")  # compiled functions built and loaded
    codegen.wait_all()
    built = segment_kernel is not None and segment_kernel.wait_built()
    print(f"compiled certificate {'built' if built else 'NOT available'}; trajectory runs use "
          f"{'NumPy' if args.numpy or not built else 'the compiled certificate'}")

    original = CollisionChecker.segments_clearance
    calls: list[tuple[float, np.ndarray, np.ndarray, CollisionChecker]] = []

    def timed(self, Q, **kw):
        t0 = time.perf_counter()
        out = original(self, Q, **kw)
        if np.shape(Q)[0] == 2:
            Qc = np.array(Q, dtype=float)
            calls.append((time.perf_counter() - t0, Qc, self._pair_bounds(Qc, 0.02), self))
        return out

    CollisionChecker.segments_clearance = timed
    if args.numpy:
        CollisionChecker.use_segment_kernel = False
    times = []
    try:
        for _ in range(args.repeats):
            calls.clear()
            t0 = time.perf_counter()
            retarget_optimised(robot, demo, mode="trajectory")
            times.append(time.perf_counter() - t0)
    finally:
        CollisionChecker.segments_clearance = original
        CollisionChecker.use_segment_kernel = True
    ms = 1e3 * np.array(times)
    seg = 1e3 * np.array([c[0] for c in calls])
    print(f"{args.file.name} ({demo.n_frames} frames) trajectory: {ms.min():.1f} ms min, "
          f"{np.median(ms):.1f} median ({len(ms)} runs)")
    print(f"  single-segment calls in the last run: {len(calls)}, {seg.sum():.2f} ms in all, "
          f"{1e3 * seg.mean() if len(seg) else 0:.1f} us per call")
    if not calls:
        return

    def replay(kernel: bool) -> tuple[np.ndarray, list[tuple[float, float]]]:
        """Per call, its best time of 20 (s), and the answers."""
        CollisionChecker.use_segment_kernel = kernel
        best, out = np.full(len(calls), np.inf), []
        try:
            for _ in range(20):
                out = []
                for n, (_t, Q, c, checker) in enumerate(calls):
                    checker.remember(Q, c)  # (the cache keeps 16 configurations: just before)
                    t0 = time.perf_counter()
                    out.append(checker.segment_clearance(Q[0], Q[1]))
                    best[n] = min(best[n], time.perf_counter() - t0)
        finally:
            CollisionChecker.use_segment_kernel = True
        return best, out

    numpy_s, numpy_out = replay(False)
    kernel_s, kernel_out = replay(True) if built else (np.full(len(calls), np.nan), numpy_out)
    a, b = np.array(numpy_out), np.array(kernel_out)
    same_sign = bool(np.all((a[:, 0] < 0) == (b[:, 0] < 0)))
    finite = np.isfinite(a[:, 0])
    diff = float(np.max(np.abs(a[finite] - b[finite]), initial=0.0))
    print(f"  replay of those segments (ends remembered), best of 20 per call, mean over calls: NumPy "
          f"{1e6 * numpy_s.mean():.1f} us, compiled {1e6 * kernel_s.mean():.1f} us; same verdicts {same_sign}, "
          f"{int((~finite).sum())}/{len(a)} certified, largest difference {diff:.1e}")
    if built:
        midpoints = []
        for _t, Q, c, checker in calls:
            checker.remember(Q, c)
            checker.segment_clearance(Q[0], Q[1])
            midpoints.append(checker._kernel.evaluations)
        m = np.array(midpoints)
        for n in np.unique(m):
            at = m == n
            print(f"    {n} midpoints ({at.sum()} calls): NumPy {1e6 * numpy_s[at].mean():.1f} us, "
                  f"compiled {1e6 * kernel_s[at].mean():.1f} us")


if __name__ == "__main__":
    main()
