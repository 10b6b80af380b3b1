"""Cleaning and segmentation on the shared recordings: repairs, agreement, speed.

    python benchmarks/cleaning_segmentation.py [--shared PATH] [--plot out.png]

Prints, per dataset, how much cleaning repaired (and how long it took), how many
injected spikes of known size it finds in (cleaned) real recordings, and for MSRC-12 the agreement of automatic segmentation with the annotated action points
(one-to-one matching, a point may lie up to 0.5 s outside its segment).
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

from retarget.skeleton.cleaning import clean, summarise
from retarget.skeleton.readers import load
from retarget.skeleton.segmentation import match_points, motion_energy, segment, thresholds

DATASETS = (("msrc12", "*.csv"), ("msr_action3d", "*.txt"), ("laban_kinect_v2", "Ges*.csv"),
            ("bandai_namco_bvh", "*.bvh"))


def cleaning_report(data: Path) -> None:
    print("dataset            files  frames   kept  repairs/frame  ms/file  by reason")
    for folder, pattern in DATASETS:
        files = sorted((data / folder).glob(pattern))
        if not files:
            continue
        reasons: Counter[str] = Counter()
        frames = kept = repairs = 0
        elapsed = 0.0
        for path in files:
            raw = load(path)
            t0 = time.perf_counter()
            out = clean(raw)
            elapsed += time.perf_counter() - t0
            s = summarise(out.repairs[len(raw.repairs):])
            reasons.update(s["by_reason"])
            frames, kept, repairs = frames + raw.n_frames, kept + out.n_frames, repairs + s["total"]
        print(f"{folder:18s} {len(files):5d} {frames:7d} {kept:6d} {repairs / frames:14.3f} "
              f"{1e3 * elapsed / len(files):8.1f}  {dict(reasons)}")


INJECT_JOINTS = ("right_shoulder", "right_elbow", "right_wrist", "right_hand", "left_shoulder", "left_elbow",
                 "left_wrist", "left_hand", "head")


def injection_report(data: Path, seed: int = 0) -> None:
    """Spikes of known size injected into cleaned recordings: how many are found."""
    print("\ninjected spikes (1-3 frames, random direction) into cleaned recordings")
    print("dataset            size_m  injected  found  recall  other jump repairs")
    for folder, pattern, per_file in (("bandai_namco_bvh", "*.bvh", 6), ("msrc12", "*.csv", 20)):
        files = sorted((data / folder).glob(pattern))
        if not files:
            continue
        base = [clean(load(p)) for p in files]
        for size in (0.1, 0.15, 0.2, 0.3, 0.5):
            rng = np.random.default_rng(seed)
            found = total = extra = 0
            for demo in base:
                pos = demo.positions.copy()
                injected = set()
                joints = [j for j in INJECT_JOINTS if demo.has(j)]
                for _ in range(per_file):
                    j = demo.index(str(rng.choice(joints)))
                    length = int(rng.integers(1, 4))
                    t0 = int(rng.integers(5, demo.n_frames - 5 - length))
                    v = rng.normal(size=3)
                    pos[t0:t0 + length, j] += size * v / np.linalg.norm(v)
                    injected |= {(t, demo.joint_names[j]) for t in range(t0, t0 + length)}
                out = clean(demo.replace(positions=pos, repairs=()))
                hits = {(r.frame, r.joint) for r in out.repairs if r.reason == "jump"}
                found, total, extra = found + len(hits & injected), total + len(injected), extra + len(hits - injected)
            print(f"{folder:18s} {size:6.2f} {total:9d} {found:6d} {found / total:7.3f} {extra:10d}")


def segmentation_report(data: Path, plot: Path | None) -> None:
    files = sorted((data / "msrc12").glob("*.csv"), key=lambda p: int(p.stem.split("_")[2]))
    if not files:
        return
    print("\nMSRC-12 auto segmentation vs tagstream (tolerance 0.5 s)")
    print("file               points  segments  matched  precision  recall")
    totals = np.zeros(3, int)
    rows = []
    for path in files:
        demo = clean(load(path))
        points = [f for f, _ in demo.metadata["action_points"]]
        auto = segment(demo)
        agr = match_points(auto.segments, points, tolerance=int(0.5 * demo.fps))
        totals += (agr.n_points, agr.n_segments, len(agr.matched))
        rows.append((path, demo, auto, points))
        print(f"{path.stem:18s} {agr.n_points:6d} {agr.n_segments:9d} {len(agr.matched):8d} "
              f"{agr.precision:10.2f} {agr.recall:7.2f}")
    p, s, m = totals
    print(f"{'total':18s} {p:6d} {s:9d} {m:8d} {m / s:10.2f} {m / p:7.2f}   F1 {2 * m / (p + s):.2f}")
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(len(rows), 1, figsize=(14, 1.8 * len(rows)), sharex=False)
        for ax, (path, demo, auto, points) in zip(np.atleast_1d(axes), rows):
            e = motion_energy(demo)
            on, off = thresholds(e)
            ax.plot(demo.times, e, lw=0.8)
            ax.axhline(on, color="r", lw=0.5)
            ax.axhline(off, color="orange", lw=0.5)
            for seg in auto.segments:
                ax.axvspan(demo.times[seg.start], demo.times[seg.stop - 1], color="g", alpha=0.2)
            for f in points:
                ax.axvline(demo.times[f], color="k", lw=0.8)
            ax.set_ylabel("m/s")
            ax.set_title(path.stem, fontsize=8, loc="left")
        fig.tight_layout()
        fig.savefig(plot, dpi=80)
        print(f"wrote {plot}")


def main() -> None:
    default = Path(os.environ.get("RETARGET_SHARED", Path(__file__).resolve().parents[2] / "shared"))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=default)
    parser.add_argument("--plot", type=Path, default=None, help="energy/segments/points figure (PNG)")
    args = parser.parse_args()
    data = args.shared / "data"
    cleaning_report(data)
    injection_report(data)
    segmentation_report(data, args.plot)


if __name__ == "__main__":
    main()
