"""Helpers shared by the readers: parsing with located errors, name mapping, axes.

Every reader parses its file into source-ordered arrays, then calls
:func:`build_demonstration`, which maps source joint names onto
:data:`~retarget.skeleton.demonstration.CANONICAL_JOINTS` *by name* (never by
position), converts the source axes into the performer frame and checks that
the arms are there.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import CANONICAL_JOINTS, REQUIRED_ARM_JOINTS, Demonstration
from retarget.bounds import check_times as check_bounds, read_bytes_bounded

#: Depth-sensor camera space shared by Kinect v1, Kinect v2 and MSR Action3D:
#: +x toward the subject's right, +y up, +z away from the sensor. A subject facing
#: the sensor therefore has forward = -z, left = -x, up = +y. Rows map source
#: axes onto performer axes: ``p_performer = KINECT_TO_PERFORMER @ p_source``.
#: det = +1 (both triads are right-handed).
KINECT_TO_PERFORMER = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def read_text(path: str | Path) -> str:
    """The whole file as text; empty, unreadable, non-regular or too large files raise :class:`InputError`."""
    p = Path(path)
    raw = read_bytes_bounded(p, what="recording")  # a regular file within the size bound (no FIFO)
    if not raw.strip():
        raise InputError("file is empty", file=str(p))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        # Old recorders sometimes write latin-1 headers; numbers are ASCII anyway.
        return raw.decode("latin-1")


def parse_float(text: str, *, file: str, line: int, what: str = "value",
                joint: str | None = None, frame: int | None = None) -> float:
    """One finite float, or an :class:`InputError` naming where it was."""
    try:
        v = float(text)
    except ValueError:
        cell = text.strip()  # shortened: a message must not reproduce a file that is not a recording
        cell = cell if len(cell) <= 24 else cell[:20] + "..."
        raise InputError(f"{what} {cell!r} is not a number", file=file, line=line,
                         frame=frame, joint=joint) from None
    if not math.isfinite(v):
        raise InputError(f"{what} is {text.strip()}", file=file, line=line, frame=frame,
                         joint=joint)
    return v


class ParsedRows(Sequence):
    """Rows of numbers parsed while reading (8 bytes a value, not a Python string a cell).

    What :func:`split_rows` returns: a sequence of rows (each the row's cells as strings, so
    :func:`rows_to_array` can still name a bad cell) whose numbers are already in one flat
    ``array('d')``. Only rows with a cell that is not a finite number keep their text.
    """

    def __init__(self, n_values: int) -> None:
        self.n_values = n_values
        self.values = array.array("d")
        self.bad: dict[int, list[str]] = {}
        self._count = 0

    def append(self, cells: list[str]) -> None:
        try:
            vals = list(map(float, cells))
            if not all(map(math.isfinite, vals)):
                raise ValueError
        except ValueError:
            self.bad[self._count] = cells
            vals = [math.nan] * self.n_values
        self.values.extend(vals)
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, i):  # noqa: ANN001, ANN204 - Sequence protocol
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._count))]
        if i < 0:
            i += self._count
        if not 0 <= i < self._count:
            raise IndexError(i)
        if i in self.bad:
            return self.bad[i]
        return [repr(v) for v in self.values[i * self.n_values:(i + 1) * self.n_values]]

    def array(self) -> np.ndarray:
        return np.frombuffer(self.values, dtype=float).reshape(self._count, self.n_values)


def rows_to_array(rows: Sequence[Sequence[str]], *, file: str, first_line: Sequence[int],
                  describe: Any) -> np.ndarray:
    """Convert rows of equal length to a float array, locating the first bad cell.

    Args:
        rows: string cells, all of one length (or :class:`ParsedRows`).
        first_line: 1-based file line number of each row.
        describe: ``describe(row_index, column) -> (what, joint, frame)`` used to
            name a bad cell in the error.
    """
    if isinstance(rows, ParsedRows):
        if not rows.bad:
            return rows.array()
        arr = None
        order = sorted(rows.bad)
    else:
        try:
            arr = np.array(rows, dtype=float)
        except ValueError:
            arr = None
        order = range(len(rows))
    if arr is not None and np.isfinite(arr).all():
        return arr
    for i in order:
        for c, cell in enumerate(rows[i]):
            what, joint, frame = describe(i, c)
            parse_float(cell, file=file, line=first_line[i], what=what, joint=joint, frame=frame)
    raise AssertionError("unreachable: a bad cell must have been found")  # pragma: no cover


def split_rows(path: str | Path, n_values: int, *, what: str,
               split: Callable[[str], list[str]] = str.split,
               locate: Callable[[int], Mapping[str, Any]] = lambda k: {"frame": k},
               ) -> tuple[ParsedRows, list[int]]:
    """The cells of every non-blank line of a text file; each line must hold ``n_values``.

    Args:
        what: names the cells in the error: "expected {n_values} {what}, got {n}".
        split: line -> cells.
        locate: row index -> ``frame``/``joint`` keywords of that error.

    Returns:
        ``(rows, line_numbers)``: the rows (:class:`ParsedRows`, for :func:`rows_to_array`)
        and each row's 1-based line number.

    Raises:
        InputError: empty/unreadable file, or a line with another number of cells.
    """
    file = str(path)
    rows = ParsedRows(n_values)
    line_numbers: list[int] = []
    for k, (lineno, text) in enumerate(split_lines(read_text(path))):
        cells = split(text)
        if len(cells) != n_values:
            raise InputError(f"expected {n_values} {what}, got {len(cells)}", file=file, line=lineno, **locate(k))
        rows.append(cells)
        line_numbers.append(lineno)
    return rows, line_numbers


def check_times(times: np.ndarray, *, file: str, line_of: Any, scale: float = 1.0) -> np.ndarray:
    """Seconds from 0: ``(times - times[0]) * scale``; times must not decrease.

    Re-basing before scaling keeps sub-microsecond precision for large epoch stamps.
    """
    if times.size == 0:
        return times
    d = np.diff(times)
    bad = np.flatnonzero(d < 0)
    if bad.size:
        f = int(bad[0]) + 1
        raise InputError(f"timestamp goes backwards ({times[f - 1]!r} -> {times[f]!r})",
                         file=file, line=line_of(f), frame=f)
    return (times - times[0]) * scale


def check_recording_times(times: np.ndarray, *, file: str) -> None:
    """Refuse absurd recordings: all timestamps equal, or beyond the bounds of :mod:`retarget.bounds`
    (duration, frame count, gap between frames: e.g. an 11-day clock jump inside one take)."""
    if times.size > 1 and times[-1] == times[0]:
        raise InputError(f"all {times.size} timestamps are equal: the recording has no duration "
                         "(a broken clock or a wrong time column?)", file=file)
    gap = float(np.max(np.diff(times))) if times.size > 1 else 0.0
    if times.size:
        check_bounds(float(times[0]), float(times[-1]), int(times.size), gap, file=file)


def build_demonstration(
    *,
    path: str | Path,
    fmt: str,
    source_names: Sequence[str],
    name_map: Mapping[str, str],
    positions: np.ndarray,
    valid: np.ndarray,
    confidence: np.ndarray,
    times: np.ndarray,
    to_performer: np.ndarray | None = None,
    scale: float = 1.0,
    kind: str = "motion",
    labels: Sequence[str] | None = None,
    metadata: dict[str, Any] | None = None,
    derived: Mapping[str, tuple[str, str]] | None = None,
) -> Demonstration:
    """Map source joints onto canonical names and axes, and check the arms exist.

    Args:
        source_names: source joint name of each axis-1 entry of ``positions``.
        name_map: source name -> canonical name. Source joints missing from the
            map (thumbs, fingertips, ``JOINT_NONE``) are dropped.
        positions: ``(frames, source_joints, 3)`` in source axes and units.
        to_performer: 3x3 matrix taking source axes to performer axes.
        scale: multiplies positions into metres (0.01 for centimetres).
        derived: canonical name -> (canonical a, canonical b): add the midpoint of
            two mapped joints when the source lacks that joint (e.g. ``collar``).
    """
    file = str(path)
    positions = np.asarray(positions, dtype=float)
    n_frames = positions.shape[0]
    if n_frames == 0:
        raise InputError("no frames", file=file)
    canonical_of: dict[str, int] = {}
    for i, name in enumerate(source_names):
        canon = name_map.get(name)
        if canon is None:
            continue
        if canon in canonical_of:
            raise InputError(f"two source joints map to {canon!r}", file=file, joint=name)
        canonical_of[canon] = i
    derived = dict(derived or {})
    names = tuple(n for n in CANONICAL_JOINTS if n in canonical_of or
                  (n in derived and all(d in canonical_of for d in derived[n])))
    missing = [j for j in REQUIRED_ARM_JOINTS if j not in names]
    if missing:
        raise InputError(
            f"skeleton has no {', '.join(missing)} (joints present: "
            f"{', '.join(names) or 'none'}); cannot compute arm angles",
            file=file, joint=missing[0])
    p = np.empty((n_frames, len(names), 3))
    v = np.empty((n_frames, len(names)), dtype=bool)
    c = np.empty((n_frames, len(names)))
    for k, n in enumerate(names):
        if n in canonical_of:
            i = canonical_of[n]
            p[:, k], v[:, k], c[:, k] = positions[:, i], valid[:, i], confidence[:, i]
        else:
            a, b = (canonical_of[d] for d in derived[n])
            p[:, k] = 0.5 * (positions[:, a] + positions[:, b])
            v[:, k] = valid[:, a] & valid[:, b]
            c[:, k] = np.minimum(confidence[:, a], confidence[:, b])
    if to_performer is not None:
        p = p @ np.asarray(to_performer, dtype=float).T
    if scale != 1.0:
        p = p * scale
    times = np.asarray(times, dtype=float)
    check_recording_times(times, file=file)
    meta = dict(metadata or {})
    meta.setdefault("source_joints", {n: source_names[canonical_of[n]] for n in names
                                      if n in canonical_of})
    if any(n in derived for n in names if n not in canonical_of):
        meta.setdefault("derived_joints", {n: list(derived[n]) for n in names
                                           if n not in canonical_of})
    return Demonstration(
        positions=p,
        joint_names=names,
        times=times,
        valid=v,
        confidence=np.clip(c, 0.0, 1.0),
        source=file,
        format=fmt,
        kind=kind,  # type: ignore[arg-type]
        labels=None if labels is None else tuple(labels),
        metadata=meta,
    )


def split_lines(text: str) -> list[tuple[int, str]]:
    """Non-blank lines with their 1-based line numbers."""
    return [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]
