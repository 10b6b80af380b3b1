"""Jump detection: samples that leave their joint's own trajectory, or bones that change length.

Trackers glitch in two ways that gaps do not catch: a joint snaps away for a few frames
(an occluded hand jumps onto the body) or a bone suddenly stretches. :func:`detect_jumps`
finds both with robust statistics (medians, not means) on the kinematic tree
:data:`PARENT`; :func:`retarget.skeleton.cleaning.clean` repairs what it flags.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from retarget.skeleton.cleaning import CleaningOptions

__all__ = ["PARENT", "detect_jumps", "parent_index"]

#: Parent of each canonical joint in the kinematic tree (``None`` for the root).
PARENT: dict[str, str | None] = {
    "pelvis": None,
    "torso": "pelvis",
    "collar": "torso",
    "neck": "collar",
    "head": "neck",
    "right_collar": "collar",
    "right_shoulder": "right_collar",
    "right_elbow": "right_shoulder",
    "right_wrist": "right_elbow",
    "right_hand": "right_wrist",
    "left_collar": "collar",
    "left_shoulder": "left_collar",
    "left_elbow": "left_shoulder",
    "left_wrist": "left_elbow",
    "left_hand": "left_wrist",
    "right_hip": "pelvis",
    "right_knee": "right_hip",
    "right_ankle": "right_knee",
    "right_foot": "right_ankle",
    "left_hip": "pelvis",
    "left_knee": "left_hip",
    "left_ankle": "left_knee",
    "left_foot": "left_ankle",
}

def parent_index(names: Sequence[str]) -> list[int]:
    """Index of each joint's nearest present ancestor (-1 for none)."""
    out = []
    for name in names:
        parent = PARENT.get(name)
        while parent is not None and parent not in names:
            parent = PARENT.get(parent)
        out.append(names.index(parent) if parent is not None else -1)
    return out


