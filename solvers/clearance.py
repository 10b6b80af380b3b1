"""Exact self-collision clearance of many configurations at once.

:class:`BatchClearance` works on a :class:`~solvers.collision.CollisionModel` (its
geometries and checked pairs with margins). Geometry poses come from
:class:`~solvers.batch_kinematics.BatchKinematics` for all configurations at once;
every pair's enclosing capsules then give, in closed form and vectorised
(:func:`solvers.segments.capsule_contacts`), the exact distance of sphere/capsule
pairs and a lower bound of the distance of any other pair, which FCL refines.

Clearance = distance − margin (metres, the model's root frame); a configuration is
safe when every non-allowed pair has clearance ≥ 0. Distances follow the collision
model's conventions (signed, negative = penetration depth).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

_NO_POINT = np.zeros(3)
#: single configurations whose per-pair clearances are remembered (streaming re-checks them)
_CACHE_SIZE = 16


def enclosing_capsules(geometries: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Per geometry: local half-axis ``(G, 3)`` and radius ``(G,)`` of a capsule enclosing it.

    Spheres and capsules are their own; a cylinder its capsule of the same radius and
    axis (local z); a box the segment along its longest edge with the half-diagonal of
    the other two edges as radius.
    """
    half = np.zeros((len(geometries), 3))
    radius = np.zeros(len(geometries))
    for i, g in enumerate(geometries):
        if g.shape == "sphere":
            radius[i] = g.size[0]
        elif g.shape in ("capsule", "cylinder"):  # axis = local z
            radius[i], half[i, 2] = g.size[0], 0.5 * g.size[1]
        else:
            size = np.asarray(g.size, dtype=float)
            k = int(np.argmax(size))
            half[i, k] = 0.5 * size[k]
            radius[i] = 0.5 * float(np.linalg.norm(np.delete(size, k)))
    return half, radius


