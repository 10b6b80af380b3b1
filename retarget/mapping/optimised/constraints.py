"""Constraints of the optimised mapping, and the safety checks of its output.

* :class:`Box` — bounds on each step ``Δq`` (joint limits, streaming velocity
  bounds and the SQP trust region all become one box, by intersection).
* :class:`DistanceRow` — one linearised self-collision constraint
  ``d + ∇d · Δq ≥ margin`` (``∇d`` from the witness points and the link Jacobians),
  either at a frame or at an interpolated configuration between two frames.
* :class:`CollisionChecker` — broad phase (bounding spheres within a trigger
  distance), exact distances with gradients for the near pairs, and the exact
  clearance of configurations and of the straight joint-space segments between
  them, certified by bisection with a motion bound (the path itself must be clear,
  not only its samples).

Clearance = distance − margin (metres); a configuration is safe when every
non-allowed pair has clearance ≥ 0.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np


#: Elastic-mode penalty on each distance row's slack s >= 0 (metres): cost SLACK_LINEAR * s
#: + SLACK_QUADRATIC/2 * s^2. Large against the direction costs (~1 per rad^2), so a slack is
#: non-zero only when the linearised rows cannot all hold within the trust region.
SLACK_LINEAR = 1e3
SLACK_QUADRATIC = 1e5


class Box(NamedTuple):
    """Elementwise bounds ``lower ≤ Δq ≤ upper`` (rad)."""

    lower: np.ndarray
    upper: np.ndarray

    def intersect(self, other: "Box") -> "Box":
        return Box(np.maximum(self.lower, other.lower), np.minimum(self.upper, other.upper))


def limit_box(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> Box:
    """Steps that keep ``q + Δq`` inside the position limits."""
    return Box(lower - q, upper - q)


def trust_box(q: np.ndarray, radius: float) -> Box:
    """Steps of at most ``radius`` rad per joint (SQP trust region)."""
    r = np.full_like(q, radius)
    return Box(-r, r)


def velocity_box(q: np.ndarray, q_previous: np.ndarray, max_velocity: np.ndarray, dt: float) -> Box:
    """Streaming only: ``|q + Δq − q_previous| ≤ v_max · dt``."""
    reach = np.asarray(max_velocity) * dt
    return Box(q_previous - reach - q, q_previous + reach - q)


class DistanceRow(NamedTuple):
    """``distance + gradient · (t_a Δq_k + t_b Δq_{k+1}) ≥ margin + buffer``.

    At a frame: ``t_a = 1, t_b = 0``. At the configuration interpolated at
    fraction ``t`` between frames k and k+1: ``t_a = 1 − t, t_b = t``.
    """

    frame: int
    pair: int
    distance: float
    margin: float
    gradient: np.ndarray
    t_a: float = 1.0
    t_b: float = 0.0


class Contact(NamedTuple):
    """Exact distance of one pair in one configuration, with its gradient."""

    pair: int
    distance: float
    margin: float
    gradient: np.ndarray

    @property
    def clearance(self) -> float:
        return self.distance - self.margin


_NO_POINT = np.zeros(3)


def _enclosing_capsules(geometries: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per geometry: local half-axis ``(G, 3)`` and radius ``(G,)`` of a capsule enclosing it."""
    half = np.zeros((len(geometries), 3))
    radius = np.zeros(len(geometries))
    for i, g in enumerate(geometries):
        if g.shape == "sphere":
            radius[i] = g.size[0]
        elif g.shape in ("capsule", "cylinder"):  # axis = local z
            radius[i], half[i, 2] = g.size[0], 0.5 * g.size[1]
        else:  # box: segment along the longest edge, radius = half-diagonal of the other two
            size = np.asarray(g.size, dtype=float)
            k = int(np.argmax(size))
            half[i, k] = 0.5 * size[k]
            radius[i] = 0.5 * float(np.linalg.norm(np.delete(size, k)))
    return half, radius


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances between segments ``p1q1`` and ``p2q2`` (arrays ``(..., 3)``), vectorised."""
    from solvers.collision import closest_points_batch

    c1, c2 = closest_points_batch(p1, q1, p2, q2)
    return np.linalg.norm(c1 - c2, axis=-1)


class CollisionChecker:
    """Distances, gradients and exact clearance of many configurations.

    Works on a ``solvers.collision.CollisionModel``: its geometries (link, shape,
    placement, bounding radius) and checked pairs (with margins). Geometry poses
    come from :class:`~retarget.mapping.optimised.kinematics.BatchKinematics` for
    all configurations at once; the broad phase (bounding spheres, vectorised) then
    sends only the pairs that can be near to the exact computation. Distances follow the
    collision model's conventions (signed, negative = penetration depth), and the gradient of a distance is ``n · (J_b(p_b) − J_a(p_a))`` with
    the witness points held fixed to their links.

    Exactness: a pair whose bounding spheres are at least its margin apart has
    clearance ≥ 0, which is a proof, not an estimate; every other pair is queried
    exactly. :meth:`clearances` queries pairs in increasing lower-bound order until
    the bound exceeds the smallest exact value found, so it returns the exact minimum.

    Args:
        collision: the collision model (``geometries``, ``pairs``).
        joint_names: configuration order (the model's).
        pin_model: ``pinocchio.Model`` of the robot.
        segment_tolerance_m: the continuous check between frames is exact to this
            distance (see :meth:`segments_clearance`).
        reach_m: override the lever bound of every joint (m per rad); default from the
            model (``BatchKinematics.lever_bounds``).
        fcl_everywhere: query FCL for every near pair (a reference for tests). By default
            sphere and capsule pairs (all of QTrobot's) get their distance, witness points
            and normal from :func:`solvers.collision.capsule_contacts`, the one closed form
            that ``CollisionModel.distances`` uses too (vectorised over frames and pairs,
            exact when penetrating, ~50× cheaper per pair than FCL from Python); FCL serves
            every other shape.
    """

    def __init__(self, collision: Any, joint_names: tuple[str, ...], pin_model: Any, *,
                 segment_tolerance_m: float = 1e-4, reach_m: float | None = None,
                 fcl_everywhere: bool = False) -> None:
        import fcl

        from retarget.mapping.optimised.kinematics import BatchKinematics

        self._fcl = fcl
        self.collision = collision
        self.geometries = tuple(collision.geometries)
        self.pairs = tuple(collision.pairs)
        names = [g.name for g in self.geometries]
        self.links = tuple(dict.fromkeys(g.link for g in self.geometries))
        self.kin = BatchKinematics(pin_model, joint_names, self.links)
        self._link_of = np.array([self.links.index(g.link) for g in self.geometries])
        self._R_local = np.array([np.asarray(g.placement)[:3, :3] for g in self.geometries])
        self._t_local = np.array([np.asarray(g.placement)[:3, 3] for g in self.geometries])
        self._radius = np.array([g.bounding_radius for g in self.geometries])
        self._half_axis, self._capsule_radius = _enclosing_capsules(self.geometries)
        self._objects = [fcl.CollisionObject(g.fcl_geometry(), fcl.Transform()) for g in self.geometries]
        self.pa = np.array([names.index(p.a) for p in self.pairs])
        self.pb = np.array([names.index(p.b) for p in self.pairs])
        self.margins = np.array([float(p.margin) for p in self.pairs])
        shapes = [g.shape for g in self.geometries]
        #: pairs of spheres/capsules, whose capsule bound *is* their exact distance
        self.bound_is_exact = np.array([shapes[a] in ("sphere", "capsule") and shapes[b] in ("sphere", "capsule")
                                        for a, b in zip(self.pa, self.pb)])
        self._request = fcl.DistanceRequest(enable_nearest_points=True)
        self._signed = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        self.segment_tolerance_m = segment_tolerance_m
        self.fcl_everywhere = fcl_everywhere
        levers = np.array([self.kin.lever_bounds(g.link, self._t_local[i], self._radius[i])
                           for i, g in enumerate(self.geometries)])
        if reach_m is not None:
            levers = np.where(levers > 0, reach_m, 0.0)
        #: (G, nq): how far (m) a point of each geometry can move per radian of each joint
        self.geometry_levers = levers
        #: (nq,): the same for any geometry
        self.levers = levers.max(axis=0)
        self._pair_levers = levers[self.pa] + levers[self.pb]  # (P, nq)
        self.distance_queries = 0
        self._is_sphere = [g.shape == "sphere" for g in self.geometries]
        self._posed: list[tuple[int, int]] = [(-1, -1)] * len(self.geometries)
        self._batch = 0
        #: every pair's capsule distance is its exact distance (QTrobot: spheres and capsules):
        #: clearances come from the closed form, FCL is only needed for other shapes
        self.all_exact = bool(not fcl_everywhere and self.bound_is_exact.all())
        # per-pair clearances of the last few single configurations seen (streaming: the
        # linearisation at q already has them, so the exact check of q costs nothing)
        self._bounds_cache: dict[bytes, np.ndarray] = {}
        #: optional ``Q (K, nq) -> (K, P)`` clearances by the same closed form (e.g. the
        #: streaming solver's compiled function), used for a few configurations at a time
        self.bounds_function: Any = None

    def pair_name(self, i: int) -> str:
        return f"{self.pairs[i].a}|{self.pairs[i].b}"

    def _remember(self, Q: np.ndarray, lb: np.ndarray) -> None:
        if Q.shape[0] > 2:
            return
        for q, row in zip(Q, lb):
            self._bounds_cache[q.tobytes()] = row
        while len(self._bounds_cache) > 16:  # oldest first (dicts keep insertion order)
            del self._bounds_cache[next(iter(self._bounds_cache))]

    def _cached_bounds(self, Q: np.ndarray) -> np.ndarray | None:
        """``(N, P)`` closed-form clearances of ``Q`` if all are cached (small N only)."""
        if Q.shape[0] > 2 or not self.all_exact:
            return None
        rows = [self._bounds_cache.get(q.tobytes()) for q in Q]
        return None if any(r is None for r in rows) else np.stack(rows)

    # ------------------------------------------------------------ geometry poses
    def _poses(self, Q: np.ndarray, kin: Any = None):
        """Geometry poses ``R (N, G, 3, 3)``, ``p (N, G, 3)`` at ``Q``; ``kin`` may be a
        KinematicState of ``Q`` (from a BatchKinematics covering :attr:`links`) to reuse."""
        self._batch += 1
        if kin is None:
            kin = self.kin.compute(Q)
        elif kin.frame_names != self.links:
            idx = [kin.index(f) for f in self.links]
            kin = type(kin)(kin.q, self.links, kin.positions[:, idx], kin.rotations[:, idx],
                            kin.jac_linear[:, idx], kin.jac_angular[:, idx])
        Rl = kin.rotations[:, self._link_of]  # (N, G, 3, 3)
        pl = kin.positions[:, self._link_of]
        R = Rl @ self._R_local
        p = pl + np.einsum("ngij,gj->ngi", Rl, self._t_local)
        return kin, R, p

    def _pair_contacts(self, R: np.ndarray, p: np.ndarray):
        """Closed-form contacts of every pair's enclosing capsules, ``(N, P)`` arrays.

        :func:`solvers.collision.capsule_contacts` on each geometry's enclosing capsule
        (spheres and capsules are their own, a cylinder its capsule of the same radius and
        axis, a box the capsule along its longest edge): exact distances, witness points
        and normals for sphere/capsule pairs, lower bounds of the distance for the others.
        """
        from solvers.collision import capsule_contacts

        h = np.einsum("ngij,gj->ngi", R, self._half_axis)
        return capsule_contacts(p[:, self.pa] - h[:, self.pa], p[:, self.pa] + h[:, self.pa],
                                self._capsule_radius[self.pa],
                                p[:, self.pb] - h[:, self.pb], p[:, self.pb] + h[:, self.pb],
                                self._capsule_radius[self.pb])

    def _candidate_contacts(self, R: np.ndarray, p: np.ndarray, n: np.ndarray, i: np.ndarray):
        """:meth:`_pair_contacts` of the (configuration, pair) entries ``(n, i)`` only."""
        from solvers.collision import capsule_contacts

        a, b = self.pa[i], self.pb[i]
        ha = np.einsum("mij,mj->mi", R[n, a], self._half_axis[a])
        hb = np.einsum("mij,mj->mi", R[n, b], self._half_axis[b])
        return capsule_contacts(p[n, a] - ha, p[n, a] + ha, self._capsule_radius[a],
                                p[n, b] - hb, p[n, b] + hb, self._capsule_radius[b])

    def _lower_bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``(N, P)`` lower bounds of each pair's clearance, metres (exact for sphere and
        capsule pairs, see :meth:`_pair_contacts`)."""
        return self._pair_contacts(R, p).distance - self.margins

    def _place(self, R: np.ndarray, p: np.ndarray, n: int, g: int) -> None:
        """Pose geometry ``g`` as in configuration ``n`` of the current batch (cached)."""
        if self._posed[g] == (self._batch, n):
            return
        obj = self._objects[g]
        if not self._is_sphere[g]:  # a sphere's distance ignores its orientation
            obj.setRotation(R[n, g])
        obj.setTranslation(p[n, g])
        self._posed[g] = (self._batch, n)

    def _query(self, R: np.ndarray, p: np.ndarray, n: int, i: int, *, sign_only: bool = False
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance of pair ``i`` in configuration ``n``: (d, point_a, point_b, normal).

        With ``sign_only`` a penetration is reported by FCL's unsigned ``d <= 0`` (then not
        its depth) and no witness points are computed.
        """
        fcl = self._fcl
        a, b = self.pa[i], self.pb[i]
        self._place(R, p, n, a)
        self._place(R, p, n, b)
        oa, ob = self._objects[a], self._objects[b]
        self.distance_queries += 1
        result = fcl.DistanceResult()
        d = fcl.distance(oa, ob, self._request, result)
        if sign_only:
            return float(d), _NO_POINT, _NO_POINT, _NO_POINT
        if d <= 0.0:
            result = fcl.DistanceResult()
            d = fcl.distance(oa, ob, self._signed, result)
        wa = np.array(result.nearest_points[0], dtype=float)
        wb = np.array(result.nearest_points[1], dtype=float)
        delta = wb - wa if d > 0 else wa - wb
        norm = float(np.linalg.norm(delta))
        if norm > 1e-9:
            normal = delta / norm
        else:
            centre = p[n, b] - p[n, a]
            c = float(np.linalg.norm(centre))
            normal = centre / c if c > 1e-12 else np.zeros(3)
        return float(d), wa, wb, normal

    def _gradients(self, kin: Any, n: np.ndarray, i: np.ndarray, wa: np.ndarray, wb: np.ndarray,
                   normal: np.ndarray) -> np.ndarray:
        """``(M, nq)`` distance gradients ``n · (J_b(w_b) − J_a(w_a))`` for M queries at once."""
        from retarget.mapping.optimised.kinematics import _cross_matrix_apply

        la = self._link_of[self.pa[i]]
        lb = self._link_of[self.pb[i]]

        def point_jac(link: np.ndarray, w: np.ndarray) -> np.ndarray:
            r = w - kin.positions[n, link]
            return kin.jac_linear[n, link] - _cross_matrix_apply(r, kin.jac_angular[n, link])

        return np.einsum("mi,mij->mj", normal, point_jac(lb, wb) - point_jac(la, wa))

    # ------------------------------------------------------------ near pairs
    def contact_arrays(self, Q: np.ndarray, trigger_m: float, kin: Any = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Near pairs of every configuration as arrays: ``(frame, pair, distance, gradient)``.

        Every pair whose clearance is below ``trigger_m``, with its exact distance (m) and
        gradient ``(M, nq)``. ``kin``: optionally the KinematicState of ``Q`` (covering
        :attr:`links`) to reuse.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        kin, R, p = self._poses(Q, kin)
        if Q.shape[0] <= 2:  # every pair (remembered for the exact check of these configurations)
            closed = self._pair_contacts(R, p)
            lb = closed.distance - self.margins
            self._remember(Q, lb)
            near_n, near_i = np.nonzero(lb < trigger_m)
            at = (near_n, near_i)
        else:  # many configurations: bounding spheres first, the closed form for candidates only
            centre_gap = (np.linalg.norm(p[:, self.pa] - p[:, self.pb], axis=-1)
                          - self._radius[self.pa] - self._radius[self.pb] - self.margins)
            cand_n, cand_i = np.nonzero(centre_gap < trigger_m)
            closed = self._candidate_contacts(R, p, cand_n, cand_i)
            near = np.flatnonzero(closed.distance - self.margins[cand_i] < trigger_m)
            near_n, near_i = cand_n[near], cand_i[near]
            at = (near,)
        parts_n, parts_i, parts_d, parts_wa, parts_wb, parts_u = [], [], [], [], [], []
        fcl_mask = np.ones(near_n.size, dtype=bool)
        if not self.fcl_everywhere and near_n.size:
            keep = np.flatnonzero(self.bound_is_exact[near_i])
            if keep.size:
                sel = tuple(x[keep] for x in at)
                parts_n.append(near_n[keep])
                parts_i.append(near_i[keep])
                parts_d.append(closed.distance[sel])
                parts_wa.append(closed.point_a[sel])
                parts_wb.append(closed.point_b[sel])
                parts_u.append(closed.normal[sel])
                fcl_mask[keep] = False
        rest = [self._query(R, p, n, i) + (n, i) for n, i in zip(near_n[fcl_mask], near_i[fcl_mask])]
        rest = [r for r in rest if r[0] - self.margins[r[5]] < trigger_m]
        if rest:
            parts_d.append(np.array([r[0] for r in rest]))
            parts_wa.append(np.array([r[1] for r in rest]))
            parts_wb.append(np.array([r[2] for r in rest]))
            parts_u.append(np.array([r[3] for r in rest]))
            parts_n.append(np.array([r[4] for r in rest], dtype=int))
            parts_i.append(np.array([r[5] for r in rest], dtype=int))
        if not parts_n:
            return np.empty(0, int), np.empty(0, int), np.empty(0), np.empty((0, self.kin.nq))
        n_arr, i_arr = np.concatenate(parts_n), np.concatenate(parts_i)
        grads = self._gradients(kin, n_arr, i_arr, np.concatenate(parts_wa), np.concatenate(parts_wb),
                                np.concatenate(parts_u))
        return n_arr, i_arr, np.concatenate(parts_d), grads

    def contacts_batch(self, Q: np.ndarray, trigger_m: float, kin: Any = None) -> list[list[Contact]]:
        """Per configuration, every pair whose clearance is below ``trigger_m`` (see
        :meth:`contact_arrays`), as :class:`Contact` lists."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out: list[list[Contact]] = [[] for _ in range(Q.shape[0])]
        n_arr, i_arr, d_arr, grads = self.contact_arrays(Q, trigger_m, kin)
        for n, i, d, g in zip(n_arr.tolist(), i_arr.tolist(), d_arr.tolist(), grads):
            out[n].append(Contact(i, d, float(self.margins[i]), g))
        return out

    def contacts(self, q: np.ndarray, trigger_m: float, kin: Any = None) -> list[Contact]:
        return self.contacts_batch(np.asarray(q, dtype=float)[None], trigger_m, kin)[0]

    # ------------------------------------------------------------ exact checks
    def clearances(self, Q: np.ndarray, *, exact: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(N,)`` smallest clearance per configuration and ``(N,)`` index of that pair.

        When every pair is a sphere/capsule pair (:attr:`all_exact`) the closed form is the
        exact answer, penetration depth included, for both values of ``exact``. Otherwise
        FCL refines the candidates; with ``exact=False`` only the sign is then guaranteed
        (faster): configurations whose every lower bound is ≥ 0 report the smallest bound,
        the search stops at the first negative clearance, and depths are not computed.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        lb = self._cached_bounds(Q)
        if lb is None and self.bounds_function is not None and self.all_exact and Q.shape[0] <= 4:
            lb = self.bounds_function(Q)
            self._remember(Q, lb)
        if lb is None:
            _kin, R, p = self._poses(Q)
            lb = self._lower_bounds(R, p)
            self._remember(Q, lb)
        best = np.min(lb, axis=1)
        arg = np.argmin(lb, axis=1)
        if self.all_exact:  # the closed form is exact, penetration depth included
            return best, arg
        for n in range(Q.shape[0]):
            if not exact and (best[n] >= 0.0 or self.bound_is_exact[arg[n]]):
                continue  # sign known: no bound negative, or the negative one is exact
            order = np.argsort(lb[n])
            found = np.inf
            for i in order:
                if lb[n, i] >= found or (not exact and found < 0.0):
                    break
                c = self._query(R, p, n, i, sign_only=not exact)[0] - self.margins[i]
                if c < found:
                    found, arg[n] = c, i
            best[n] = found
        return best, arg

    def clearance(self, q: np.ndarray) -> float:
        """Exact smallest clearance at ``q`` (metres)."""
        return float(self.clearances(np.asarray(q, dtype=float)[None])[0][0])

    def clearance_with_pair(self, q: np.ndarray) -> tuple[float, str]:
        c, i = self.clearances(np.asarray(q, dtype=float)[None])
        return float(c[0]), self.pair_name(int(i[0]))

    def motion_bound(self, dQ: np.ndarray) -> np.ndarray:
        """Upper bound (m) on how far any robot point moves along joint steps ``dQ (..., nq)``."""
        return np.abs(np.asarray(dQ, dtype=float)) @ self.levers

    def _pair_bounds(self, Q: np.ndarray, refine_below_m: float) -> np.ndarray:
        """``(K, P)`` lower bounds of every pair's clearance; exact (FCL) where the capsule
        bound is below ``refine_below_m`` (negative values there are true penetrations)."""
        lb = self._cached_bounds(Q)
        if lb is not None:
            return lb
        if self.bounds_function is not None and self.all_exact and Q.shape[0] <= 4:
            lb = self.bounds_function(Q)
            self._remember(Q, lb)
            return lb
        _kin, R, p = self._poses(Q)
        lb = self._lower_bounds(R, p)
        self._remember(Q, lb)
        for n, i in zip(*np.nonzero((lb < refine_below_m) & ~self.bound_is_exact)):
            lb[n, i] = self._query(R, p, n, i)[0] - self.margins[i]
        return lb

    def segments_clearance(self, Q: np.ndarray, *, tolerance_m: float | None = None,
                           endpoint_clearance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Certify the straight joint-space segments between consecutive rows of ``Q``.

        Along a segment, a point of geometry g moves at most ``M_g = Σ_j |Δq_j| · lever_gj``
        (see ``BatchKinematics.lever_bounds``), so the distance of a pair (a, b) changes by at
        most ``M_ab = M_a + M_b`` over the segment (linearly bounded in the fraction t). With
        clearance lower bounds ``c_0, c_1`` at the ends, the pair's clearance is at least
        ``max(c_0 − M_ab·t, c_1 − M_ab·(1 − t)) ≥ (c_0 + c_1 − M_ab)/2`` everywhere on the
        segment (capsule bounds: exact for sphere/capsule pairs, FCL values for other near pairs). Segments with a pair whose bound
        is negative are bisected (bounds at the midpoints) until certified, until a
        configuration with negative clearance is found, or until ``M_ab < tolerance_m``
        (then the ends decide). ``endpoint_clearance`` is accepted for interface
        compatibility and ignored (per-pair bounds are computed here).

        Returns:
            ``(K-1,)`` per segment: ``+inf`` if certified clear, else the (negative)
            clearance found; and the fraction of the segment where it was found (NaN).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        tolerance_m = self.segment_tolerance_m if tolerance_m is None else tolerance_m
        K = Q.shape[0]
        worst = np.full(max(K - 1, 0), np.inf)
        where = np.full(worst.shape, np.nan)
        if K < 2:
            return worst, where
        pair_levers = self._pair_levers
        refine = 0.02
        c = self._pair_bounds(Q, refine)
        if K == 2:  # one segment (streaming): certified at once in the usual case
            if c.min() >= 0.0 and np.all(0.5 * (c[0] + c[1] - pair_levers @ np.abs(Q[1] - Q[0])) >= 0.0):
                return worst, where
        owner = np.arange(K - 1)
        ta, tb = np.zeros(K - 1), np.ones(K - 1)
        qa, qb = Q[:-1], Q[1:]
        ca, cb = c[:-1], c[1:]
        for ends, t in ((ca, 0.0), (cb, 1.0)):
            low = ends.min(axis=1)
            for k in np.flatnonzero(low < 0):
                if low[k] < worst[k]:
                    worst[k], where[k] = low[k], t
        for _depth in range(40):
            M = np.abs(qb - qa) @ pair_levers.T  # (I, P)
            uncertain = (0.5 * (ca + cb - M) < 0.0) & (M >= tolerance_m)
            open_ = uncertain.any(axis=1) & (ca.min(axis=1) >= 0) & (cb.min(axis=1) >= 0)
            open_ &= ~(worst[owner] < 0)
            if not open_.any():
                break
            owner, ta, tb, qa, qb, ca, cb = (x[open_] for x in (owner, ta, tb, qa, qb, ca, cb))
            qm, tm = 0.5 * (qa + qb), 0.5 * (ta + tb)
            cm = self._pair_bounds(qm, refine)
            low = cm.min(axis=1)
            for j in np.flatnonzero(low < 0):
                k = owner[j]
                if low[j] < worst[k]:
                    worst[k], where[k] = low[j], tm[j]
            owner = np.concatenate([owner, owner])
            ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
            qa, qb = np.concatenate([qa, qm]), np.concatenate([qm, qb])
            ca, cb = np.concatenate([ca, cm]), np.concatenate([cm, cb])
        return worst, where

    def segment_clearance(self, qa: np.ndarray, qb: np.ndarray) -> tuple[float, float]:
        """:meth:`segments_clearance` of one segment: ``(+inf or negative clearance, fraction)``."""
        w, t = self.segments_clearance(np.stack([np.asarray(qa, float), np.asarray(qb, float)]))
        return float(w[0]), float(t[0])
