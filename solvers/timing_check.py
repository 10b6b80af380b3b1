"""Dense verification of timed paths: divided differences of uniform samples, chunked.

The contract of every timed path (see :mod:`solvers.timing`): velocities are first divided
differences and accelerations twice the second divided differences of its samples at a
uniform step; :func:`verify_samples` checks samples, :func:`_dense_scan` evaluates a
path's samples chunk by chunk (bounded memory) and can also return per-sample ratios
(where the local slow-down of :mod:`solvers.timing` acts).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from solvers.errors import TimingError

#: Bound of the strict check: ratios up to this count as within the limits.
RATIO_TOLERANCE = 1e-6
#: Excursions (rad) outside the position limits up to this count as inside (round-off).
POSITION_TOLERANCE = 1e-9

@dataclass(frozen=True)
class TimingCheck:
    """Dense check of a timed trajectory.

    Attributes:
        max_velocity_ratio: max over samples and joints of |q̇| / v_max.
        max_acceleration_ratio: max over samples and joints of |q̈| / a_max.
        position_violation: largest excursion (rad) outside [lower, upper]; 0 if inside.
        worst_velocity_joint / worst_acceleration_joint: column index of the worst joint.
        n_samples: samples checked.
        ok: both ratios <= 1 + RATIO_TOLERANCE and no position violation (> POSITION_TOLERANCE rad).
    """

    max_velocity_ratio: float
    max_acceleration_ratio: float
    position_violation: float
    worst_velocity_joint: int
    worst_acceleration_joint: int
    n_samples: int

    @property
    def ok(self) -> bool:
        return (
            self.max_velocity_ratio <= 1.0 + RATIO_TOLERANCE
            and self.max_acceleration_ratio <= 1.0 + RATIO_TOLERANCE
            and self.position_violation <= POSITION_TOLERANCE
        )

    def describe(self, joint_names: Sequence[str] | None = None) -> str:
        """One line naming what exceeds (ratios, degrees outside the position limits, joints)."""
        def joint(i: int) -> str:
            return joint_names[i] if joint_names is not None and 0 <= i < len(joint_names) else f"column {i}"

        bad = []
        if self.max_velocity_ratio > 1.0 + RATIO_TOLERANCE:
            bad.append(f"velocity {self.max_velocity_ratio:.3g}x its limit ({joint(self.worst_velocity_joint)})")
        if self.max_acceleration_ratio > 1.0 + RATIO_TOLERANCE:
            bad.append(f"acceleration {self.max_acceleration_ratio:.3g}x its limit "
                       f"({joint(self.worst_acceleration_joint)})")
        if self.position_violation > POSITION_TOLERANCE:
            bad.append(f"position {math.degrees(self.position_violation):.1f} deg outside the joint limits")
        return "; ".join(bad) if bad else "within the limits"

    def as_dict(self) -> dict[str, float | int | bool]:
        return {
            "max_velocity_ratio": self.max_velocity_ratio,
            "max_acceleration_ratio": self.max_acceleration_ratio,
            "position_violation": self.position_violation,
            "worst_velocity_joint": self.worst_velocity_joint,
            "worst_acceleration_joint": self.worst_acceleration_joint,
            "n_samples": self.n_samples,
            "ok": self.ok,
        }


def dense_times(duration: float, dt: float) -> np.ndarray:
    """Uniform times from 0 to ``duration`` inclusive, step ``duration / ceil(duration / dt) <= dt``."""
    if duration <= 0:
        return np.zeros(1)
    k = max(1, int(math.ceil(duration / dt - 1e-9)))
    return np.linspace(0.0, duration, k + 1)



def finite_differences(times: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First divided differences ``(K-1, n)`` and twice the second ``(K-2, n)``.

    ``2 q[t0, t1, t2]`` is the acceleration of the quadratic through three samples.
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    if t.size < 2:
        return np.zeros((0, q.shape[1])), np.zeros((0, q.shape[1]))
    h = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.diff(q, axis=0) / h[:, None]
        a = 2.0 * np.diff(v, axis=0) / (h[1:] + h[:-1])[:, None] if t.size > 2 else np.zeros((0, q.shape[1]))
    return v, a


def difference_blocks(times: np.ndarray, positions: np.ndarray, rows: int | None = None
                      ) -> Iterator[tuple[int, np.ndarray, int, np.ndarray]]:
    """:func:`finite_differences` of a long motion in blocks of about ``rows`` samples (default
    :data:`CHECK_CHUNK`): ``(v_start, v, a_start, a)``, the rows of the whole arrays from those
    indices on. Blocks overlap by two samples, so every divided difference is formed once, from the
    same numbers as on the whole array, and only a block is held at a time."""
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    rows = CHECK_CHUNK if rows is None else int(rows)
    for lo in range(0, max(t.size, 1), rows):
        a0 = max(0, lo - 2)
        v, a = finite_differences(t[a0:lo + rows], q[a0:lo + rows])
        # the block's first velocity was the previous block's last
        yield (lo - 1, v[1:], a0, a) if lo else (0, v, 0, a)


def verify_samples(
    times: np.ndarray,
    positions: np.ndarray,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> TimingCheck:
    """Check dense samples: divided-difference velocity/acceleration ratios and position limits.

    Velocities are first divided differences, accelerations twice the second
    divided differences (exact for piecewise-quadratic motion, and averages of
    the continuous values otherwise).
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    vmax = np.asarray(velocity_limits, dtype=float)
    amax = np.asarray(acceleration_limits, dtype=float)
    if t.size and np.any(np.diff(t) <= 0):
        raise TimingError("sample times must be strictly increasing")
    # in blocks (difference_blocks), so the check of a long motion holds a block at a time
    best = [0.0, 0.0]
    worst = [0, 0]
    K = t.size
    for _, v, _, a in difference_blocks(t, q, CHECK_CHUNK):
        for k, (d, lim) in enumerate(zip((v, a), (vmax, amax))):
            if not d.size:
                continue
            r = np.abs(d) / lim
            m = float(r.max())
            if m > best[k] or (math.isnan(m) and not math.isnan(best[k])):
                best[k], worst[k] = m, int(np.unravel_index(np.argmax(r), r.shape)[1])
    viol = 0.0
    for lo in range(0, K, CHECK_CHUNK):
        own = q[lo:lo + CHECK_CHUNK]
        if lower is not None:
            viol = max(viol, float(np.max(np.asarray(lower) - own, initial=0.0)))
        if upper is not None:
            viol = max(viol, float(np.max(own - np.asarray(upper), initial=0.0)))
    return TimingCheck(
        max_velocity_ratio=best[0],
        max_acceleration_ratio=best[1],
        position_violation=viol,
        worst_velocity_joint=worst[0],
        worst_acceleration_joint=worst[1],
        n_samples=int(K),
    )


