"""HeadYaw from where the performer looks (issue 24).

Two sources, best first:

* **orientation**: the head's recorded orientation (``Demonstration.head_rotation``: BVH joint
  rotations), its face axis in the torso frame: yaw = ``atan2(f_y, f_x)`` (positive = toward the
  performer's left, as QTrobot's HeadYaw turns toward its own left, base_link +y). Frames whose
  face points almost straight up or down (horizontal part below :data:`MIN_FACE_HORIZONTAL`)
  hold the previous yaw.
* **position**: sensors with joint positions only (MSR Action3D, MSRC-12, the Kinect v2 CSV)
  place the head point a few centimetres forward of the neck; turning the head turns that
  offset. Yaw = the horizontal offset's angle from its recording median (the performer looks
  ahead most of the time, as :mod:`retarget.skeleton.neutral_head` assumes for the lean),
  weighted down to 0 where the offset is shorter than :data:`MIN_OFFSET_M` +
  :data:`FULL_OFFSET_M` (a few cm of tracker noise would otherwise swing it), smoothed over
  :data:`SMOOTH_S`. Where the recording's median offset is shorter than :data:`MIN_OFFSET_M`
  there is nothing to read: yaw 0 (``source "none"``); likewise for key-pose sets (independent
  poses have no median).

Both are clipped to HeadYaw's limits and then limited to its velocity (in time order). Units:
radians, seconds; the demonstration in its torso frame (mirrored already if asked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Horizontal part of the face axis (unit) below which the yaw is undefined (looking at the
#: floor or the ceiling): the previous yaw holds.
MIN_FACE_HORIZONTAL = 0.3
#: Position source: horizontal head-from-neck offsets shorter than this (m) carry no yaw ...
MIN_OFFSET_M = 0.02
#: ... and this much longer (m) count fully (in between: linearly weighted toward 0).
FULL_OFFSET_M = 0.03
#: Position source: moving-average window (s) against tracker jitter.
SMOOTH_S = 0.2
#: HeadYaw velocity when the model carries no limits (rad/s; QTrobot v1: 45 deg/s).
DEFAULT_VELOCITY_RAD_S = math.radians(45.0)
#: Presets that keep HeadYaw at 0, as the paper does.
PAPER_PRESETS = ("paper", "code")


@dataclass(frozen=True)
class HeadYaw:
    """HeadYaw per frame: ``yaw_rad (N,)`` and ``source`` (``orientation``, ``position``, ``none``)."""

    yaw_rad: np.ndarray
    source: str


def _hold(values: np.ndarray, ok: np.ndarray, first: float = 0.0) -> np.ndarray:
    """``values`` with every frame not ``ok`` holding the last ok value (``first`` before any)."""
    idx = np.maximum.accumulate(np.where(ok, np.arange(values.size), -1))
    return np.where(idx >= 0, values[np.maximum(idx, 0)], first)


def _orientation_yaw(rotation: np.ndarray) -> np.ndarray:
    face = rotation[:, :, 0]
    horizontal = np.hypot(face[:, 0], face[:, 1])
    yaw = np.unwrap(np.arctan2(face[:, 1], face[:, 0]))
    return _hold(yaw, horizontal >= MIN_FACE_HORIZONTAL)


def _median_rows(x: np.ndarray) -> np.ndarray:
    """``np.median(x, axis=0)`` of finite ``x (n >= 1, k)``: the middle row of the sorted columns,
    or the mean of the middle two (their sum halved, as np.mean takes it), at a fifth of its cost."""
    s = np.sort(x, axis=0)
    h = s.shape[0] // 2
    return s[h] if s.shape[0] % 2 else (s[h - 1] + s[h]) / 2.0


def _position_yaw(demo: Any) -> np.ndarray | None:
    from retarget.mapping.links import pick_joint

    head = pick_joint(demo, ("head",))
    base = pick_joint(demo, ("neck", "collar"))
    if head is None or base is None:
        return None
    v = (head[0] - base[0])[:, :2]
    ok = head[1] & base[1] & np.all(np.isfinite(v), axis=1)
    if not ok.any():
        return None
    ref = _median_rows(v[ok])
    if np.hypot(*ref) < MIN_OFFSET_M:
        return None
    length = np.hypot(v[:, 0], v[:, 1])
    weight = np.clip((length - MIN_OFFSET_M) / FULL_OFFSET_M, 0.0, 1.0) * ok
    angle = np.arctan2(v[:, 1], v[:, 0]) - math.atan2(ref[1], ref[0])
    angle = (angle + math.pi) % (2 * math.pi) - math.pi
    yaw = np.where(np.isnan(angle), 0.0, angle) * weight  # (np.nan_to_num: the angle is never infinite)
    dt = np.diff(demo.times)
    dt = dt[dt > 0]
    dt = float(_median_rows(dt[:, None])[0]) if dt.size else 1.0 / 30.0
    width = max(1, int(round(SMOOTH_S / dt)))
    if width > 1 and yaw.size > 1:
        kernel = np.ones(width) / width
        # the ends repeated (np.pad's "edge")
        padded = np.concatenate([np.full(width // 2, yaw[0]), yaw, np.full(width - 1 - width // 2, yaw[-1])])
        yaw = np.convolve(padded, kernel, mode="valid")
    return yaw


def _rate_limited(yaw: np.ndarray, times: np.ndarray, velocity: float) -> np.ndarray:
    """``yaw`` with each step into frame k at most ``velocity`` × the frame interval (negative
    intervals: 0), in time order from frame 0."""
    from solvers import chain_kernels

    if yaw.size > 1 and chain_kernels.available():
        step = np.empty(yaw.size)
        step[0] = 0.0  # (unused: frame 0 is kept)
        step[1:] = velocity * np.maximum(np.diff(times), 0.0)
        # the same comparisons as the loop below in one C pass; a NaN (which the loop's min/max
        # pass over and the kernel does not) keeps the loop
        if np.isfinite(step).all() and np.isfinite(yaw).all():
            return chain_kernels.clamp_steps(yaw[:, None], step, None)[0][:, 0]
    out = yaw.copy()
    for k in range(1, out.size):
        step = velocity * max(float(times[k] - times[k - 1]), 0.0)
        out[k] = min(max(out[k], out[k - 1] - step), out[k - 1] + step)
    return out


def head_yaw(demo: Any, *, lower: float, upper: float, velocity_rad_s: float = DEFAULT_VELOCITY_RAD_S) -> HeadYaw:
    """HeadYaw (rad) per frame of a torso-frame demonstration, within ``[lower, upper]`` (rad)
    and ``velocity_rad_s`` (see the module docstring for the sources)."""
    from retarget.mapping.links import require_torso_frame

    require_torso_frame(demo, "head_yaw")
    N = demo.n_frames
    if demo.head_rotation is not None:
        yaw, source = _orientation_yaw(np.asarray(demo.head_rotation, dtype=float)), "orientation"
    else:
        # key poses are independent: no recording median to read the offset against
        est = _position_yaw(demo) if N and demo.kind != "key_poses" else None
        yaw, source = (np.zeros(N), "none") if est is None else (est, "position")
    yaw = np.clip(yaw, lower, upper)
    if demo.kind != "key_poses":
        yaw = _rate_limited(yaw, np.asarray(demo.times, dtype=float), velocity_rad_s)
    return HeadYaw(yaw_rad=yaw, source=source)


def model_head_yaw(demo: Any, model: Any) -> HeadYaw:
    """:func:`head_yaw` within ``model``'s HeadYaw limits (``model.limits`` velocity if present)."""
    names = list(model.joint_names)
    j = names.index("HeadYaw")
    limits = getattr(model, "limits", None)
    velocity = float(limits.velocity[j]) if limits is not None else DEFAULT_VELOCITY_RAD_S
    return head_yaw(demo, lower=float(model.lower[j]), upper=float(model.upper[j]), velocity_rad_s=velocity)


def linear_head_yaw(demo: Any, preset: str, given_rad: float, lower: float, upper: float,
                    model: Any = None) -> tuple[np.ndarray, str]:
    """The linear mapping's HeadYaw ``(N,)`` rad and its source: the constant ``given_rad`` for
    the paper presets (:data:`PAPER_PRESETS`) or when one was given (non-zero), else
    :func:`head_yaw` of the torso-frame ``demo`` (``model``'s HeadYaw velocity if it has limits)."""
    if preset in PAPER_PRESETS or given_rad != 0.0:
        return np.full(demo.n_frames, float(given_rad)), "given"
    velocity = DEFAULT_VELOCITY_RAD_S
    limits = getattr(model, "limits", None)
    if limits is not None and "HeadYaw" in list(getattr(model, "joint_names", ())):
        velocity = float(limits.velocity[list(model.joint_names).index("HeadYaw")])
    est = head_yaw(demo, lower=float(lower), upper=float(upper), velocity_rad_s=velocity)
    return est.yaw_rad, est.source
