"""Streaming mode: one frame at a time, warm-started from the previous output.

Per frame, the SQP of :func:`~.sqp.trust_region_sqp` on a dense one-frame
:class:`~.sqp.QPLayout` (8 steps + ``max_rows_per_frame`` elastic distance rows, built
once): linearise the cost terms (Gauss-Newton; by one compiled CasADi call when the terms
allow, :mod:`.compiled`) and the near collision pairs at the current guess, solve, step,
repeat until the step is small and the *true* distances hold — at the frame and along the
joint-space segment from the previous output. A frame that does not get there falls back
to the nearest safe configuration on that segment (see :func:`safe_along_segment`). Live
use: :class:`StreamingSolver` keeps its state between calls of :meth:`StreamingSolver.step`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from retarget.mapping.optimised.constraints import (
    SLACK_LINEAR,
    Box,
    FrameCollision,
    JointBox,
    Rows,
    SegmentCollision,
    VelocityBound,
)
from retarget.mapping.optimised.costs import PostureCost
from retarget.mapping.optimised.problem import FrameReport, Problem
from retarget.mapping.optimised.sqp import Linearisation, QPLayout, trust_region_sqp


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


def frame_is_safe(checker: Any, q: np.ndarray, q_previous: np.ndarray | None,
                  known_clearance: float | None = None) -> tuple[bool, float, str]:
    """Exact check of one output frame and of the segment from the previous one.

    ``known_clearance``: the frame's exact clearance (m) if a batch check found it already
    (then only the segment is checked)."""
    if known_clearance is not None and known_clearance >= 0.0:
        c = float(known_clearance)
    else:
        c, pair = checker.clearance_with_pair(q)
        if c < 0.0:
            return False, c, f"clearance {c * 1000:.1f} mm at {pair}"
    if q_previous is not None:
        cs, t = checker.segment_clearance(q_previous, q)
        if cs < 0.0:
            return False, c, f"clearance {cs * 1000:.1f} mm between frames (t={t:.2f})"
    return True, c, ""


def recheck_changed(checker: Any, Q: np.ndarray, clearance: np.ndarray, segments: np.ndarray,
                    changed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact per-frame clearances ``(N,)`` and segment certificates ``(N-1,)`` of ``Q`` (as
    ``checker.clearances(Q, exact=True)`` and ``checker.segments_clearance(Q)`` give them), from
    those of the path before the frames ``changed (N,)`` were replaced: only the changed frames
    and the segments that touch them (per run of consecutive changed frames) are checked again."""
    c = np.array(clearance, dtype=float, copy=True)
    seg = np.array(segments, dtype=float, copy=True)
    idx = np.flatnonzero(changed)
    if idx.size == 0:
        return c, seg
    c[idx] = checker.clearances(Q[idx], exact=True)[0]
    N = Q.shape[0]
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        a, b = max(int(run[0]) - 1, 0), min(int(run[-1]) + 1, N - 1)
        if b > a:
            seg[a:b] = checker.segments_clearance(Q[a:b + 1])[0]
    return c, seg


