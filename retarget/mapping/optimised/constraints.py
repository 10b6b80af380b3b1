"""Constraints of the optimised mapping, and the safety checks of its output.

Each constraint gives typed rows of the SQP's QP over the per-frame steps ``Δq``:

* boxes (:class:`Box`, elementwise bounds on ``Δq``): :class:`JointBox` (position limits),
  :class:`VelocityBound` (streaming: servo velocity × frame interval) and the SQP trust
  region (:func:`trust_box`), intersected into one box;
* :class:`Rows` (linearised inequalities ``lb ≤ G·(a Δq_k + b Δq_{k+1})``):
  :class:`FrameCollision` (every near pair at a frame, ``d + ∇d·Δq ≥ margin + buffer``) and
  :class:`SegmentCollision` (the same at the worst point of a joint-space segment between
  frames k and k+1, at fraction t: ``a = 1 − t, b = t``; or, when frame k is fixed, ``a = t``).

:class:`CollisionChecker` — on top of :class:`solvers.clearance.BatchClearance` (exact
clearance of configurations): broad phase (bounding spheres within a trigger distance),
exact distances with gradients for the near pairs, and the clearance of the straight
joint-space segments between configurations, certified by bisection with a motion bound
(the path itself must be clear, not only its samples).

Clearance = distance − margin (metres); a configuration is safe when every
non-allowed pair has clearance ≥ 0.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from solvers import segment_kernel
from solvers.clearance import BatchClearance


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


    def containing_zero(self) -> "Box":
        """The box widened to contain ``Δq = 0`` (staying put is always allowed)."""
        return Box(np.minimum(self.lower, 0.0), np.maximum(self.upper, 0.0))


class Rows(NamedTuple):
    """Linear rows ``lb ≤ G·(a Δq_frame + b Δq_frame+1)`` of the QP (``M`` rows, arrays).

    Attributes:
        frame: ``(M,)`` frame index of each row.
        G: ``(M, nq)`` gradient (m/rad for distance rows).
        lb: ``(M,)`` lower bound (m): target − current value; the largest is the tightest.
        a, b: ``(M,)`` weights of the frame's and the next frame's step.
        pair: ``(M,)`` collision pair of each row (diagnostics).
    """

    frame: np.ndarray
    G: np.ndarray
    lb: np.ndarray
    a: np.ndarray
    b: np.ndarray
    pair: np.ndarray

    @staticmethod
    def empty(nq: int) -> "Rows":
        return Rows(np.empty(0, int), np.empty((0, nq)), np.empty(0), np.empty(0), np.empty(0), np.empty(0, int))

    @staticmethod
    def distance(frame: np.ndarray, pair: np.ndarray, distance: np.ndarray, gradient: np.ndarray,
                 target: np.ndarray, a: Any = 1.0, b: Any = 0.0) -> "Rows":
        """Rows ``distance + gradient·Δ ≥ target`` (arrays ``(M,)``, gradient ``(M, nq)``)."""
        M = len(pair)
        a = a if isinstance(a, np.ndarray) else np.full(M, float(a))
        b = b if isinstance(b, np.ndarray) else np.full(M, float(b))
        return Rows(np.asarray(frame, dtype=int), np.asarray(gradient, dtype=float).reshape(M, -1),
                    np.asarray(target - distance, dtype=float), a, b, np.asarray(pair, dtype=int))

    def concat(self, *others: "Rows") -> "Rows":
        others = tuple(o for o in others if o.frame.size)
        if not others:
            return self
        return Rows(*(np.concatenate(parts) for parts in zip(self, *others)))


class JointBox(NamedTuple):
    """Position limits (rad): steps that keep ``q + Δq`` inside ``[lower, upper]``."""

    lower: np.ndarray
    upper: np.ndarray

    def box(self, Q: np.ndarray) -> Box:
        """``(N·nq,)`` bounds of the steps of configurations ``Q (N, nq)``."""
        return Box((self.lower - Q).ravel(), (self.upper - Q).ravel())


class VelocityBound(NamedTuple):
    """``|q + Δq − q_previous| ≤ velocity · dt`` (rad/s, s): streaming's servo bound."""

    q_previous: np.ndarray
    velocity: np.ndarray
    dt: float

    def box(self, Q: np.ndarray) -> Box:
        reach = np.asarray(self.velocity) * self.dt
        return Box((self.q_previous - reach - Q).ravel(), (self.q_previous + reach - Q).ravel())


