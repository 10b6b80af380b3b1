"""Streaming mode: one frame at a time, warm-started from the previous output.

Per frame, an SQP: linearise the cost terms (Gauss-Newton) and the near
collision pairs at the current guess, solve one 8-variable QP (built once, fixed
pattern: dense H, ``max_rows_per_frame`` distance rows), step, repeat until the
step is small and the *true* distances hold — at the frame and along the
joint-space segment from the previous output. A frame that does not get there
falls back to the nearest safe configuration on that segment (see
:func:`safe_along_segment`). Live use: :class:`StreamingSolver` keeps its state
between calls of :meth:`StreamingSolver.step`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from retarget.mapping.optimised.constraints import (
    SLACK_LINEAR,
    SLACK_QUADRATIC,
    Box,
    limit_box,
    trust_box,
    velocity_box,
)
from retarget.mapping.optimised.costs import PostureCost
from retarget.mapping.optimised.problem import FrameReport, Problem
from solvers.errors import QPError
from solvers.qp import INF, ConicQP


def safe_along_segment(checker: Any, q_safe: np.ndarray, q_target: np.ndarray,
                       iterations: int = 12) -> tuple[np.ndarray, float]:
    """The configuration closest to ``q_target`` on ``q_safe → q_target`` whose segment is clear.

    ``q_safe`` must be safe. Bisection on the fraction ``t``: ``q(t)`` is accepted when
    it and the segment ``q_safe → q(t)`` have clearance ≥ 0. Returns ``(q, t)``; ``t = 0``
    (holding ``q_safe``) when nothing better is found.
    """
    q_safe = np.asarray(q_safe, dtype=float)
    d = np.asarray(q_target, dtype=float) - q_safe

    def ok(t: float) -> bool:
        q = q_safe + t * d
        return checker.clearance(q) >= 0.0 and checker.segment_clearance(q_safe, q)[0] >= 0.0

    if ok(1.0):
        return q_safe + d, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return q_safe + lo * d, lo


#: The merit penalises distances below margin + MERIT_BUFFER·buffer, while the QP's rows ask
#: for margin + buffer: a step that the linearisation lets end slightly inside the buffer (sliding
#: along an obstacle) is then not rejected for it (the exact check still asks for the margin).
MERIT_BUFFER = 0.5


def _unconstrained_if_feasible(lin: dict[str, Any], box: Box, rows: int) -> np.ndarray | None:
    """The QP's solution when no constraint is active, else None.

    The Gauss-Newton step ``Δq = −H⁻¹g`` (zero slacks) minimises the strictly convex QP
    without constraints; if it lies in the box and satisfies every distance row, it is the
    constrained optimum too (all multipliers zero), so the QP call (~0.1 ms) is skipped.
    (A box-only active set in NumPy was measured slower than the QP call when bounds bind.)
    """
    dq = -np.linalg.solve(lin["Hk"], lin["gk"])
    if np.any(dq < box.lower) or np.any(dq > box.upper):
        return None
    if np.any(lin["A"][:, : dq.size] @ dq < lin["lba"]):
        return None
    return np.concatenate([dq, np.zeros(rows)])


def frame_is_safe(checker: Any, q: np.ndarray, q_previous: np.ndarray | None) -> tuple[bool, float, str]:
    """Exact check of one output frame and of the segment from the previous one."""
    c, pair = checker.clearance_with_pair(q)
    if c < 0.0:
        return False, c, f"clearance {c * 1000:.1f} mm at {pair}"
    if q_previous is not None:
        cs, t = checker.segment_clearance(q_previous, q)
        if cs < 0.0:
            return False, c, f"clearance {cs * 1000:.1f} mm between frames (t={t:.2f})"
    return True, c, ""


class StreamingSolver:
    """Frame-by-frame retargeting with one pre-built QP.

    Args:
        problem: the :class:`~retarget.mapping.optimised.problem.Problem`.
    """

    def __init__(self, problem: Problem, *, respect_velocity: bool | None = None) -> None:
        self.p = problem
        self.respect_velocity = (problem.options.respect_velocity if respect_velocity is None
                                 else respect_velocity)
        nq, S = problem.nq, problem.options.max_rows_per_frame
        self.rows = S
        # variables: Δq (nq) and one elastic slack per distance row (see trajectory.SLACK_*)
        h_pattern = np.zeros((nq + S, nq + S), dtype=bool)
        h_pattern[:nq, :nq] = True
        h_pattern[range(nq, nq + S), range(nq, nq + S)] = True
        a_pattern = np.hstack([np.ones((S, nq), dtype=bool), np.eye(S, dtype=bool)])
        self.qp = ConicQP(h_pattern, a_pattern, solver=problem.options.streaming_solver)
        self._H = np.zeros((nq + S, nq + S))
        self._H[range(nq, nq + S), range(nq, nq + S)] = SLACK_QUADRATIC
        self._A = np.hstack([np.zeros((S, nq)), np.eye(S)])
        self.smooth = PostureCost("previous_frame", problem.q_home, problem.weights.previous_frame)
        self.q_previous: np.ndarray | None = None
        self.t_previous: float | None = None
        # kinematics and contacts of the last linearised configuration: the next frame
        # starts where this one ended, so its first linearisation reuses them
        self._cache: tuple[bytes, Any, tuple[np.ndarray, ...]] | None = None
        #: the one-call CasADi linearisation (:mod:`.compiled`), built on first use if possible
        self._compiled: Any = None if problem.options.compiled_streaming else False
        self._params: np.ndarray | None = None

    def prepare(self) -> None:
        """Build the compiled linearisation now (~50 ms) rather than on the first step."""
        if self._compiled is None:
            from retarget.mapping.optimised.compiled import build

            self._compiled = build(self.p, self.smooth) or False
            if self._compiled:
                self.p.checker.bounds_function = self._compiled.clearances

    def _step_bound(self, q_prev: np.ndarray | None, dt: float) -> np.ndarray | None:
        """Largest per-joint change from the previous frame (rad), or None (unbounded).

        With ``respect_velocity``: the servo velocity limits × dt (live). Otherwise, when the
        frames start from the continuous best-pose seed (``initial="seed"``), the seed's own
        continuity bound (:func:`retarget.mapping.arm_seed.max_pitch_step_rad`, far above any
        servo): where the best pose swings round (an arm passing the shoulder line) the output
        follows over a few frames instead of flipping in one.
        """
        if q_prev is None or not math.isfinite(dt):
            return None
        if self.respect_velocity:
            return self.p.velocity * dt
        if self.p.options.initial == "seed":
            from retarget.mapping.arm_seed import max_pitch_step_rad

            return np.full(self.p.nq, max_pitch_step_rad(dt))
        return None

    def _dt(self, k: int) -> float:
        t = self.p.times
        if self.t_previous is None:
            return math.inf
        dt = float(t[k] - self.t_previous)
        if dt <= 0:
            dts = np.diff(t)
            dt = float(np.median(dts[dts > 0])) if np.any(dts > 0) else 1.0 / 30.0
        return dt

    def _rows(self, i: np.ndarray, d: np.ndarray, grad: np.ndarray,
              segment_rows: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, np.ndarray]:
        """The QP's distance rows: the ``rows`` tightest of the near pairs and segment rows."""
        p, opt = self.p, self.p.options
        target = p.checker.margins[i] + opt.buffer_m  # rows ask d + ∇d·Δq ≥ target
        frac = np.ones(i.size)
        if segment_rows is not None:  # (fraction, pair, distance, gradient) between frames
            ts, si, sd, sg = segment_rows
            i, d, grad, frac = (np.concatenate([x, y]) for x, y in ((i, si), (d, sd), (grad, sg), (frac, ts)))
            target = np.concatenate([target, p.checker.margins[si] + opt.buffer_m])
        order = np.argsort(d - target)[: self.rows]
        A = self._A.copy()
        lba = np.full(self.rows, -INF)
        A[: order.size, : p.nq] = frac[order, None] * grad[order]
        lba[: order.size] = target[order] - d[order]
        return A, lba

    def _linearise_compiled(self, k: int, q: np.ndarray, segment_rows: tuple[np.ndarray, ...] | None,
                            model: bool) -> dict[str, Any] | None:
        """:meth:`_linearise` by one CasADi call; None where it does not apply (crossing cores)."""
        p, opt = self.p, self.p.options
        cf = self._compiled
        if model:
            out = cf.evaluate(q, self._params)
            if out is None:
                return None
            Hk, gk, cost, d_all, J_all = out
        else:
            cost, d_all = cf.value(q, self._params)
        clearance = d_all - p.checker.margins
        # the same closed form the checker evaluates (tests: equal to 1e-9), so its exact
        # check of q need not recompute the kinematics
        p.checker._remember(q[None], clearance[None])
        near = np.flatnonzero(clearance < opt.trigger_m)
        lin = {"k": k, "q": q, "segment_rows": segment_rows, "active": near, "cost": cost,
               "penalty": SLACK_LINEAR * float(np.sum(np.maximum(0.0, p.checker.margins[near] + MERIT_BUFFER
                                                                  * opt.buffer_m - d_all[near])))}
        lin["merit"] = cost + lin["penalty"]
        if model:
            lin["A"], lin["lba"] = self._rows(near, d_all[near], J_all[near], segment_rows)
            H = self._H.copy()
            H[: p.nq, : p.nq] = Hk
            lin.update(H=H, g=np.concatenate([gk, np.full(self.rows, SLACK_LINEAR)]), Hk=Hk, gk=gk)
        return lin

    def _linearise(self, k: int, q: np.ndarray, extra: list[Any],
                   segment_rows: tuple[np.ndarray, ...] | None, *, model: bool = True) -> dict[str, Any]:
        """QP numbers at ``q`` and the merit (frame costs + collision penalty).

        With ``model=False`` only the merit (what the trust-region test needs);
        :meth:`_with_model` adds the Gauss-Newton blocks and rows when the next QP needs them.
        """
        if self._compiled:
            lin = self._linearise_compiled(k, q, segment_rows, model)
            if lin is not None:
                lin["extra"] = extra
                return lin
        p, opt = self.p, self.p.options
        key = q.tobytes()
        if self._cache is not None and self._cache[0] == key:
            kin, near = self._cache[1], self._cache[2]  # the previous frame ended here
        else:
            kin = p.kin.compute(q[None])
            _n, i, d, grad = p.checker.contact_arrays(q[None], opt.trigger_m, kin)
            near = (i, d, grad)
            self._cache = (key, kin, near)
        A, lba = self._rows(*near, segment_rows)
        lin = {"k": k, "kin": kin, "extra": extra, "A": A, "lba": lba, "active": near[0],
               "penalty": SLACK_LINEAR * float(np.sum(np.maximum(0.0, p.checker.margins[near[0]] + MERIT_BUFFER
                                                                  * opt.buffer_m - near[1])))}
        if model:
            return self._with_model(lin)
        lin["cost"] = float(p.frame_values(kin, np.array([k]), extra)[0])
        lin["merit"] = lin["cost"] + lin["penalty"]
        return lin

    def _with_model(self, lin: dict[str, Any]) -> dict[str, Any]:
        if "Hk" in lin:
            return lin
        if "kin" not in lin:  # a compiled merit evaluation: evaluate the model there
            return self._linearise(lin["k"], lin["q"], lin["extra"], lin["segment_rows"])
        p = self.p
        Hk, gk, cost = p.frame_blocks(lin["kin"], np.array([lin["k"]]), lin["extra"])
        H = self._H.copy()
        H[: p.nq, : p.nq] = Hk[0]
        lin.update(H=H, g=np.concatenate([gk[0], np.full(self.rows, SLACK_LINEAR)]), Hk=Hk[0], gk=gk[0],
                   cost=float(cost[0]), merit=float(cost[0]) + lin["penalty"])
        return lin

    def step(self, k: int, guess: np.ndarray | None = None) -> tuple[np.ndarray, FrameReport]:
        """Solve frame ``k`` of the problem; returns the configuration and its report.

        SQP with a trust region that shrinks when the merit (frame costs + collision
        penalty) does not drop as the QP predicted, and grows when it does.
        """
        p, opt = self.p, self.p.options
        t0 = time.perf_counter()
        report = FrameReport()
        q_prev = self.q_previous
        if guess is not None:
            q = np.clip(np.asarray(guess, dtype=float), p.lower, p.upper)
        else:
            q = q_prev.copy() if q_prev is not None else p.initial_guess()[k]
        extra = []
        if q_prev is not None and self.smooth.weight > 0:
            self.smooth.set_reference(q_prev)
            extra = [self.smooth]
        dt = self._dt(k)
        step_bound = self._step_bound(q_prev, dt)
        if guess is not None and step_bound is not None:
            # a seed farther than one bounded step: start at the bound toward it
            q = np.clip(q, q_prev - step_bound, q_prev + step_bound)
        if self._compiled is None:
            self.prepare()
        if self._compiled:
            self._params = self._compiled.parameters(k, q_prev if extra else None)
        segment_rows: tuple[np.ndarray, ...] | None = None
        active: set[int] = set()
        status = "max_iterations"
        verified: tuple[bool, float, str] | None = None
        radius = opt.trust_region_rad
        lin = self._linearise(k, q, extra, segment_rows)
        for it in range(opt.max_iterations):
            report.iterations = it + 1
            active.update(lin["active"].tolist())
            box = limit_box(q, p.lower, p.upper).intersect(trust_box(q, radius))
            if step_bound is not None:
                box = box.intersect(velocity_box(q, q_prev, step_bound, 1.0))
            box = Box(np.minimum(box.lower, 0.0), np.maximum(box.upper, 0.0))  # Δq = 0 always allowed
            lbx = np.concatenate([box.lower, np.zeros(self.rows)])
            ubx = np.concatenate([box.upper, np.full(self.rows, INF)])
            lin = self._with_model(lin)
            x = _unconstrained_if_feasible(lin, box, self.rows)
            if x is None:
                try:
                    # cold start: on an 8-variable QP warm starting measured no faster (DAQP) or slower
                    x = self.qp.solve(lin["H"], lin["g"], lin["A"], lin["lba"], None, lbx, ubx,
                                      warm_start=False).x
                except QPError as exc:
                    status, report.reason = "qp_failed", str(exc)
                    break
            dq = x[: p.nq]
            step = float(np.max(np.abs(dq)))
            q_new = np.clip(q + dq, p.lower, p.upper)
            if step < opt.step_tolerance_rad:
                q = q_new
                verified = frame_is_safe(p.checker, q, q_prev)
                if verified[0]:
                    status = "solved"
                    break
                # a violation the rows did not see (between frames or out of slots)
                if q_prev is not None:
                    cs, tfrac = p.checker.segment_clearance(q_prev, q)
                    if cs < 0.0 and 0.0 < tfrac < 1.0:
                        q_t = q_prev + tfrac * (q - q_prev)
                        _n, si, sd, sg = p.checker.contact_arrays(q_t[None], 0.0)
                        segment_rows = (np.full(si.size, tfrac), si, sd, sg)
                lin = self._linearise(k, q, extra, segment_rows)
                continue
            lin_new = self._linearise(k, q_new, extra, segment_rows, model=False)
            predicted = lin["merit"] - (lin["cost"] + lin["gk"] @ dq + 0.5 * dq @ lin["Hk"] @ dq
                                        + SLACK_LINEAR * float(np.sum(x[p.nq:])))
            actual = lin["merit"] - lin_new["merit"]
            if actual < 0.0 and predicted <= 1e-6 * (1e-3 + abs(lin["merit"])):
                # the model promised (next to) nothing and the step made it worse: q is already
                # a stationary point up to round-off; stop here, pending the exact check
                verified = frame_is_safe(p.checker, q, q_prev)
                if verified[0]:
                    status = "solved"
                    break
            if actual >= 0.0:
                q, lin = q_new, lin_new
                if actual >= 0.9 * predicted and step < 0.9 * radius:
                    # The Gauss-Newton model was accurate and the trust region did not bind:
                    # the next step would be tiny. Converged, pending the exact check.
                    verified = frame_is_safe(p.checker, q, q_prev)
                    if verified[0]:
                        status = "solved"
                        break
                if actual < 0.25 * predicted:
                    radius = 0.5 * step
                elif actual > 0.75 * predicted and step > 0.9 * radius:
                    radius = min(2.0 * radius, opt.trust_region_rad)
            else:
                radius = 0.25 * step
            radius = max(radius, 0.5 * opt.step_tolerance_rad)
        report.status = status
        report.active_pairs = sorted(p.checker.pair_name(i) for i in active)
        safe, c, why = verified if status == "solved" and verified else frame_is_safe(p.checker, q, q_prev)
        if not safe:
            base = q_prev if q_prev is not None else p.q_home
            q, tfrac = safe_along_segment(p.checker, base, q)
            report.status = "fallback"
            report.reason = (report.reason + "; " if report.reason else "") + why + f"; held at t={tfrac:.3f}"
            c = p.checker.clearance(q)
        report.min_clearance_m = float(c)
        self.q_previous = q.copy()
        self.t_previous = float(p.times[k])
        report.time_ms = (time.perf_counter() - t0) * 1e3
        return q, report

    def run(self, *, independent: bool = False) -> tuple[np.ndarray, list[FrameReport]]:
        """Every frame in order.

        With ``independent`` (key-pose sets) each frame is solved on its own: no previous
        frame (no smoothing, no velocity bound, no segment check), started from the
        linear mapping, falling back toward the home pose.
        """
        Q = np.empty((self.p.N, self.p.nq))
        reports = []
        for k in range(self.p.N):
            if independent:
                self.q_previous = self.t_previous = None
                Q[k], rep = self.step(k, guess=self.p.initial_guess_frame(k))
            elif self.p.options.initial == "seed":  # the frame's best reachable pose (continuous)
                Q[k], rep = self.step(k, guess=self.p.initial_guess_frame(k))
            else:
                Q[k], rep = self.step(k)
            reports.append(rep)
        return Q, reports
