"""A node that replays a recording as ``qt_nuitrack_app/Skeletons`` on ``/qt_nuitrack_app/skeletons``.

``python -m retarget.backends.ros.skeleton_replay RECORDING [--rate-scale 1] [--start-delay 0.5] [--loop]``

Performer-frame metres are converted to what the Nuitrack app sends:
millimetres in the sensor frame (see :mod:`retarget.backends.ros.messages`), one
person with id 1, untracked joints left out. Messages follow the recording's
own timestamps.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from retarget.backends.ros.live import load_demonstration
from retarget.backends.ros.messages import SKELETONS_TOPIC, nuitrack_msgs, skeleton_message


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", help="demonstration file (retarget.backends.ros.demonstration JSON or any reader format)")
    parser.add_argument("--rate-scale", type=float, default=1.0, help="replay speed factor (default 1)")
    parser.add_argument("--start-delay", type=float, default=0.5, help="seconds to wait for subscribers")
    parser.add_argument("--wait-subscribers", type=int, default=0, help="wait for this many subscribers first")
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument("--log", help="write the wall-clock publish time of every message (JSON lines)")
    parser.add_argument("--all-joints", action="store_true",
                        help="send joints the recording marks untracked too (default: leave them out)")
    args = parser.parse_args(argv)

    demo = load_demonstration(args.recording)
    if demo.frame != "performer":
        print(f"skeleton_replay: {args.recording} is in the {demo.frame!r} frame, need 'performer'", file=sys.stderr)
        return 2
    from retarget.backends.ros.env import init_node

    rospy = init_node("qt_nuitrack_replay", anonymous=False)
    pub = rospy.Publisher(SKELETONS_TOPIC, nuitrack_msgs().Skeletons, queue_size=10)
    messages = [
        skeleton_message(demo.positions[k], demo.joint_names, valid=None if args.all_joints else demo.valid[k],
                         confidence=None if args.all_joints else demo.confidence[k])
        for k in range(demo.n_frames)
    ]
    deadline = time.monotonic() + 10.0
    while pub.get_num_connections() < args.wait_subscribers and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(args.start_delay)
    print(f"skeleton_replay: {demo.n_frames} frames, {demo.duration_s:.2f} s", flush=True)
    log = open(args.log, "w", encoding="utf-8") if args.log else None  # noqa: SIM115
    try:
        while not rospy.is_shutdown():
            t0 = time.monotonic()
            for k, msg in enumerate(messages):
                wait = t0 + (demo.times[k] - demo.times[0]) / args.rate_scale - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if log is not None:
                    log.write(f'{{"frame": {k}, "t": {time.time()!r}}}\n')
                pub.publish(msg)
            if not args.loop:
                break
        time.sleep(0.3)  # let the last messages leave the socket
    except KeyboardInterrupt:
        pass
    finally:
        if log is not None:
            log.close()
        rospy.signal_shutdown("replay done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
