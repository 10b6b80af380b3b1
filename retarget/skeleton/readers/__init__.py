"""Readers: every supported recording format becomes a :class:`Demonstration`.

>>> from retarget.skeleton.readers import load
>>> demo = load("Ges01_wavehand.csv")            # format detected from the content
>>> demo = load("take.txt", format="msr_action3d")  # or named explicitly

All readers return ``frame="performer"`` (x forward, y the performer's left,
z up, metres), times in seconds from 0, and per-joint ``valid``/``confidence``.
Joint names are mapped by name from each source's joint table.

Formats (:data:`FORMATS`, tried in this order by :func:`detect_format`):

``msr_action3d``  MSR Action3D ``.txt`` (20 lines of ``x y z c`` per frame, 15 Hz)
``msrc12``        MSRC-12 Kinect v1 ``.csv`` (+ ``.tagstream`` action points)
``kinect_v2``     Kinect v2 joint ``.csv`` (LabanotationSuite KinectReader)
``bvh``           Biovision hierarchy (mocap), full forward kinematics
``nuitrack_paper`` the paper authors' key-pose CSV (``"[ x y z]"`` cells)
``nuitrack_csv``  Nuitrack App CSV Recorder (``JOINT_<NAME>.x/.y/.z``)
``canonical``     this project's ``.skel.json`` (lossless; see :mod:`.canonical`)
``columns``       any tracker's delimited text through a column map (YAML; see :mod:`.columns`):
                  never detected from content, chosen by ``format="columns"`` or a map beside the file

For live Nuitrack messages (ROS, millimetres) see
:func:`retarget.skeleton.readers.nuitrack.nuitrack_joint_array_to_performer`.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import TYPE_CHECKING

from retarget.errors import InputError, UnknownNameError
from retarget.bounds import check_regular_file
from retarget.skeleton.readers.canonical import write
from retarget.skeleton.readers.columns import find_map

if TYPE_CHECKING:
    from retarget.skeleton.demonstration import Demonstration

#: Format name -> reader module (each has ``read(path)`` and ``looks_like(head)``).
FORMATS: dict[str, str] = {
    "canonical": "retarget.skeleton.readers.canonical",
    "bvh": "retarget.skeleton.readers.bvh",
    "nuitrack_paper": "retarget.skeleton.readers.nuitrack_paper",
    "nuitrack_csv": "retarget.skeleton.readers.nuitrack_csv",
    "kinect_v2": "retarget.skeleton.readers.kinect_v2",
    "msrc12": "retarget.skeleton.readers.msrc12",
    "msr_action3d": "retarget.skeleton.readers.msr_action3d",
    "columns": "retarget.skeleton.readers.columns",
}

#: Extensions that name one format; used when the content matches no reader, so
#: that a damaged file gets that reader's precise error instead of "unrecognised".
EXTENSIONS: dict[str, str] = {".bvh": "bvh", ".json": "canonical", ".gz": "canonical"}

#: Bytes read from the start of a file to detect its format.
_HEAD_BYTES = 16384


def _module(name: str):  # noqa: ANN202 - module type
    try:
        target = FORMATS[name]
    except KeyError:
        raise UnknownNameError("format", name, FORMATS) from None
    return importlib.import_module(target)


def detect_format(path: str | Path) -> str:
    """Format name of a recording, from its content (else from a telling extension).

    Raises:
        InputError: empty/unreadable file, or no reader recognises it.
    """
    p = Path(path)
    check_regular_file(p, what="recording")  # a FIFO or device would block the read below
    try:
        # O_NONBLOCK: should the file be swapped for a FIFO after the check, open() still returns
        with open(os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)), "rb") as fh:
            raw = fh.read(_HEAD_BYTES)
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror or exc})", file=str(p)) from None
    if not raw.strip():
        raise InputError("file is empty", file=str(p))
    if raw[:2] == b"\x1f\x8b":  # gzip: only the canonical format is written compressed
        return "canonical"
    head = raw.decode("utf-8", errors="replace")
    if len(raw) == _HEAD_BYTES:  # drop a partial last line
        head = head[: head.rfind("\n") + 1] or head
    if p.suffix.lower() == ".tagstream":
        raise InputError("this is an MSRC-12 annotation file; load the .csv beside it",
                         file=str(p))
    for name in FORMATS:
        if _module(name).looks_like(head):
            return name
    if p.suffix.lower() in EXTENSIONS:
        return EXTENSIONS[p.suffix.lower()]

    if find_map(p) is not None:  # a column map beside the file says how to read it
        return "columns"
    raise InputError(f"unrecognised recording format; valid formats: {', '.join(FORMATS)} (another tracker's "
                     "text files: write a column map, see docs/formats.md, and pass --map MAP.yaml to run, "
                     "inspect, compare or convert, or put it beside the file as "
                     f"{p.name}.map.yaml)", file=str(p))


def load(path: str | Path, format: str | None = None, **options) -> "Demonstration":  # noqa: A002, ANN003
    """Read a recording into a performer-frame :class:`Demonstration`.

    Args:
        path: the recording.
        format: one of :data:`FORMATS`, or None to detect it from the content.
        options: passed to the reader (e.g. ``map=`` for ``columns``).

    Raises:
        UnknownNameError: ``format`` is not a known name (the message lists them).
        InputError: the file is empty, truncated, non-numeric, has NaN, wrong
            column counts, or a skeleton without arms; the message names the
            file and where known the line, frame and joint.
    """
    name = detect_format(path) if format is None else format
    module = _module(name)
    return module.read(path, **options)


def save_canonical(demo: "Demonstration", path: str | Path) -> Path:
    """Write ``demo`` losslessly as canonical ``.skel.json`` (atomically); returns the path."""
    return write(demo, path)


def __getattr__(name: str):  # noqa: ANN202 - lazy re-export of the Nuitrack helpers
    if name in ("nuitrack_joint_array_to_performer", "nuitrack_canonical_names"):
        from retarget.skeleton.readers import nuitrack

        return getattr(nuitrack, name)
    raise AttributeError(name)


__all__ = ["FORMATS", "detect_format", "load", "nuitrack_canonical_names",
           "nuitrack_joint_array_to_performer", "save_canonical"]
