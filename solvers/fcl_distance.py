"""Completing python-fcl distance queries: signed distance, witness points and a normal.

Shared by :class:`solvers.collision.CollisionModel` (one configuration) and
:class:`solvers.clearance.BatchClearance` (many), so both read a penetrating pair the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def fcl_witness(fcl: Any, oa: Any, ob: Any, d: float, result: Any, signed_request: Any,
                centre: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Complete an unsigned FCL distance query ``(d, result)`` of objects ``oa``, ``ob``.

    python-fcl's unsigned query returns -1 and zero witness points when the objects
    penetrate, so a penetrating pair is asked again with ``signed_request``. Returns
    (signed distance m, point on a, point on b, unit normal from a to b), world frame;
    when the witness points coincide (touching) the normal falls back to ``centre``
    (the vector from a's origin to b's).
    """
    if d <= 0.0:
        result = fcl.DistanceResult()
        d = fcl.distance(oa, ob, signed_request, result)
    pa = np.array(result.nearest_points[0], dtype=float)
    pb = np.array(result.nearest_points[1], dtype=float)
    delta = pb - pa if d > 0 else pa - pb
    norm = float(np.linalg.norm(delta))
    if norm > 1e-9:
        normal = delta / norm
    else:
        c = float(np.linalg.norm(centre))
        normal = centre / c if c > 1e-12 else np.zeros(3)
    return float(d), pa, pb, normal