class StreamingSolver:
    """Frame-by-frame retargeting with one pre-built QP (the :class:`~.sqp.SQPModel` of one frame).

    Args:
        problem: the :class:`~retarget.mapping.optimised.problem.Problem`.
        respect_velocity: bound each step by the servo velocity (default: the option).
    """

    def __init__(self, problem: Problem, *, respect_velocity: bool | None = None) -> None:
        self.p = problem
        self.options = opt = problem.options.streaming
        self.respect_velocity = opt.respect_velocity if respect_velocity is None else respect_velocity
        nq = problem.nq
        self.layout = QPLayout(1, nq, opt.max_rows_per_frame, np.ones((nq, nq), dtype=bool),
                               solver=opt.streaming_solver, warm_start=False)
        # cold start: on an 8-variable QP warm starting measured no faster (DAQP) or slower
        self.lower, self.upper = problem.lower, problem.upper
        self.joint_box = JointBox(problem.lower, problem.upper)
        self.frame_collision = FrameCollision(problem.checker, opt.trigger_m, opt.buffer_m, opt.merit_buffer)
        self.segment_collision = SegmentCollision(problem.checker, opt.buffer_m, fixed_start=True)
        #: the previous-frame smoothing term (weight 0 while there is no previous frame)
        self.smooth = PostureCost("previous_frame", problem.q_home, 0.0)
        self.q_previous: np.ndarray | None = None
        self.t_previous: float | None = None
        #: ``(N, nq)`` rad replacing the problem's seeded step bounds (a repair that lowered
        #: some: :func:`retarget.mapping.arm_seed.tighten_needless`), or None
        self.step_bounds: np.ndarray | None = None
        # kinematics and contacts of the last linearised configuration: the next frame
        # starts where this one ended, so its first linearisation reuses them
        self._cache: tuple[bytes, Any, tuple[np.ndarray, ...]] | None = None
        #: the one-call CasADi linearisation (:mod:`.compiled`), built on first use if possible
        self._compiled: Any = None if opt.compiled_streaming else False
        self._compiled_for: Any = None
        # the frame being solved
        self._k = 0
        self._terms: list[Any] = []
        self._params: np.ndarray | None = None
        self._no_rows = self._segment_rows = Rows.empty(nq)
        self._velocity: VelocityBound | None = None
        self._verified: tuple[bool, float, str] | None = None
        self._active: set[int] = set()
        #: offline pass (:meth:`run`): each frame's exact check is left to one batch check of
        #: the whole path afterwards (:meth:`repair_path`), the costliest part of a step
        self._deferring = False

    def terms(self) -> list[Any]:
        """The frame terms of a step: the problem's, then the previous-frame term."""
        return [*self.p.frame_costs, self.smooth]

    def prepare(self) -> None:
        """Build the compiled linearisation now (~50 ms) rather than on the first step."""
        if self._compiled is not False and self._compiled_for is not self.p.frame_costs:
            from retarget.mapping.optimised.compiled import build

            self._compiled = build(self.p, self.terms()) or False
            self._compiled_for = self.p.frame_costs
            if self._compiled:
                self.p.checker.bounds_function = self._compiled.clearances

    def _step_bound(self, k: int, q_prev: np.ndarray | None, dt: float) -> np.ndarray | None:
        """Largest per-joint change from the previous frame into frame ``k`` (rad), or None
        (unbounded).

        With ``respect_velocity``: the servo velocity limits × dt (live). Otherwise, when the
        frames start from the continuous best-pose seed (``initial="seed"``), the seed's own
        continuity bound (:attr:`Problem.step_bounds
        <retarget.mapping.optimised.problem.Problem.step_bounds>`: an arm joint at most 2.5×
        the performer's link turn, at least 10° per frame; far above any servo): where the best
        pose swings round (an arm passing the shoulder line) or moves while the performer's
        links hold still (a singular pose) the output follows over a few frames instead of in one.
        """
        if q_prev is None or not math.isfinite(dt):
            return None
        if self.respect_velocity:
            return self.p.velocity * dt
        if self.p.options.initial == "seed":
            bounds = self.p.step_bounds if self.step_bounds is None else self.step_bounds
            if 0 < k < bounds.shape[0]:
                return bounds[k]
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

    # ------------------------------------------------------------ the SQPModel protocol
    def _linearisation(self, q: np.ndarray, cost: float, contacts: tuple[np.ndarray, ...],
                       blocks: tuple[np.ndarray, np.ndarray] | None, state: Any) -> Linearisation:
        value = np.array([cost + SLACK_LINEAR * float(self.frame_collision.penalty(contacts, 1)[0])])
        qp = None
        if blocks is not None:
            rows = self.frame_collision.rows(contacts).concat(self._segment_rows)
            qp, _kept = self.layout.numbers(blocks[0], blocks[1], q[None], rows)
        return Linearisation(q[None], np.array([cost]), value, float(value[0]), blocks, qp,
                             (contacts[0], contacts[1]), state)

    def _linearise_compiled(self, q: np.ndarray, model: bool) -> Linearisation | None:
        """:meth:`linearise` by one CasADi call; None where it does not apply (crossing cores)."""
        cf, checker = self._compiled, self.p.checker
        if model:
            out = cf.evaluate(q, self._params)
            if out is None:
                return None
            Hk, gk, cost, d_all, J_all = out
        else:
            cost, d_all = cf.value(q, self._params)
        clearance = d_all - checker.margins
        # the same closed form the checker evaluates (tests: equal to 1e-9), so its exact
        # check of q need not recompute the kinematics
        checker.remember(q[None], clearance[None])
        near = np.flatnonzero(clearance < self.options.trigger_m)
        contacts = (np.zeros(near.size, dtype=int), near, d_all[near], J_all[near] if model else None)
        return self._linearisation(q, cost, contacts, (Hk[None], gk[None]) if model else None, None)

    def linearise(self, Q: np.ndarray, *, model: bool = True) -> Linearisation:
        """The merit at ``Q (1, nq)`` (frame costs + collision penalty) and, with ``model``,
        the QP's numbers."""
        q = Q[0]
        if self._compiled:
            lin = self._linearise_compiled(q, model)
            if lin is not None:
                return lin
        p = self.p
        key = q.tobytes()
        if self._cache is not None and self._cache[0] == key:
            kin, contacts = self._cache[1], self._cache[2]  # the previous frame ended here
        else:
            kin = p.kin.compute(q[None])
            contacts = self.frame_collision.contacts(q[None], kin)
            self._cache = (key, kin, contacts)
        frames = np.array([self._k])
        if not model:
            return self._linearisation(q, float(p.frame_values(kin, frames, self._terms)[0]), contacts, None, kin)
        Hb, gb, cost = p.frame_blocks(kin, frames, self._terms)
        return self._linearisation(q, float(cost[0]), contacts, (Hb, gb), kin)

    def with_model(self, lin: Linearisation) -> Linearisation:
        return lin if lin.qp is not None else self.linearise(lin.Q, model=True)

    def step_box(self, Q: np.ndarray, radius: np.ndarray) -> Box:
        box = self.joint_box.box(Q).intersect(Box(-radius, radius))
        if self._velocity is not None:
            box = box.intersect(self._velocity.box(Q))
        return box.containing_zero()

    def exact_check(self, Q: np.ndarray) -> Linearisation | None:
        q, q_prev = Q[0], self.q_previous
        if self._deferring:  # the batch check after the pass decides (see run)
            self._verified = (True, math.nan, "")
            return None
        self._verified = frame_is_safe(self.p.checker, q, q_prev)
        if self._verified[0]:
            return None
        # a violation the rows did not see (between frames or out of slots)
        if q_prev is not None:
            cs, tfrac = self.p.checker.segment_clearance(q_prev, q)
            if cs < 0.0 and 0.0 < tfrac < 1.0:
                self._segment_rows = self.segment_collision.rows(np.stack([q_prev, q]), np.array([0]),
                                                                 np.array([tfrac]), frames=np.array([0]))
        return self.linearise(Q, model=True)

    def note(self, lin: Linearisation) -> None:
        self._active.update(lin.active[1].tolist())

    # ------------------------------------------------------------ frames
    def _start_frame(self, k: int) -> None:
        """Per-frame state: terms (previous-frame reference), velocity box, compiled parameters."""
        p, q_prev = self.p, self.q_previous
        self._k = k
        self.smooth.weight = p.weights.previous_frame if q_prev is not None else 0.0
        if q_prev is not None:
            self.smooth.set_reference(q_prev)
        self._terms = self.terms()
        dt = self._dt(k)
        self._bound = self._step_bound(k, q_prev, dt)
        self._velocity = VelocityBound(q_prev, self._bound, 1.0) if self._bound is not None else None
        self.prepare()
        if self._compiled:
            self._params = self._compiled.parameters(self._terms, k)
        self._segment_rows = self._no_rows
        self._verified = None
        self._active = set()

    def step(self, k: int, guess: np.ndarray | None = None) -> tuple[np.ndarray, FrameReport]:
        """Solve frame ``k`` of the problem; returns the configuration and its report.

        Starts at ``guess`` if given, else the previous output, else the problem's
        :meth:`~.problem.Problem.initial_guess`.
        """
        p = self.p
        t0 = time.perf_counter()
        report = FrameReport()
        q_prev = self.q_previous
        if guess is not None:
            q = np.clip(np.asarray(guess, dtype=float), p.lower, p.upper)
        else:
            q = q_prev.copy() if q_prev is not None else p.initial_guess_frame(k)
        self._start_frame(k)
        if guess is not None and self._bound is not None:
            # a seed farther than one bounded step: start at the bound toward it
            q = np.clip(q, q_prev - self._bound, q_prev + self._bound)
        result = trust_region_sqp(self, self.linearise(q[None], model=True), self.options)
        q = result.Q[0]
        report.iterations, report.status, report.reason = result.iterations, result.status, result.reason
        report.active_pairs = sorted(p.checker.pair_name(i) for i in self._active)
        solved = result.status == "solved" and self._verified is not None
        safe, c, why = self._verified if solved else frame_is_safe(p.checker, q, q_prev)
        # (deferred: c is NaN until run's batch check fills it)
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
        initial guess, falling back toward the home pose.
        """
        p = self.p
        Q = np.empty((p.N, p.nq))
        reports = []
        self._deferring = not independent and self.options.batch_checks
        try:
            for k in range(p.N):
                if independent:
                    self.q_previous = self.t_previous = None
                Q[k], rep = self.step(k, guess=self._guess(k, independent))
                reports.append(rep)
        finally:
            self._deferring = False
        if independent or not self.options.batch_checks:
            return Q, reports
        # the deferred exact checks, all frames and segments in one batch; from the first
        # failure on, frames are kept or re-solved (with the check) in time order
        c, _pair = p.checker.clearances(Q, exact=True)
        seg, _where = p.checker.segments_clearance(Q)
        for k in range(p.N):
            reports[k].min_clearance_m = float(c[k])
        seeded = self.p.options.initial == "seed" and not self.respect_velocity
        bounds = self.p.step_bounds if seeded else None
        changed = np.zeros(p.N, dtype=bool)
        for round_ in range(8):  # a round's repairs can leave a needless step behind them
            if round_:  # only the re-solved frames and their segments can have changed
                c, seg = recheck_changed(p.checker, Q, c, seg, changed)
                changed[:] = False
            unsafe = (np.asarray(c) < 0.0) | np.concatenate([[False], np.asarray(seg) < 0.0])
            if bounds is not None:
                # a step that spins the arm about itself is needless: its bound drops
                from retarget.mapping.arm_seed import tighten_needless

                bounds, _needless = tighten_needless(p.model, Q, bounds)
                unsafe[1:] |= np.any(np.abs(np.diff(Q, axis=0)) > bounds[1:] + 1e-9, axis=1)
            if not unsafe.any():
                break
            self.step_bounds = bounds
            # a re-solved frame moves its successor's start: bound its step again from there
            try:
                for k, rep, _why in self.repair_path(Q, unsafe,
                                                     lambda k, q_prev: self._step_bound(k, q_prev, self._dt(k)),
                                                     lambda k, _continuity: self._guess(k, False),
                                                     np.asarray(c, dtype=float).copy()):
                    if rep is not None:
                        reports[k] = rep
                        changed[k] = True
            finally:
                self.step_bounds = None
            if bounds is None:
                break
        return Q, reports

    def _guess(self, k: int, independent: bool) -> np.ndarray | None:
        """Where frame ``k``'s solve starts: the seed's pose (clipped to one bounded step from
        the previous output), or None (the previous output)."""
        if independent or self.p.options.initial == "seed":  # the best reachable pose (continuous)
            return self.p.initial_guess_frame(k)
        return None

    def repair_path(self, Q: np.ndarray, unsafe: np.ndarray, bound: Any, guess: Any,
                    clearance: np.ndarray | None = None) -> list[tuple[int, FrameReport | None, str]]:
        """Keep or re-solve the frames of ``Q`` in time order, in place.

        ``unsafe (N,)``: the frames that failed the batch check of the path as it is (the
        frame, the segment into it or the step into it). A frame is kept when it and the segment
        from its (kept or re-solved) predecessor are clear (exact check) and its step from that
        predecessor is within ``bound(k, q_previous)`` (``(nq,)`` rad, or None: unbounded);
        otherwise it is re-solved by :meth:`step` (with the exact check) from
        ``guess(k, continuity)``, where ``continuity`` says that only the step bound failed.
        Frames whose predecessor was kept are not checked again: the batch check holds for them;
        with ``clearance`` (``(N,)`` the batch check's exact clearance of each frame of ``Q`` as
        given) a frame's own clearance is not computed again either, only its segment.

        Returns ``(k, report, why)`` for every frame from the first unsafe one on: ``report``
        None for a kept frame, else the re-solve's; ``why`` the failed check ("" when kept).
        """
        p = self.p
        # the compiled clearances (and compiled.build's segment certificate) serve the kept
        # frames' checks too, not only those after the first re-solve (step() prepares them)
        self.prepare()
        out: list[tuple[int, FrameReport | None, str]] = []
        first = int(np.argmax(unsafe))
        self.q_previous = Q[first - 1].copy() if first > 0 else None
        self.t_previous = float(p.times[first - 1]) if first > 0 else None
        moved = False  # was the predecessor re-solved?
        for k in range(first, p.N):
            q_prev = self.q_previous
            if not moved and not unsafe[k]:
                self.q_previous, self.t_previous = Q[k].copy(), float(p.times[k])
                out.append((k, None, ""))
                continue
            safe, _c, why = frame_is_safe(p.checker, Q[k], q_prev,
                                          None if clearance is None else float(clearance[k]))
            limit = bound(k, q_prev) if safe and q_prev is not None else None
            continuity = False
            if limit is not None:
                step = np.abs(Q[k] - q_prev)
                if np.any(step > limit + 1e-9):
                    j = int(np.argmax(step - limit))
                    safe, continuity = False, True
                    why = (f"{p.model.joint_names[j]} steps {np.degrees(step[j]):.0f} deg from the previous "
                           f"frame (bound {np.degrees(limit[j]):.0f} deg)")
            if safe:
                self.q_previous, self.t_previous = Q[k].copy(), float(p.times[k])
                out.append((k, None, ""))
                moved = False
                continue
            Q[k], rep = self.step(k, guess=guess(k, continuity))
            out.append((k, rep, why))
            moved = True
        return out