class FrameCollision(NamedTuple):
    """Distance rows of every pair within ``trigger_m`` of its margin, at each frame.

    Rows ask ``d + ∇d·Δq ≥ margin + buffer_m``; :meth:`penalty` is the merit's
    ``Σ max(0, margin + merit_buffer·buffer − d)`` per frame (m).
    """

    checker: Any
    trigger_m: float
    buffer_m: float
    merit_buffer: float = 1.0

    def contacts(self, Q: np.ndarray, kin: Any = None) -> tuple[np.ndarray, ...]:
        """``(frame, pair, distance, gradient)`` arrays of the near pairs of ``Q (N, nq)``."""
        return self.checker.contact_arrays(Q, self.trigger_m, kin)

    def rows(self, contacts: tuple[np.ndarray, ...]) -> Rows:
        n, i, d, grad = contacts
        return Rows.distance(n, i, d, grad, self.checker.margins[i] + self.buffer_m)

    def penalty(self, contacts: tuple[np.ndarray, ...], n_frames: int) -> np.ndarray:
        n, i, d, _grad = contacts
        excess = np.maximum(0.0, self.checker.margins[i] + self.merit_buffer * self.buffer_m - d)
        if n_frames == 1:
            return np.array([excess.sum()])
        return np.bincount(n, weights=excess, minlength=n_frames)


class SegmentCollision(NamedTuple):
    """Distance rows at the worst interior point of joint-space segments that collide.

    ``fixed_start``: the segment's start frame is not a variable (streaming: the previous
    output), so the row acts on the end frame's step alone, weighted by the fraction t.
    """

    checker: Any
    buffer_m: float
    fixed_start: bool = False

    def rows(self, Q: np.ndarray, starts: np.ndarray, fractions: np.ndarray, frames: np.ndarray | None = None
             ) -> Rows:
        """Rows of segments ``Q[starts] → Q[starts + 1]`` at ``fractions`` (row frames: ``frames``,
        default ``starts``)."""
        starts = np.asarray(starts, dtype=int)
        if starts.size == 0:
            return Rows.empty(Q.shape[1])
        t = np.asarray(fractions, dtype=float)
        Qt = Q[starts] + t[:, None] * (Q[starts + 1] - Q[starts])
        n, i, d, grad = self.checker.contact_arrays(Qt, 0.0)
        frame = (starts if frames is None else np.asarray(frames, dtype=int))[n]
        target = self.checker.margins[i] + self.buffer_m
        if self.fixed_start:
            return Rows.distance(frame, i, d, grad, target, a=t[n], b=0.0)
        return Rows.distance(frame, i, d, grad, target, a=1.0 - t[n], b=t[n])