#: Samples per chunk of the dense check (bounds its memory on long motions).
CHECK_CHUNK = 1 << 16


@dataclass(frozen=True)
class _Scan:
    check: TimingCheck
    sample_ratio: np.ndarray | None  # (K,) per sample max(|v|/vmax, sqrt(|a|/amax)), if asked
    outside: np.ndarray  # (n,) largest excursion outside [lower, upper] per joint column, rad


def _dense_scan(positions, duration: float, dt: float, vmax, amax, lower=None, upper=None, *,
                per_sample: bool = False) -> _Scan:
    """Divided-difference ratios of the uniform samples of ``positions(t) -> (K, n)``, chunked.

    Chunks overlap by two samples so every divided difference is formed exactly once
    from the same numbers as on the whole array.
    """
    t_all = dense_times(duration, dt)
    K = t_all.size
    vmax = np.asarray(vmax, dtype=float)
    amax = np.asarray(amax, dtype=float)
    vbest = abest = 0.0
    vj = aj = 0
    n = vmax.size
    outside = np.zeros(n)
    ratio = np.zeros(K) if per_sample else None
    lo = 0
    while lo < K:
        hi = min(K, lo + CHECK_CHUNK)
        a0 = max(0, lo - 2)
        t = t_all[a0:hi]
        q = positions(t)
        if lower is not None:
            outside = np.maximum(outside, np.max(np.asarray(lower) - q[lo - a0:], axis=0, initial=0.0))
        if upper is not None:
            outside = np.maximum(outside, np.max(q[lo - a0:] - np.asarray(upper), axis=0, initial=0.0))
        v, a = finite_differences(t, q)
        vr = np.abs(v) / vmax
        ar = np.abs(a) / amax
        # with two samples of overlap, the chunk's first velocity (pair lo-2, lo-1) was counted
        # by the previous chunk; its first acceleration (triple lo-2, lo-1, lo) is new
        vr_new = vr[1:] if lo else vr
        ar_new = ar
        if vr_new.size and vr_new.max() > vbest:
            vbest = float(vr_new.max())
            vj = int(np.unravel_index(np.argmax(vr_new), vr_new.shape)[1])
        if ar_new.size and ar_new.max() > abest:
            abest = float(ar_new.max())
            aj = int(np.unravel_index(np.argmax(ar_new), ar_new.shape)[1])
        if ratio is not None:
            rs = np.zeros(t.size)
            if vr.size:
                rv = vr.max(axis=1)
                rs[:-1] = np.maximum(rs[:-1], rv)
                rs[1:] = np.maximum(rs[1:], rv)
            if ar.size:
                rs[1:-1] = np.maximum(rs[1:-1], np.sqrt(ar.max(axis=1)))
            ratio[a0:hi] = np.maximum(ratio[a0:hi], rs)
        lo = hi
    viol = float(outside.max(initial=0.0))
    check = TimingCheck(vbest, abest, viol, vj, aj, int(K))
    return _Scan(check, ratio, outside)
