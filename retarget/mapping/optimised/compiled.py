"""One frame's linearisation as a single CasADi function (streaming's fast path).

Streaming solves one 8-joint frame at a time, so NumPy's per-call overhead, not
arithmetic, sets its speed: a linearisation is ~100 small array operations. This
module writes the same quantities symbolically once — forward kinematics of the
Pinocchio model's revolute chain, the direction and posture residuals, the
closed-form capsule distances of every checked pair (:func:`solvers.collision.
capsule_contacts`' formulas) — and lets CasADi differentiate them, so a
linearisation is one call: ``(q, frame parameters) → (H, g, cost, d, ∂d/∂q)``.

Same numbers as the NumPy path (tests compare them to 1e-9), except where two core
segments cross (the distance is not differentiable there): those pairs are flagged and
the caller takes the NumPy path. Used only when every frame cost is a direction or
posture term and every pair is a sphere/capsule pair (QTrobot's defaults);
:func:`build` returns None otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.mapping.optimised.costs import DirectionCost, PostureCost
from retarget.metrics.pose import SAGITTAL

#: Core segments closer than this (m) count as crossing (no gradient; NumPy path).
CROSSING_M = 1e-9

_FUNCTIONS: dict[tuple[Any, ...], tuple[Any, ...]] = {}


def _rot(ca: Any, axis: np.ndarray, angle: Any) -> Any:
    K = ca.SX(np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]]))
    return ca.SX.eye(3) + ca.sin(angle) * K + (1.0 - ca.cos(angle)) * (K @ K)


def _clip01(ca: Any, x: Any) -> Any:
    return ca.fmin(ca.fmax(x, 0.0), 1.0)


def _closest_gap(ca: Any, a0: Any, a1: Any, b0: Any, b1: Any, eps: float) -> Any:
    """Vector between the closest points of two segments (the clamped parametric method,
    with the same branches as :func:`solvers.collision.closest_points_batch`)."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e, b = ca.dot(d1, d1), ca.dot(d2, d2), ca.dot(d1, d2)
    c, f = ca.dot(d1, r), ca.dot(d2, r)
    denom = a * e - b * b
    a_ok, e_ok = a > eps, e > eps
    safe_a = ca.if_else(a_ok, a, 1.0)
    safe_e = ca.if_else(e_ok, e, 1.0)
    general = denom > eps * eps
    s = ca.if_else(general, _clip01(ca, (b * f - c * e) / ca.if_else(general, denom, 1.0)), 0.0)
    t = (b * s + f) / safe_e
    s = ca.if_else(t < 0.0, _clip01(ca, -c / safe_a), ca.if_else(t > 1.0, _clip01(ca, (b - c) / safe_a), s))
    t = _clip01(ca, t)
    s = ca.if_else(a_ok, s, 0.0)
    t = ca.if_else(a_ok, t, _clip01(ca, f / safe_e))
    t = ca.if_else(e_ok, t, 0.0)
    s = ca.if_else(ca.logic_or(e_ok, ca.logic_not(a_ok)), s, _clip01(ca, -c / safe_a))
    return (b0 + t * d2) - (a0 + s * d1)


