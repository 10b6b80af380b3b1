"""Collision-checked playback of a timed motion.

The motion is sampled at a step of at most ``max_step_s`` (5 ms by default;
timed motions are stored at 5 ms, positions linear between samples) and every
sample is checked against the collision model (``solvers.collision``). A
*collision* is a pair distance <= 0; a *margin violation* is a clearance
(distance - margin) < 0. The first contact, its pair, and the clearance curve
(smallest clearance over all pairs per sample) are reported.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from retarget.motion.path import JointPath
from retarget.robot import clearance_engine


#: Samples evaluated at once by the batch clearance (bounds memory: ~P x 8 floats per sample
#: per intermediate array, a few MB per chunk for QTrobot's 28 pairs).
CHUNK_SAMPLES = 4096


@dataclass(frozen=True)
class PlaybackReport:
    """Clearance of a motion along time.

    Attributes:
        times: ``(K,)`` sample times, s.
        clearance_m: ``(K,)`` smallest clearance (distance - margin) over all pairs, m.
        distance_m: ``(K,)`` smallest distance over all pairs (no margin), m.
        worst_pair_index: ``(K,)`` per sample, the index into ``pair_names`` of ``clearance_m``.
        pair_names: the collision pairs ``(a, b)`` checked.
        collision_samples: samples with a distance <= 0.
        margin_violation_samples: samples with a clearance < 0.
        first_contact_time_s / first_contact_pair: first sample with a distance <= 0 (None if none).
        min_clearance_m / min_clearance_time_s / min_clearance_pair: the worst sample.
        max_step_s: largest time step actually checked.
    """

    times: np.ndarray
    clearance_m: np.ndarray
    distance_m: np.ndarray
    worst_pair_index: np.ndarray
    pair_names: tuple[tuple[str, str], ...]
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

    @property
    def worst_pair(self) -> tuple[tuple[str, str], ...]:
        """Per sample, the pair ``(a, b)`` of ``clearance_m``."""
        return tuple(self.pair_names[int(i)] for i in self.worst_pair_index)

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
    gaps = np.diff(t)
    k = np.maximum(1, np.ceil(gaps / max_step_s - 1e-9).astype(int))
    if np.all(k == 1):
        return t.copy()
    seg = np.repeat(np.arange(gaps.size), k)
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    return np.concatenate([t[seg] + frac * gaps[seg], t[-1:]])


def _sample_distances(collision_model: Any, Q: np.ndarray):
    """``(K, P)`` distances and ``(P,)`` margins, one ``distances(q)`` call per sample (stand-ins)."""
    rows, pairs = [], None
    for q in Q:
        ds = collision_model.distances(q)
        pairs = pairs or [pd.pair for pd in ds]
        rows.append([pd.distance for pd in ds])
    margins = np.array([float(p.margin) for p in pairs or ()])
    return np.array(rows).reshape(Q.shape[0], -1), margins, tuple((p.a, p.b) for p in pairs or ())


def _interp_rows(times: np.ndarray, m: JointPath) -> np.ndarray:
    if m.n_frames < 2:
        return np.repeat(m.positions[:1], times.size, axis=0)
    i = np.clip(np.searchsorted(m.times, times, side="right") - 1, 0, m.n_frames - 2)
    t0, t1 = m.times[i], m.times[i + 1]
    w = np.clip((times - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)[:, None]
    return (1.0 - w) * m.positions[i] + w * m.positions[i + 1]


def check_playback(motion: JointPath, collision_model: Any, *, max_step_s: float = 0.005,
                   joint_names: tuple[str, ...] | None = None, progress: Any = None) -> PlaybackReport:
    """Check every sample (step <= ``max_step_s``) of ``motion`` against ``collision_model``.

    A real :class:`solvers.collision.CollisionModel` is evaluated in whole chunks of
    :data:`CHUNK_SAMPLES` samples (:meth:`solvers.clearance.BatchClearance.pair_distances`:
    closed form for sphere/capsule pairs, FCL only for other shapes), so memory stays bounded
    on long motions; any other object answering ``distances(q)`` is asked sample by sample.

    Args:
        motion: timed (or untimed: then its frames are checked at their times).
        collision_model: a ``solvers.collision.CollisionModel`` (``distances(q)``), joints in
            ``joint_names`` order (default: the model's ``joint_names`` if it has them, else
            the motion's order).
        progress: optional callable ``(samples_done)`` called after each chunk (progress bars).
    """
    if max_step_s <= 0:
        raise ValueError("max_step_s must be > 0")
    names = tuple(joint_names or getattr(getattr(collision_model, "model", None), "joint_names", ()) or
                  motion.joint_names)
    m = motion.reordered(names) if tuple(motion.joint_names) != names else motion
    times = playback_times(m, max_step_s)
    batch = clearance_engine(collision_model, names)
    clear = np.empty(times.size)
    dist = np.empty(times.size)
    worst = np.empty(times.size, dtype=np.int64)
    nearest = np.empty(times.size, dtype=np.int64)
    pair_names: tuple[tuple[str, str], ...] = ()
    for lo in range(0, times.size, CHUNK_SAMPLES):
        Q = _interp_rows(times[lo:lo + CHUNK_SAMPLES], m)
        if batch is not None:
            D, margins = batch.pair_distances(Q), batch.margins
            pair_names = tuple((p.a, p.b) for p in batch.pairs)
        else:
            D, margins, pair_names = _sample_distances(collision_model, Q)
        C = D - margins
        worst[lo:lo + Q.shape[0]] = np.argmin(C, axis=1)
        nearest[lo:lo + Q.shape[0]] = np.argmin(D, axis=1)
        clear[lo:lo + Q.shape[0]] = np.min(C, axis=1)
        dist[lo:lo + Q.shape[0]] = np.min(D, axis=1)
        if progress is not None:
            progress(Q.shape[0])
    return _report(times, clear, dist, worst, nearest, pair_names)


def _report(times: np.ndarray, clear: np.ndarray, dist: np.ndarray, worst: np.ndarray, nearest: np.ndarray,
            pair_names: tuple[tuple[str, str], ...]) -> PlaybackReport:
    hit = dist <= 0.0
    first = int(np.argmax(hit)) if hit.any() else None
    w = int(np.argmin(clear))
    return PlaybackReport(
        times=times, clearance_m=clear, distance_m=dist, worst_pair_index=worst, pair_names=pair_names,
        collision_samples=int(np.count_nonzero(hit)),
        margin_violation_samples=int(np.count_nonzero(clear < 0.0)),
        first_contact_time_s=None if first is None else float(times[first]),
        first_contact_pair=None if first is None else pair_names[int(nearest[first])],
        min_clearance_m=float(clear[w]), min_clearance_time_s=float(times[w]),
        min_clearance_pair=pair_names[int(worst[w])],
        max_step_s=float(np.max(np.diff(times))) if times.size > 1 else 0.0,
    )


def join_reports(reports: list[PlaybackReport], offsets_s: list[float]) -> PlaybackReport:
    """One report for motions played one after another: ``reports[i]`` shifted by ``offsets_s[i]``.

    The parts of a bracketed motion meet at a shared sample (the last of one is the first
    of the next), which is kept once, so no sample is checked twice to build this report.
    """
    if len(reports) != len(offsets_s) or not reports:
        raise ValueError("need one offset per report")
    names = reports[0].pair_names
    keep = [np.ones(r.times.size, bool) for r in reports]
    for k in range(1, len(reports)):
        keep[k][0] = False if reports[k].times.size > 1 else keep[k][0]
    cat = lambda f: np.concatenate([f(r)[m] for r, m in zip(reports, keep)])  # noqa: E731
    times = np.concatenate([r.times[m] + o for r, m, o in zip(reports, keep, offsets_s)])
    remap = [np.array([names.index(p) for p in r.pair_names], dtype=np.int64) if r.pair_names != names
             else np.arange(len(names)) for r in reports]
    worst = np.concatenate([rm[r.worst_pair_index][m] for r, m, rm in zip(reports, keep, remap)])
    dist = cat(lambda r: r.distance_m)
    # the nearest pair is only needed at the first contact: take it from that part's report
    nearest = worst.copy()
    hit = dist <= 0.0
    if hit.any():
        k = int(np.argmax(hit))
        t = times[k]
        for r, o in zip(reports, offsets_s):
            if r.first_contact_pair is not None and abs(r.first_contact_time_s + o - t) < 1e-9:
                nearest[k] = names.index(r.first_contact_pair)
                break
    out = _report(times, cat(lambda r: r.clearance_m), dist, worst, nearest, names)
    steps = [r.max_step_s for r in reports]
    return dataclasses.replace(out, max_step_s=max(steps + [out.max_step_s]))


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
    ax.plot(report.times, 1000 * report.clearance_m, lw=1, label="clearance (distance - margin)")
    ax.plot(report.times, 1000 * report.distance_m, lw=0.8, alpha=0.6, label="distance")
    ax.axhline(0.0, color="k", lw=0.5)
    if report.first_contact_time_s is not None:
        ax.axvline(report.first_contact_time_s, color="r", ls="--",
                   label=f"first contact {report.first_contact_pair}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mm")
    ax.set_title(title or f"min clearance {1000 * report.min_clearance_m:.0f} mm ({report.min_clearance_pair})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
