"""Causal smoothing of streamed skeleton positions (live teaching).

RGB-D trackers jitter by centimetres from frame to frame. Retargeted frame by
frame, that jitter becomes joint steps far beyond the servo velocity limits,
which the command guard then clips. :class:`OneEuroFilter` removes it before
retargeting, using only past frames, so it can run on a live stream.

The One Euro filter (Casiez, Roussel and Vogel, CHI 2012) is a first-order
low-pass filter whose cutoff rises with speed: at rest a low cutoff removes
jitter, while a fast movement raises the cutoff, which keeps the lag short.
Here the speed is that of the whole joint (the norm of its filtered 3-D
velocity), so all three coordinates of a joint share one cutoff, and the
filtered point does not bend towards an axis.

Positions are metres, times seconds, cutoffs Hz.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from retarget.errors import InputError


@dataclass(frozen=True)
class OneEuroParams:
    """Parameters of :class:`OneEuroFilter`.

    Attributes:
        min_cutoff_hz: cutoff of a joint at rest, Hz. Lower: less jitter, more lag when slow.
        beta_per_m: how fast the cutoff rises with the joint's speed, Hz per (m/s)
            (i.e. 1/m): ``cutoff = min_cutoff_hz + beta_per_m * speed``. Higher: less lag
            when fast.
        derivative_cutoff_hz: cutoff of the low-pass on the speed estimate itself, Hz.
        max_gap_s: a joint missing for longer than this, or a time gap longer than this,
            restarts the filter on that joint from the raw value (no smoothing across a gap).

    The defaults were chosen on the bundled Kinect v2 wave (``Ges01_wavehand.csv``,
    30 Hz, linear mapping): they halve the 90th percentile of the joint speeds
    of the resting joints (jitter), and the retargeted joints lag by about 25 ms
    (see ``benchmarks/live_latency.py``). With ``beta_per_m = 0`` the filter is
    a plain first-order low-pass: a ramp lags by ``1 / (2 pi min_cutoff_hz)``
    (0.16 s at 1 Hz).
    """

    min_cutoff_hz: float = 1.0
    beta_per_m: float = 2.0
    derivative_cutoff_hz: float = 1.0
    max_gap_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "derivative_cutoff_hz", "max_gap_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"OneEuroParams.{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.beta_per_m) and self.beta_per_m >= 0):
            raise InputError(f"OneEuroParams.beta_per_m must be >= 0, got {self.beta_per_m!r}")


def smoothing_factor(cutoff_hz: np.ndarray | float, dt: float) -> np.ndarray:
    """Weight of the new sample in a first-order low-pass at ``cutoff_hz`` after ``dt`` seconds."""
    tau = 1.0 / (2.0 * math.pi * np.asarray(cutoff_hz, dtype=float))
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """Causal One Euro filter over ``(joints, 3)`` frames; NaN rows are missing joints.

    Call it once per frame, in time order, with the frame's time in seconds. It
    returns the filtered frame: same shape, NaN where the input is NaN. A frame
    with a time at or before the previous one changes nothing: each valid joint
    gets its last filtered position (its raw value if it has none).

    Args:
        params: see :class:`OneEuroParams`.
    """

    def __init__(self, params: OneEuroParams | None = None) -> None:
        self.params = params or OneEuroParams()
        self.reset()

    def reset(self) -> None:
        """Forget the past; the next frame passes through unchanged."""
        self._x: np.ndarray | None = None  # (J, 3) filtered positions
        self._dx: np.ndarray | None = None  # (J, 3) filtered velocities, m/s
        self._seen: np.ndarray | None = None  # (J,) time each joint was last valid, s
        self._t: float | None = None

    def __call__(self, positions: np.ndarray, t: float) -> np.ndarray:
        x = np.asarray(positions, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3:
            raise InputError(f"skeleton frame must be (joints, 3), got shape {x.shape}")
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"skeleton frame time must be finite, got {t!r}")
        valid = np.isfinite(x).all(axis=1)
        if self._x is None or self._x.shape != x.shape:
            self._x = np.where(valid[:, None], x, np.nan)
            self._dx = np.zeros_like(x)
            self._seen = np.where(valid, t, -np.inf)
            self._t = t
            return self._x.copy()
        assert self._dx is not None and self._seen is not None and self._t is not None
        dt = t - self._t
        if dt <= 0.0:
            return np.where(valid[:, None], np.where(np.isfinite(self._x), self._x, x), np.nan)
        p = self.params
        fresh = valid & ((t - self._seen > p.max_gap_s) | ~np.isfinite(self._x).all(axis=1))
        keep = valid & ~fresh
        dx = np.zeros_like(x)
        # Velocity since the last frame; a joint that was missing since then uses its last valid time.
        since = np.where(keep, t - self._seen, 1.0)
        dx[keep] = (x[keep] - self._x[keep]) / since[keep, None]
        a_d = smoothing_factor(p.derivative_cutoff_hz, dt)
        dx_hat = self._dx + a_d * (dx - self._dx)
        speed = np.linalg.norm(dx_hat, axis=1)
        a = smoothing_factor(p.min_cutoff_hz + p.beta_per_m * speed, dt)[:, None]
        out = self._x.copy()
        out[keep] = self._x[keep] + a[keep] * (x[keep] - self._x[keep])
        out[fresh] = x[fresh]
        self._dx = np.where(keep[:, None], dx_hat, np.where(fresh[:, None], 0.0, self._dx))
        self._x = out
        self._seen = np.where(valid, t, self._seen)
        self._t = t
        return np.where(valid[:, None], out, np.nan)

    def run(self, frames: np.ndarray, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Filter a whole recording ``(frames, joints, 3)`` causally (from a reset state)."""
        frames = np.asarray(frames, dtype=float)
        times = np.asarray(times, dtype=float)
        if frames.ndim != 3 or len(frames) != len(times):
            raise InputError(f"need (frames, joints, 3) positions and one time per frame, got {frames.shape} "
                             f"and {times.shape}")
        self.reset()
        return np.stack([self(f, t) for f, t in zip(frames, times)]) if len(frames) else frames.copy()
