"""The performer's neutral head, so that looking ahead maps to HeadPitch ≈ 0.

Every sensor and skeleton places its head joint differently relative to the neck: Kinect v1
(MSR Action3D, MSRC-12) puts "head" forward of the shoulder centre, Kinect v2's neck sits
in front of the spine-shoulder joint, BVH rigs lean the neck bone forward. Taken literally,
that offset reads as a bowed (or raised) head all the time and pins QTrobot's HeadPitch at a
limit (-15°..+25°). This step, applied to the torso-frame demonstration before either mapping,
estimates the neutral head per recording and rotates the head links so that the neutral
pose points straight up the torso's z axis; head motion relative to it is kept.

Angles are sagittal leans: ``atan2(v_x, v_z)`` of a link ``v`` in the torso frame (degrees,
+ = forward). Two links (where present):

* ``collar -> neck`` (only when there is a neck joint): rotated about the collar by minus its
  neutral lean, carrying the head with it;
* ``neck -> head`` (``collar -> head`` without a neck): rotated about its base by minus its
  neutral lean.

Rotations are about the torso's y axis, so the head's sideways position is untouched.

Range (``head_range_deg``, given by the mappings from the robot's HeadPitch limits): the head
link's lean relative to neutral is then passed through a soft limiter,
``hi·(2/π)·atan(π/2·lean/hi)`` forward and the same with ``lo`` backward: slope 1 at 0 (small
nods 1:1), compressed toward the limits, within 1° of them only for leans beyond ~90° (a tanh
limiter reached them at ~2× the range, which MSR Action3D's head swings still did in 22 % of
a punching clip's frames). QTrobot's head pitches -15°..+25°
while a performer's head (and a depth tracker's noisy head joint: MSR Action3D's swings 20-40°
within a second while the performer punches) moves far more; mapped 1:1 the robot head sits
pinned at a limit for long stretches instead of showing the motion.

Neutral (``neutral_head`` option of the mappings):

* ``"auto"``: the median lean over the tracked frames (robust to looking around; a performer
  who mostly looks ahead gives their own neutral). Fewer than :data:`MIN_FRAMES` frames: no
  median (a median of one pose is that pose), lean 0, but still the soft range (a 9-frame MSR
  Action3D clip sat at the HeadPitch limit in 2 of its frames without it).
* ``"off"``: the skeleton as recorded.
* a number: the ``neck -> head`` lean (degrees, + forward) the performer has when looking
  ahead, e.g. measured once for a sensor set-up; ``collar -> neck`` is left as recorded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration

#: Fewer frames than this: ``"auto"`` leaves the head as recorded.
MIN_FRAMES = 10
NEUTRAL_CHOICES: tuple[str, ...] = ("auto", "off")


@dataclass(frozen=True)
class HeadNeutral:
    """What :func:`apply_neutral_head` did.

    Attributes:
        neck_lean_deg: neutral ``collar -> neck`` lean removed (0 if none).
        head_lean_deg: neutral ``neck -> head`` (or ``collar -> head``) lean removed.
        source: ``"median"``, ``"given"``, ``"off"`` or ``"too few frames"``.
    """

    neck_lean_deg: float
    head_lean_deg: float
    source: str

    def as_dict(self) -> dict[str, Any]:
        return {"neck_lean_deg": self.neck_lean_deg, "head_lean_deg": self.head_lean_deg, "source": self.source}


def _lean_deg(v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(v[:, 0], v[:, 2]))


def _rotate_about(points: np.ndarray, pivot: np.ndarray, angle_deg: float) -> np.ndarray:
    """Rotate ``(N, 3)`` points about ``pivot`` (``(N, 3)``) around the y axis by ``angle`` (+ = forward)."""
    return _rotate_about_each(points, pivot, np.full(len(points), float(angle_deg)))


def _median_lean(v: np.ndarray, ok: np.ndarray) -> float:
    good = ok & (np.hypot(v[:, 0], v[:, 2]) > 1e-6)
    return float(np.median(_lean_deg(v[good]))) if good.any() else 0.0


def soft_limit_deg(lean_deg: np.ndarray, lo_deg: float, hi_deg: float) -> np.ndarray:
    """``r·(2/π)·atan(π/2·x/r)`` with ``r = hi`` for x ≥ 0 and ``r = lo`` for x < 0
    (``lo < 0 < hi``), degrees: slope 1 at 0, asymptotes ``lo`` and ``hi``."""
    x = np.asarray(lean_deg, dtype=float)
    k = 2.0 / np.pi
    return np.where(x >= 0, hi_deg * k * np.arctan(x / (k * hi_deg)), lo_deg * k * np.arctan(x / (k * lo_deg)))


def apply_neutral_head(demo: Demonstration, neutral: str | float = "auto",
                       head_range_deg: tuple[float, float] | None = None) -> tuple[Demonstration, HeadNeutral]:
    """The torso-frame demonstration with its neutral head upright (see the module docstring).

    ``head_range_deg``: ``(lo, hi)`` (lo < 0 < hi) soft range of the head lean after the
    neutral is removed, or None (no limiter). Not applied with ``neutral="off"``.

    Raises:
        InputError: ``demo`` not in the torso frame, or an unknown ``neutral`` choice.
    """
    if isinstance(neutral, str) and neutral not in NEUTRAL_CHOICES:
        try:
            neutral = float(neutral)
        except ValueError:
            raise InputError(f"neutral head must be one of {', '.join(NEUTRAL_CHOICES)} or a lean in degrees, "
                             f"got {neutral!r}") from None
    if not isinstance(neutral, str) and not np.isfinite(float(neutral)):
        raise InputError(f"neutral head lean must be finite, got {neutral!r}")
    if demo.frame != "torso":
        raise InputError("apply_neutral_head needs a torso-frame demonstration", file=demo.source or None)
    if neutral == "off" or not demo.has("head"):
        return demo, HeadNeutral(0.0, 0.0, "off")
    few = neutral == "auto" and demo.n_frames < MIN_FRAMES
    if few:  # no median of a few poses; their lean still goes through the soft range below
        neutral = 0.0
    P = demo.positions.copy()
    ih = demo.index("head")
    collar = P[:, demo.index("collar")] if demo.has("collar") else np.zeros((demo.n_frames, 3))
    collar_ok = demo.valid[:, demo.index("collar")] if demo.has("collar") else np.ones(demo.n_frames, bool)
    head_ok = demo.valid[:, ih]
    neck_lean = 0.0
    if demo.has("neck"):
        iN = demo.index("neck")
        base_ok = demo.valid[:, iN]
        if neutral == "auto":
            neck_lean = _median_lean(P[:, iN] - collar, base_ok & collar_ok)
            P[:, ih] = _rotate_about(P[:, ih], collar, -neck_lean)
            P[:, iN] = _rotate_about(P[:, iN], collar, -neck_lean)
        base = P[:, iN]
    else:
        base, base_ok = collar, collar_ok
    if neutral == "auto":
        head_lean, source = _median_lean(P[:, ih] - base, base_ok & head_ok), "median"
    else:
        head_lean, source = float(neutral), "too few frames" if few else "given"
    P[:, ih] = _rotate_about(P[:, ih], base, -head_lean)
    if head_range_deg is not None:
        lo, hi = float(head_range_deg[0]), float(head_range_deg[1])
        if not lo < 0.0 < hi:
            raise InputError(f"head range must have lo < 0 < hi degrees, got {head_range_deg}")
        lean = _lean_deg(P[:, ih] - base)
        P[:, ih] = _rotate_about_each(P[:, ih], base, soft_limit_deg(lean, lo, hi) - lean)
    return demo.replace(positions=P), HeadNeutral(float(neck_lean), float(head_lean), source)


def _rotate_about_each(points: np.ndarray, pivot: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
    """Rotate ``(N, 3)`` points about ``pivot`` (``(N, 3)``) around the y axis, one angle (deg, + = forward) per row."""
    a = np.radians(np.asarray(angle_deg, dtype=float))
    c, s = np.cos(a), np.sin(a)
    d = points - pivot
    out = d.copy()
    out[:, 0] = c * d[:, 0] + s * d[:, 2]
    out[:, 2] = -s * d[:, 0] + c * d[:, 2]
    return pivot + out
