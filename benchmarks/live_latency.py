"""Live latency of ``retarget live``: skeleton message in -> joint command out.

Starts a real ``roscore`` on a free loopback port, the simulated QTrobot driver
node and a node replaying a recording as ``qt_nuitrack_app/Skeletons``; this
process runs the live path (:class:`retarget.ros.live.LiveSession` driving
:class:`retarget.ros.backend.RosRobot`). Prints, per retargeting method:

* in-node: subscriber callback entered -> three part commands published;
* end to end: replay node publishes the skeleton -> the driver node receives
  the resulting right-arm command (wall clock, same machine; includes TCPROS
  transport both ways and message (de)serialisation).

    python benchmarks/live_latency.py [--recording FILE] [--method linear optimised analytic]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def percentiles(values_s: list[float]) -> str:
    if not values_s:
        return "      -        -"
    v = np.asarray(values_s) * 1e3
    return f"{np.median(v):7.2f}  {np.percentile(v, 99):7.2f}"


def main() -> int:
    from retarget.data import __file__ as data_init

    default = Path(data_init).parent / "samples" / "Ges01_wavehand.csv"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", default=str(default), help=f"skeleton recording (default {default.name})")
    parser.add_argument("--method", nargs="+", default=["linear", "analytic", "optimised"])
    parser.add_argument("--rate-scale", type=float, default=1.0, help="replay speed factor")
    args = parser.parse_args()

    from retarget.ros.backend import RosRobot
    from retarget.ros.harness import RosGraph
    from retarget.ros.live import LIVE_JOINTS, LiveSession, load_demonstration, make_retargeter

    demo = load_demonstration(args.recording)
    print(f"recording: {Path(args.recording).name}, {demo.n_frames} frames at {demo.fps:.1f} Hz "
          f"(x{args.rate_scale:g}); {os.cpu_count()} CPUs")
    with RosGraph() as g:
        driver_log = g.home / "driver.jsonl"
        g.start("retarget.ros.driver_sim", "--log", str(driver_log), name="driver",
                wait_topic="/qt_robot/joints/state", wait_service="/qt_robot/motors/home")
        for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR"):
            os.environ[k] = g.env[k]
        robot = RosRobot(node_name="latency_bench", max_velocity_scale=1.0)
        robot.wait_for_state()
        print(f"{'method':42s} {'msgs':>5s} {'cmds':>5s}   in-node ms (median p99)   end-to-end ms (median p99)")
        for method in args.method:
            robot.home()
            time.sleep(1.5)
            retargeter, name = make_retargeter(method)
            robot.guard.reset(robot.read(), robot.now())
            live = LiveSession(robot, retargeter=retargeter)
            replay_log = g.home / f"replay_{method}.jsonl"
            n_before = sum(1 for _ in driver_log.open()) if driver_log.exists() else 0
            proc = g.start("retarget.ros.skeleton_replay", args.recording, "--wait-subscribers", "1",
                           "--start-delay", "0.3", "--all-joints", "--rate-scale", str(args.rate_scale),
                           "--log", str(replay_log), name=f"replay_{method}")
            proc.wait(120)
            time.sleep(0.5)
            live.close()
            # end to end: frame published -> its right-arm command received by the driver
            published = [json.loads(line)["t"] for line in replay_log.read_text().splitlines()]
            received = [e["t"] for e in map(json.loads, driver_log.read_text().splitlines()[n_before:])
                        if e.get("part") == "right_arm"][: len(live.commands)]
            # which recording frame each command came from: match the received head position
            heads = np.asarray(live.frames)[:, LIVE_JOINTS.index("head")]
            j = demo.joint_names.index("head")
            source = [int(np.argmin(np.abs(demo.positions[:, j] - heads[i]).max(axis=1))) for i in live.command_frames]
            e2e = [r - published[k] for r, k in zip(received, source)]
            print(f"{name:42s} {live.stats.messages:5d} {live.stats.commanded:5d}   {percentiles(live.stats.latency_s)}"
                  f"                 {percentiles(e2e)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
