"""Timing on recordings not tuned on: the figures of issues 13 and 24.

Run: python benchmarks/timing_clips.py [RECORDING ...] [--method optimised] [--work DIR]
                                       [--save OUT.json] [--compare BEFORE.json] [--held-out] [--repeats 3]

Per recording (default: two MSRC-12 clips, one MSR Action3D, one BVH from ../shared/data;
``--held-out``: recordings kept out of the development of issue 24, see HELD_OUT) the motion is
mapped once (``retarget run``, cached in ``--work``), then timed in this process and printed:

* T_human, T_optimal and T_demonstrated (motion part, s); whether
  T_human <= T_demonstrated <= T_human + T_optimal and T_optimal <= T_demonstrated;
* lead-in and lead-out (``--transitions``: planned, time-optimal, margin-checked) in s;
* wall time of collision-checked timing (``time --transitions`` as the CLI runs it) against
  ``--no-collision-check`` in the same run, and their ratio (min of ``--repeats`` alternating
  runs of each, default 3);
* the transition routes, samples inside a margin in the 5 ms playback, and the dense check.

``--save`` writes the numbers as JSON; ``--compare`` prints them next to an earlier run's (the
before/after table of a change: run the old commit with ``--save``, the new one with
``--compare``, both on the same ``--work`` folder so both time the same mapped motions).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(os.environ.get("RETARGET_SHARED", Path(__file__).resolve().parents[2] / "shared"))
DEFAULT = ["msrc12/P1_1_10_p19.csv", "msrc12/P1_1_4_p19.csv", "msr_action3d/a02_s05_e01_skeleton3D.txt",
           "bandai_namco_bvh/dataset-1_bow_happy_001.bvh"]
#: Not looked at while the timing of issue 24 was developed (which used MSRC-12, every 25th MSR
#: Action3D clip from the 3rd, Ges01-06 and every 5th BVH): other participants/actions/styles.
HELD_OUT = ["msr_action3d/a02_s06_e02_skeleton3D.txt", "msr_action3d/a06_s02_e03_skeleton3D.txt",
            "msr_action3d/a09_s04_e03_skeleton3D.txt", "msr_action3d/a12_s04_e02_skeleton3D.txt",
            "msr_action3d/a15_s07_e03_skeleton3D.txt", "msr_action3d/a18_s07_e02_skeleton3D.txt",
            "laban_kinect_v2/KinectReader_sample_joints.csv",
            "bandai_namco_bvh/dataset-1_call_normal_001.bvh", "bandai_namco_bvh/dataset-1_punch_normal_001.bvh",
            "bandai_namco_bvh/dataset-2_raise-up-both-hands_active_001.bvh",
            "bandai_namco_bvh/dataset-2_wave-both-hands_feminine_001.bvh"]


def mapped(recording: Path, method: str, work: Path) -> Path:
    out = work / f"{recording.stem}.{method}.json"
    if not out.is_file():
        cmd = [sys.executable, "-m", "retarget.cli.main", "run", str(recording), "--method", method, "--out", str(out)]
        if method == "optimised":
            cmd += ["--mode", "trajectory"]
        subprocess.run(cmd, check=True, capture_output=True)
    return out


def measure(path, robot, warm: bool, repeats: int = 3) -> dict:
    from retarget.motion.pipeline import time_pipeline
    from retarget.motion.timing import verify_motion

    cm, lim = robot.collision_model, robot.limits
    if warm:  # imports and first-call costs belong to neither column
        time_pipeline(path, limits=lim, collision_model=cm, transitions=True)
    unchecked = checked = float("inf")
    for _ in range(repeats):  # alternating, min of each (the machine may be shared)
        t0 = time.perf_counter()
        time_pipeline(path, limits=lim, transitions=True)
        unchecked = min(unchecked, time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = time_pipeline(path, limits=lim, collision_model=cm, transitions=True)
        checked = min(checked, time.perf_counter() - t0)
    opt = time_pipeline(path, limits=lim).core.duration_s
    dem = time_pipeline(path, limits=lim, policy="demonstrated").core.duration_s
    parts = res.record.parts
    return {"T_human": path.duration_s, "T_optimal": opt, "T_demonstrated": dem,
            "lead_in": parts[0].duration_s, "lead_out": parts[-1].duration_s,
            "checked_s": checked, "unchecked_s": unchecked,
            "routes": [str(r) for r in res.record.transition_routes],
            "margin_samples": int(res.playback.margin_violation_samples), "ok": bool(verify_motion(res.motion, lim).ok)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="*")
    ap.add_argument("--method", default="optimised")
    ap.add_argument("--held-out", action="store_true", help="the recordings in HELD_OUT")
    ap.add_argument("--work", type=Path, help="folder for the mapped motions (reused between runs)")
    ap.add_argument("--save", type=Path, help="write the numbers as JSON")
    ap.add_argument("--compare", type=Path, help="an earlier --save: print before -> after")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each column (min of them)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    from retarget.motion.path import JointPath
    from retarget.robot import stock_robot

    robot = stock_robot("v1")
    work = args.work or Path(tempfile.mkdtemp())
    work.mkdir(parents=True, exist_ok=True)
    names = args.recordings or (HELD_OUT if args.held_out else DEFAULT)
    files = [Path(r) if Path(r).is_file() else SHARED / "data" / r for r in names]
    before = json.loads(args.compare.read_text()) if args.compare else {}
    results = {}
    print(f"{'recording':>30} {'T_h':>6} {'T_opt':>6} {'T_dem':>6} {'<=T_h+T_opt':>11} {'opt<=dem':>8} "
          f"{'in':>5} {'out':>5} {'chk s':>6} {'no s':>5} {'ratio':>5} {'margin':>6} ok  routes")
    for k, f in enumerate(files):
        r = measure(JointPath.load(mapped(f, args.method, work)), robot, warm=k == 0, repeats=args.repeats)
        results[f.name] = r
        inside = r["T_human"] - 1e-6 <= r["T_demonstrated"] <= r["T_human"] + r["T_optimal"] + 1e-6
        shortest = r["T_optimal"] <= r["T_demonstrated"] + 1e-6
        print(f"{f.name[:30]:>30} {r['T_human']:6.1f} {r['T_optimal']:6.1f} {r['T_demonstrated']:6.1f} "
              f"{'yes' if inside else 'NO':>11} {'yes' if shortest else 'NO':>8} {r['lead_in']:5.2f} "
              f"{r['lead_out']:5.2f} {r['checked_s']:6.1f} {r['unchecked_s']:5.1f} "
              f"{r['checked_s'] / r['unchecked_s']:5.2f} {r['margin_samples']:>6} {r['ok']}  {','.join(r['routes'])}",
              flush=True)
        if f.name in before:
            b = before[f.name]
            print(f"{'before':>30} {b['T_human']:6.1f} {b['T_optimal']:6.1f} {b['T_demonstrated']:6.1f} "
                  f"{'yes' if b['T_demonstrated'] <= b['T_human'] + b['T_optimal'] + 1e-6 else 'NO':>11} "
                  f"{'yes' if b['T_optimal'] <= b['T_demonstrated'] + 1e-6 else 'NO':>8} {b['lead_in']:5.2f} "
                  f"{b['lead_out']:5.2f} {b['checked_s']:6.1f} {b['unchecked_s']:5.1f} "
                  f"{b['checked_s'] / b['unchecked_s']:5.2f} {b['margin_samples']:>6} {b['ok']}  {','.join(b['routes'])}")
    if args.save:
        args.save.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
