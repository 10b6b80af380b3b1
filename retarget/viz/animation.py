"""Playback sampling and MeshCat animation tracks.

MeshCat (three.js) animations are keyframe tracks per scene node. Motions and
skeletons are first resampled onto one uniform clock (``fps``), so that the robot(s)
and the performer stay in step and the file size is bounded by duration, not by
the recording's frame rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


def playback_times(duration_s: float, fps: float) -> np.ndarray:
    """Uniform sample times ``0, 1/fps, ...`` covering ``[0, duration_s]`` (at least one)."""
    if not np.isfinite(duration_s) or duration_s <= 0:
        return np.zeros(1)
    n = int(np.floor(duration_s * fps + 1e-9)) + 1
    t = np.arange(n) / fps
    if t[-1] < duration_s - 1e-9:
        t = np.append(t, duration_s)
    return t


def resample_rows(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (frames, ...) at times ``at``; ends are held.

    Non-finite entries are ignored per column (filled from their finite
    neighbours); a column with no finite value stays NaN.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    flat = values.reshape(values.shape[0], -1)
    out = np.full((len(at), flat.shape[1]), np.nan)
    for c in range(flat.shape[1]):
        ok = np.isfinite(flat[:, c])
        if ok.any():
            out[:, c] = np.interp(at, times[ok], flat[ok, c])
    return out.reshape((len(at),) + values.shape[1:])


def quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 4)`` quaternions (x, y, z, w), as three.js wants."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rotations, dtype=float)
    return Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat().reshape(r.shape[:-2] + (4,))


def _shortest_arc_from_y(d: np.ndarray) -> np.ndarray:
    """R = I + K + K^2 / (1 + cos), K = cross-product matrix of y x d; stable for d_y >= 0."""
    v = np.column_stack([d[:, 2], np.zeros(len(d)), -d[:, 0]])  # y x d
    K = np.zeros((len(d), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -v[:, 2], v[:, 1]
    K[:, 1, 0], K[:, 1, 2] = v[:, 2], -v[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -v[:, 1], v[:, 0]
    return np.eye(3) + K + (K @ K) / (1.0 + d[:, 1])[:, None, None]


def rotation_y_to(directions: np.ndarray) -> np.ndarray:
    """Rotations ``(n, 3, 3)`` taking the local y axis onto each unit direction ``(n, 3)``.

    Used for bones drawn as three.js cylinders (whose axis is y). Directions in
    the upper half (d_y >= 0) use the shortest arc; the others a half turn about
    x followed by the shortest arc to the reflected direction, which avoids the
    1 / (1 + cos) blow-up near antiparallel.
    """
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    flip = np.diag([1.0, -1.0, -1.0])  # half turn about x
    lower = d[:, 1] < 0
    out = np.empty((len(d), 3, 3))
    out[~lower] = _shortest_arc_from_y(d[~lower])
    out[lower] = flip @ _shortest_arc_from_y(d[lower] @ flip)
    return out


#: Values per key of each three.js track type used here.
TRACK_WIDTH: dict[str, int] = {"vector3": 3, "quaternion": 4, "boolean": 1, "number": 1}


@dataclass
class AnimationTracks:
    """Keyframe tracks per scene path, lowered to one MeshCat ``set_animation`` command.

    Times are given in seconds and stored as (fractional) frames of ``fps``, as
    MeshCat's clip format expects. Tracks are lowered in three.js's compact form
    (flat ``times`` and ``values`` arrays, which ``THREE.AnimationClip.parse``
    reads as well as the per-key form meshcat-python writes), about half the size.
    """

    fps: float = 30.0
    tracks: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def add(self, path: str, prop: str, jstype: str, times: np.ndarray, values: Any) -> None:
        """One track: ``values[i]`` at ``times[i]`` (seconds) for property ``prop`` of ``path``."""
        if jstype not in TRACK_WIDTH:
            from retarget.errors import UnknownNameError

            raise UnknownNameError("track type", jstype, TRACK_WIDTH)
        values = values.tolist() if isinstance(values, np.ndarray) else list(values)
        frames = [float(t) * self.fps for t in np.asarray(times, dtype=float).tolist()]
        if len(values) != len(frames):
            raise ValueError(f"{path}.{prop}: {len(values)} values for {len(frames)} times")
        self.tracks.setdefault(path, []).append({"name": "." + prop, "type": jstype, "times": frames,
                                                 "values": values})

    def add_pose(self, path: str, times: np.ndarray, positions: np.ndarray, rotations: np.ndarray) -> None:
        """Position and orientation tracks from ``(n, 3)`` positions and ``(n, 3, 3)`` rotations."""
        self.add(path, "position", "vector3", times, np.asarray(positions, dtype=float))
        self.add(path, "quaternion", "quaternion", times, quaternions_xyzw(rotations))

    def add_visibility(self, path: str, times: np.ndarray, visible: np.ndarray) -> None:
        """A boolean track keyed only where visibility changes (and at the first frame)."""
        visible = np.asarray(visible, dtype=bool)
        if visible.size == 0:
            return
        change = np.flatnonzero(np.r_[True, visible[1:] != visible[:-1]])
        self.add(path, "visible", "boolean", np.asarray(times)[change], [bool(v) for v in visible[change]])

    def lower(self, repetitions: int = 1000, play: bool = True) -> dict[str, Any]:
        """The MeshCat ``set_animation`` command (a plain dict).

        Every track is extended (holding its last value) to the end of the longest
        one: three.js loops each clip over its own duration, so clips of different
        lengths would drift apart on repeat.
        """
        end = max((tr["times"][-1] for trs in self.tracks.values() for tr in trs if tr["times"]), default=0.0)
        animations = []
        for path, trs in self.tracks.items():
            lowered = []
            for tr in trs:
                times, values = list(tr["times"]), list(tr["values"])
                if times and times[-1] < end:
                    times.append(end)
                    values.append(values[-1])
                times, values = drop_held_keys(times, values)
                flat = values if TRACK_WIDTH[tr["type"]] == 1 else [x for v in values for x in v]
                lowered.append({"name": tr["name"], "type": tr["type"], "times": times, "values": flat})
            animations.append({"path": path, "clip": {"fps": float(self.fps), "name": "default", "tracks": lowered}})
        return {"type": "set_animation", "path": "", "animations": animations,
                "options": {"play": bool(play), "repetitions": int(repetitions)}}


def drop_held_keys(times: list[float], values: list[Any], tol: float = 1e-6) -> tuple[list[float], list[Any]]:
    """Drop keys inside runs of equal values (within ``tol``): interpolation gives the same motion.

    The first and last keys of every run are kept, so both linear and discrete
    (boolean) interpolation reproduce the original samples exactly (to ``tol``).
    """
    n = len(values)
    if n < 3:
        return times, values
    arr = np.asarray(values, dtype=float).reshape(n, -1)
    same_prev = np.r_[False, np.all(np.abs(arr[1:] - arr[:-1]) <= tol, axis=1)]
    same_next = np.r_[same_prev[1:], False]
    keep = ~(same_prev & same_next)
    idx = np.flatnonzero(keep)
    return [times[i] for i in idx], [values[i] for i in idx]


def track_keys(track: dict[str, Any]) -> list[dict[str, Any]]:
    """``[{"time": frame, "value": v}, ...]`` of a lowered track (for inspection and tests)."""
    w = TRACK_WIDTH[track["type"]]
    vals = track["values"]
    values = vals if w == 1 else [vals[i:i + w] for i in range(0, len(vals), w)]
    return [{"time": t, "value": v} for t, v in zip(track["times"], values)]
