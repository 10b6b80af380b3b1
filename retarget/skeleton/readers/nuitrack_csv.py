"""Nuitrack App CSV Recorder files.

Comma-separated with a header: ``timestamp`` (sensor time, µs), ``serial``,
``id`` (user), then ``JOINT_<NAME>.x``, ``.y``, ``.z`` in metres and optional
``JOINT_<NAME>.rot`` (ignored). Axes are raw Nuitrack (+x sensor's right =
subject's left, +y up, +z away), converted with
:data:`~retarget.skeleton.readers.nuitrack.NUITRACK_RAW_TO_PERFORMER`.
Empty cells mean the joint was not tracked in that frame (invalid). If several
users were recorded, the one with the most rows is read (``user=`` to choose).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers._common import build_demonstration, check_times, parse_float, read_text
from retarget.skeleton.readers.nuitrack import (
    NUITRACK_DERIVED,
    NUITRACK_RAW_TO_PERFORMER,
    NUITRACK_TO_CANONICAL,
)

FORMAT = "nuitrack_csv"


def looks_like(head: str) -> bool:
    first = head.lstrip().split("\n", 1)[0]
    return "timestamp" in first and "JOINT_" in first and ".x" in first


def read(path: str | Path, *, user: str | None = None) -> Demonstration:
    """Read a Nuitrack CSV Recorder file into a performer-frame :class:`Demonstration`."""
    file = str(path)
    reader = csv.reader(io.StringIO(read_text(path)))
    try:
        header = [h.strip() for h in next(reader)]
        rows = [(reader.line_num, r) for r in reader if any(c.strip() for c in r)]
    except csv.Error as exc:
        raise InputError(f"malformed CSV ({exc})", file=file, line=reader.line_num) from None
    col = {name: i for i, name in enumerate(header)}
    if "timestamp" not in col:
        raise InputError("no 'timestamp' column", file=file, line=1)
    joints = []
    for name in NUITRACK_TO_CANONICAL:
        axes = [col.get(f"{name}.{a}") for a in "xyz"]
        if all(a is not None for a in axes):
            joints.append((name, axes))
        elif any(a is not None for a in axes):
            raise InputError(f"{name} has only some of .x/.y/.z", file=file, line=1, joint=name)
    if "id" in col and rows:
        ids = [r[col["id"]].strip() if len(r) > col["id"] else "" for _, r in rows]
        if user is None:
            user = max(set(ids), key=ids.count)
        rows = [lr for lr, i in zip(rows, ids) if i == str(user)]
    if not rows:
        raise InputError("no data rows after the header", file=file, line=2)
    t = np.empty(len(rows))
    p = np.zeros((len(rows), len(joints), 3))
    valid = np.ones((len(rows), len(joints)), dtype=bool)
    for f, (line, r) in enumerate(rows):
        if len(r) != len(header):
            raise InputError(f"expected {len(header)} columns, got {len(r)}", file=file, line=line,
                             frame=f)
        t[f] = parse_float(r[col["timestamp"]], file=file, line=line, what="timestamp", frame=f)
        for j, (name, axes) in enumerate(joints):
            cells = [r[a].strip() for a in axes]
            if not any(cells):
                valid[f, j] = False
                continue
            p[f, j] = [parse_float(c, file=file, line=line, what=f"{name}.{a}", joint=name, frame=f)
                       for c, a in zip(cells, "xyz")]
    times = check_times(t, scale=1e-6, file=file, line_of=lambda f: rows[f][0])
    return build_demonstration(
        path=file, fmt=FORMAT, source_names=[n for n, _ in joints], name_map=NUITRACK_TO_CANONICAL,
        positions=p, valid=valid, confidence=valid.astype(float), times=times,
        to_performer=NUITRACK_RAW_TO_PERFORMER, derived=NUITRACK_DERIVED,
        metadata={"sensor": "Nuitrack CSV Recorder", "source_units": "m",
                  "source_axes": "+x sensor's right (subject's left), +y up, +z away",
                  "user": None if user is None else str(user)})
