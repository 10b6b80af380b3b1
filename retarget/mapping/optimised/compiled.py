"""One frame's linearisation as a single CasADi function, generated from the cost terms.

Streaming solves one 8-joint frame at a time, so NumPy's per-call overhead, not
arithmetic, sets its speed: a linearisation is ~100 small array operations. Here the
frame terms' own symbolic residuals (:meth:`~.costs.FrameTerm.expression`, on the
symbolic forward kinematics of :meth:`solvers.batch_kinematics.BatchKinematics.symbolic`)
and the collision checker's closed-form capsule distances
(:meth:`solvers.clearance.BatchClearance.symbolic_distances`) are stacked once and
CasADi differentiates them, so a linearisation is one call:
``(q, parameters) → (H, g, cost, d, ∂d/∂q)``. Nothing here knows which terms there are:
a new term with an :meth:`~.costs.FrameTerm.expression` is compiled like the others.

Same numbers as the NumPy path (tests compare them to 1e-9), except where two core
segments cross (the distance is not differentiable there): those pairs are flagged and
the caller takes the NumPy path. :func:`build` returns None when some term has no
symbolic form or some collision pair is not a sphere/capsule pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: Core segments closer than this (m) count as crossing (no gradient; NumPy path).
CROSSING_M = 1e-9



class CompiledFrame:
    """``evaluate(q, params) -> (H, g, cost, distances, gradients)`` for one frame.

    Built by :func:`build`. The parameter vector (:meth:`parameters`) holds every term's
    per-frame numbers and its weight, so one function serves every frame and every weight.
    """

    def __init__(self, problem: Any, functions: tuple[Any, ...], n_params: int) -> None:
        self.nq = problem.nq
        self.margins = problem.checker.margins
        self._full, self._value, self._distances = functions
        # generated C (solvers.codegen) where a compiler is present: no per-call VM overhead
        from solvers.codegen import HOT_CFLAGS, Lazy

        # called per SQP iteration of every streaming frame, per frame of every warm-start pass
        # and per midpoint of the segment certificate: optimised code (solvers.codegen.HOT_CFLAGS)
        self._full_c, self._value_c = (Lazy(f, flags=HOT_CFLAGS) for f in functions[:2])
        # the distances alone: the collision model's own library (its playback checks call it),
        # the same closed form of the same numbers, so one build serves both
        self._distances_c = _engine_distances(problem) or Lazy(functions[2], flags=HOT_CFLAGS)
        self.n_params = n_params
        self.P = len(self.margins)

    @staticmethod
    def parameters(terms: Sequence[Any], k: int) -> np.ndarray:
        """Frame ``k``'s parameters: each term's :meth:`~.costs.FrameTerm.parameters`, then the weights."""
        return np.concatenate([*(t.parameters(k) for t in terms), [t.weight for t in terms]])

    @staticmethod
    def parameter_matrix(terms: Sequence[Any], frames: np.ndarray) -> np.ndarray:
        """``(n, n_params)``: :meth:`parameters` of each of ``frames``, built by whole columns."""
        frames = np.asarray(frames, dtype=int)
        weights = np.broadcast_to(np.array([t.weight for t in terms], dtype=float), (frames.size, len(terms)))
        return np.concatenate([*(t.parameter_rows(frames) for t in terms), weights], axis=1)

    def evaluate_many(self, Q: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """:meth:`evaluate` of every row of ``Q (n, nq)`` with ``params (n, n_params)`` in one C
        loop: ``(H (n, nq, nq), g (n, nq), cost (n,), d (n, P), ∂d/∂q (n, P, nq))``.

        None when the generated C is not loaded yet (per row, CasADi's interpreter costs more
        than the NumPy path) or where some frame's cores cross (the NumPy path decides there).
        """
        c = self._full_c.get()
        if c is None:
            return None
        out = c.many(np.concatenate([np.asarray(Q, dtype=float), params], axis=1))
        n, nq, P = out.shape[0], self.nq, self.P
        o = nq * nq
        if np.any(out[:, o + nq + 1 + P + P * nq:] > 0.5):
            return None
        H = out[:, :o].reshape(n, nq, nq).transpose(0, 2, 1)  # column-major blocks (symmetric anyway)
        g = out[:, o: o + nq]
        cost = out[:, o + nq]
        o += nq + 1
        d = out[:, o: o + P]
        o += P
        Jd = out[:, o: o + P * nq].reshape(n, nq, P).transpose(0, 2, 1)
        return H, g, cost, d, Jd

    def evaluate(self, q: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """``(H, g, cost, d (P,), ∂d/∂q (P, nq))``, or None where a pair's cores cross."""
        x = np.concatenate([q, params])
        c = self._full_c.get()
        out = c(x) if c is not None else np.asarray(self._full(x)).ravel()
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

    def value(self, q: np.ndarray, params: np.ndarray) -> tuple[float, np.ndarray]:
        """``(cost, d (P,))`` without derivatives."""
        x = np.concatenate([q, params])
        c = self._value_c.get()
        out = c(x) if c is not None else np.asarray(self._value(x)).ravel()
        return float(out[0]), out[1:]

    @property
    def compiled_distances(self) -> Any:
        """``get()`` -> the generated-C ``q (nq,) -> d (P,)`` (:class:`solvers.codegen.CompiledFunction`)
        once built, else None (the checker's compiled segment certificate calls it from C)."""
        return self._distances_c

    def clearances(self, Q: np.ndarray) -> np.ndarray:
        """``(K, P)`` clearances (distance − margin) of configurations ``Q (K, nq)``."""
        Q = np.atleast_2d(Q)
        c = self._distances_c.get()
        if c is not None and Q.shape[0] > 1:  # one C loop over the rows
            return c.many(Q) - self.margins
        f = c or (lambda q: np.asarray(self._distances(q)).ravel())
        return np.stack([f(q) for q in Q]) - self.margins


