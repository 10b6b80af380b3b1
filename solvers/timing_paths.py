"""Geometric paths through waypoints for timing: natural cubic spline, PCHIP, and mixed.

Each follows toppra's ``AbstractGeometricPath`` protocol (``__call__(s, order)``, ``dof``,
``path_interval``); :func:`cubic_range` gives the exact range of a piecewise cubic, so a
spline that would leave the position limits is detected without sampling.
"""

from __future__ import annotations

import numpy as np

from solvers.timing_check import POSITION_TOLERANCE

class ShapePreservingPath:
    """PCHIP through ``(s_i, q_i)``; the geometric path TOPPRA sees (its
    ``AbstractGeometricPath`` protocol: ``__call__(s, order)``, ``dof``, ``path_interval``)."""

    def __init__(self, s: np.ndarray, q: np.ndarray) -> None:
        from scipy.interpolate import PchipInterpolator

        self.s = np.asarray(s, dtype=float)
        self.q = np.asarray(q, dtype=float)
        self._pp = [PchipInterpolator(self.s, self.q, axis=0)]
        self._pp += [self._pp[0].derivative(1), self._pp[0].derivative(2)]

    def __call__(self, ss: float | np.ndarray, order: int = 0) -> np.ndarray:
        return self._pp[order](np.clip(ss, self.s[0], self.s[-1]))

    def eval(self, ss):  # noqa: D102 - toppra protocol
        return self(ss, 0)

    def evald(self, ss):  # noqa: D102
        return self(ss, 1)

    def evaldd(self, ss):  # noqa: D102
        return self(ss, 2)

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.s[0], self.s[-1]])

    @property
    def waypoints(self):
        return self.s, self.q

    def value_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``(min, max)`` per joint over the whole path (see :func:`cubic_range`)."""
        pp = self._pp[0]
        return cubic_range(pp.x, pp.c.reshape(4, pp.c.shape[1], -1))


class SplinePath(ShapePreservingPath):
    """Natural cubic spline through ``(s_i, q_i)`` (C2): continuous path acceleration, so
    TOPPRA's gridpoint constraints bound it between gridpoints too. May overshoot
    the waypoints slightly (about 1 mrad on noisy recordings)."""

    def __init__(self, s: np.ndarray, q: np.ndarray) -> None:
        from scipy.interpolate import CubicSpline

        self.s = np.asarray(s, dtype=float)
        self.q = np.asarray(q, dtype=float)
        spline = CubicSpline(self.s, self.q, axis=0, bc_type="natural")
        self._pp = [spline, spline.derivative(1), spline.derivative(2)]


class MixedPath(ShapePreservingPath):
    """The natural spline for most joints, PCHIP for the joints in ``pchip_columns``
    (those whose spline would leave the position limits)."""

    def __init__(self, s: np.ndarray, q: np.ndarray, pchip_columns: np.ndarray) -> None:
        self.s = np.asarray(s, dtype=float)
        self.q = np.asarray(q, dtype=float)
        self.mask = np.asarray(pchip_columns, dtype=bool)
        self._spline = SplinePath(s, q)
        self._pchip = ShapePreservingPath(s, q[:, self.mask])

    def __call__(self, ss: float | np.ndarray, order: int = 0) -> np.ndarray:
        out = np.array(self._spline(ss, order), copy=True)
        out[..., self.mask] = self._pchip(ss, order)
        return out

    def value_range(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self._spline.value_range()
        lo[self.mask], hi[self.mask] = self._pchip.value_range()
        return lo, hi


def cubic_range(x: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact smallest and largest value, per column, of a piecewise cubic.

    Args:
        x: ``(m+1,)`` breakpoints.
        c: ``(4, m, n)`` coefficients in scipy's ``PPoly`` layout: on segment ``i``,
            ``sum_k c[k, i] (s - x[i])^(3-k)``.

    Each segment's extremes are at its ends or at the real roots of the
    derivative inside it, so this sees excursions of any width (a sampled check
    misses those in short segments, where a path that nearly stops puts them).
    """
    h = np.diff(np.asarray(x, dtype=float))[:, None]
    a, b, cc, d = (np.asarray(c[k], dtype=float) for k in range(4))
    cands = [d, ((a * h + b) * h + cc) * h + d]
    # roots of 3a t^2 + 2b t + cc, with a linear fallback where the cubic term vanishes
    disc = b * b - 3.0 * a * cc
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        cubic = np.abs(a) > 1e-300
        roots = [np.where(cubic, (-b + root) / (3.0 * a), -cc / (2.0 * b)),
                 np.where(cubic, (-b - root) / (3.0 * a), np.nan)]
    for t in roots:
        ok = np.isfinite(t) & (t > 0.0) & (t < h) & (disc >= 0.0)
        t = np.where(ok, t, 0.0)
        cands.append(np.where(ok, ((a * t + b) * t + cc) * t + d, d))
    stack = np.stack(cands)
    return stack.min(axis=(0, 1)), stack.max(axis=(0, 1))


def _columns_leaving_limits(path: ShapePreservingPath, lower, upper) -> np.ndarray:
    """Joint columns whose interpolant leaves ``[lower, upper]`` anywhere (exact, not sampled)."""
    if lower is None or upper is None:
        return np.zeros(path.dof, dtype=bool)
    lo, hi = path.value_range()
    return (lo < np.asarray(lower) - POSITION_TOLERANCE) | (hi > np.asarray(upper) + POSITION_TOLERANCE)
