"""Velocity and acceleration peaks of quantised samples (robot readings, recorded gestures).

QTrobot reports its joints, and its recorder saves gesture points, to 0.1 deg
(:func:`reading_quantum_rad`, ``robots/qtrobot_urdf/readings.yaml``). Divided differences
of such samples carry the rounding: one 0.1 deg step at the recorder's 32.7 ms spacing is a
94 deg/s^2 second divided difference, so a still or slow recording would fail an
acceleration check on noise alone. A moving average would hide a genuine fast move by an
amount nobody bounds; instead:

:func:`peak_rates` returns the rates of the *gentlest motion consistent with the samples*:
among all sample sequences ``x`` with ``|x_k - y_k| <= quantum / 2`` (the values the
quantised samples ``y`` may have come from), the one whose peak |first divided difference|
is smallest, and separately the one whose peak |2x second divided difference| is smallest
(each a small linear programme per joint, solved with HiGHS). Guarantees, for samples ``y``
of any true sequence ``x*`` rounded to the quantum ``q`` (``|x* - y| <= q/2``):

* never above the truth: ``peak(estimate) <= peak(divided differences of x*)``, since ``x*``
  is one of the candidates;
* never below it by more than the quantum's worst effect on one stencil: for velocity
  ``2 q / min dt``, for acceleration ``4 q / min(dt_k dt_{k+1})`` (:func:`bias_bound`),
  since every candidate is within ``q`` of ``x*``. A move that stays fast over several
  samples is caught far more tightly: the candidates must stay within ``q`` of it over the
  whole move, so a sustained acceleration ``a`` over a span ``W`` keeps ``a - 16 q / W^2``.

Units: seconds and radians (any unit works if times, samples and quantum agree).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from retarget.robot import description_dir
from solvers.errors import DescriptionError

#: File of the robot description that holds the reading resolution.
READINGS_FILE = "readings.yaml"


@functools.lru_cache(maxsize=1)
def reading_quantum_rad() -> float:
    """Resolution of QTrobot's joint readings and recorded gesture points, radians (0.1 deg)."""
    import yaml


    path = description_dir() / READINGS_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        value = float(data["quantum_deg"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise DescriptionError(f"{path}: cannot read quantum_deg ({exc})") from exc
    if not (math.isfinite(value) and value > 0):
        raise DescriptionError(f"{path}: quantum_deg must be > 0, got {value}")
    return math.radians(value)


def _difference_matrices(times: np.ndarray):
    """Sparse first (``(N-1, N)``) and 2x second (``(N-2, N)``) divided-difference operators,
    the same stencils as :func:`solvers.timing.finite_differences`."""
    from scipy import sparse

    n = times.size
    dt = np.diff(times)
    rows = np.arange(n - 1)
    D1 = sparse.csr_matrix((np.r_[-1.0 / dt, 1.0 / dt], (np.r_[rows, rows], np.r_[rows, rows + 1])), shape=(n - 1, n))
    if n < 3:
        return D1, sparse.csr_matrix((0, n))
    d1, d2 = dt[:-1], dt[1:]
    span = d1 + d2
    r = np.arange(n - 2)
    vals = np.r_[2.0 / (span * d1), -2.0 / span * (1.0 / d1 + 1.0 / d2), 2.0 / (span * d2)]
    D2 = sparse.csr_matrix((vals, (np.r_[r, r, r], np.r_[r, r + 1, r + 2])), shape=(n - 2, n))
    return D1, D2


def _gentlest(D, y: np.ndarray, half: float) -> np.ndarray:
    """``D @ x`` for the ``x`` within ``half`` of ``y`` (every entry) that minimises ``max |D @ x|``.

    Linear programme in ``u = (x - y) / half`` in [-1, 1] and the peak ``s``:
    minimise ``s`` subject to ``-s <= D y + half D u <= s``.
    """
    from scipy import sparse
    from scipy.optimize import linprog

    m, n = D.shape
    Dy = D @ y
    if m == 0:
        return Dy
    # rows whose stencil cannot reach zero bound the peak from below; if none can, the peak is 0
    reach = half * np.asarray(abs(D).sum(axis=1)).ravel()
    if np.all(np.abs(Dy) <= reach):
        lower = 0.0
    else:
        lower = float(np.max(np.abs(Dy) - reach))
    ones = sparse.csr_matrix(np.ones((m, 1)))
    hD = half * D
    A = sparse.vstack([sparse.hstack([hD, -ones]), sparse.hstack([-hD, -ones])]).tocsr()
    b = np.r_[-Dy, Dy]
    c = np.r_[np.zeros(n), 1.0]
    bounds = [(-1.0, 1.0)] * n + [(max(lower, 0.0), None)]
    res = linprog(c, A_ub=A, b_ub=b, bounds=bounds, method="highs")
    if res.status != 0:  # cannot happen for a bounded feasible LP; fall back to the samples as they are
        return Dy
    u = np.clip(res.x[:n], -1.0, 1.0)
    return Dy + hD @ u


def peak_rates(times: np.ndarray, positions: np.ndarray, quantum: float, *, velocity: bool = True,
               acceleration: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Velocity ``(N-1, J)`` and acceleration ``(N-2, J)`` of the gentlest motions within half a
    ``quantum`` of the samples (see the module docstring), in the shapes and stencils of
    :func:`solvers.timing.finite_differences` (first and 2x second divided differences).

    Args:
        times: ``(N,)`` strictly increasing sample times, s.
        positions: ``(N, J)`` samples (``(N,)`` for one joint), radians.
        quantum: the samples' resolution (same unit as ``positions``); 0 = exact samples.
        velocity, acceleration: False returns that kind's plain divided differences (never
            lower than the gentlest motion's), skipping its linear programmes.
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    one = q.ndim == 1
    Q = q[:, None] if one else q
    if t.ndim != 1 or Q.shape[0] != t.size:
        raise ValueError(f"times {t.shape} and positions {q.shape} disagree")
    if t.size >= 2 and np.any(np.diff(t) <= 0):
        raise ValueError("times must increase strictly")
    if not (quantum >= 0 and math.isfinite(quantum)):
        raise ValueError(f"quantum must be a finite number >= 0, got {quantum}")
    n, J = Q.shape
    if n < 2:
        return np.zeros((0, J)), np.zeros((0, J))
    D1, D2 = _difference_matrices(t)
    half = 0.5 * float(quantum)
    if half == 0.0:
        v, a = D1 @ Q, D2 @ Q
    else:
        v = np.column_stack([_gentlest(D1, Q[:, j], half) for j in range(J)]) if velocity else D1 @ Q
        if n < 3:
            a = np.zeros((0, J))
        else:
            a = np.column_stack([_gentlest(D2, Q[:, j], half) for j in range(J)]) if acceleration else D2 @ Q
    return (v[:, 0], a[:, 0]) if one else (v, a)


def bias_bound(times: np.ndarray, quantum: float) -> tuple[float, float]:
    """Largest amounts (velocity, acceleration) by which :func:`peak_rates`' peaks can lie below
    the peaks of the true samples that rounded to the given ones: ``2 q / min dt`` and
    ``4 q / min(dt_k dt_{k+1})`` (every candidate is within ``q`` of the truth, and a stencil
    moves by at most ``q`` times its absolute weights)."""
    dt = np.diff(np.asarray(times, dtype=float))
    bv = 2.0 * quantum / float(dt.min()) if dt.size else 0.0
    ba = 4.0 * quantum / float((dt[:-1] * dt[1:]).min()) if dt.size >= 2 else 0.0
    return bv, ba


__all__ = ["bias_bound", "peak_rates", "reading_quantum_rad"]
