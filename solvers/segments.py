"""Closest points of segments and exact capsule distances, vectorised (NumPy) and symbolic.

A capsule is a core segment plus a radius (a sphere: a point core), so the distance of two
capsules is the distance of their cores minus both radii: one closest-point computation
gives every pair's distance, witness points and normal, separated or penetrating.
:func:`segment_parameters` is written once over an operations namespace, so the same
formulas serve arrays (:func:`closest_points_batch`, :func:`capsule_contacts`) and CasADi
expressions (:class:`CasadiOps`, used by ``BatchClearance.symbolic_distances``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


def segment_closest_points(
    a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments [a0, a1] and [b0, b1] (degenerate segments = points).

    One pair of segments; :func:`closest_points_batch` is the same computation (it is
    called here) for arrays of segments.
    """
    ca, cb = closest_points_batch(*(np.asarray(x, dtype=float)[None] for x in (a0, a1, b0, b1)))
    return ca[0], cb[0]


#: Squared segment length (m²) below which a segment is treated as (nearly) a point.
DEGENERATE_M2 = 1e-12


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, y)


def _clip01(x: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(x, 0.0), 1.0)


def _point_on_segment(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """Point of segment [s0, s1] closest to ``p`` (arrays ``(..., 3)``)."""
    d = s1 - s0
    e = np.sum(d * d, axis=-1)
    ok = e > 1e-300
    t = np.where(ok, np.clip(np.sum((p - s0) * d, axis=-1) / np.where(ok, e, 1.0), 0.0, 1.0), 0.0)
    return s0 + t[..., None] * d


class _NumpyOps:
    """Array operations of :func:`segment_parameters` for NumPy arrays ``(..., 3)``."""

    where = staticmethod(np.where)
    logical_not = staticmethod(np.logical_not)
    logical_or = staticmethod(np.logical_or)
    dot = staticmethod(_dot)
    clip01 = staticmethod(_clip01)


class CasadiOps:
    """The same operations on CasADi expressions (3-vectors), for symbolic distances."""

    def __init__(self) -> None:
        import casadi as ca

        self.where = ca.if_else
        self.logical_not = ca.logic_not
        self.logical_or = ca.logic_or
        self.dot = ca.dot
        self.clip01 = lambda x: ca.fmin(ca.fmax(x, 0.0), 1.0)


def segment_parameters(d1: Any, d2: Any, r: Any, ops: Any = _NumpyOps) -> tuple[Any, Any]:
    """Fractions ``(s, t)`` of the closest points ``a0 + s·d1`` and ``b0 + t·d2`` of two segments.

    ``d1 = a1 − a0``, ``d2 = b1 − b0``, ``r = a0 − b0``. The clamped parametric method (Ericson,
    *Real-Time Collision Detection*, §5.1.9), with the point branches (a segment shorter than
    √:data:`DEGENERATE_M2` is a point). Written once over ``ops`` (:class:`_NumpyOps` for
    arrays, :class:`CasadiOps` for symbolic expressions), so the numeric distances and the
    compiled ones are the same formulas.
    """
    a, e, b = ops.dot(d1, d1), ops.dot(d2, d2), ops.dot(d1, d2)
    c, f = ops.dot(d1, r), ops.dot(d2, r)
    denom = a * e - b * b
    eps = DEGENERATE_M2
    a_ok, e_ok = a > eps, e > eps
    safe_a = ops.where(a_ok, a, 1.0)
    safe_e = ops.where(e_ok, e, 1.0)
    general = denom > eps * eps
    s = ops.where(general, ops.clip01((b * f - c * e) / ops.where(general, denom, 1.0)), 0.0)
    t = (b * s + f) / safe_e
    s = ops.where(t < 0.0, ops.clip01(-c / safe_a), ops.where(t > 1.0, ops.clip01((b - c) / safe_a), s))
    t = ops.clip01(t)
    # points (spheres) and near-points
    s = ops.where(a_ok, s, 0.0)
    t = ops.where(a_ok, t, ops.clip01(f / safe_e))
    t = ops.where(e_ok, t, 0.0)
    s = ops.where(ops.logical_or(e_ok, ops.logical_not(a_ok)), s, ops.clip01(-c / safe_a))
    return s, t


def closest_points_batch(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments ``[a0, a1]`` and ``[b0, b1]``, arrays ``(..., 3)``, vectorised.

    :func:`segment_parameters` (the clamped parametric method). Where a segment is (nearly)
    but not exactly a point its parametric system is ill-conditioned, so there the best of
    that answer and the four endpoint-to-segment answers is taken (the minimum of a convex
    distance over a segment shorter than 1e-6 m is within round-off of them).
    """
    if np.ndim(a0) == np.ndim(a1) == np.ndim(b0) == np.ndim(b1) == 1:
        ca, cb = closest_points_batch(*(np.asarray(x, dtype=float)[None] for x in (a0, a1, b0, b1)))
        return ca[0], cb[0]
    a0, a1, b0, b1 = np.broadcast_arrays(a0, a1, b0, b1)
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    s, t = segment_parameters(d1, d2, r)
    ca, cb = a0 + s[..., None] * d1, b0 + t[..., None] * d2
    a, e = _dot(d1, d1), _dot(d2, d2)
    # exact points (spheres: a == 0) are answered exactly above; only tiny non-zero segments
    # are at risk
    degenerate = ((a > 0) & (a <= DEGENERATE_M2)) | ((e > 0) & (e <= DEGENERATE_M2))
    if np.any(degenerate):
        idx = np.nonzero(degenerate)
        A0, A1, B0, B1 = (x[idx] for x in (a0, a1, b0, b1))
        pa, pb = ca[idx], cb[idx]
        best = np.sum((pb - pa) ** 2, axis=-1)
        for xa, xb in ((A0, _point_on_segment(A0, B0, B1)), (A1, _point_on_segment(A1, B0, B1)),
                       (_point_on_segment(B0, A0, A1), B0), (_point_on_segment(B1, A0, A1), B1)):
            dist = np.sum((xb - xa) ** 2, axis=-1)
            better = dist < best
            pa = np.where(better[:, None], xa, pa)
            pb = np.where(better[:, None], xb, pb)
            best = np.where(better, dist, best)
        ca, cb = ca.copy(), cb.copy()
        ca[idx], cb[idx] = pa, pb
    return ca, cb


class CapsuleContacts(NamedTuple):
    """Closed-form contact of sphere/capsule pairs (arrays over any leading shape).

    Attributes:
        distance: signed distance, metres (negative = penetration depth; exact both ways).
        point_a, point_b: witness points on the surfaces of a and b (world frame, metres).
        normal: unit vector along which moving b away from a increases the distance.
        crossing: True where the two core segments meet (no unique normal: the common
            perpendicular of the cores is used, else the centre line, else +z).
    """

    distance: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    crossing: np.ndarray


def _unit_or(v: np.ndarray, fallback: np.ndarray, tiny: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    ok = n > tiny
    return np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], fallback), ok


def capsule_contacts(a0: np.ndarray, a1: np.ndarray, ra: np.ndarray, b0: np.ndarray, b1: np.ndarray,
                     rb: np.ndarray) -> CapsuleContacts:
    """Exact signed distances of capsules (core segment + radius; a sphere is a point core).

    Args:
        a0, a1, b0, b1: ``(..., 3)`` core segment ends, world frame, metres.
        ra, rb: radii ``(...)`` (broadcast), metres.

    The distance of two capsules is the distance of their cores minus both radii, so one
    vectorised closest-point computation gives every pair's distance, witness points and
    normal, separated or penetrating: the same numbers as FCL for separated pairs (see
    tests/test_collision.py), and the exact depth where FCL's signed query is approximate.
    """
    ca, cb = closest_points_batch(a0, a1, b0, b1)
    gap = cb - ca
    length = np.linalg.norm(gap, axis=-1)
    crossing = length <= 1e-12
    normal = gap / np.where(crossing, 1.0, length)[..., None]
    if np.any(crossing):
        centre, centre_ok = _unit_or(0.5 * (b0 + b1) - 0.5 * (a0 + a1), np.array([0.0, 0.0, 1.0]))
        perpendicular, _ok = _unit_or(np.cross(a1 - a0, b1 - b0), centre)
        normal = np.where(crossing[..., None], perpendicular, normal)
    ra = np.asarray(ra, dtype=float)
    rb = np.asarray(rb, dtype=float)
    return CapsuleContacts(length - ra - rb, ca + ra[..., None] * normal, cb - rb[..., None] * normal,
                           normal, crossing)
