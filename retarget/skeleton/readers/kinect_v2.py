"""Kinect v2 joint CSV (as written by Microsoft's LabanotationSuite KinectReader).

One line per frame, comma-separated, no header::

    t_100ns, x0, y0, z0, state0, ..., x24, y24, z24, state24,

(101 numbers and usually a trailing comma). ``t`` is Kinect ``RelativeTime`` in
100-ns ticks; ``x y z`` are metres in Kinect v2 camera space (+x toward the
subject's right, +y up, +z away from the sensor); ``state`` is the Kinect
``TrackingState`` (2 tracked, 1 inferred, 0 not tracked). Joints with
``state < 2`` are marked invalid; confidence = state / 2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers._common import (
    KINECT_TO_PERFORMER,
    build_demonstration,
    check_times,
    rows_to_array,
    split_rows,
)

FORMAT = "kinect_v2"

#: Kinect v2 ``JointType`` order, as the file stores the joints.
KINECT_V2_JOINTS: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)  # fmt: skip

#: Kinect v2 name -> canonical name (hand tips and thumbs are dropped).
KINECT_V2_TO_CANONICAL: dict[str, str] = {
    "SpineBase": "pelvis", "SpineMid": "torso", "Neck": "neck", "Head": "head",
    "SpineShoulder": "collar",
    "ShoulderLeft": "left_shoulder", "ElbowLeft": "left_elbow",
    "WristLeft": "left_wrist", "HandLeft": "left_hand",
    "ShoulderRight": "right_shoulder", "ElbowRight": "right_elbow",
    "WristRight": "right_wrist", "HandRight": "right_hand",
    "HipLeft": "left_hip", "KneeLeft": "left_knee", "AnkleLeft": "left_ankle", "FootLeft": "left_foot",
    "HipRight": "right_hip", "KneeRight": "right_knee", "AnkleRight": "right_ankle",
    "FootRight": "right_foot",
}  # fmt: skip

N_JOINTS = len(KINECT_V2_JOINTS)
N_VALUES = 1 + 4 * N_JOINTS  # 101
TICKS_PER_SECOND = 1e7


def looks_like(head: str) -> bool:
    """True if the first data line has 101 comma-separated numbers (+ trailing comma)."""
    first = next((ln for ln in head.splitlines() if ln.strip()), "")
    cells = first.strip().split(",")
    if cells and cells[-1].strip() == "":
        cells = cells[:-1]
    return len(cells) == N_VALUES


def _cells(text: str) -> list[str]:
    """Comma-separated cells, without the usual trailing empty one."""
    cells = text.strip().split(",")
    if cells[-1].strip() == "":
        cells.pop()
    return cells


def _describe(row: int, col: int) -> tuple[str, str | None, int]:
    if col == 0:
        return "timestamp", None, row
    j, k = divmod(col - 1, 4)
    return ("x", "y", "z", "state")[k], KINECT_V2_JOINTS[j], row


def read(path: str | Path) -> Demonstration:
    """Read a Kinect v2 joint CSV into a performer-frame :class:`Demonstration`."""
    file = str(path)
    rows, line_numbers = split_rows(
        path, N_VALUES, split=_cells,
        what=f"comma-separated values (timestamp + {N_JOINTS} joints x x,y,z,state)")
    data = rows_to_array(rows, file=file, first_line=line_numbers, describe=_describe)
    joints = data[:, 1:].reshape(len(rows), N_JOINTS, 4)
    state = joints[:, :, 3]
    bad = ~np.isin(state, (0.0, 1.0, 2.0))
    if bad.any():
        f, j = (int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"tracking state {state[f, j]!r} is not 0, 1 or 2", file=file,
                         line=line_numbers[f], frame=f, joint=KINECT_V2_JOINTS[j])
    xyz = joints[:, :, :3]
    untracked = np.all(xyz == 0.0, axis=2)
    times = check_times(data[:, 0], scale=1.0 / TICKS_PER_SECOND, file=file,
                        line_of=lambda f: line_numbers[f])
    return build_demonstration(
        path=file,
        fmt=FORMAT,
        source_names=KINECT_V2_JOINTS,
        name_map=KINECT_V2_TO_CANONICAL,
        positions=xyz,
        valid=(state >= 2) & ~untracked,
        confidence=np.where(untracked, 0.0, state / 2.0),
        times=times,
        to_performer=KINECT_TO_PERFORMER,
        metadata={"sensor": "Kinect v2", "source_units": "m",
                  "source_axes": "+x subject's right, +y up, +z away from sensor",
                  "label": Path(file).stem},
    )
