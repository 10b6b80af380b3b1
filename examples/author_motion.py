"""Author a library motion from a demonstration: retarget, time, trim, check, store.

The recording is cleaned, retargeted with the collision-aware optimised mapping,
timed within the servo limits (keeping the performer's pace where the servos can
follow; less smoothed where smoothing would touch the body), optionally trimmed, bracketed by safe moves from and back to the home
pose, judged by the one verdict (limits, speeds, clearance >= margin at 5 ms), and stored in a motion library.

    python examples/author_motion.py [RECORDING] [--name wave] [--library DIR]
                                     [--start S] [--end S] [--overwrite]

Then play it back: ``python examples/playback_library_motion.py wave``.
"""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path

from retarget.motion.authoring import trim
from retarget.library import Library
from retarget.mapping import get_method
from retarget.motion.pipeline import time_pipeline
from retarget.checks.verdict import check
from retarget.robot import stock_robot
from retarget.skeleton.cleaning import clean
from retarget.skeleton.readers import load
from retarget.motion.timed import timing_of


def main() -> int:
    sample = Path(str(resources.files("retarget.data").joinpath("samples", "Ges01_wavehand.csv")))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", nargs="?", default=str(sample))
    ap.add_argument("--name", default="wave", help="library name (default: wave)")
    ap.add_argument("--library", help="library folder (default: $RETARGET_LIBRARY, else ~/.local/share/retarget/library)")
    ap.add_argument("--start", type=float, help="keep from this time (s, on the timed motion)")
    ap.add_argument("--end", type=float, help="keep until this time (s, on the timed motion)")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args()

    demo = clean(load(args.recording))
    print(f"{Path(args.recording).name}: {demo.n_frames} frames, {demo.duration_s:.2f} s, "
          f"{len(demo.repairs)} repairs by cleaning")
    robot = stock_robot("v1")  # the one robot value: everything below is for it
    collision = robot.collision_model
    motion = robot.stamp(get_method("optimised")(robot, demo))
    # One pipeline (as `retarget time --transitions`): timing smooths noisy paths first (shorter,
    # gentler motions); with the collision model it plays the timed samples back and reduces the
    # smoothing (2 -> 1 -> 0.5 -> 0 frames) where smoothing alone would cut a corner into the body;
    # the optional trim is applied to the timed motion; then planned transitions from and to home
    # are added and the whole motion's playback report is joined from its checked pieces.
    trimming = args.start is not None or args.end is not None

    def cut(timed):
        end = args.end if args.end is not None else timed.duration_s
        return trim(timed, args.start or 0.0, end, limits=robot.limits, collision_model=collision, allow_collision=True)

    res = time_pipeline(motion, policy="demonstrated", limits=robot.limits, smooth_sigma=2.0, collision_model=collision,
                        transitions=True, edit=cut if trimming else None)
    timing = timing_of(res.timed)
    for rejected in timing.rejected_smoothing:
        print(f"  smoothing {rejected['smooth_sigma']:g} frames rejected: contact at "
              f"{rejected['first_contact_time_s']:.2f} s ({' - '.join(rejected['first_contact_pair'])})")
    print(f"optimised mapping, timed (smoothing {timing.smooth_sigma:g} frames): {res.timed.duration_s:.2f} s")
    if trimming:
        print(f"trimmed to {res.core.duration_s:.2f} s")
    checked, report = res.motion, res.playback
    print(f"with home transitions: {checked.duration_s:.2f} s; min clearance {1e3 * report.min_clearance_m:.0f} mm "
          f"({' - '.join(report.min_clearance_pair)}), {report.collision_samples} colliding samples")
    verdict = check(robot, checked)  # the one verdict, as `retarget check` prints it
    print(f"verdict: {verdict.line()}")
    if not verdict.ok:
        print("refusing to store a motion that fails the verdict")
        return 1
    library = Library(args.library)
    entry = library.add(robot, args.name, checked, method="optimised", source_demonstration=args.recording,
                        parameters={"policy": "demonstrated", "start": args.start, "end": args.end},
                        overwrite=args.overwrite)
    print(f"stored {entry.name!r} in {library.root.resolve()} (hash {entry.content_hash[:12]})")
    return 0


if __name__ == "__main__":
    from retarget.errors import run_script

    run_script(main)  # a RetargetError exits with one line, no traceback
