"""Whole-trajectory mode: every frame in one sparse QP per SQP iteration.

Variables: the steps ``Δq`` of all ``N`` frames, stacked (``N·nq``), and one elastic
slack per distance row (penalised, so the QP stays feasible when the linearised rows
conflict, e.g. when starting deep inside a collision). The Hessian
has a dense ``nq×nq`` block per frame (Gauss-Newton of the frame costs) and the
band of the velocity/acceleration terms; the constraint matrix has
``max_rows_per_frame`` distance-row slots per frame, each spanning frames k and
k+1 so that a slot can hold either a frame constraint or a constraint at an
interpolated configuration between k and k+1. The pattern is fixed, so the QP
(OSQP by default: sparse, warm-startable) is built once and only numbers change.

Start: an augmented-Lagrangian Gauss-Newton solve of the same problem (frame costs, path
terms, distance constraints as an augmented penalty; one banded Cholesky per step, see
:meth:`TrajectorySolver.smoothed_warm_start`). When its rows all hold and the exact check
of frames and segments passes, that is the result (``sqp_iterations`` 0; the QP is never
built). When its frames hold and only segments between frames fail, the failing frames are
repaired alone (below; ``TrajectoryOptions.sqp_on_segment_violations`` runs the SQP instead);
otherwise (or with ``TrajectoryOptions.always_sqp``) the SQP below continues from it.

Iterate (:func:`~.sqp.trust_region_sqp` on the banded sparse :class:`~.sqp.QPLayout`):
linearise at the current path, solve, step (trust region per frame), until the steps
are small and the exact check of every frame *and* every segment between frames passes;
violations found by that check become rows of the next iteration. Whatever still fails afterwards is repaired frame by frame in time
order, each failing frame moved to the nearest safe configuration on the
segment from its (already safe) predecessor — so the output is always clear.
"""

from __future__ import annotations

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
)
from retarget.mapping.arm_seed import tighten_needless
from retarget.mapping.optimised.problem import FrameReport, Problem
from retarget.mapping.optimised.sqp import Linearisation, QPLayout, trust_region_sqp


#: Verification rounds of the trajectory (and offline streaming) output: a round's repairs can
#: leave a needless step in the catch-up behind them, which the next round bounds.
_REPAIR_ROUNDS = 8


def _block_pattern(p: Problem) -> np.ndarray:
    """``(nq, nq)`` structural non-zeros of one frame's Gauss-Newton block.

    Evaluated at a few random configurations (structural zeros stay zero everywhere:
    the left arm's joints never move the right arm's links), plus the diagonal.
    """
    rng = np.random.default_rng(0)
    q = rng.uniform(p.lower, p.upper, size=(3, p.nq))
    kin = p.kin.compute(q)
    frames = np.zeros(3, dtype=int)
    mask = np.eye(p.nq, dtype=bool)
    for term in p.frame_costs:
        _r, J = term.residuals(kin, frames)
        mask |= np.any(np.abs(np.einsum("nmi,nmj->nij", J, J)) > 0, axis=0)
    return mask


def _add_by_frame(target: np.ndarray, frames: np.ndarray, values: np.ndarray) -> None:
    """``np.add.at(target, frames, values)`` in place; frames in time order (as the contact
    queries give them) are summed per frame by one ``reduceat`` (several times faster)."""
    if frames.size == 0:
        return
    if frames.size > 1 and np.any(frames[1:] < frames[:-1]):
        np.add.at(target, frames, values)
        return
    starts = np.flatnonzero(np.concatenate([[True], frames[1:] != frames[:-1]]))
    target[frames[starts]] += np.add.reduceat(values, starts, axis=0)


