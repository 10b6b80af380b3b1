"""Collision-checked playback of a timed motion.

The motion is sampled at a step of at most ``max_step_s`` (5 ms by default;
timed motions are stored at 5 ms, positions linear between samples) and every
sample is checked against the collision model (``solvers.collision``). A
*collision* is a pair distance <= 0; a *margin violation* is a clearance
(distance - margin) < 0. The first contact, its pair, and the clearance curve
(smallest clearance over all pairs per sample) are reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from retarget.motion import JointPath


@dataclass(frozen=True)
class PlaybackReport:
    """Clearance of a motion along time.

    Attributes:
        times: ``(K,)`` sample times, s.
        clearance_m: ``(K,)`` smallest clearance (distance - margin) over all pairs, m.
        distance_m: ``(K,)`` smallest distance over all pairs (no margin), m.
        worst_pair: per sample, the pair ``(a, b)`` of ``clearance_m``.
        collision_samples: samples with a distance <= 0.
        margin_violation_samples: samples with a clearance < 0.
        first_contact_time_s / first_contact_pair: first sample with a distance <= 0 (None if none).
        min_clearance_m / min_clearance_time_s / min_clearance_pair: the worst sample.
        max_step_s: largest time step actually checked.
    """

    times: np.ndarray
    clearance_m: np.ndarray
    distance_m: np.ndarray
    worst_pair: tuple[tuple[str, str], ...]
    collision_samples: int
    margin_violation_samples: int
    first_contact_time_s: float | None
    first_contact_pair: tuple[str, str] | None
    min_clearance_m: float
    min_clearance_time_s: float
    min_clearance_pair: tuple[str, str]
    max_step_s: float

    @property
    def collides(self) -> bool:
        return self.collision_samples > 0

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts (no curves)."""
        return {
            "collision_samples": self.collision_samples,
            "margin_violation_samples": self.margin_violation_samples,
            "first_contact_time_s": self.first_contact_time_s,
            "first_contact_pair": None if self.first_contact_pair is None else list(self.first_contact_pair),
            "min_clearance_m": self.min_clearance_m,
            "min_clearance_time_s": self.min_clearance_time_s,
            "min_clearance_pair": list(self.min_clearance_pair),
            "samples_checked": int(self.times.size),
            "max_step_s": self.max_step_s,
        }


def playback_times(motion: JointPath, max_step_s: float = 0.005) -> np.ndarray:
    """The motion's own sample times, with extra points wherever a gap exceeds ``max_step_s``."""
    t = motion.times
    if t.size < 2:
        return t.copy()
    pieces = []
    for a, b in zip(t[:-1], t[1:]):
        k = max(1, int(math.ceil((b - a) / max_step_s - 1e-9)))
        pieces.append(np.linspace(a, b, k + 1)[:-1])
    pieces.append(t[-1:])
    return np.concatenate(pieces)


def check_playback(motion: JointPath, collision_model: Any, *, max_step_s: float = 0.005,
                   joint_names: tuple[str, ...] | None = None) -> PlaybackReport:
    """Check every sample (step <= ``max_step_s``) of ``motion`` against ``collision_model``.

    Args:
        motion: timed (or untimed: then its frames are checked at their times).
        collision_model: a ``solvers.collision.CollisionModel`` (``distances(q)``), joints in
            ``joint_names`` order (default: the model's ``joint_names`` if it has them, else
            the motion's order).
    """
    if max_step_s <= 0:
        raise ValueError("max_step_s must be > 0")
    names = joint_names or tuple(getattr(getattr(collision_model, "model", None), "joint_names", ()) or
                                 motion.joint_names)
    m = motion.reordered(names) if tuple(motion.joint_names) != tuple(names) else motion
    times = playback_times(m, max_step_s)
    q = np.column_stack([np.interp(times, m.times, m.positions[:, j]) for j in range(len(names))]) \
        if m.n_frames > 1 else m.positions.copy()
    clear = np.empty(times.size)
    dist = np.empty(times.size)
    pairs: list[tuple[str, str]] = []
    first_t = first_pair = None
    for k in range(times.size):
        ds = collision_model.distances(q[k])
        c = [pd.distance - pd.pair.margin for pd in ds]
        i = int(np.argmin(c))
        clear[k] = c[i]
        dist[k] = min(pd.distance for pd in ds)
        pairs.append((ds[i].pair.a, ds[i].pair.b))
        if first_t is None and dist[k] <= 0.0:
            hit = min(ds, key=lambda pd: pd.distance)
            first_t, first_pair = float(times[k]), (hit.pair.a, hit.pair.b)
    w = int(np.argmin(clear))
    return PlaybackReport(
        times=times, clearance_m=clear, distance_m=dist, worst_pair=tuple(pairs),
        collision_samples=int(np.count_nonzero(dist <= 0.0)),
        margin_violation_samples=int(np.count_nonzero(clear < 0.0)),
        first_contact_time_s=first_t, first_contact_pair=first_pair,
        min_clearance_m=float(clear[w]), min_clearance_time_s=float(times[w]), min_clearance_pair=pairs[w],
        max_step_s=float(np.max(np.diff(times))) if times.size > 1 else 0.0,
    )


def with_playback_check(motion: JointPath, collision_model: Any, **kwargs: Any) -> tuple[JointPath, PlaybackReport]:
    """The motion with ``diagnostics["playback"]`` set from :func:`check_playback` (exports read it)."""
    rep = check_playback(motion, collision_model, **kwargs)
    return motion.replace(diagnostics={**motion.diagnostics, "playback": rep.summary()}), rep


def plot_clearance(report: PlaybackReport, path: str | Path, *, title: str = "") -> Path:
    """PNG of the clearance curve with the first contact marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(report.times, 100 * report.clearance_m, lw=1, label="clearance (distance - margin)")
    ax.plot(report.times, 100 * report.distance_m, lw=0.8, alpha=0.6, label="distance")
    ax.axhline(0.0, color="k", lw=0.5)
    if report.first_contact_time_s is not None:
        ax.axvline(report.first_contact_time_s, color="r", ls="--",
                   label=f"first contact {report.first_contact_pair}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("cm")
    ax.set_title(title or f"min clearance {100 * report.min_clearance_m:.1f} cm ({report.min_clearance_pair})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
