"""MSRC-12 Kinect gesture files (Kinect SDK v1): ``<name>.csv`` + ``<name>.tagstream``.

The csv has one line per frame, space-separated: ``t_us`` then 20 joints
``x y z w`` in Kinect SDK v1 order; metres in skeleton space (+x toward the
subject's right, +y up, +z away from the sensor). ``w`` is 1 when a skeleton is
present (not a per-joint confidence); frames of zeros (mostly at the start) are
untracked and marked invalid.

The tagstream beside it (``XQPCTick;Tag``) marks one "action point" per gesture
instance. Ticks convert to the csv time base with
``t_us = (XQPCTick * 1000 + 49875 / 2) / 49875``; each point is attached to the
nearest frame and stored as ``metadata["action_points"] = [(frame, tag), ...]``.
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
    check_times,
    parse_float,
    read_text,
    rows_to_array,
    split_lines,
    split_rows,
)
from retarget.skeleton.readers.msr_action3d import KINECT_V1_TO_CANONICAL

FORMAT = "msrc12"

#: Kinect SDK v1 ``NUI_SKELETON_POSITION_*`` order.
KINECT_V1_JOINTS: tuple[str, ...] = (
    "HipCenter", "Spine", "ShoulderCenter", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
)  # fmt: skip

N_JOINTS = len(KINECT_V1_JOINTS)
N_VALUES = 1 + 4 * N_JOINTS  # 81
_GESTURE = re.compile(r"P\d+_\d+_(\d+)A?_p(\d+)", re.IGNORECASE)


def looks_like(head: str) -> bool:
    first = next((ln for ln in head.splitlines() if ln.strip()), "")
    return len(first.split()) == N_VALUES and "," not in first


def tick_to_us(tick: float) -> float:
    """MSRC-12 tagstream ``XQPCTick`` -> csv timestamp (µs)."""
    return (tick * 1000 + 49875 / 2) / 49875


def read_tagstream(path: str | Path, frame_times_us: np.ndarray) -> list[tuple[int, str]]:
    """Action points ``(nearest frame index, tag)`` from a tagstream file."""
    file = str(path)
    out: list[tuple[int, str]] = []
    for lineno, text in split_lines(read_text(path)):
        text = text.strip()
        if lineno == 1 and text.lower().startswith("xqpctick"):
            continue
        tick, sep, tag = text.partition(";")
        if not sep:
            raise InputError("expected 'XQPCTick;Tag'", file=file, line=lineno)
        t = tick_to_us(parse_float(tick, file=file, line=lineno, what="XQPCTick"))
        out.append((int(np.argmin(np.abs(frame_times_us - t))), tag.strip()))
    return out


def _describe(row: int, col: int) -> tuple[str, str | None, int]:
    if col == 0:
        return "timestamp", None, row
    j, k = divmod(col - 1, 4)
    return "xyzw"[k], KINECT_V1_JOINTS[j], row


def read(path: str | Path) -> Demonstration:
    """Read an MSRC-12 csv (and its tagstream, if present) into a :class:`Demonstration`."""
    file = str(path)
    rows, line_numbers = split_rows(path, N_VALUES,
                                    what=f"space-separated values (t_us + {N_JOINTS} joints x 'x y z w')")
    data = rows_to_array(rows, file=file, first_line=line_numbers, describe=_describe)
    t_us = data[:, 0]
    joints = data[:, 1:].reshape(len(rows), N_JOINTS, 4)
    xyz, w = joints[:, :, :3], joints[:, :, 3]
    untracked = np.all(xyz == 0.0, axis=2) | (w == 0.0)
    times = check_times(t_us, scale=1e-6, file=file, line_of=lambda f: line_numbers[f])
    meta: dict = {"sensor": "Kinect v1 (Kinect SDK)", "source_units": "m",
                  "source_axes": "+x subject's right, +y up, +z away from sensor",
                  "untracked_frames": np.flatnonzero(untracked.all(axis=1)).tolist()}
    m = _GESTURE.search(Path(file).name)
    if m:
        meta.update(gesture=int(m.group(1)), participant=int(m.group(2)), label=f"G{m.group(1)}")
    tags = Path(file).with_suffix(".tagstream")
    if tags.exists():
        meta["action_points"] = read_tagstream(tags, t_us)
        meta["tagstream"] = str(tags)
    return build_demonstration(
        path=file, fmt=FORMAT, source_names=KINECT_V1_JOINTS, name_map=KINECT_V1_TO_CANONICAL,
        positions=xyz, valid=~untracked, confidence=(~untracked).astype(float), times=times,
        to_performer=KINECT_TO_PERFORMER, metadata=meta)