def _path_hessian(path_costs: Any, times: np.ndarray, nq: int, bandwidth: int) -> tuple[Any, np.ndarray]:
    """``Σ w DᵀD`` of the path terms: sparse ``(N·nq, N·nq)`` (frames × joints, row-major) and
    its lower band ``(bandwidth + 1, N·nq)`` (entries farther out are dropped).

    Terms that act alike on every joint (``same_for_every_joint``) are built for one joint,
    ``A (N, N)``, and spread over the joints (``A ⊗ I``): the same numbers without building
    the nq-times larger operators (~4 ms of sparse bookkeeping on 600 frames)."""
    import scipy.sparse as sps

    N = len(times)
    n = N * nq
    separable = all(getattr(term, "same_for_every_joint", False) for term in path_costs)
    size, width = (N, 1) if separable else (n, nq)
    H = sps.csr_matrix((size, size))
    for term in path_costs:
        D = term.operator(times, width)
        if D.shape[0]:
            H = H + term.weight * (D.T @ D)
    H = H.tocsr()
    ab = np.zeros((bandwidth + 1, n))
    if separable:
        for off in range(min(N, bandwidth // nq + 1)):
            diagonal = H.diagonal(-off)  # A[l + off, l]: joint j of frame l+off with joint j of frame l
            if diagonal.size:
                ab[off * nq, : n - off * nq] = np.repeat(diagonal, nq)
        return sps.kron(H, sps.eye(nq), format="csr"), ab
    dia = H.todia()
    for off, data in zip(dia.offsets, dia.data):
        if 0 <= off <= bandwidth:
            ab[off, : n - off] = data[off:]
    return H, ab


class TrajectorySolver:
    """Builds the path QP once for a problem and runs the SQP (the :class:`~.sqp.SQPModel`
    of a whole path)."""

    def __init__(self, problem: Problem) -> None:
        self.p = p = problem
        self.options = opt = problem.options.trajectory
        N, nq = p.N, p.nq
        n = N * nq
        # lower banded form of the path Hessian (LAPACK layout ab[i - j, j] = H[i, j]) for the
        # smoothed warm start: frames couple to their second neighbours at most
        self.bandwidth = 3 * nq - 1
        self.H_path, self.ab_path = _path_hessian(p.path_costs, p.times, nq, self.bandwidth)
        self.n = n
        self.lower, self.upper = p.lower, p.upper
        self.joint_box = JointBox(p.lower, p.upper)
        self.frame_collision = FrameCollision(p.checker, opt.trigger_m, opt.buffer_m, opt.merit_buffer)
        self.segment_collision = SegmentCollision(p.checker, opt.buffer_m)
        self._memo: dict[str, tuple[Any, Any]] = {}
        self.layout: QPLayout | None = None  # built when the SQP runs (often it need not)
        #: rows added by failed exact checks (they stay for the rest of the SQP)
        self.extra_rows = Rows.empty(nq)
        self._with_segments = False
        self.active_pairs: list[set[str]] = [set() for _ in range(N)]
        #: frames where the pull target ``problem.q_linear`` violates a margin, read off the warm
        #: start's first contact query when it starts there and that query is exact (every pair
        #: closed-form); else None
        self.start_collision_frames: np.ndarray | None = None

    def _build_layout(self) -> None:
        p = self.p
        self.layout = QPLayout(p.N, p.nq, self.options.max_rows_per_frame, _block_pattern(p), H_path=self.H_path,
                               solver=self.options.trajectory_solver, warm_start=True)

    # ------------------------------------------------------------ the SQPModel protocol
    def linearise(self, Q: np.ndarray, *, model: bool = True) -> Linearisation:
        """QP numbers at the path ``Q`` and the merit there (the path QP is always built whole)."""
        p, N = self.p, self.p.N
        kin = p.kin.compute(Q)
        Hb, gb, cost = p.frame_blocks(kin, np.arange(N))
        contacts = self.frame_collision.contacts(Q, kin)
        rows = self.frame_collision.rows(contacts).concat(self.extra_rows)
        if self._with_segments:  # the path between frames: certified, else linearised where it fails
            rows = rows.concat(self._segment_rows(Q))
        qp, kept = self.layout.numbers(Hb, gb, Q, rows)
        value = cost + SLACK_LINEAR * self.frame_collision.penalty(contacts, N)
        merit = float(np.sum(value) + 0.5 * Q.ravel() @ (self.H_path @ Q.ravel()))
        return Linearisation(Q, cost, value, merit, (Hb, gb), qp, (kept.frame, kept.pair))

    def with_model(self, lin: Linearisation) -> Linearisation:
        return lin

    def step_box(self, Q: np.ndarray, radius: np.ndarray) -> Box:
        return self.joint_box.box(Q).intersect(Box(-radius, radius)).containing_zero()

    def exact_check(self, Q: np.ndarray) -> Linearisation | None:
        violations = self._violations(Q)
        if violations.frame.size == 0:
            return None
        self.extra_rows = self.extra_rows.concat(violations)
        self._with_segments = True
        return self.linearise(Q)

    def note(self, lin: Linearisation) -> None:
        for k, pair in zip(*(x.tolist() for x in lin.active)):
            self.active_pairs[k].add(self.p.checker.pair_name(pair))

    # ------------------------------------------------------------ solve
    def _banded_step(self, H: np.ndarray, g: np.ndarray, Q: np.ndarray, lam: float) -> np.ndarray | None:
        """The damped Gauss-Newton step ``(H_blocks + H_path + λI) Δq = −g`` by one banded
        Cholesky solve, ``(N, nq)``; None if the system is not positive definite.

        Projected Newton (Bertsekas): joints at a limit that the gradient pushes outward are
        held this step (clipping them after the solve would spoil the other joints' step).
        """
        from scipy.linalg import LinAlgError, solveh_banded

        p = self.p
        N, nq = Q.shape
        n_var = N * nq
        ab = self.ab_path.copy()
        for u in range(nq):  # the frame blocks' lower diagonals: row u holds H_k[i + u, i] at column k·nq + i
            ab[u].reshape(N, nq)[:, : nq - u] += np.diagonal(H, -u, axis1=1, axis2=2)
        ab[0] += lam
        if getattr(self, "_flat_limits", None) is None or self._flat_limits[0].size != n_var:
            self._flat_limits = (np.tile(p.lower, N) + 1e-9, np.tile(p.upper, N) - 1e-9)
        q_flat = Q.ravel()
        held = ((q_flat <= self._flat_limits[0]) & (g > 0)) | ((q_flat >= self._flat_limits[1]) & (g < 0))
        rhs = -g
        if held.any():
            # a held joint's rows and columns leave the system: entry (c + u, c) of band row u
            # stays only where both c and c + u are free (entries past the end are unused)
            free = (~held).astype(float)
            padded = np.concatenate([free, np.zeros(self.bandwidth)])
            ab[1:] *= free[None, :] * np.lib.stride_tricks.sliding_window_view(padded, n_var)[1: self.bandwidth + 1]
            ab[0, held] = 1.0
            rhs = np.where(held, 0.0, rhs)
        try:
            return solveh_banded(ab, rhs, lower=True, check_finite=False).reshape(N, nq)
        except (LinAlgError, ValueError):
            return None

    def smoothed_warm_start(self, Q: np.ndarray, iterations: int = 4, collision_weight: float = 3e3,
                            rtol: float = 1e-3, outer: int = 1, growth: float = 10.0,
                            tolerance_m: float = 0.0) -> tuple[np.ndarray, int, float]:
        """Augmented-Lagrangian Levenberg-Marquardt on the whole path.

        The path QP's problem with its distance constraints ``d ≥ margin + buffer`` moved into
        the cost as an augmented Lagrangian ``½ μ Σ max(0, margin + buffer − d + λ/μ)²``, solved
        by Gauss-Newton: each step is one banded Cholesky solve (``(N·nq)²`` matrix of
        bandwidth ``3·nq − 1``, milliseconds, where the QP takes ~50 ms). After each inner
        solve the multipliers are updated, ``λ ← max(0, λ + μ (margin + buffer − d))``, which
        drives the constraint violation to zero; μ grows ×``growth`` per round so that it gets
        there in a few rounds. Rounds stop once every violation is below ``tolerance_m``. Steps stay within the trust
        region and the limits; a step is kept only if the inner merit (frame costs +
        ½ qᵀH_path q + the augmented term) decreased; damping ×10 on rejection, ÷3 on acceptance.

        Returns:
            The path, the Gauss-Newton steps taken, and the largest remaining violation of
            ``margin + buffer − d`` over the near pairs (m; ≤ 0 means every row holds).
        """
        p, opt = self.p, self.options
        N, nq = Q.shape
        frames = np.arange(N)
        mu = collision_weight
        target = p.checker.margins + opt.buffer_m  # (P,)
        multipliers = np.zeros((N, len(target)))

        compiled = self._compiled_frames()

        def frame_terms(Qx: np.ndarray) -> tuple[Any, ...]:
            """``(kin or None, H, g, cost, (d, ∂d/∂q) of every pair or None)`` at ``Qx``: one C
            loop over the frames where the compiled linearisation is loaded, else NumPy."""
            if compiled is not None:
                out = compiled[0].evaluate_many(Qx, compiled[1])
                if out is not None:
                    H, g, cost, d_all, J_all = out
                    return None, H, g, cost, (d_all, J_all)
            kin = p.kin.compute(Qx)
            return (kin, *p.frame_blocks(kin, frames), None)

        def evaluate(Qx: np.ndarray, terms: tuple[Any, ...], known: tuple[Any, ...] | None = None):
            """Augmented Gauss-Newton blocks at Qx; ``known``: the near pairs of Qx found with
            a larger reach (the same arrays, filtered, without a new contact query)."""
            kin, H, g, cost, every_pair = terms
            H, g = H.copy(), g.copy()
            # only pairs whose augmented term can be active need rows: c + λ/μ > 0
            reach = opt.buffer_m + float(np.max(multipliers, initial=0.0)) / mu + 1e-3
            if known is not None and reach <= known[4]:
                keep = known[2] - p.checker.margins[known[1]] < reach
                n, i, d, grad = (x[keep] for x in known[:4])
            elif every_pair is not None:  # the same closed form as the contact query, every pair
                d_all, J_all = every_pair
                n, i = np.nonzero(d_all - p.checker.margins < reach)
                d, grad = d_all[n, i], J_all[n, i]
            else:
                n, i, d, grad = p.checker.contact_arrays(Qx, reach, kin)
            c = target[i] - d  # > 0: violated
            r = c + multipliers[n, i] / mu
            on = r > 0
            n_on, r_on, grad_on = n[on], r[on], grad[on]
            _add_by_frame(H, n_on, mu * grad_on[:, :, None] * grad_on[:, None, :])
            _add_by_frame(g, n_on, -mu * r_on[:, None] * grad_on)
            Hq = self.H_path @ Qx.ravel()
            merit = float(np.sum(cost) + 0.5 * mu * np.sum(r_on * r_on) + 0.5 * Qx.ravel() @ Hq)
            return H, g.ravel() + Hq, merit, (n, i, c, d, grad, reach)

        Q = np.clip(np.asarray(Q, dtype=float).copy(), p.lower, p.upper)
        terms = frame_terms(Q)
        H, g, merit, near = evaluate(Q, terms)
        if p.checker.all_exact and np.array_equal(Q, p.q_linear):
            # closed-form distances of every pair that can collide (exact) at the pull target
            n0, i0, _c0, d0 = near[:4]
            self.start_collision_frames = np.unique(n0[d0 < p.checker.margins[i0]])
        lam = 1e-3
        steps = 0
        for round_ in range(outer + 1):
            for _ in range(iterations):
                dQ = self._banded_step(H, g, Q, lam)
                if dQ is None:
                    break
                steps += 1
                dQ = np.clip(dQ, -opt.trust_region_rad, opt.trust_region_rad)
                Q_new = np.clip(Q + dQ, p.lower, p.upper)
                terms_new = frame_terms(Q_new)
                H_new, g_new, merit_new, near_new = evaluate(Q_new, terms_new)
                if merit_new < merit:
                    decrease = (merit - merit_new) / max(abs(merit), 1e-12)
                    Q, H, g, merit, near, terms = Q_new, H_new, g_new, merit_new, near_new, terms_new
                    lam /= 3.0
                    if decrease < rtol or np.max(np.abs(dQ)) < opt.step_tolerance_rad:
                        break
                else:
                    lam *= 10.0
            n, i, c, d, grad, reach = near
            worst = float(np.max(c, initial=-np.inf))
            if round_ == outer or worst <= tolerance_m:
                break
            updated = np.maximum(0.0, multipliers[n, i] + mu * c)
            mu *= growth
            multipliers[:] = 0.0  # pairs no longer near have λ = 0 (their constraints are slack)
            multipliers[n, i] = updated
            # same path: only the augmented term changed
            H, g, merit, near = evaluate(Q, terms, known=(n, i, d, grad, reach))
        #: the kinematics of the returned path (None after the compiled evaluation): its exact
        #: check and needless-step test reuse them
        self._kin_of = (Q.tobytes(), terms[0])
        if terms[4] is not None:  # every pair's clearance of the returned path: the exact check's
            p.checker.remember(Q, terms[4][0] - p.checker.margins)
        return Q, steps, worst

    def _compiled_frames(self) -> tuple[Any, np.ndarray] | None:
        """The streaming step's compiled linearisation (:mod:`.compiled`, the same function:
        the frame terms and a previous-frame term of weight 0) and every frame's parameters,
        or None where it does not apply (some term or pair without a closed form, or
        ``StreamingOptions.compiled_streaming`` off)."""
        p = self.p
        if not p.options.streaming.compiled_streaming:
            return None
        from retarget.mapping.optimised.compiled import build
        from retarget.mapping.optimised.costs import PostureCost

        terms = [*p.frame_costs, PostureCost("previous_frame", p.q_home, 0.0)]
        frame = build(p, terms)
        if frame is None:
            return None
        return frame, frame.parameter_matrix(terms, np.arange(p.N))

    def run(self) -> tuple[np.ndarray, list[FrameReport], dict[str, Any]]:
        """Warm start, the SQP if it is needed, then the exact check and repair."""
        p, opt = self.p, self.options
        t0 = time.perf_counter()
        # the rows ask for margin + buffer (the buffer absorbs linearisation error); evaluated at
        # true distances, half the buffer is enough, the exact check decides anyway
        tolerance = 0.5 * opt.buffer_m
        Q, warm_steps, worst = self.smoothed_warm_start(
            p.initial_guess(), collision_weight=opt.warm_start_weight, outer=opt.warm_start_rounds,
            iterations=opt.warm_start_iterations, tolerance_m=tolerance)
        status, iterations, reason, rejected = "max_iterations", 0, "", 0
        sqp_needed = True
        if not opt.always_sqp and worst <= tolerance:
            violations = self._violations(Q)
            if violations.frame.size == 0:
                # every distance row holds at the augmented-Lagrangian optimum and the exact
                # check of frames and segments passes: the SQP would only confirm it
                status, sqp_needed = "solved", False
            elif not opt.sqp_on_segment_violations and bool(np.all(violations.b > 0.0)):
                # the frames hold; only some segments between them cross a collision: the
                # repair below re-solves just those frames (see sqp_on_segment_violations)
                status, sqp_needed = "solved", False
        if sqp_needed and opt.max_iterations > 0:
            self._build_layout()
            # the first linearisation skips the segment check: the first steps move the path a lot
            self._with_segments = False
            lin = self.linearise(Q)
            self._with_segments = True
            result = trust_region_sqp(self, lin, opt)
            Q, status, iterations, reason, rejected = (result.Q, result.status, result.iterations,
                                                       result.reason, result.rejected)
        Q, reports = self._verify_and_repair(Q.copy(), status, iterations, reason, self.active_pairs)
        elapsed = (time.perf_counter() - t0) * 1e3
        for rep in reports:
            rep.time_ms = elapsed / p.N
        return Q, reports, {"start_collision_frames": self.start_collision_frames,
                            "sqp_iterations": iterations, "sqp_status": status, "qp_solver": opt.trajectory_solver,
                            "warm_start_steps": warm_steps, "warm_start_violation_m": worst,
                            "rejected_steps": rejected, "total_time_ms": elapsed}

    def _segments(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``checker.segments_clearance(Q)``, remembered for the last path (the convergence
        check and the final verification look at the same path)."""
        key = Q.tobytes()
        if self._memo.get("segments", (None,))[0] != key:
            self._memo["segments"] = (key, self.p.checker.segments_clearance(Q))
        return self._memo["segments"][1]

    def _clearances(self, Q: np.ndarray, exact: bool = False) -> np.ndarray:
        """Per-frame clearance of ``Q`` (sign exact; value exact with ``exact``), remembered."""
        key = (Q.tobytes(), exact or self.p.checker.all_exact)
        if self._memo.get("clearances", (None,))[0] != key:
            kin = self._known_kinematics(Q)
            if kin is not None:
                self.p.checker.remember_path(Q, kin)
            self._memo["clearances"] = (key, self.p.checker.clearances(Q, exact=exact)[0])
        return self._memo["clearances"][1]

    def _known_kinematics(self, Q: np.ndarray) -> Any:
        """The KinematicState of ``Q`` if the warm start left it (the same path), else None."""
        known = getattr(self, "_kin_of", None)
        return known[1] if known is not None and known[0] == Q.tobytes() else None

    def _segment_rows(self, Q: np.ndarray) -> Rows:
        """Rows at the worst interior point of every segment that is not certified clear."""
        seg, where = self._segments(Q)
        bad = np.flatnonzero((seg < 0.0) & (where > 0.0) & (where < 1.0))
        return self.segment_collision.rows(Q, bad, where[bad])

    def _violations(self, Q: np.ndarray) -> Rows:
        """Exact check of frames and segments; each violation as a linearised row."""
        p, opt = self.p, self.options
        c = self._clearances(Q)
        bad = np.flatnonzero(c < 0.0)
        rows = Rows.empty(p.nq)
        if bad.size:
            n, i, d, grad = p.checker.contact_arrays(Q[bad], 0.0)
            rows = Rows.distance(bad[n], i, d, grad, p.checker.margins[i] + opt.buffer_m)
        return rows.concat(self._segment_rows(Q))

    def _continuity_bounds(self) -> np.ndarray | None:
        """``(N, nq)`` largest joint change into each frame from its predecessor (rad; entry 0
        unused), or None (no bound: the linear start, whose repair bounds by servo velocity).

        With the best-pose seed, the seed's per-frame caps (:attr:`Problem.step_bounds
        <retarget.mapping.optimised.problem.Problem.step_bounds>`: an arm joint at most 2.5× the
        performer's link turn, at least 10°, at most
        :data:`retarget.mapping.arm_seed.MAX_PITCH_STEP_RAD`): the path's smoothing terms
        are soft, so near a limit or the shoulder-line singularity the optimum can still
        swing a joint much farther in one frame than the performer's links turn (a branch
        flip); such frames are re-solved with the bound, like collisions, and the output
        catches up over a few frames instead.
        """
        if self.p.options.initial != "seed":
            return None
        return self.p.step_bounds

    def _verify_and_repair(self, Q: np.ndarray, status: str, iterations: int, reason: str,
                           active_pairs: list[set[str]]) -> tuple[np.ndarray, list[FrameReport]]:
        """Exact check of every frame and segment (and of the continuity bound between
        frames, :meth:`_continuity_bounds`); failures re-solved in time order.

        From the first failing frame on, every frame whose configuration, segment from its
        (already safe) predecessor or step from it fails is re-solved by the streaming solver (one-frame SQP
        with the segment as a constraint, warm-started at the trajectory's value); that
        solver's own last resort is the nearest safe configuration on the segment.
        """
        from retarget.mapping.optimised.streaming import StreamingSolver, recheck_changed

        p = self.p
        c = self._clearances(Q, exact=True)
        seg, _ = self._segments(Q)
        reports = [FrameReport(status=status, iterations=iterations, active_pairs=sorted(active_pairs[k]),
                               reason=reason, min_clearance_m=float(c[k])) for k in range(p.N)]
        base_bound = self._continuity_bounds()
        # bounded steps keep each re-solved frame near its safe predecessor, so the repaired
        # stretch slides along the obstacle instead of jumping through it
        # (with the best-pose seed: its continuity bound, so that the stretch does not lag
        # behind and jump back when the trajectory's frames are safe again)
        seeded = p.options.initial == "seed"
        repair = StreamingSolver(p, respect_velocity=not seeded)

        def guess(k: int, continuity: bool) -> np.ndarray | None:
            # too far only: start one bounded step toward the path, to rejoin it (after a
            # needless step: toward the seed, which has none); a collision: start at the safe
            # predecessor and slide along the obstacle
            if continuity and needless[k]:  # the seed's arms, the path's head
                out = Q[k].copy()
                out[arm_cols] = p.initial_guess_frame(k)[arm_cols]
                return out
            return Q[k].copy() if continuity else None

        bound = base_bound
        needless = np.zeros(p.N, dtype=bool)
        from retarget.mapping.arm_seed import ARM_JOINTS

        arm_cols = [list(p.model.joint_names).index(j) for side in ARM_JOINTS.values() for j in side]
        changed = np.zeros(p.N, dtype=bool)
        for round_ in range(_REPAIR_ROUNDS):
            if round_:  # only the re-solved frames and their segments can have changed
                c, seg = recheck_changed(p.checker, Q, c, seg, changed)
                changed[:] = False
            unsafe = (c < 0.0) | np.concatenate([[False], seg < 0.0])
            if bound is not None:
                # a step that spins the arm about itself (its links hardly turn) is needless:
                # its frame's bound drops (arm_seed.tighten_needless), and the catch-up follows
                bound, found = tighten_needless(p.model, Q, bound, self._known_kinematics(Q))
                needless |= found
                unsafe[1:] |= np.any(np.abs(np.diff(Q, axis=0)) > bound[1:] + 1e-9, axis=1)
            if not unsafe.any():
                break
            repair.step_bounds = bound
            for k, rep, why in repair.repair_path(Q, unsafe, lambda k, _q: None if bound is None else bound[k],
                                                  guess, np.asarray(c, dtype=float).copy()):
                if rep is None:
                    if round_ == 0:
                        reports[k].min_clearance_m = float(c[k])
                    continue
                changed[k] = True
                rep.reason = f"trajectory solution unsafe ({why}); re-solved alone" + (
                    f": {rep.reason}" if rep.reason else "")
                if rep.status != "fallback":
                    rep.status = "repaired"
                rep.active_pairs = sorted(set(rep.active_pairs) | set(reports[k].active_pairs))
                reports[k] = rep
            if bound is None:
                break
        return Q, reports