class Contact(NamedTuple):
    """Exact distance of one pair in one configuration, with its gradient."""

    pair: int
    distance: float
    margin: float
    gradient: np.ndarray

    @property
    def clearance(self) -> float:
        return self.distance - self.margin


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances between segments ``p1q1`` and ``p2q2`` (arrays ``(..., 3)``), vectorised."""
    from solvers.collision import closest_points_batch

    c1, c2 = closest_points_batch(p1, q1, p2, q2)
    return np.linalg.norm(c1 - c2, axis=-1)


#: Levels of midpoints at most in the bisection of :meth:`CollisionChecker.segments_clearance`
SEGMENT_DEPTH = 40

#: Configurations up to which :meth:`CollisionChecker._pair_bounds` takes the compiled closed form
COMPILED_BOUNDS_ROWS = 32


class CollisionChecker(BatchClearance):
    """Distances, gradients and exact clearance of many configurations, for the optimiser.

    Builds on :class:`solvers.clearance.BatchClearance` (geometry poses from
    :class:`~solvers.batch_kinematics.BatchKinematics` for all configurations at once,
    closed-form capsule contacts, FCL for other shapes, the exact :meth:`clearances`),
    and adds what the SQP needs: near pairs with distance gradients
    ``n · (J_b(p_b) − J_a(p_a))`` (witness points held fixed to their links) and the
    certified clearance of the straight joint-space segments between configurations.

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

    #: take the compiled certificate when it applies (off: the NumPy bisection; benchmarks and
    #: tests compare the two)
    use_segment_kernel: bool = True

    def __init__(self, collision: Any, joint_names: tuple[str, ...], pin_model: Any, *,
                 segment_tolerance_m: float = 1e-4, reach_m: float | None = None,
                 fcl_everywhere: bool = False) -> None:
        super().__init__(collision, joint_names, pin_model, fcl_everywhere=fcl_everywhere)
        self.segment_tolerance_m = segment_tolerance_m
        levers = np.array([self.kin.lever_bounds(g.link, self._t_local[i], self._radius[i])
                           for i, g in enumerate(self.geometries)])
        if reach_m is not None:
            levers = np.where(levers > 0, reach_m, 0.0)
        #: (G, nq): how far (m) a point of each geometry can move per radian of each joint
        self.geometry_levers = levers
        #: (nq,): the same for any geometry
        self.levers = levers.max(axis=0)
        self._pair_levers = levers[self.pa] + levers[self.pb]  # (P, nq)
        #: optional compiled ``q (nq,) -> distances (P,)`` of the same closed form (an object
        #: whose ``get()`` gives a :class:`solvers.codegen.CompiledFunction` or None, e.g. a
        #: :class:`solvers.codegen.Lazy`): with it :meth:`segments_clearance` runs in one C call
        self.compiled_distances: Any = None
        self._kernel: Any = None

    def remember(self, Q: np.ndarray, clearances: np.ndarray) -> None:
        """Keep per-pair clearances ``(K, P)`` of ``Q`` computed elsewhere by the same closed
        form (the compiled linearisation), so the exact check of ``Q`` reuses them."""
        self._remember(Q, clearances)

    def remember_path(self, Q: np.ndarray, kin: Any) -> None:
        """Compute and keep the per-pair clearances of the path ``Q`` from its kinematics
        ``kin`` (covering :attr:`links`), so that :meth:`clearances` of ``Q`` does not compute
        the kinematics again (only where the closed form is exact and ``Q`` has > 2 rows)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if not self.all_exact or Q.shape[0] <= 2 or self._cached_bounds(Q) is not None:
            return
        _kin, R, p = self._poses(Q, kin)
        self._remember(Q, self._lower_bounds(R, p))

    def _gradients(self, kin: Any, n: np.ndarray, i: np.ndarray, wa: np.ndarray, wb: np.ndarray,
                   normal: np.ndarray) -> np.ndarray:
        """``(M, nq)`` distance gradients ``n · (J_b(w_b) − J_a(w_a))`` for M queries at once."""
        from solvers.batch_kinematics import cross_matrix_apply

        la = self._link_of[self.pa[i]]
        lb = self._link_of[self.pb[i]]

        def point_jac(link: np.ndarray, w: np.ndarray) -> np.ndarray:
            r = w - kin.positions[n, link]
            return kin.jac_linear[n, link] - cross_matrix_apply(r, kin.jac_angular[n, link])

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

    # ------------------------------------------------------------ between configurations
    def motion_bound(self, dQ: np.ndarray) -> np.ndarray:
        """Upper bound (m) on how far any robot point moves along joint steps ``dQ (..., nq)``."""
        return np.abs(np.asarray(dQ, dtype=float)) @ self.levers

    def _pair_bounds(self, Q: np.ndarray, refine_below_m: float) -> np.ndarray:
        """``(K, P)`` lower bounds of every pair's clearance; exact (FCL) where the capsule
        bound is below ``refine_below_m`` (negative values there are true penetrations)."""
        lb = self._cached_bounds(Q)
        if lb is not None:
            return lb
        # the compiled closed form (one C call per row, ~10 µs) below the NumPy batch's fixed
        # cost (~0.5 ms): the bisection of a segment asks for 1, 2, 4, 8, ... midpoints
        if self.bounds_function is not None and self.all_exact and Q.shape[0] <= COMPILED_BOUNDS_ROWS:
            lb = self.bounds_function(Q)
            self._remember(Q, lb)
            return lb
        _kin, R, p = self._poses(Q)
        lb = self._lower_bounds(R, p)
        self._remember(Q, lb)
        for n, i in zip(*np.nonzero((lb < refine_below_m) & ~self.bound_is_exact)):
            lb[n, i] = self._query(R, p, n, i)[0] - self.margins[i]
        return lb

    def segments_clearance(self, Q: np.ndarray, *, tolerance_m: float | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Certify the straight joint-space segments between consecutive rows of ``Q``.

        Along a segment, a point of geometry g moves at most ``M_g = Σ_j |Δq_j| · lever_gj``
        (see ``BatchKinematics.lever_bounds``), so the distance of a pair (a, b) changes by at
        most ``M_ab = M_a + M_b`` over the segment (linearly bounded in the fraction t). With
        clearance lower bounds ``c_0, c_1`` at the ends, the pair's clearance is at least
        ``max(c_0 − M_ab·t, c_1 − M_ab·(1 − t)) ≥ (c_0 + c_1 − M_ab)/2`` everywhere on the
        segment (capsule bounds: exact for sphere/capsule pairs, FCL values for other near pairs). Segments with a pair whose bound
        is negative are bisected (bounds at the midpoints) until certified, until a
        configuration with negative clearance is found, or until ``M_ab < tolerance_m``
        (then the ends decide). Levels are breadth-first: every open sub-segment's midpoint is
        evaluated, the worst negative value of a level wins, and a segment stops opening once
        one is found. Where every pair is exact and :attr:`compiled_distances` is there, the
        bisection is one C call (:class:`solvers.segment_kernel.SegmentKernel`, the same
        semantics), else NumPy (:meth:`_bisect`).

        Returns:
            ``(K-1,)`` per segment: ``+inf`` if certified clear, else the (negative)
            clearance found; and the fraction of the segment where it was found (NaN).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        tolerance_m = self.segment_tolerance_m if tolerance_m is None else tolerance_m
        K = Q.shape[0]
        if K < 2:
            return np.full(0, np.inf), np.full(0, np.nan)
        refine = 0.02
        kernel = self._segment_kernel()
        if kernel is not None:  # the same bisection in one C call (all pairs exact: no refining)
            # one segment: the ends' remembered clearances (the linearisation left them), the
            # others computed in the same call and remembered
            rows = self._cached_rows(Q) if K <= 2 else self._pair_bounds(Q, refine)
            done = kernel(Q, rows, tolerance_m, SEGMENT_DEPTH)
            if done is not None:
                if K <= 2:
                    for r, row in enumerate(rows):
                        if row is None:
                            self._remember(Q[r:r + 1], done.clearances[r:r + 1])
                return done.worst, done.where
        return self._bisect(Q, self._pair_bounds(Q, refine), tolerance_m, refine)

    def _segment_kernel(self) -> Any:
        """The compiled certificate (:class:`solvers.segment_kernel.SegmentKernel`) of
        :attr:`compiled_distances`, or None where it does not apply: some pair's closed form is
        not exact (the bisection refines those with FCL), no compiled function (yet), or
        :attr:`use_segment_kernel` off."""
        if not (self.use_segment_kernel and self.all_exact and self.compiled_distances is not None):
            return None
        function = self.compiled_distances.get()
        if function is None or not segment_kernel.available():
            return None
        if self._kernel is None or self._kernel.distances is not function:
            self._kernel = segment_kernel.SegmentKernel(function, self.margins, self._pair_levers)
        return self._kernel

    def _bisect(self, Q: np.ndarray, c: np.ndarray, tolerance_m: float, refine: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`segments_clearance` of ``Q (K, nq)`` from the clearance bounds ``c (K, P)`` of
        its rows, in NumPy (the reference of the compiled certificate, and its fallback)."""
        K = Q.shape[0]
        worst = np.full(K - 1, np.inf)
        where = np.full(worst.shape, np.nan)
        pair_levers = self._pair_levers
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
        for _depth in range(SEGMENT_DEPTH):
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
        w, t = self.segments_clearance(np.array([qa, qb], dtype=float))  # (np.stack: 4 µs more)
        return float(w[0]), float(t[0])