def _engine_distances(problem: Any) -> Any:
    """The compiled distances of the collision model's clearance engine for the problem's joint
    order (:meth:`solvers.clearance.BatchClearance.distances_function`), or None where its
    numbers are not the problem checker's (another kinematic model) or code generation is off."""
    checker = problem.checker
    engine = checker.collision.batch_clearance(tuple(problem.model.joint_names))
    if engine.distances_key() != checker.distances_key():
        return None
    return engine.distances_function()


def _functions(problem: Any, terms: Sequence[Any]) -> tuple[tuple[Any, ...], int] | None:
    import casadi as ca

    nq = problem.nq
    q = ca.SX.sym("q", nq)
    fk = problem.kin.symbolic(q)
    params = [ca.SX.sym(f"p{j}", int(t.parameter_size)) for j, t in enumerate(terms)]
    weights = ca.SX.sym("w", len(terms))
    residuals = []
    for j, (term, p) in enumerate(zip(terms, params)):
        r = term.expression(fk, p)
        if r is NotImplemented:
            return None
        residuals.append(ca.sqrt(weights[j]) * r)
    r = ca.vertcat(*residuals)
    J = ca.jacobian(r, q)
    H = J.T @ J + problem.weights.damping * ca.SX.eye(nq)
    g = J.T @ r
    cost = 0.5 * ca.dot(r, r)
    d, crossing = problem.checker.symbolic_distances(fk, CROSSING_M)
    Jd = ca.jacobian(d, q)
    x = ca.vertcat(q, *params, weights)
    full = ca.Function("frame_linearisation", [x], [ca.vertcat(ca.vec(H), g, cost, d, ca.vec(Jd), crossing)])
    value = ca.Function("frame_value", [x], [ca.vertcat(cost, d)])
    distances = ca.Function("frame_distances", [q], [d])
    return (full, value, distances), int(x.numel()) - nq


def build(problem: Any, terms: Sequence[Any]) -> CompiledFrame | None:
    """A :class:`CompiledFrame` of ``terms`` (the frame terms of one streaming step, in the
    order :meth:`CompiledFrame.parameters` will be given them), or None if it cannot apply."""
    if not problem.checker.all_exact:
        return None
    # building costs ~50 ms: one set per robot, collision model, damping and term structure
    # (kept with the kinematic model; the collision model is part of the key, held by it)
    key = ("compiled_frame", problem.checker.collision, problem.weights.damping,
           tuple(t.structure() for t in terms), tuple(int(t.parameter_size) for t in terms))
    built, frames = problem.model.derived(key, lambda: (_functions(problem, terms), {}))
    if built is None:
        return None
    # one CompiledFrame per margins too (live builds a step's terms anew every frame)
    mkey = problem.checker.margins.tobytes()
    if mkey not in frames:
        frames[mkey] = CompiledFrame(problem, *built)
    # the checker's segment certificate calls the same closed form from C (solvers.segment_kernel)
    problem.checker.compiled_distances = frames[mkey].compiled_distances
    return frames[mkey]
