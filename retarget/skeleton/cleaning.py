"""Cleaning of recorded skeletons: find untracked and noisy samples, repair them, report.

The raw :class:`~retarget.skeleton.demonstration.Demonstration` is never modified:
:func:`clean` returns a new one whose ``repairs`` list every change.

What counts as bad (per joint and frame):

``"nan"``
    a non-finite coordinate.
``"untracked"``
    the position is exactly ``(0, 0, 0)`` (Kinect/Nuitrack write zeros when no
    skeleton is found; a whole all-zero frame is reported once with joint ``None``). In
    the torso frame, whose origin is the collar, only all-zero frames count.
``"low_confidence"`` / ``"invalid"``
    the position is present but the tracker only inferred it (confidence below
    :attr:`CleaningOptions.min_confidence`, or ``valid`` False). Such samples are only
    replaced where the joint is reliably tracked most of the time
    (:attr:`CleaningOptions.min_reliable_fraction`): some trackers *always* infer some
    joints (MSR Action3D's spine), and then the inferred position is all there is.
``"jump"``
    a joint that leaves its own recent trajectory by far more than its usual motion
    (change detection, see :func:`detect_jumps`) or whose bone to its parent suddenly
    changes length (an occluded hand snapping onto the body).

How bad samples are repaired (per joint, per run of consecutive bad frames):

``"interpolated"``
    linear in time between the good samples on both sides, for gaps up to
    :attr:`CleaningOptions.max_gap_s`; of the offset to the parent joint where the parent
    is usable (an occluded hand follows its wrist), else of the position.
``"dropped"``
    the frames are removed: runs at the start/end of the recording, or longer gaps, of
    an *essential* joint (arms and trunk). Times of the kept frames are the original
    times (re-based to start at 0), so speeds stay true across a dropped gap.
``"held"`` / long ``"interpolated"``
    non-essential joints (legs, hands...) are never a reason to drop a frame: their
    long gaps are interpolated and their start/end gaps hold the nearest good value.
A long interior gap of *inferred* samples (position present) keeps the tracker's
estimate without a repair entry: it beats dropping seconds of motion. Inferred samples at
the start or end are treated like untracked ones.
``"scaled"``
    wrong units (mm or cm instead of m) are detected from the median shoulder width and
    fixed by scaling: one ``Repair(-1, None, "units", "scaled x0.001")``.
``"removed"``
    a non-required joint that is never tracked is removed from the Demonstration.

``Repair.frame`` always indexes the frames of the *input* Demonstration; ``-1`` means the
whole recording. When frames are dropped, the output's ``metadata["source_frames"]`` maps
each output frame to its input frame, and ``metadata["action_points"]`` and ``segments``
are re-indexed onto the kept frames.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import (
    REQUIRED_ARM_JOINTS,
    Demonstration,
    Repair,
    Segment,
)
from retarget.skeleton.jumps import PARENT, detect_jumps, parent_index

__all__ = [
    "CleaningOptions",
    "ESSENTIAL_JOINTS",
    "PARENT",
    "clean",
    "detect_jumps",
    "detect_units",
    "summarise",
]

#: Joints whose loss makes a frame unusable (arm angles and the torso frame need them).
ESSENTIAL_JOINTS: tuple[str, ...] = REQUIRED_ARM_JOINTS + ("collar", "neck", "pelvis", "torso")

Units = Literal["auto", "m", "cm", "mm"]
_UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: A typical adult shoulder width (m); auto-detected units bring the median closest to it.
_TYPICAL_SHOULDER_WIDTH_M = 0.35

# Reasons, ordered by precedence when several apply to one sample.
_NAN, _ZERO, _LOWCONF, _INVALID, _JUMP = 1, 2, 3, 4, 5
_REASON = {_NAN: "nan", _ZERO: "untracked", _LOWCONF: "low_confidence", _INVALID: "invalid", _JUMP: "jump"}


@dataclass(frozen=True)
class CleaningOptions:
    """Thresholds of :func:`clean` (defaults tuned on Kinect v1/v2 recordings at 15–30 Hz).

    Attributes:
        min_confidence: samples with confidence strictly below this (in [0, 1]) are
            inferred. 0.3 keeps Kinect v2 "inferred = 0.5"-style encodings and rejects
            trackers' near-zero confidences.
        use_valid: treat ``valid == False`` samples (with a position) as inferred.
        min_reliable_fraction: inferred samples of a joint are replaced only if the joint
            is reliable (tracked, confident) in at least this fraction of the frames.
        max_gap_s: longest gap (s, from the last good sample before to the first good
            sample after) that is bridged by linear interpolation. 0.5 s is about the
            duration of the fastest arm strokes in the paper's moves; longer gaps could
            hide a whole stroke, so essential joints' frames are dropped instead.
        jump_window_s: half-width (s) of the window whose robust local linear trend
            (median velocity, median level) defines a joint's recent trajectory.
            0.15 s (±4–5 frames at 30 Hz, ±2 at 15 Hz) tolerates tracker spikes of up
            to about 4 frames while following real arm motion closely.
        jump_z: robust z-score (deviation / (1.4826 · MAD) of the joint's own
            deviations) above which a deviation is a jump.
        jump_min_m: a jump must also move the joint by more than this (m): Kinect
            jitter is 1–3 cm, occlusion jumps 10–50 cm.
        jump_limb_fraction: ... and by more than this fraction of the joint's bone
            length to its parent (median over the recording), so that short bones
            (wrist → hand) and long bones are judged alike.
        jump_speed_factor: the allowance also grows by this × (half-window frames) ×
            the median per-frame travel (m) of the joint or its parent around the
            sample: a linear trend misses fast *curved* motion (a throw's turn) by up
            to about that much. With 1.0 the clean mocap set gives no repair at all.
        bone_length_tolerance: a bone whose length departs from its median by more than
            this fraction (and by more than ``jump_min_m``) marks its joint as jumped.
            Real bones do not stretch; Kinect bone lengths vary by ~10–20 %.
        jump_passes: detection is repeated on the remaining samples, and again on the
            repaired data, so that a big spike cannot mask a smaller one next to it.
        units: ``"auto"`` (detect from shoulder width) or the units the data are in.
        max_shoulder_width_m: auto-detection rescales when the median shoulder width
            exceeds this (m); an adult's is 0.3–0.45 m.
        essential_joints: joints whose long gaps drop frames; ``None`` =
            :data:`ESSENTIAL_JOINTS`.
    """

    min_confidence: float = 0.3
    use_valid: bool = True
    min_reliable_fraction: float = 0.5
    max_gap_s: float = 0.5
    jump_window_s: float = 0.15
    jump_z: float = 6.0
    jump_min_m: float = 0.10
    jump_limb_fraction: float = 0.5
    bone_length_tolerance: float = 0.5
    jump_speed_factor: float = 1.0
    jump_passes: int = 2
    units: Units = "auto"
    max_shoulder_width_m: float = 1.0
    essential_joints: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.units not in ("auto", *_UNIT_SCALE):
            raise ValueError(f"units must be one of auto, m, cm, mm; got {self.units!r}")
        for name in ("max_gap_s", "jump_window_s", "jump_z", "jump_min_m", "max_shoulder_width_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


# --------------------------------------------------------------------------- helpers
def _depth(j: int, parents: Sequence[int]) -> int:
    d = 0
    while parents[j] >= 0:
        j, d = parents[j], d + 1
    return d


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True in a 1-D boolean array."""
    m = np.concatenate(([False], mask.astype(bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def detect_units(positions: np.ndarray, names: Sequence[str], good: np.ndarray, *,
                 max_shoulder_width_m: float = 1.0) -> tuple[float, float]:
    """``(scale, width)``: factor that converts ``positions`` to metres, and the measure used.

    The measure is the median shoulder width over frames where both shoulders are good
    (or, lacking shoulders, the median bone length × 1.4). ``scale`` is 1 unless the
    measure exceeds ``max_shoulder_width_m``; then it is 0.01 or 0.001, whichever
    brings the width closest (in log scale) to a typical 0.35 m.
    """
    width = np.nan
    if "right_shoulder" in names and "left_shoulder" in names:
        r, l = names.index("right_shoulder"), names.index("left_shoulder")
        ok = good[:, r] & good[:, l]
        if ok.any():
            width = float(np.median(np.linalg.norm(positions[ok, r] - positions[ok, l], axis=-1)))
    if not np.isfinite(width):
        lengths = []
        for j, p in enumerate(parent_index(names)):
            ok = good[:, j] & good[:, p] if p >= 0 else np.zeros(len(positions), bool)
            if ok.any():
                lengths.append(np.median(np.linalg.norm(positions[ok, j] - positions[ok, p], axis=-1)))
        if lengths:
            width = 1.4 * float(np.median(lengths))
    if not np.isfinite(width) or width <= max_shoulder_width_m:
        return 1.0, width
    scale = min((0.01, 0.001), key=lambda s: abs(np.log(width * s / _TYPICAL_SHOULDER_WIDTH_M)))
    return scale, width


# --------------------------------------------------------------------------- clean
def _check_input(demo: Demonstration, src: str) -> None:
    """Refuse what cleaning cannot repair: a missing arm joint, no frames, a non-finite time."""
    names = tuple(demo.joint_names)
    for joint in REQUIRED_ARM_JOINTS:
        if joint not in names:
            raise InputError(
                f"arm joint missing from the recording (has: {', '.join(names) or 'none'})",
                file=src, joint=joint)
    if demo.n_frames == 0:
        raise InputError("recording has zero frames", file=src)
    if not np.all(np.isfinite(demo.times)):
        bad = int(np.flatnonzero(~np.isfinite(demo.times))[0])
        raise InputError("timestamp is not finite", file=src, frame=bad)


def _flag_missing(demo: Demonstration, pos: np.ndarray, opt: CleaningOptions) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: ``(reason, finite)`` per (frame, joint): missing samples, and inferred ones where
    the joint is reliable enough that its inferred samples are worth replacing."""
    n, nj = pos.shape[:2]
    reason = np.zeros((n, nj), dtype=np.int8)
    finite = np.all(np.isfinite(pos), axis=-1)
    zero = finite & np.all(pos == 0.0, axis=-1)
    if demo.frame != "performer":  # the torso frame's origin *is* a joint (the collar)
        zero &= zero.all(axis=1, keepdims=True)
    reason[~finite] = _NAN
    reason[zero] = _ZERO
    missing = reason > 0
    lowconf = ~missing & (demo.confidence < opt.min_confidence)
    invalid = ~missing & ~lowconf & (~demo.valid if opt.use_valid else False)
    reliable = ~missing & ~lowconf & ~invalid
    replace_inferred = reliable.mean(axis=0) >= opt.min_reliable_fraction
    reason[lowconf & replace_inferred] = _LOWCONF
    reason[invalid & replace_inferred] = _INVALID
    return reason, finite


def _absent_joints(names: Sequence[str], missing: np.ndarray, finite: np.ndarray, reason: np.ndarray,
                   src: str, repairs: list[Repair]) -> np.ndarray:
    """Step 2: mask of joints to keep; a joint missing in every frame is removed (an arm joint is an error)."""
    keep_joint = np.ones(len(names), dtype=bool)
    for j, name in enumerate(names):
        if missing[:, j].all():
            if name in REQUIRED_ARM_JOINTS:
                why = "NaN" if (~finite[:, j]).all() else "untracked (zero)"
                raise InputError(f"arm joint is {why} in every frame", file=src, joint=name)
            keep_joint[j] = False
            repairs.append(Repair(-1, name, _REASON[int(reason[0, j])], "removed"))
    return keep_joint


def _fix_units(pos: np.ndarray, names: Sequence[str], missing: np.ndarray, opt: CleaningOptions,
               repairs: list[Repair]) -> None:
    """Step 3: scale ``pos`` (in place) to metres when it is in cm or mm."""
    if opt.units == "auto":
        scale, _ = detect_units(pos, names, ~missing, max_shoulder_width_m=opt.max_shoulder_width_m)
    else:
        scale = _UNIT_SCALE[opt.units]
    if scale != 1.0:
        pos[~missing] *= scale
        repairs.append(Repair(-1, None, "units", f"scaled x{scale:g}"))


def _jumps_and_repair(pos: np.ndarray, times: np.ndarray, names: Sequence[str], reason: np.ndarray, kind: str,
                      essential: set[str], opt: CleaningOptions
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Steps 4-5: flag jumps (``reason`` updated in place), repair; ``(positions m, action, drop, reason)``."""
    # 4. Jumps (time series only: key poses are independent of each other).
    if kind == "motion":
        for _ in range(max(1, opt.jump_passes)):
            judged = reason == 0
            jumps = detect_jumps(pos, times, names, judged, opt)
            if not jumps.any():
                break
            reason[jumps] = _JUMP

    # 5. Repair; then look for jumps again on the repaired data (a glitch next to a gap
    # is only judged once the gap is filled) until nothing new turns up.
    pos0 = pos
    pos, action, drop, reason_r = _repair(pos0, times, names, reason, kind, essential, opt)
    for _ in range(opt.jump_passes if kind == "motion" else 0):
        context = np.broadcast_to(~drop[:, None], reason.shape)
        new = detect_jumps(pos, times, names, context, opt, judge=context & (reason_r == 0))
        if not new.any():
            break
        reason[new] = _JUMP
        pos, action, drop, reason_r = _repair(pos0, times, names, reason, kind, essential, opt)
    return pos, action, drop, reason_r


def _report(bad: np.ndarray, reason: np.ndarray, action: np.ndarray, names: Sequence[str],
            repairs: list[Repair]) -> None:
    """One Repair per bad sample; a frame whose joints all share one reason and action gets one line."""
    nj = bad.shape[1]
    for f in np.flatnonzero(bad.any(axis=1)):
        js = np.flatnonzero(bad[f])
        reasons = {int(reason[f, j]) for j in js}
        actions = {action[f, j] for j in js}
        if len(js) == nj and len(reasons) == 1 and len(actions) == 1:
            repairs.append(Repair(int(f), None, _REASON[reasons.pop()], actions.pop()))
        else:
            repairs.extend(Repair(int(f), names[j], _REASON[int(reason[f, j])], action[f, j]) for j in js)


def clean(demo: Demonstration, *, options: CleaningOptions | None = None) -> Demonstration:
    """A cleaned copy of ``demo`` with ``repairs`` listing every change (see module docs).

    Raises:
        InputError: an arm joint is missing or never tracked, times are not finite,
            or no usable frame remains; the message names the file and the joint.
    """
    opt = options or CleaningOptions()
    src = demo.source or "<generated>"
    _check_input(demo, src)
    names = tuple(demo.joint_names)
    pos = np.array(demo.positions, dtype=float, copy=True)
    times = np.array(demo.times, dtype=float, copy=True)
    n = pos.shape[0]
    essential = set(opt.essential_joints if opt.essential_joints is not None else ESSENTIAL_JOINTS)
    repairs: list[Repair] = []

    reason, finite = _flag_missing(demo, pos, opt)
    missing = reason > 0
    keep_joint = _absent_joints(names, missing, finite, reason, src, repairs)
    if not keep_joint.all():
        names = tuple(nm for nm, k in zip(names, keep_joint) if k)
        pos, reason, missing = pos[:, keep_joint], reason[:, keep_joint], missing[:, keep_joint]
        confidence = np.array(demo.confidence[:, keep_joint], dtype=float)
        valid = np.array(demo.valid[:, keep_joint], dtype=bool)
    else:
        confidence = np.array(demo.confidence, dtype=float, copy=True)
        valid = np.array(demo.valid, dtype=bool, copy=True)
    _fix_units(pos, names, missing, opt, repairs)

    pos, action, drop, reason = _jumps_and_repair(pos, times, names, reason, demo.kind, essential, opt)
    # Samples in dropped frames are reported as dropped, whatever else happened to them.
    bad = reason > 0
    action[drop[:, None] & bad] = "dropped"
    touched = bad & ~drop[:, None]
    valid[touched] = True
    confidence[touched] = np.maximum(confidence[touched], opt.min_confidence)
    _report(bad, reason, action, names, repairs)

    kept = np.flatnonzero(~drop)
    if kept.size == 0:
        worst = Counter(names[j] for f, j in zip(*np.nonzero(bad)) if names[j] in essential)
        joint = worst.most_common(1)[0][0] if worst else None
        raise InputError(f"no usable frame after cleaning ({len(repairs)} repairs, "
                         f"{n} frames all dropped)", file=src, joint=joint)

    metadata = dict(demo.metadata)
    segments = demo.segments
    if drop.any():
        metadata["source_frames"] = tuple(int(i) for i in kept) if "source_frames" not in demo.metadata \
            else tuple(demo.metadata["source_frames"][i] for i in kept)
        if "action_points" in metadata:
            metadata["action_points"] = _reindex_points(metadata["action_points"], kept)
        segments = _reindex_segments(segments, kept)
    t = times[kept]
    return dataclasses.replace(
        demo,
        positions=pos[kept],
        joint_names=names,
        times=t - t[0],
        valid=valid[kept],
        confidence=confidence[kept],
        labels=None if demo.labels is None else tuple(demo.labels[i] for i in kept),
        segments=segments,
        repairs=tuple(demo.repairs) + tuple(repairs),
        metadata=metadata,
    )


def _repair(pos0: np.ndarray, times: np.ndarray, names: Sequence[str], reason: np.ndarray, kind: str,
            essential: set[str], opt: CleaningOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fill or drop every bad sample; returns ``(positions, action, drop, reason)`` (new arrays)."""
    pos, reason = pos0.copy(), reason.copy()
    n, nj = reason.shape
    bad = reason > 0
    # 5. Repair, per joint and run of bad samples. Parents first: a child is filled in
    # relative to its (already repaired) parent, so an occluded hand follows its wrist and
    # keeps its bone length instead of cutting a straight line through space.
    action = np.zeros((n, nj), dtype=object)  # "" = untouched
    action[:] = ""
    drop = np.zeros(n, dtype=bool)
    usable = ~bad
    parents = parent_index(names)
    for j in sorted(range(nj), key=lambda k: _depth(k, parents)):
        name, par = names[j], parents[j]
        good_idx = np.flatnonzero(~bad[:, j])
        for a, b in _runs(bad[:, j]):
            interior = a > 0 and b < n
            if kind != "motion":
                drop[a:b] = True
                action[a:b, j] = "dropped"
                continue
            short = interior and (times[b] - times[a - 1]) <= opt.max_gap_s
            all_inferred = np.all(np.isin(reason[a:b, j], (_LOWCONF, _INVALID)))
            anchors = good_idx if par < 0 else good_idx[usable[good_idx, par]]
            relative = par >= 0 and usable[a:b, par].all() and anchors.size > 0
            base = pos[:, par] if relative else np.zeros((n, 3))
            if not relative:
                anchors = good_idx
            if short or (interior and name not in essential):
                offset = pos[anchors, j] - base[anchors]
                pos[a:b, j] = base[a:b] + np.stack(
                    [np.interp(times[a:b], times[anchors], offset[:, k]) for k in range(3)], axis=-1)
                action[a:b, j] = "interpolated"
                usable[a:b, j] = True
            elif all_inferred and interior:
                reason[a:b, j] = 0  # long inferred gap: the tracker's estimate beats a hole
                usable[a:b, j] = True
            elif name in essential:
                drop[a:b] = True
                action[a:b, j] = "dropped"
            else:  # non-essential joint at the start or end: hold the nearest good offset
                k = anchors[0] if a == 0 else anchors[-1]
                pos[a:b, j] = base[a:b] + (pos[k, j] - base[k])
                action[a:b, j] = "held"
                usable[a:b, j] = True
    return pos, action, drop, reason


def _reindex_points(points: Iterable[tuple[int, Any]], kept: np.ndarray) -> list[tuple[int, Any]]:
    """Action points moved to the nearest kept frame (points outside the kept span dropped)."""
    out = []
    for frame, tag in points:
        if frame < kept[0] or frame > kept[-1]:
            continue
        k = int(np.searchsorted(kept, frame))
        if k > 0 and (k == len(kept) or frame - kept[k - 1] <= kept[k] - frame):
            k -= 1
        out.append((k, tag))
    return out


def _reindex_segments(segments: Iterable[Segment], kept: np.ndarray) -> tuple[Segment, ...]:
    out = []
    for s in segments:
        a, b = int(np.searchsorted(kept, s.start)), int(np.searchsorted(kept, s.stop))
        if b > a:
            out.append(Segment(s.label, a, b))
    return tuple(out)


# --------------------------------------------------------------------------- report
def summarise(repairs: Iterable[Repair]) -> dict[str, Any]:
    """A compact, JSON-friendly summary of repairs for reports.

    Returns:
        ``{"total": int, "by_reason": {reason: n}, "by_action": {action: n},
        "by_joint": {joint or "(frame)": n}, "frames": sorted repaired frame indices
        (whole-recording repairs, frame -1, excluded), "dropped_frames": [...],
        "whole_recording": ["units: scaled x0.001", ...]}``
    """
    repairs = list(repairs)
    frames = sorted({r.frame for r in repairs if r.frame >= 0})
    dropped = sorted({r.frame for r in repairs if r.frame >= 0 and r.action == "dropped"})
    return {
        "total": len(repairs),
        "by_reason": dict(Counter(r.reason for r in repairs)),
        "by_action": dict(Counter(r.action for r in repairs)),
        "by_joint": dict(Counter(r.joint or "(frame)" for r in repairs)),
        "frames": frames,
        "dropped_frames": dropped,
        "whole_recording": [f"{r.joint + ' ' if r.joint else ''}{r.reason}: {r.action}"
                            for r in repairs if r.frame < 0],
    }