class CompiledFrame:
    """``evaluate(q, params) -> (H, g, cost, distances, gradients)`` for one frame.

    Args:
        problem: the streaming :class:`~.problem.Problem` (its kinematics, checker, weights).
        smooth: the solver's previous-frame :class:`~.costs.PostureCost` (its reference and
            weight are parameters, so one function serves every frame).
    """

    def __init__(self, problem: Any, smooth: PostureCost) -> None:
        p = self.p = problem
        self.smooth = smooth
        self.direction = next(t for t in p.frame_costs if isinstance(t, DirectionCost))
        self.postures = [t for t in p.frame_costs if isinstance(t, PostureCost)]
        # building the functions costs ~50 ms: one set per robot, collision model and weights
        key = (id(p.model), id(p.checker.collision), p.weights, tuple(t.name for t in self.postures))
        if key not in _FUNCTIONS:
            if len(_FUNCTIONS) > 8:
                _FUNCTIONS.clear()
            _FUNCTIONS[key] = (p.model, p.checker.collision, *self._build())  # (keeps the ids alive)
        self._full, self._value, self.n_params, self.P = _FUNCTIONS[key][2:]
        self.nq = p.nq

    def _build(self) -> tuple[Any, Any, int, int]:
        import casadi as ca

        from solvers.collision import _DEGENERATE_M2

        p = self.p
        kin, chk = p.kin, p.checker
        nq = p.nq
        direction = self.direction
        L = len(direction.links)
        q = ca.SX.sym("q", nq)
        targets = ca.SX.sym("targets", 3 * L)
        scale = ca.SX.sym("scale", L)
        refs = ca.SX.sym("refs", nq * (len(self.postures) + 1))  # posture references, then previous
        w_prev = ca.SX.sym("w_prev")
        # forward kinematics of the joints, in BatchKinematics' order (parents first)
        R = {0: ca.SX.eye(3)}
        o = {0: ca.SX.zeros(3)}
        for jid, parent, Rp, tp, axis in kin._joints:
            o[jid] = o[parent] + R[parent] @ ca.SX(tp)
            R[jid] = (R[parent] @ ca.SX(Rp)) @ _rot(ca, axis, q[kin._col_of_joint[jid]])
        frame_R, frame_p = {}, {}
        for name, (_fid, parent, Rf, tf, _anc) in zip(kin.frame_names, kin._frames):
            frame_R[name] = R[parent] @ ca.SX(Rf)
            frame_p[name] = o[parent] + R[parent] @ ca.SX(tf)
        # residuals, each scaled by √weight, stacked
        res = []
        for k, link in enumerate(direction.links):
            if link.robot_axis is not None:
                v = frame_R[link.robot_from][:, link.robot_axis]
            else:
                v = frame_p[link.robot_to] - frame_p[link.robot_from]
            if link.sagittal:
                v = v * ca.SX(SAGITTAL)
            u = v / ca.norm_2(v)
            res.append((u - targets[3 * k: 3 * k + 3]) * scale[k] * np.sqrt(direction.weight))
        for j, term in enumerate(self.postures):
            mask = np.ones(nq) if term.joints is None else term.joints
            res.append((q - refs[nq * j: nq * (j + 1)]) * ca.SX(mask) * np.sqrt(term.weight))
        res.append((q - refs[nq * len(self.postures):]) * ca.sqrt(w_prev))
        r = ca.vertcat(*res)
        J = ca.jacobian(r, q)
        H = J.T @ J + p.weights.damping * ca.SX.eye(nq)
        g = J.T @ r
        cost = 0.5 * ca.dot(r, r)
        # closed-form capsule distances of every pair
        dists, crossing = [], []
        for a, b in zip(chk.pa, chk.pb):
            ends = []
            for gidx in (a, b):
                link = chk.links[chk._link_of[gidx]]
                Rl, pl = frame_R[link], frame_p[link]
                Rg = Rl @ ca.SX(chk._R_local[gidx])
                pg = pl + Rl @ ca.SX(chk._t_local[gidx])
                h = Rg @ ca.SX(chk._half_axis[gidx])
                ends.append((pg - h, pg + h))
            gap = _closest_gap(ca, ends[0][0], ends[0][1], ends[1][0], ends[1][1], _DEGENERATE_M2)
            length = ca.norm_2(gap)
            dists.append(length - chk._capsule_radius[a] - chk._capsule_radius[b])
            crossing.append(length < CROSSING_M)
        d = ca.vertcat(*dists)
        Jd = ca.jacobian(d, q)
        params = ca.vertcat(targets, scale, refs, w_prev)
        x = ca.vertcat(q, params)
        full = ca.Function("frame_linearisation", [x],
                           [ca.vertcat(ca.vec(H), g, cost, d, ca.vec(Jd), ca.vertcat(*crossing))])
        value = ca.Function("frame_value", [x], [ca.vertcat(cost, d)])
        return full, value, int(params.numel()), len(dists)

    def parameters(self, k: int, q_previous: np.ndarray | None) -> np.ndarray:
        """Frame ``k``'s parameter vector (targets, scales, references, previous-frame weight)."""
        # the problem's current terms (live use swaps them every frame; same kinds, same order)
        d = next(t for t in self.p.frame_costs if isinstance(t, DirectionCost))
        postures = [t for t in self.p.frame_costs if isinstance(t, PostureCost)]
        refs = [t.reference[0] if t.reference.shape[0] == 1 else t.reference[k] for t in postures]
        prev = q_previous if q_previous is not None else np.zeros(self.nq)
        w = self.smooth.weight if q_previous is not None else 0.0
        return np.concatenate([d.targets[k].ravel(), d.scale[k], *refs, prev, [w]])

    def evaluate(self, q: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """``(H, g, cost, d (P,), ∂d/∂q (P, nq))``, or None where a pair's cores cross."""
        out = np.asarray(self._full(np.concatenate([q, params]))).ravel()
        nq, P = self.nq, self.P
        H = out[: nq * nq].reshape(nq, nq, order="F")
        o = nq * nq
        g = out[o: o + nq]
        cost = float(out[o + nq])
        o += nq + 1
        d = out[o: o + P]
        o += P
        Jd = out[o: o + P * nq].reshape(P, nq, order="F")
        o += P * nq
        if np.any(out[o:] > 0.5):
            return None
        return H, g, cost, d, Jd

    def clearances(self, Q: np.ndarray) -> np.ndarray:
        """``(K, P)`` clearances (distance − margin) of configurations ``Q (K, nq)``."""
        zeros = np.zeros(self.n_params)
        return np.stack([self.value(q, zeros)[1] for q in np.atleast_2d(Q)]) - self.p.checker.margins

    def value(self, q: np.ndarray, params: np.ndarray) -> tuple[float, np.ndarray]:
        """``(cost, d (P,))`` without derivatives."""
        out = np.asarray(self._value(np.concatenate([q, params]))).ravel()
        return float(out[0]), out[1:]


def build(problem: Any, smooth: PostureCost) -> CompiledFrame | None:
    """A :class:`CompiledFrame` if the problem has only the terms it knows, else None."""
    known = all(isinstance(t, (DirectionCost, PostureCost)) for t in problem.frame_costs)
    directions = sum(isinstance(t, DirectionCost) for t in problem.frame_costs)
    if not known or directions != 1 or not problem.checker.all_exact:
        return None
    return CompiledFrame(problem, smooth)
