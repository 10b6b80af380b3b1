"""Cutting single moves out of continuous recordings.

Two methods, both returning a copy of the Demonstration with ``segments`` set
(:class:`~retarget.skeleton.demonstration.Segment` ``[start, stop)`` frame spans):

``"auto"``
    from the *motion energy*: the mean speed (m/s) of the arm joints and the head,
    smoothed; a move starts when the energy rises above an "on" threshold and ends when it
    falls below a lower "off" threshold (hysteresis, so jitter around one threshold cannot
    chop a move). Thresholds adapt to the recording (a fraction of the way from its
    resting level to its typical peak) with an absolute floor, so a still recording has
    no segments. Short pauses are bridged, short bursts discarded.
``"labels"``
    from annotated instants, ``metadata["action_points"] = [(frame, tag), ...]`` (MSRC-12
    tagstreams: the instant a recogniser should fire). Each point owns the frames between
    the midpoints to its neighbours; inside that window the segment is the span of
    active (above-threshold) motion, or the whole window when nothing moves.

:func:`split` turns the segments into one Demonstration per move, and
:func:`match_points` measures how well segments agree with annotated points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.skeleton.demonstration import Demonstration, Segment

__all__ = [
    "ENERGY_JOINTS",
    "PointAgreement",
    "SegmentationOptions",
    "active_mask",
    "body_pose",
    "hand_energy",
    "match_points",
    "motion_energy",
    "segment",
    "split",
    "thresholds",
]

#: Joints whose speed makes up the motion energy (those present are used).
ENERGY_JOINTS: tuple[str, ...] = (
    "right_elbow", "right_wrist", "right_hand", "left_elbow", "left_wrist", "left_hand", "head",
)
#: Joints averaged as the body reference when ``reference == "body"``.
_BODY_JOINTS = ("pelvis", "torso", "collar", "right_shoulder", "left_shoulder")

Method = Literal["auto", "labels"]


@dataclass(frozen=True)
class SegmentationOptions:
    """Parameters of :func:`segment` (times in seconds, speeds in m/s).

    Attributes:
        joints: joints whose mean speed is the energy; ``None`` = :data:`ENERGY_JOINTS`.
        reference: ``"body"`` subtracts the mean motion of the trunk joints first
            (walking or swaying does not count); ``"world"`` uses speeds in the
            Demonstration's own frame (a duck counts as motion). "body" agreed better
            with the MSRC-12 annotations (recall 0.89 vs 0.88 at equal precision).
        smooth_s: standard deviation of the Gaussian that smooths the energy. 0.1 s
            removes Kinect jitter (1–3 cm per frame ≈ 0.3–1 m/s raw) while keeping the
            0.2–0.3 s pauses between quick repetitions.
        on_fraction, off_fraction: hysteresis thresholds as fractions of the way from
            the resting level (``rest_percentile`` of the energy) to the typical peak
            (``peak_percentile``). 0.25 / 0.10: the "on" level is safely above jitter, the
            lower "off" level keeps the slow start and end of a stroke inside the move.
        min_on_speed: the "on" threshold is at least this far (m/s) above the resting
            level. Jitter biases the resting level up (Kinect's 4–6 mm per frame reads
            as ~0.15 m/s) but its smoothed fluctuations stay below ~0.03 m/s.
        min_pause_s: pauses shorter than this are bridged (a move's own turning points
            slow the arm for less; MSRC-12 performers rest ≥ 0.2 s between repetitions).
        min_segment_s: bursts shorter than this are discarded (a twitch, a tracker glitch).
        pad_s: each segment is widened by this much on both sides (never past its
            neighbours) so that the start and end of the stroke are inside.
        rest_percentile, peak_percentile: see ``on_fraction``.
        split_at: ``"rest"``: a move ends only in a pause at the rest pose (the pose of
            the leading/trailing pause), so "raise arms, hold, lower arms" is one move;
            ``"pauses"``: every pause ends a stroke.
        rest_tolerance_m: a pause is at rest when the energy joints (relative to the
            trunk) are on average within this distance (m) of the rest pose; 0.15 m is
            about half a forearm, far above jitter and far below a raised arm.
    """

    joints: tuple[str, ...] | None = None
    reference: Literal["world", "body"] = "body"
    smooth_s: float = 0.1
    on_fraction: float = 0.25
    off_fraction: float = 0.10
    min_on_speed: float = 0.10
    min_pause_s: float = 0.2
    min_segment_s: float = 0.5
    pad_s: float = 0.1
    rest_percentile: float = 10.0
    peak_percentile: float = 95.0
    split_at: Literal["rest", "pauses"] = "rest"
    rest_tolerance_m: float = 0.15

    def __post_init__(self) -> None:
        if not 0 <= self.off_fraction <= self.on_fraction <= 1:
            raise ValueError("need 0 <= off_fraction <= on_fraction <= 1")
        if self.reference not in ("world", "body"):
            raise ValueError(f"reference must be 'world' or 'body', got {self.reference!r}")


# --------------------------------------------------------------------------- energy
def _gaussian_smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    if sigma_frames <= 0 or x.size < 2:
        return x.copy()
    half = max(1, int(np.ceil(3 * sigma_frames)))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_frames) ** 2)
    k /= k.sum()
    xp = np.pad(x, half, mode="reflect" if x.size > half else "edge")
    return np.convolve(xp, k, mode="valid")


def motion_energy(demo: Demonstration, options: SegmentationOptions | None = None) -> np.ndarray:
    """``(frames,)`` smoothed mean speed (m/s) of the energy joints.

    Speeds are central differences over the real timestamps (so dropped frames do not
    create fake spikes). Expects clean data (run :func:`~retarget.skeleton.cleaning.clean`
    first): NaN samples are ignored in the mean.
    """
    opt = options or SegmentationOptions()
    wanted = opt.joints if opt.joints is not None else ENERGY_JOINTS
    idx = [demo.index(j) for j in wanted if demo.has(j)] if opt.joints is None else [demo.index(j) for j in wanted]
    if not idx:
        raise InputError(f"no joint to measure motion with (need one of {', '.join(wanted)})",
                         file=demo.source or "<generated>")
    if demo.n_frames < 2:
        return np.zeros(demo.n_frames)
    p = demo.positions[:, idx]
    if opt.reference == "body":
        body = [demo.index(j) for j in _BODY_JOINTS if demo.has(j)]
        if body:
            p = p - demo.positions[:, body].mean(axis=1, keepdims=True)
    t = demo.times
    if np.any(np.diff(t) <= 0):
        t = t + np.arange(len(t)) * 1e-9  # repeated stamps: keep gradient finite
    v = np.linalg.norm(np.gradient(p, t, axis=0), axis=-1)
    with np.errstate(invalid="ignore"):
        e = np.nanmean(np.where(np.isfinite(v), v, np.nan), axis=1)
    e = np.where(np.isfinite(e), e, 0.0)
    if e.size >= 3:  # one-sided differences at the ends double the jitter
        e[0], e[-1] = e[1], e[-2]
    fps = demo.fps or 30.0
    return _gaussian_smooth(e, opt.smooth_s * fps)


def thresholds(energy: np.ndarray, options: SegmentationOptions | None = None) -> tuple[float, float]:
    """``(on, off)`` hysteresis thresholds (m/s) for this energy curve.

    ``on = rest + max(on_fraction (peak - rest), min_on_speed)``,
    ``off = min(rest + off_fraction (peak - rest), on)``.
    """
    opt = options or SegmentationOptions()
    if energy.size == 0:
        return opt.min_on_speed, opt.min_on_speed
    rest = float(np.percentile(energy, opt.rest_percentile))
    peak = float(np.percentile(energy, opt.peak_percentile))
    on = rest + max(opt.on_fraction * (peak - rest), opt.min_on_speed)
    off = min(rest + opt.off_fraction * (peak - rest), on)
    return on, off


def body_pose(demo: Demonstration, options: SegmentationOptions | None = None) -> np.ndarray:
    """``(frames, k, 3)`` energy joints relative to the mean of the trunk joints (m)."""
    opt = options or SegmentationOptions()
    wanted = opt.joints if opt.joints is not None else ENERGY_JOINTS
    idx = [demo.index(j) for j in wanted if demo.has(j)]
    body = [demo.index(j) for j in _BODY_JOINTS if demo.has(j)]
    p = demo.positions[:, idx]
    return p - demo.positions[:, body].mean(axis=1, keepdims=True) if body else p


def active_mask(energy: np.ndarray, times: np.ndarray, options: SegmentationOptions | None = None,
                pose: np.ndarray | None = None) -> np.ndarray:
    """``(frames,)`` True while a move is under way.

    Steps: hysteresis on ``energy``; pauses shorter than ``min_pause_s`` bridged; with
    ``pose`` (see :func:`body_pose`) and ``split_at == "rest"``, pauses whose pose is
    farther than ``rest_tolerance_m`` from the rest pose are bridged too; finally bursts
    shorter than ``min_segment_s`` dropped.
    """
    opt = options or SegmentationOptions()
    on, off = thresholds(energy, opt)
    active = np.zeros(energy.size, dtype=bool)
    state = False
    for i, e in enumerate(energy):
        state = e > on if not state else e >= off
        active[i] = state
    runs = _runs(active)
    # Bridge short pauses.
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and times[a] - times[merged[-1][1] - 1] < opt.min_pause_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    if pose is not None and opt.split_at == "rest" and len(merged) > 1:
        merged = _merge_away_from_rest(merged, pose, opt.rest_tolerance_m)
    out = np.zeros_like(active)
    for a, b in merged:
        if times[b - 1] - times[a] >= opt.min_segment_s:
            out[a:b] = True
    return out


def _merge_away_from_rest(runs: list[list[int]], pose: np.ndarray, tolerance: float) -> list[list[int]]:
    """Bridge the pauses that are not at the rest pose (a hold at a move's apex).

    The rest pose is the median pose of the leading and/or trailing pause (a
    demonstration starts and ends at rest); without either, every pause is a boundary.
    """
    n = pose.shape[0]
    rests = []
    if runs[0][0] > 0:
        rests.append(np.nanmedian(pose[: runs[0][0]], axis=0))
    if runs[-1][1] < n:
        rests.append(np.nanmedian(pose[runs[-1][1]:], axis=0))
    if not rests:
        return runs
    out = [list(runs[0])]
    for a, b in runs[1:]:
        gap = np.nanmedian(pose[out[-1][1]:a], axis=0)
        dist = min(float(np.nanmean(np.linalg.norm(gap - r, axis=-1))) for r in rests)
        if dist > tolerance:
            out[-1][1] = b
        else:
            out.append([a, b])
    return out


#: Per side, the joints of the hand: their speed alone finds a wave (a hand moving while the
#: arm holds still), which the mean over all energy joints dilutes below the "on" level.
_HAND_JOINTS = {"right": ("right_wrist", "right_hand"), "left": ("left_wrist", "left_hand")}


def hand_energy(demo: Demonstration, options: SegmentationOptions | None = None) -> np.ndarray:
    """``(frames,)`` the larger over the two sides of the mean speed (m/s) of that side's
    wrist and hand relative to the trunk, smoothed as :func:`motion_energy` (zeros if absent)."""
    opt = options or SegmentationOptions()
    sides = [tuple(j for j in joints if demo.has(j)) for joints in _HAND_JOINTS.values()]
    curves = [motion_energy(demo, SegmentationOptions(joints=js, reference=opt.reference, smooth_s=opt.smooth_s))
              for js in sides if js]
    return np.max(curves, axis=0) if curves else np.zeros(demo.n_frames)


def _hand_moves_between(demo: Demonstration, runs: list[tuple[int, int]],
                        opt: SegmentationOptions) -> list[tuple[int, int]]:
    """Moves of a hand alone inside the pauses between strokes (e.g. the wave between raising
    and lowering an arm): runs where :func:`hand_energy` passes the hysteresis levels of
    :func:`thresholds` - the recording's resting level, the pause's own peak - for at least
    ``min_segment_s``. A still hold stays below the ``min_on_speed`` floor."""
    if len(runs) < 2:
        return []
    hand = hand_energy(demo, opt)
    rest = float(np.percentile(hand, opt.rest_percentile))
    t = demo.times
    out = []
    for (_a, b), (c, _d) in zip(runs[:-1], runs[1:]):
        if c - b < 2:
            continue
        # the strokes' peaks would hide a gentle wave: the levels come from the pause itself
        peak = float(np.percentile(hand[b:c], opt.peak_percentile))
        on = rest + max(opt.on_fraction * (peak - rest), opt.min_on_speed)
        off = min(rest + opt.off_fraction * (peak - rest), on)
        state = False
        mask = np.zeros(c - b, dtype=bool)
        for i, e in enumerate(hand[b:c]):
            state = e > on if not state else e >= off
            mask[i] = state
        for x, y in _runs(mask):
            if t[b + y - 1] - t[b + x] >= opt.min_segment_s:
                out.append((b + x, b + y))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate(([False], np.asarray(mask, bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _pad(spans: list[tuple[int, int]], times: np.ndarray, pad_s: float,
         bounds: list[tuple[int, int]] | None = None) -> list[tuple[int, int]]:
    """Widen each span by ``pad_s`` without crossing its bounds or its neighbours."""
    n = times.size
    out = []
    for i, (a, b) in enumerate(spans):
        lo, hi = bounds[i] if bounds is not None else (0, n)
        if i > 0:
            lo = max(lo, spans[i - 1][1])
        if i + 1 < len(spans):
            hi = min(hi, spans[i + 1][0])
        a2 = int(np.searchsorted(times, times[a] - pad_s, side="left"))
        b2 = int(np.searchsorted(times, times[b - 1] + pad_s, side="right"))
        out.append((max(a2, lo, 0), min(b2, hi, n)))
    return out


# --------------------------------------------------------------------------- segment
def segment(demo: Demonstration, method: Method = "auto", *,
            options: SegmentationOptions | None = None, label: str | None = None) -> Demonstration:
    """A copy of ``demo`` with ``segments`` found by ``method`` (see module docs).

    Args:
        method: ``"auto"`` (motion energy) or ``"labels"`` (``metadata["action_points"]``).
        label: label of auto segments, numbered ``"<label>/<i>"``; default
            ``metadata["action"]`` or ``"move"``.

    Raises:
        UnknownNameError: unknown method.
        InputError: ``"labels"`` without action points, or an action point outside
            the recording.
    """
    if method not in ("auto", "labels"):
        raise UnknownNameError("segmentation method", str(method), ("auto", "labels"))
    if demo.kind != "motion":
        raise InputError("key poses cannot be segmented in time", file=demo.source or "<generated>")
    opt = options or SegmentationOptions()
    n = demo.n_frames
    if n == 0:
        return demo.replace(segments=())
    energy = motion_energy(demo, opt)
    active = active_mask(energy, demo.times, opt, pose=body_pose(demo, opt))
    if method == "auto":
        name = label or str(demo.metadata.get("action") or "move")
        runs = _runs(active)
        if opt.split_at == "pauses" and opt.joints is None:
            runs = sorted(runs + _hand_moves_between(demo, runs, opt))
        spans = _pad(runs, demo.times, opt.pad_s)
        segs = tuple(Segment(f"{name}/{i}", a, b) for i, (a, b) in enumerate(spans))
        return demo.replace(segments=segs)

    points = demo.metadata.get("action_points")
    if not points:
        raise InputError("no action points in metadata['action_points'] to segment by",
                         file=demo.source or "<generated>")
    points = sorted((int(f), str(tag)) for f, tag in points)
    for f, _ in points:
        if not 0 <= f < n:
            raise InputError(f"action point outside the recording (0..{n - 1})",
                             file=demo.source or "<generated>", frame=f)
    frames = [f for f, _ in points]
    gaps = np.diff(frames)
    half_gap = int(np.median(gaps) // 2) if gaps.size else n
    bounds = []
    for i, f in enumerate(frames):
        lo = (frames[i - 1] + f + 1) // 2 if i > 0 else max(0, f - half_gap)
        hi = (f + frames[i + 1] + 1) // 2 if i + 1 < len(frames) else min(n, f + half_gap + 1)
        bounds.append((lo, max(hi, lo + 1)))
    spans = []
    for lo, hi in bounds:
        inside = np.flatnonzero(active[lo:hi])
        spans.append((lo + int(inside[0]), lo + int(inside[-1]) + 1) if inside.size else (lo, hi))
    spans = _pad(spans, demo.times, opt.pad_s, bounds)
    segs = tuple(Segment(tag, a, b) for (a, b), (_, tag) in zip(spans, points))
    return demo.replace(segments=segs)


def split(demo: Demonstration) -> list[Demonstration]:
    """One Demonstration per segment (times re-based to 0), labels in ``metadata``.

    Each piece's ``metadata`` gains ``"segment"`` (the label) and ``"source_span"``
    (``(start, stop)`` frames in ``demo``). Raises InputError when ``demo`` has no segments.
    """
    if not demo.segments:
        raise InputError("no segments to split (run segment() first)", file=demo.source or "<generated>")
    out = []
    for s in demo.segments:
        piece = demo.select_frames(slice(s.start, s.stop))
        meta: dict[str, Any] = {k: v for k, v in demo.metadata.items() if k not in ("action_points", "source_frames")}
        meta["segment"] = s.label
        meta["source_span"] = (s.start, s.stop)
        if "source_frames" in demo.metadata:
            meta["source_frames"] = tuple(demo.metadata["source_frames"][s.start:s.stop])
        out.append(piece.replace(metadata=meta))
    return out


# --------------------------------------------------------------------------- agreement
@dataclass(frozen=True)
class PointAgreement:
    """How segments agree with annotated instants (one-to-one matching).

    Attributes:
        n_segments, n_points: counts.
        matched: pairs ``(segment index, point index)``.
        precision: matched segments / segments; recall: matched points / points.
    """

    n_segments: int
    n_points: int
    matched: tuple[tuple[int, int], ...]

    @property
    def precision(self) -> float:
        return len(self.matched) / self.n_segments if self.n_segments else float(self.n_points == 0)

    @property
    def recall(self) -> float:
        return len(self.matched) / self.n_points if self.n_points else float(self.n_segments == 0)

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0


def match_points(segments: Sequence[Segment], points: Sequence[int], tolerance: int = 0) -> PointAgreement:
    """Match each point to at most one segment containing it (widened by ``tolerance`` frames).

    Greedy in time order; a point inside two widened segments goes to the nearer one.
    """
    segs = sorted(enumerate(segments), key=lambda s: s[1].start)
    used: set[int] = set()
    matched = []
    for pi, f in sorted(enumerate(points), key=lambda p: p[1]):
        best, dist = None, None
        for si, s in segs:
            if si in used or not (s.start - tolerance <= f < s.stop + tolerance):
                continue
            d = 0 if s.start <= f < s.stop else min(abs(f - s.start), abs(f - (s.stop - 1)))
            if dist is None or d < dist:
                best, dist = si, d
        if best is not None:
            used.add(best)
            matched.append((best, pi))
    return PointAgreement(len(segments), len(points), tuple(sorted(matched)))
