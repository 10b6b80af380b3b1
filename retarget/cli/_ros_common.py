"""Options and set-up shared by ``retarget play``, ``live`` and ``record`` (standard library only)."""

from __future__ import annotations

import argparse
import os

#: exit status when the watchdog (or the online check) stopped the motion (``play``, ``live``)
EXIT_STOPPED = 3


def add_master_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--master", metavar="URI",
        help="ROS master, e.g. http://192.168.100.1:11311 (default: $ROS_MASTER_URI)",
    )


def apply_master(args: argparse.Namespace) -> None:
    """Point rospy at ``--master`` (must run before the first rospy.init_node)."""
    if getattr(args, "master", None):
        os.environ["ROS_MASTER_URI"] = args.master
