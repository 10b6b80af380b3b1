"""The paper authors' Nuitrack key-pose CSV (``combined_actions_filtered.csv``, ``human_pose.csv``).

Header ``,participant_id,frame_id,timestamp,action,JOINT_NONE,JOINT_HEAD,...``;
one row per (participant, action) key pose. Joint cells are numpy-printed
strings ``"[ x y z]"`` in metres, in robot-aligned camera axes (x = away from
the camera, y = the robot's left, z = up); a performer facing the robot has
forward = -x and left = -y. ``timestamp`` is ns since the epoch written with a
decimal comma in E-notation (``"1,64986450074555E+018"``).

Result: ``kind="key_poses"``, one frame per row, ``labels`` like ``"p16/teacup"``,
``times`` = row index in seconds (the poses are independent; the original
timestamps are in ``metadata["timestamp_ns"]``), and ``metadata`` arrays
``participant``, ``action``, ``frame_id``, ``row_index``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers._common import build_demonstration, parse_float, read_text
from retarget.skeleton.readers.nuitrack import (
    NUITRACK_DERIVED,
    NUITRACK_ROBOT_AXES_TO_PERFORMER,
    NUITRACK_TO_CANONICAL,
)

FORMAT = "nuitrack_paper"
_META_COLUMNS = ("participant_id", "frame_id", "timestamp", "action")


def looks_like(head: str) -> bool:
    first = head.lstrip().split("\n", 1)[0]
    return "JOINT_HEAD" in first and "participant_id" in first and "action" in first


def _cell_xyz(text: str, *, file: str, line: int, joint: str, frame: int) -> list[float]:
    s = text.strip()
    if not (s.startswith("[") and s.endswith("]")):
        raise InputError(f"expected '[ x y z]', got {s!r:.40}", file=file, line=line, frame=frame,
                         joint=joint)
    parts = s[1:-1].split()
    if len(parts) != 3:
        raise InputError(f"expected 3 numbers in {s!r:.60}", file=file, line=line, frame=frame,
                         joint=joint)
    return [parse_float(v, file=file, line=line, what="coordinate", joint=joint, frame=frame)
            for v in parts]


def read(path: str | Path) -> Demonstration:
    """Read the authors' key-pose CSV into a ``kind="key_poses"`` :class:`Demonstration`."""
    file = str(path)
    reader = csv.reader(io.StringIO(read_text(path)))
    try:
        header = next(reader)
    except (StopIteration, csv.Error):
        raise InputError("no header line", file=file, line=1) from None
    missing = [c for c in _META_COLUMNS if c not in header]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", file=file, line=1)
    col = {name: i for i, name in enumerate(header)}
    joint_cols = [(name, i) for i, name in enumerate(header) if name in NUITRACK_TO_CANONICAL]
    positions, participants, actions, frame_ids, stamps, index, labels = [], [], [], [], [], [], []
    try:
        for frame, row in enumerate(reader):
            line = reader.line_num
            if not any(c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise InputError(f"expected {len(header)} columns, got {len(row)}", file=file,
                                 line=line, frame=len(positions))
            f = len(positions)
            positions.append([_cell_xyz(row[i], file=file, line=line, joint=name, frame=f)
                              for name, i in joint_cols])
            pid = parse_float(row[col["participant_id"]], file=file, line=line, what="participant_id")
            participants.append(int(pid))
            actions.append(row[col["action"]].strip())
            frame_ids.append(int(parse_float(row[col["frame_id"]], file=file, line=line,
                                             what="frame_id")))
            stamps.append(parse_float(row[col["timestamp"]].replace(",", "."), file=file,
                                      line=line, what="timestamp"))
            index.append(row[0].strip())
            labels.append(f"p{int(pid)}/{actions[-1]}")
    except csv.Error as exc:
        raise InputError(f"malformed CSV ({exc})", file=file, line=reader.line_num) from None
    if not positions:
        raise InputError("no pose rows after the header", file=file, line=2)
    p = np.array(positions)
    valid = ~np.all(p == 0.0, axis=2)
    return build_demonstration(
        path=file, fmt=FORMAT, source_names=[n for n, _ in joint_cols], name_map=NUITRACK_TO_CANONICAL,
        positions=p, valid=valid, confidence=valid.astype(float), times=np.arange(len(p), dtype=float),
        to_performer=NUITRACK_ROBOT_AXES_TO_PERFORMER, kind="key_poses", labels=labels,
        derived=NUITRACK_DERIVED,
        metadata={"sensor": "Nuitrack (Intel RealSense on QTrobot)", "source_units": "m",
                  "source_axes": "x away from camera, y robot's left, z up",
                  "participant": np.array(participants), "action": np.array(actions),
                  "frame_id": np.array(frame_ids), "timestamp_ns": np.array(stamps),
                  "row_index": np.array(index)})
