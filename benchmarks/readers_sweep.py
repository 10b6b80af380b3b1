"""Load every shared recording and print the time per format (and the torso-frame cost).

Usage: python benchmarks/readers_sweep.py [SHARED_DIR]
"""

from __future__ import annotations

import os
import sys
import time
from collections import defaultdict
from pathlib import Path

from retarget.skeleton.body_frame import to_torso_frame
from retarget.skeleton.readers import load


def main() -> int:
    default = Path(os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[2] / "shared")
    shared = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    files = sorted(p for p in (shared / "data").glob("*/*") if p.suffix not in (".md", ".tagstream"))
    files += sorted((shared / "reference" / "paper_data").glob("[ch]*.csv"))
    if not files:
        print(f"no recordings under {shared}")
        return 1
    load_s: dict[str, float] = defaultdict(float)
    torso_s: dict[str, float] = defaultdict(float)
    frames: dict[str, int] = defaultdict(int)
    count: dict[str, int] = defaultdict(int)
    for path in files:
        t0 = time.perf_counter()
        demo = load(path)
        t1 = time.perf_counter()
        to_torso_frame(demo.select_frames(demo.valid[:, [demo.index("left_shoulder"),
                                                          demo.index("right_shoulder")]].all(axis=1)))
        t2 = time.perf_counter()
        load_s[demo.format] += t1 - t0
        torso_s[demo.format] += t2 - t1
        frames[demo.format] += demo.n_frames
        count[demo.format] += 1
    print(f"{'format':<16}{'files':>6}{'frames':>8}{'load s':>9}{'us/frame':>10}{'torso s':>9}")
    for fmt in sorted(load_s):
        print(f"{fmt:<16}{count[fmt]:>6}{frames[fmt]:>8}{load_s[fmt]:>9.3f}"
              f"{1e6 * load_s[fmt] / frames[fmt]:>10.1f}{torso_s[fmt]:>9.3f}")
    print(f"{'total':<16}{sum(count.values()):>6}{sum(frames.values()):>8}{sum(load_s.values()):>9.3f}"
          f"{'':>10}{sum(torso_s.values()):>9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
