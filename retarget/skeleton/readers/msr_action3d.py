"""MSR Action3D skeleton text files (``aXX_sYY_eZZ_skeleton3D.txt``).

Whitespace-separated ``x y z c``, one joint per line, 20 consecutive lines per
frame in MSR order (which is *not* the Kinect SDK order), no header and no
timestamps: frames are 1/15 s apart. ``x y z`` are metres in camera space (+x
toward the subject's right, +y up, +z away from the sensor); ``c`` is the
tracker's confidence, 0 for inferred joints (invalid here, position kept).
Frames that are all zeros are untracked (every joint invalid).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers._common import (
    KINECT_TO_PERFORMER,
    build_demonstration,
    rows_to_array,
    split_rows,
)

FORMAT = "msr_action3d"
FPS = 15.0

#: Joint order within each 20-line frame block (MSR Action3D).
MSR_JOINTS: tuple[str, ...] = (
    "ShoulderLeft", "ShoulderRight", "ShoulderCenter", "Spine", "HipLeft", "HipRight",
    "HipCenter", "ElbowLeft", "ElbowRight", "WristLeft", "WristRight", "HandLeft",
    "HandRight", "KneeLeft", "KneeRight", "AnkleLeft", "AnkleRight", "FootLeft",
    "FootRight", "Head",
)  # fmt: skip

#: Kinect-v1 style names (shared with MSRC-12) -> canonical.
KINECT_V1_TO_CANONICAL: dict[str, str] = {
    "HipCenter": "pelvis", "Spine": "torso", "ShoulderCenter": "collar", "Head": "head",
    "ShoulderLeft": "left_shoulder", "ElbowLeft": "left_elbow", "WristLeft": "left_wrist",
    "HandLeft": "left_hand", "ShoulderRight": "right_shoulder", "ElbowRight": "right_elbow",
    "WristRight": "right_wrist", "HandRight": "right_hand",
    "HipLeft": "left_hip", "KneeLeft": "left_knee", "AnkleLeft": "left_ankle", "FootLeft": "left_foot",
    "HipRight": "right_hip", "KneeRight": "right_knee", "AnkleRight": "right_ankle",
    "FootRight": "right_foot",
}  # fmt: skip

N_JOINTS = len(MSR_JOINTS)
_NAME = re.compile(r"a(\d+)_s(\d+)_e(\d+)")


def looks_like(head: str) -> bool:
    """True if the first lines have exactly 4 numbers each."""
    lines = [ln.split() for ln in head.splitlines() if ln.strip()][:20]
    if not lines or any(len(c) != 4 for c in lines):
        return False
    try:
        [float(v) for c in lines for v in c]
    except ValueError:
        return False
    return True


def read(path: str | Path) -> Demonstration:
    """Read an MSR Action3D skeleton file into a performer-frame :class:`Demonstration`."""
    file = str(path)
    rows, line_numbers = split_rows(path, 4, what="values 'x y z c'",
                                    locate=lambda k: {"frame": k // N_JOINTS, "joint": MSR_JOINTS[k % N_JOINTS]})
    if len(rows) % N_JOINTS:
        n_full = len(rows) // N_JOINTS
        raise InputError(
            f"{len(rows)} joint lines is not a multiple of {N_JOINTS}: last frame is "
            f"truncated after joint {MSR_JOINTS[len(rows) % N_JOINTS - 1]}",
            file=file, line=line_numbers[-1], frame=n_full,
            joint=MSR_JOINTS[len(rows) % N_JOINTS])
    data = rows_to_array(
        rows, file=file, first_line=line_numbers,
        describe=lambda r, c: ("xyzc"[c], MSR_JOINTS[r % N_JOINTS], r // N_JOINTS))
    data = data.reshape(-1, N_JOINTS, 4)
    conf = data[:, :, 3]
    if ((conf < 0) | (conf > 1)).any():
        r = int(np.flatnonzero(((conf < 0) | (conf > 1)).ravel())[0])
        raise InputError(f"confidence {conf.ravel()[r]!r} is outside [0, 1]", file=file,
                         line=line_numbers[r], frame=r // N_JOINTS, joint=MSR_JOINTS[r % N_JOINTS])
    xyz = data[:, :, :3]
    zero = np.all(xyz == 0.0, axis=2)
    untracked_frames = np.all(zero, axis=1)
    meta: dict = {"sensor": "depth camera (MSR Action3D)", "source_units": "m",
                  "source_axes": "+x subject's right, +y up, +z away from sensor",
                  "untracked_frames": np.flatnonzero(untracked_frames).tolist()}
    m = _NAME.search(Path(file).name)
    if m:
        meta.update(action=int(m.group(1)), subject=int(m.group(2)), repetition=int(m.group(3)),
                    label=f"a{m.group(1)}")
    return build_demonstration(
        path=file, fmt=FORMAT, source_names=MSR_JOINTS, name_map=KINECT_V1_TO_CANONICAL,
        positions=xyz, valid=(conf > 0) & ~zero, confidence=np.where(zero, 0.0, conf),
        times=np.arange(xyz.shape[0]) / FPS, to_performer=KINECT_TO_PERFORMER, metadata=meta)