def _nanmedian_last(a: np.ndarray) -> np.ndarray:
    """Median over the last axis ignoring NaN (NaN where all are NaN): the values of
    ``np.nanmedian(a, axis=-1)`` bit for bit, without its per-row Python loop."""
    W = a.shape[-1]
    if W == 0:
        return np.full(a.shape[:-1], np.nan)
    srt = np.sort(a, axis=-1)  # NaN sort last
    k = np.sum(~np.isnan(a), axis=-1)
    # rows without NaN (most): the middle by slicing; the others by their own count
    lo, hi = srt[..., (W - 1) // 2].copy(), srt[..., W // 2].copy()
    short = k < W
    if short.any():
        rows, kk = srt[short], k[short]
        lo[short] = np.take_along_axis(rows, np.maximum((kk - 1) // 2, 0)[:, None], axis=-1)[:, 0]
        hi[short] = np.take_along_axis(rows, np.maximum(kk // 2, 0)[:, None], axis=-1)[:, 0]
    return np.where(k > 0, 0.5 * (lo + hi), np.nan)


def _nanmedian_first(a: np.ndarray) -> np.ndarray:
    """``np.nanmedian(a, axis=0)``, bit for bit (see :func:`_nanmedian_last`), without a warning
    for all-NaN columns (they give NaN)."""
    return _nanmedian_last(np.moveaxis(a, 0, -1))


def _windows(x: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """Windows of ``2 half + 1`` samples along axis 0, ``(n, ..., W)``, and each window's sample
    offsets from its row ``(n, W)``.

    Centred where the recording allows; within ``half`` frames of either end the window keeps
    its size and shifts inwards instead of being cut to one side: a cut window of ``half + 1``
    samples loses its robustness to two or three glitches near the first or last frame (its
    medians are then the glitches'), a full one keeps it. Recordings shorter than a window get
    one centred, NaN-padded window per row.
    """
    n, W = x.shape[0], 2 * half + 1
    start = _window_starts(n, half)
    if start is None:
        pad = np.full((half,) + x.shape[1:], np.nan)
        win = np.lib.stride_tricks.sliding_window_view(np.concatenate((pad, x, pad), axis=0), W, axis=0)
        return win, np.broadcast_to(np.arange(-half, half + 1, dtype=float), (n, W))
    win = np.lib.stride_tricks.sliding_window_view(x, W, axis=0)[start]
    offsets = (start[:, None] + np.arange(W)[None, :] - np.arange(n)[:, None]).astype(float)
    return win, offsets


def _window_starts(n: int, half: int) -> np.ndarray | None:
    """First sample of each row's window (see :func:`_windows`), or None when the recording is
    shorter than a window (then every row has its own padded window)."""
    W = 2 * half + 1
    return None if n < W else np.clip(np.arange(n) - half, 0, n - W)


def _rolling_nanmedian(x: np.ndarray, half: int) -> np.ndarray:
    """Rolling median along axis 0, ignoring NaN (windows of :func:`_windows`)."""
    start = _window_starts(x.shape[0], half)
    if start is None:
        return _nanmedian_last(_windows(x, half)[0])
    # each distinct window once (rows near the ends share theirs)
    return _nanmedian_last(np.lib.stride_tricks.sliding_window_view(x, 2 * half + 1, axis=0))[start]


def _rolling_trend(x: np.ndarray, half: int) -> np.ndarray:
    """Robust local-linear estimate at each sample along axis 0, ignoring NaN.

    Per window (:func:`_windows`): velocity = median of the steps, level = median of the
    samples moved back to the row along that velocity. Exact for linear motion, at the ends
    too; a few outliers in the window do not move it.
    """
    n = x.shape[0]
    win, offsets = _windows(x, half)
    start = _window_starts(n, half)
    if start is None:
        v = _nanmedian_last(np.diff(win, axis=-1))
    else:  # a window's steps are a window of the steps: each distinct window's median once
        steps = np.lib.stride_tricks.sliding_window_view(np.diff(x, axis=0), 2 * half, axis=0)
        v = _nanmedian_last(steps)[start]
    v = np.where(np.isfinite(v), v, 0.0)
    shape = (n,) + (1,) * (win.ndim - 2) + (offsets.shape[1],)
    moved = np.array(win, copy=True) if start is None else win  # (_windows copied the shifted rows)
    moved -= v[..., None] * offsets.reshape(shape)
    ref = _nanmedian_last(moved)
    assert ref.shape[0] == n
    return ref


def _bone_jumps(off: np.ndarray, score: np.ndarray, parents: Sequence[int], hampel: np.ndarray) -> np.ndarray:
    """``(frames, joints)`` jumps blamed on one end of each bone whose length is ``off`` (frames, bone j =
    joint j to its parent), where neither end is already a Hampel jump; ``score`` = deviation / allowance."""
    n, nj = off.shape
    jumps = np.zeros_like(hampel)
    bones_of: list[list[int]] = [[j] if parents[j] >= 0 else [] for j in range(nj)]  # bone j = (j, parent j)
    for j, p in enumerate(parents):
        if p >= 0:
            bones_of[p].append(j)
    # An inner joint (two or more bones) all of whose bones are off; for a leaf this is no evidence.
    all_off = np.stack([np.logical_and.reduce([off[:, b] for b in bones_of[j]]) if len(bones_of[j]) >= 2
                        else np.zeros(n, bool) for j in range(nj)], axis=1)
    for j, p in enumerate(parents):
        if p < 0:
            continue
        todo = off[:, j] & ~hampel[:, j] & ~hampel[:, p]
        sj, sp = score[:, j], score[:, p]
        # 1. The end that clearly left its own trajectory; 2. the end whose every bone is off
        # (an inner joint that moved drags both its bones); 3. the distal end.
        child_clear = (sj > 2 * sp) & (sj > 0.5)
        parent_clear = (sp > 2 * sj) & (sp > 0.5)
        parent_blamed = parent_clear | (~child_clear & all_off[:, p] & ~all_off[:, j])
        jumps[:, p] |= todo & parent_blamed
        jumps[:, j] |= todo & ~parent_blamed
    return jumps


def detect_jumps(positions: np.ndarray, times: np.ndarray, names: Sequence[str], good: np.ndarray,
                 options: "CleaningOptions", *, judge: np.ndarray | None = None) -> np.ndarray:
    """``(frames, joints)`` True where a good sample is a jump (see :class:`~retarget.skeleton.cleaning.CleaningOptions`).

    Two detectors, both robust (medians, not means):

    * Hampel-style change detection: the deviation of each sample from the robust
      local linear trend of its own joint's trajectory (:func:`_rolling_trend`), as a
      z-score with the MAD of that joint's deviations; a jump must also exceed
      ``jump_min_m``, ``jump_limb_fraction`` × the bone length and an allowance for
      fast motion of the joint or its parent (``jump_speed_factor``). Whole-body
      motion is smooth, so it follows the trend and is not flagged.
    * Bone length: a bone whose length departs from its median blames the end that left
      its own trajectory more clearly, else the end all of whose bones are off (an inner
      joint drags both its bones), else the distal end (an occluded hand stuck on the body).

    Args:
        positions: ``(frames, joints, 3)`` metres; bad samples may hold anything.
        times: ``(frames,)`` seconds.
        good: samples to trust as context (the others are ignored and never flagged).
        judge: samples that may be flagged (default ``good``).
    """
    n, nj = good.shape
    jumps = np.zeros_like(good)
    if n < 3:
        return jumps
    dt = np.diff(times)
    dt = dt[dt > 0]
    fps = 1.0 / float(np.median(dt)) if dt.size else 30.0
    half = max(1, int(round(options.jump_window_s * fps)))
    parents = parent_index(names)
    x = np.where(good[..., None], positions, np.nan)

    # Bone lengths to the parent, median over the recording.
    bone = np.full((n, nj), np.nan)
    for j, p in enumerate(parents):
        if p >= 0:
            bone[:, j] = np.linalg.norm(x[:, j] - x[:, p], axis=-1)
    bone_median = _nanmedian_first(bone)
    limb = np.where(np.isfinite(bone_median), bone_median, 0.0)

    # Hampel on positions, around the robust local linear trend (so that real motion,
    # also at the first and last frames where the window is one-sided, does not lag).
    ref = _rolling_trend(x, half)
    dev = np.linalg.norm(x - ref, axis=-1)  # NaN where not good
    mad = 1.4826 * _nanmedian_first(np.abs(dev - _nanmedian_first(dev)))
    floor = np.maximum(options.jump_min_m, options.jump_limb_fraction * limb)
    # A median filter lags real fast motion by up to ~half a window of travel, so the
    # allowance grows with the typical (median) per-frame travel of the joint and its
    # parent around t: a throw is allowed, a hand leaving a still wrist is not.
    step = np.full((n, nj), np.nan)
    step[1:] = np.linalg.norm(np.diff(x, axis=0), axis=-1)
    local = _rolling_nanmedian(step, half)
    local = np.where(np.isfinite(local), local, 0.0)
    moving = np.maximum(local, np.where(np.array(parents) >= 0, local[:, parents], 0.0))
    allowance = floor + options.jump_speed_factor * half * moving
    with np.errstate(invalid="ignore", divide="ignore"):
        jumps |= (dev > allowance) & (dev > options.jump_z * np.maximum(mad, 1e-3))

    # Bone length: each bone that suddenly changes length blames one of its two ends.
    off = np.abs(bone - bone_median) > np.maximum(options.bone_length_tolerance * limb, options.jump_min_m)
    off &= np.isfinite(bone)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.where(np.isfinite(dev), dev / allowance, 0.0)
    jumps |= _bone_jumps(off, score, parents, jumps)
    return jumps & good & (good if judge is None else judge)