class BatchClearance:
    """Smallest clearance (and its pair) of many configurations, exactly.

    Exactness: the capsule bound of a sphere/capsule pair *is* its distance; every
    other pair is queried with FCL, in increasing lower-bound order, until the bound
    exceeds the smallest exact value found, so :meth:`clearances` returns the exact
    minimum.

    Args:
        collision: the collision model (``geometries``, ``pairs``, and ``model``, the
            :class:`~solvers.robot_model.RobotModel`, when the next two are omitted).
        joint_names: configuration order (default: ``collision.model.joint_names``).
        pin_model: ``pinocchio.Model`` of the robot (default: ``collision.model.pinocchio_model``).
        fcl_everywhere: query FCL for every pair the bound cannot settle, even
            sphere/capsule pairs (a reference for tests; much slower).
    """

    def __init__(self, collision: Any, joint_names: Sequence[str] | None = None, pin_model: Any = None, *,
                 fcl_everywhere: bool = False) -> None:
        import fcl

        from solvers.batch_kinematics import BatchKinematics

        if joint_names is None:
            joint_names = collision.model.joint_names
        if pin_model is None:
            pin_model = collision.model.pinocchio_model
        self._fcl = fcl
        self.collision = collision
        self.geometries = tuple(collision.geometries)
        self.pairs = tuple(collision.pairs)
        names = [g.name for g in self.geometries]
        self.links = tuple(dict.fromkeys(g.link for g in self.geometries))
        self.kin = BatchKinematics(pin_model, tuple(joint_names), self.links)
        self._link_of = np.array([self.links.index(g.link) for g in self.geometries])
        self._R_local = np.array([np.asarray(g.placement)[:3, :3] for g in self.geometries])
        self._t_local = np.array([np.asarray(g.placement)[:3, 3] for g in self.geometries])
        self._radius = np.array([g.bounding_radius for g in self.geometries])
        self._half_axis, self._capsule_radius = enclosing_capsules(self.geometries)
        #: each enclosing capsule's half-axis in its link's frame (poses then need only the
        #: link rotations: no per-geometry rotation products)
        self._half_link = np.einsum("gij,gj->gi", self._R_local, self._half_axis)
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
        self.fcl_everywhere = fcl_everywhere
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
        #: optional ``Q (K, nq) -> (K, P)`` clearances by the same closed form (e.g. a
        #: compiled function), used for a few configurations at a time
        self.bounds_function: Any = None
        # the closed-form clearances of the last path seen (the exact check of frames and
        # the certification of the segments between them start from the same numbers)
        self._path_bounds: tuple[bytes, np.ndarray] | None = None

    def pair_name(self, i: int) -> str:
        """``"a|b"`` geometry names of pair ``i``."""
        return f"{self.pairs[i].a}|{self.pairs[i].b}"

    # ------------------------------------------------------------ per-configuration cache
    def _remember(self, Q: np.ndarray, lb: np.ndarray) -> None:
        if Q.shape[0] > 2:
            if self.all_exact:
                self._path_bounds = (Q.tobytes(), lb.copy())
            return
        for q, row in zip(Q, lb):
            self._bounds_cache[q.tobytes()] = row
        while len(self._bounds_cache) > _CACHE_SIZE:  # oldest first (dicts keep insertion order;
            # pop: another thread may have dropped the same oldest entry meanwhile)
            self._bounds_cache.pop(next(iter(self._bounds_cache)), None)

    def _cached_bounds(self, Q: np.ndarray) -> np.ndarray | None:
        """``(N, P)`` closed-form clearances of ``Q`` if cached: per configuration for small
        N, else the last path's (see :meth:`_remember`); only when they are exact."""
        if not self.all_exact:
            return None
        if Q.shape[0] > 2:
            last = self._path_bounds
            return last[1].copy() if last is not None and last[0] == Q.tobytes() else None
        rows = self._cached_rows(Q)
        return None if any(r is None for r in rows) else np.array(rows)

    def _cached_rows(self, Q: np.ndarray) -> list[np.ndarray | None]:
        """Per configuration of ``Q`` (a few rows), its remembered ``(P,)`` closed-form
        clearances or None (see :meth:`_remember`)."""
        return [self._bounds_cache.get(q.tobytes()) for q in Q]

    # ------------------------------------------------------------ geometry poses
    def _poses(self, Q: np.ndarray, kin: Any = None):
        """Per geometry: its link's rotation ``R (N, G, 3, 3)`` and the geometry's origin
        ``p (N, G, 3)`` at ``Q`` (the geometry's own rotation is ``R[n, g] @ _R_local[g]``,
        formed only where FCL needs it); ``kin`` may be a KinematicState of ``Q`` (from a
        BatchKinematics covering :attr:`links`) to reuse."""
        self._batch += 1
        if kin is None:
            kin = self.kin.compute(Q)
        elif kin.frame_names != self.links:
            idx = [kin.index(f) for f in self.links]
            kin = type(kin)(kin.q, self.links, kin.positions[:, idx], kin.rotations[:, idx],
                            kin.jac_linear[:, idx], kin.jac_angular[:, idx])
        Rl = kin.rotations[:, self._link_of]  # (N, G, 3, 3)
        p = kin.positions[:, self._link_of] + np.einsum("ngij,gj->ngi", Rl, self._t_local)
        return kin, Rl, p

    def _pair_contacts(self, R: np.ndarray, p: np.ndarray):
        """Closed-form contacts of every pair's enclosing capsules, ``(N, P)`` arrays.

        :func:`solvers.segments.capsule_contacts` on each geometry's enclosing capsule
        (:func:`enclosing_capsules`): exact distances, witness points and normals for
        sphere/capsule pairs, lower bounds of the distance for the others.
        """
        from solvers.segments import capsule_contacts

        h = np.einsum("ngij,gj->ngi", R, self._half_link)
        return capsule_contacts(p[:, self.pa] - h[:, self.pa], p[:, self.pa] + h[:, self.pa],
                                self._capsule_radius[self.pa],
                                p[:, self.pb] - h[:, self.pb], p[:, self.pb] + h[:, self.pb],
                                self._capsule_radius[self.pb])

    def _candidate_contacts(self, R: np.ndarray, p: np.ndarray, n: np.ndarray, i: np.ndarray):
        """:meth:`_pair_contacts` of the (configuration, pair) entries ``(n, i)`` only."""
        from solvers.segments import capsule_contacts

        a, b = self.pa[i], self.pb[i]
        ha = np.einsum("mij,mj->mi", R[n, a], self._half_link[a])
        hb = np.einsum("mij,mj->mi", R[n, b], self._half_link[b])
        return capsule_contacts(p[n, a] - ha, p[n, a] + ha, self._capsule_radius[a],
                                p[n, b] - hb, p[n, b] + hb, self._capsule_radius[b])

    def _lower_bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``(N, P)`` lower bounds of each pair's clearance, metres (exact for sphere and
        capsule pairs, see :meth:`_pair_contacts`)."""
        return self._pair_contacts(R, p).distance - self.margins

    # ------------------------------------------------------------ FCL queries
    def _place(self, R: np.ndarray, p: np.ndarray, n: int, g: int) -> None:
        """Pose geometry ``g`` as in configuration ``n`` of the current batch (cached)."""
        if self._posed[g] == (self._batch, n):
            return
        obj = self._objects[g]
        if not self._is_sphere[g]:  # a sphere's distance ignores its orientation
            obj.setRotation(R[n, g] @ self._R_local[g])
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
        from solvers.fcl_distance import fcl_witness

        return fcl_witness(fcl, oa, ob, d, result, self._signed, p[n, b] - p[n, a])

    # ------------------------------------------------------------ exact checks
    def clearances(self, Q: np.ndarray, *, exact: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(N,)`` smallest clearance (m) per configuration of ``Q (N, nq)`` and ``(N,)``
        index (into :attr:`pairs`) of that pair.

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

    def distances_function(self) -> Any:
        """Every pair's closed-form distance of one configuration, ``q (nq,) -> d (P,)``, as
        generated C (:mod:`solvers.codegen`, optimised flags: a playback check evaluates it at
        every 5 ms sample): a :class:`solvers.codegen.Lazy` (``get()`` is None while it
        compiles), or None with code generation off. Cached on disk under the numbers it is
        generated from (:meth:`distances_key`), so a cached library loads without CasADi; the
        optimiser's compiled frame calls the same library."""
        lazy = self.__dict__.get("_distances_lazy", False)
        if lazy is False:
            from solvers import codegen

            lazy = None
            if codegen.enabled():
                lazy = codegen.Lazy(name="pair_distances", key=self.distances_key(),
                                    build=self._distances_function, flags=codegen.HOT_CFLAGS)
            self._distances_lazy = lazy
        return lazy

    def _compiled_distances(self) -> Any:
        """:meth:`distances_function` once compiled, else None (the NumPy path gives the same
        numbers meanwhile)."""
        lazy = self.distances_function()
        return None if lazy is None else lazy.get()

    def distances_key(self) -> str:
        """A text that determines :meth:`_distances_function` exactly: the kinematics' numbers
        and each pair's capsules (links, offsets, half-axes, radii)."""
        numbers = np.concatenate([self._t_local.ravel(), self._half_link.ravel(), self._capsule_radius.ravel()])
        return "\n".join([self.kin.fingerprint(), repr((self.links, self._link_of.tolist(), self.pa.tolist(),
                                                         self.pb.tolist())), numbers.tobytes().hex()])

    def _distances_function(self) -> Any:
        import casadi as ca

        q = ca.SX.sym("q", self.kin.nq)
        d, _crossing = self.symbolic_distances(self.kin.symbolic(q))
        return ca.Function("pair_distances", [q], [d])

    def symbolic_distances(self, fk: Any, crossing_m: float = 1e-9) -> tuple[Any, Any]:
        """Every pair's capsule distance (m) as a CasADi expression of a symbolic configuration.

        ``fk``: the :class:`~solvers.batch_kinematics.SymbolicKinematics` of :attr:`kin`'s
        frames (``self.kin.symbolic(q)``). Returns ``(distances (P,), crossing (P,))``: the
        same closed form as the numeric bounds (:func:`solvers.segments.segment_parameters`),
        and 1 where two core segments are closer than ``crossing_m`` (the distance has no
        gradient there). Exact only for sphere/capsule pairs (:attr:`all_exact`).
        """
        import casadi as ca

        from solvers.segments import CasadiOps, segment_parameters

        ops = CasadiOps()
        dists, crossing = [], []
        for a, b in zip(self.pa, self.pb):
            ends = []
            for g in (a, b):
                link = self.links[self._link_of[g]]
                Rl, pl = fk.rotation(link), fk.position(link)
                centre = pl + Rl @ ca.SX(self._t_local[g])
                half = Rl @ ca.SX(self._half_link[g])
                ends.append((centre - half, centre + half))
            (a0, a1), (b0, b1) = ends
            d1, d2 = a1 - a0, b1 - b0
            s, t = segment_parameters(d1, d2, a0 - b0, ops)
            gap = ca.norm_2((b0 + t * d2) - (a0 + s * d1))
            dists.append(gap - self._capsule_radius[a] - self._capsule_radius[b])
            crossing.append(gap < crossing_m)
        return ca.vertcat(*dists), ca.vertcat(*crossing)

    def clearance(self, q: np.ndarray) -> float:
        """Exact smallest clearance at ``q`` (metres)."""
        return float(self.clearances(np.asarray(q, dtype=float)[None])[0][0])

    def clearance_with_pair(self, q: np.ndarray) -> tuple[float, str]:
        """Exact smallest clearance at ``q`` (metres) and its pair's :meth:`pair_name`."""
        c, i = self.clearances(np.asarray(q, dtype=float)[None])
        return float(c[0]), self.pair_name(int(i[0]))

    def pair_distances(self, Q: np.ndarray) -> np.ndarray:
        """``(N, P)`` signed distance (m, no margin) of every pair in every configuration of ``Q``.

        Sphere/capsule pairs come from the closed form (exact, penetration depth included);
        any other pair is queried with FCL only where its lower bound could be the
        configuration's smallest distance or smallest clearance (its bound is below the
        exact pairs' minimum of either), elsewhere its entry is that lower bound. So the
        row minima of the result and of ``result - margins`` are exact.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if self.all_exact and Q.shape[0]:
            compiled = self._compiled_distances()
            if compiled is not None:  # the same closed form as generated C, one loop over the rows
                return compiled.many(Q)
        _kin, R, p = self._poses(Q)
        dist = self._pair_contacts(R, p).distance
        if self.all_exact:
            return dist
        exact = self.bound_is_exact & (not self.fcl_everywhere)
        inf = np.full(dist.shape, np.inf)
        d_floor = np.min(np.where(exact, dist, inf), axis=1)
        c_floor = np.min(np.where(exact, dist - self.margins, inf), axis=1)
        need = ~exact & ((dist < d_floor[:, None]) | (dist - self.margins < c_floor[:, None]))
        for n, i in zip(*np.nonzero(need)):
            dist[n, i] = self._query(R, p, int(n), int(i))[0]
        return dist
