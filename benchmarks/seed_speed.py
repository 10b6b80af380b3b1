"""Speed of the optimiser's start (issue 26): the best-pose seed of a whole recording and the
problem set-up around it.

    python benchmarks/seed_speed.py [--file REC ...] [--frames 600] [--repeats 15] [--stages]

Per recording (cleaned, its first ``--frames`` frames as ``benchmarks/retarget_speed.py`` takes
them, torso frame, neutral head as ``retarget_optimised`` applies it), prints
the min and median ms of :func:`retarget.mapping.arm_seed.optimiser_start` alone, of it as
``retarget_optimised`` calls it (the performer's link directions handed in), of
:func:`~retarget.mapping.arm_seed.continuity_bounds` and of
:class:`~retarget.mapping.optimised.problem.Problem`'s construction; with ``--stages`` the
seed's stages (each one's total over the repeats, divided by them; nested stages counted in
their callers too). The compiled kernels are built (or loaded) first; the machine may be
shared, so min and median are both shown.

Measured (2 shared cores, AMD EPYC 2.45 GHz; the clock speed changes from minute to minute by
up to 1.5x, so: min of 15 runs, best of five alternating runs of the code before and after
issue 26's seed work): MSRC-12 P1_1_1_p19 (600 frames) optimiser_start 12.3 -> 5.2 ms,
continuity_bounds 1.08 -> 0.31, Problem() without the directions handed in 2.8 -> 1.6 (with
them, as printed here and as retarget_optimised builds it, 0.76); Kinect v2 wave (154 frames)
4.3 -> 2.2 ms, 0.48 -> 0.17, 1.8 -> 0.76 (0.67). The seed's outputs are the same bits as before.
"""

from __future__ import annotations

import argparse
import collections
import functools
import os
import sys
import time
from pathlib import Path

import numpy as np

SHARED = Path(os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[2] / "shared")
DEFAULT_FILES = (SHARED / "data" / "msrc12" / "P1_1_1_p19.csv",
                 SHARED / "data" / "laban_kinect_v2" / "Ges01_wavehand.csv")
#: (module, function) of the seed's stages that --stages times
STAGES = (("retarget.mapping.linear", "linear_head"), ("retarget.mapping.head", "model_head_yaw"),
          ("retarget.mapping.arm_seed", "_CellScores"), ("retarget.mapping.arm_seed", "_viterbi"),
          ("retarget.mapping.arm_seed", "_link_turns"), ("retarget.mapping.arm_seed", "_cells_elbow"),
          ("retarget.mapping.arm_seed", "_refine"), ("retarget.mapping.arm_seed", "_bounded_steps"),
          ("retarget.mapping.arm_seed", "_arm_optima"), ("retarget.mapping.arm_seed", "_best_arms"))


def _torso(file: Path, frames: int, model):
    """The recording's first ``frames`` frames as ``retarget_optimised`` hands them to the seed."""
    from retarget.mapping.links import prepare
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.neutral_head import apply_neutral_head
    from retarget.skeleton.readers import load

    hp = list(model.joint_names).index("HeadPitch")
    demo = clean(load(file))
    demo = demo.select_frames(slice(0, min(frames, demo.n_frames)))
    torso, _ = apply_neutral_head(prepare(demo), "auto", head_range_deg=(
        float(np.degrees(model.lower[hp])), float(np.degrees(model.upper[hp]))))
    return torso


def _times(call, repeats: int) -> str:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        call()
        ts.append(time.perf_counter() - t)
    return f"min {min(ts) * 1e3:6.2f}  median {float(np.median(ts)) * 1e3:6.2f} ms"


def _timed_stages(totals: dict[str, float]) -> list[tuple[object, str, object]]:
    """Wrap the stage functions (module attributes, looked up by their callers at call time)."""
    import importlib

    undo = []
    for module_name, name in STAGES:
        module = importlib.import_module(module_name)
        original = getattr(module, name)

        @functools.wraps(original)
        def timed(*a, _f=original, _n=name, **k):
            t = time.perf_counter()
            try:
                return _f(*a, **k)
            finally:
                totals[_n] += time.perf_counter() - t

        setattr(module, name, timed)
        undo.append((module, name, original))
    return undo


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", type=Path, nargs="*", default=list(DEFAULT_FILES))
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--stages", action="store_true", help="also time the seed's stages")
    args = ap.parse_args(argv)
    from retarget.mapping.arm_seed import arm_grid, continuity_bounds, optimiser_start
    from retarget.mapping.links import ALL_LINKS, human_directions
    from retarget.mapping.optimised.costs import Weights
    from retarget.mapping.optimised.problem import Options, Problem, robot_parts
    from retarget.robot import stock_robot
    from solvers import chain_kernels, codegen

    robot = stock_robot("v1")
    model, collision, q_home, limits = robot_parts(robot)
    if not chain_kernels.wait_built():
        print("no C compiler: the seed runs its NumPy fallbacks")
    for side in ("right", "left"):
        arm_grid(model, side).refine_kernel()
    codegen.wait_all()
    for file in args.file:
        if not file.exists():
            print(f"recording not found: {file} (set RETARGET_SHARED or pass --file)")
            continue
        torso = _torso(file, args.frames, model)
        directions = human_directions(torso, ALL_LINKS)
        q, _seed = optimiser_start(torso, model)
        for _ in range(3):  # warm caches
            optimiser_start(torso, model)

        def problem() -> Problem:
            return Problem(torso, model=model, collision=collision, weights=Weights.from_mapping(None),
                           options=Options.from_mapping(None), q_linear=q, q_home=q_home, limits=limits,
                           directions=directions)

        problem()
        print(f"{file.name} ({torso.n_frames} frames)")
        print(f"  optimiser_start              {_times(lambda: optimiser_start(torso, model), args.repeats)}")
        print(f"  ... directions handed in     "
              f"{_times(lambda: optimiser_start(torso, model, directions=directions), args.repeats)}")
        print(f"  continuity_bounds            {_times(lambda: continuity_bounds(torso, model), args.repeats)}")
        print(f"  Problem()                    {_times(problem, args.repeats)}")
        if args.stages:
            totals: dict[str, float] = collections.defaultdict(float)
            undo = _timed_stages(totals)
            try:
                for _ in range(args.repeats):
                    optimiser_start(torso, model)
            finally:
                for module, name, original in undo:
                    setattr(module, name, original)
            for name, total in totals.items():
                print(f"    {name:26s} {total / args.repeats * 1e3:6.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
