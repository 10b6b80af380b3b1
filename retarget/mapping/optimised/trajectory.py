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
repaired alone (below; ``Options.sqp_on_segment_violations`` runs the SQP instead);
otherwise (or with ``Options.always_sqp``) the SQP below continues from it.

Iterate: linearise at the current path, solve, step (trust region), until the
steps are small and the exact check of every frame *and* every segment between
frames passes; violations found by that check become rows of the next
iteration. Whatever still fails afterwards is repaired frame by frame in time
order, each failing frame moved to the nearest safe configuration on the
segment from its (already safe) predecessor — so the output is always clear.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from retarget.mapping.optimised.constraints import SLACK_LINEAR, SLACK_QUADRATIC, DistanceRow
from retarget.mapping.optimised.problem import FrameReport, Problem, collision_blocks, violation, warm_start
from retarget.mapping.optimised.streaming import frame_is_safe, safe_along_segment
from solvers.errors import QPError
from solvers.qp import INF, ConicQP


def _position_lookup(rows: np.ndarray, cols: np.ndarray, n_cols: int):
    keys = rows.astype(np.int64) * n_cols + cols
    order = np.argsort(keys)
    sorted_keys = keys[order]

    def find(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        k = np.asarray(r, dtype=np.int64) * n_cols + np.asarray(c)
        i = np.searchsorted(sorted_keys, k)
        if np.any(i >= len(sorted_keys)) or np.any(sorted_keys[np.minimum(i, len(sorted_keys) - 1)] != k):
            raise AssertionError("entry outside the QP pattern")
        return order[i]

    return find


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


class TrajectorySolver:
    """Builds the path QP once for a problem and runs the SQP."""

    def __init__(self, problem: Problem) -> None:
        import scipy.sparse as sps

        self.p = p = problem
        N, nq, S = p.N, p.nq, p.options.max_rows_per_frame
        self.S = S
        n = N * nq
        H_path = sps.csr_matrix((n, n))
        for term in p.path_costs:
            D = term.operator(p.times, nq)
            if D.shape[0]:
                H_path = H_path + term.weight * (D.T @ D)
        self.H_path = H_path.tocsr()
        # lower banded form of the path Hessian (LAPACK layout ab[i - j, j] = H[i, j]) for the
        # smoothed warm start: frames couple to their second neighbours at most
        self.bandwidth = 3 * nq - 1
        self.ab_path = np.zeros((self.bandwidth + 1, n))
        dia = self.H_path.todia()
        for off, data in zip(dia.offsets, dia.data):
            if 0 <= off <= self.bandwidth:
                self.ab_path[off, : n - off] = data[off:]
        self.n, self.m = n, N * S
        self._memo: dict[str, tuple[Any, Any]] = {}
        self.qp: ConicQP | None = None  # built when the SQP runs (often it need not)

    def _build_qp(self) -> None:
        """The path QP's fixed pattern and the positions of every number in it."""
        import scipy.sparse as sps

        p, S, n = self.p, self.S, self.n
        N, nq = p.N, p.nq
        self.block_mask = _block_pattern(p)
        blocks = sps.kron(sps.eye(N), self.block_mask.astype(float), format="csc")
        m = N * S  # one elastic slack per distance row (keeps every QP feasible)
        pattern = sps.block_diag([blocks + abs(self.H_path) + sps.eye(n), sps.eye(m)], format="csc")
        pattern.data[:] = 1.0
        # distance-row slots: row (k, s) spans the columns of frames k and k+1
        a_rows, a_cols = [], []
        for k in range(N):
            width = nq * (2 if k + 1 < N else 1)
            for s in range(S):
                a_rows.append(np.full(width, k * S + s))
                a_cols.append(k * nq + np.arange(width))
        a_rows.append(np.arange(m))
        a_cols.append(n + np.arange(m))
        a_rows_arr = np.concatenate(a_rows)
        a_cols_arr = np.concatenate(a_cols)
        a_pattern = sps.csc_matrix((np.ones(a_rows_arr.size), (a_rows_arr, a_cols_arr)), shape=(m, n + m))
        self.qp = ConicQP(pattern, a_pattern, solver=p.options.trajectory_solver)
        hr, hc = self.qp.h_index()
        find_h = _position_lookup(hr, hc, n + m)
        bi, bj = np.nonzero(self.block_mask)
        kk = np.repeat(np.arange(N), bi.size)
        self.block_ij = (bi, bj)
        self.h_block_pos = find_h(kk * nq + np.tile(bi, N), kk * nq + np.tile(bj, N))
        coo = self.H_path.tocoo()
        self.h_path_vals = np.zeros(self.qp.h_nnz)
        if coo.nnz:
            np.add.at(self.h_path_vals, find_h(coo.row, coo.col), coo.data)
        slack = n + np.arange(m)
        self.h_path_vals[find_h(slack, slack)] += SLACK_QUADRATIC
        ar, ac = self.qp.a_index()
        find_a = _position_lookup(ar, ac, n + m)
        self.a_slack_pos = find_a(np.arange(m), slack)
        # positions of slot row (k, s)'s coefficients on frame k and on frame k+1 (-1: none)
        self.a_pos = np.full((N * S, 2, nq), -1, dtype=np.int64)
        rows = np.repeat(np.arange(N * S), nq)
        frame_of_row = rows // S
        cols = frame_of_row * nq + np.tile(np.arange(nq), N * S)
        self.a_pos[:, 0, :] = find_a(rows, cols).reshape(N * S, nq)
        has_next = frame_of_row < N - 1
        self.a_pos[:, 1, :].flat[np.flatnonzero(has_next)] = find_a(rows[has_next], cols[has_next] + nq)

    # ------------------------------------------------------------------ rows
    def _fill_rows(self, rows_per_frame: list[list[DistanceRow]]) -> tuple[np.ndarray, np.ndarray, set[tuple[int, int]]]:
        p, S = self.p, self.S
        A_vals = np.zeros(self.qp.a_nnz)
        A_vals[self.a_slack_pos] = 1.0
        lba = np.full(p.N * S, -INF)
        active: set[tuple[int, int]] = set()
        slot, grads, ta, tb = [], [], [], []
        for k, rows in enumerate(rows_per_frame):
            if not rows:
                continue
            rows = sorted(rows, key=lambda r: r.distance - r.margin)[:S]
            for s, row in enumerate(rows):
                slot.append(k * S + s)
                grads.append(row.gradient)
                ta.append(row.t_a)
                tb.append(row.t_b if k + 1 < p.N else 0.0)
                lba[k * S + s] = row.margin + p.options.buffer_m - row.distance
                active.add((k, row.pair))
        if slot:
            slot_arr, G = np.array(slot), np.array(grads)
            A_vals[self.a_pos[slot_arr, 0].ravel()] = (np.array(ta)[:, None] * G).ravel()
            nxt = self.a_pos[slot_arr, 1]
            ok = nxt[:, 0] >= 0
            A_vals[nxt[ok].ravel()] = (np.array(tb)[ok, None] * G[ok]).ravel()
        return A_vals, lba, active

    # ------------------------------------------------------------------ solve
    def _linearise(self, Q: np.ndarray, extra_rows: list[list[DistanceRow]], segments: bool = True
                   ) -> dict[str, Any]:
        """QP numbers at the path ``Q`` and the values the trust-region test needs.

        ``value`` (per frame): the non-quadratic part of the merit, frame costs + the
        collision penalty ``SLACK_LINEAR · Σ max(0, margin + buffer − d)``; the path
        (velocity, acceleration) terms are quadratic, so the QP predicts them exactly.
        """
        p, N = self.p, self.p.N
        kin = p.kin.compute(Q)
        Hb, gb, cost = p.frame_blocks(kin, np.arange(N))
        Hq = self.H_path @ Q.ravel()
        g = np.concatenate([gb.ravel() + Hq, np.full(self.m, SLACK_LINEAR)])
        H_vals = self.h_path_vals.copy()
        np.add.at(H_vals, self.h_block_pos, Hb[:, self.block_ij[0], self.block_ij[1]].ravel())
        contacts = p.checker.contacts_batch(Q, p.options.trigger_m, kin)
        rows = [[DistanceRow(k, c.pair, c.distance, c.margin, c.gradient) for c in contacts[k]]
                + extra_rows[k] for k in range(N)]
        if segments:  # the path between frames: certified, else linearised where it fails
            for k, row in self._segment_rows(Q):
                rows[k].append(row)
        A_vals, lba, active = self._fill_rows(rows)
        penalty = np.array([violation(c, p.options.buffer_m) for c in contacts])
        value = cost + SLACK_LINEAR * penalty
        merit = float(np.sum(value) + 0.5 * Q.ravel() @ Hq)
        return {"H": H_vals, "g": g, "A": A_vals, "lba": lba, "active": active, "merit": merit,
                "value": value, "Hb": Hb, "gb": gb, "cost": cost}

    def _predicted_value(self, lin: dict[str, Any], dQ: np.ndarray, slack: np.ndarray) -> np.ndarray:
        """Per-frame value the QP model predicts after the step (frame costs + penalty)."""
        quad = np.einsum("ni,ni->n", lin["gb"], dQ) + 0.5 * np.einsum("ni,nij,nj->n", dQ, lin["Hb"], dQ)
        return lin["cost"] + quad + SLACK_LINEAR * slack.reshape(self.p.N, self.S).sum(axis=1)

    #: per-frame Levenberg-Marquardt iterations before the smoothed warm start (measured: the
    #: smoothed one alone reaches the same SQP iteration count and error, 0.1 ms/frame sooner)
    frame_warm_iterations = 0
    #: multiplier updates of the augmented-Lagrangian warm start, and Gauss-Newton steps per
    #: round. Measured (MSRC-12 P1_1_1 and P1_1_10, Kinect v2 wave-hand and chicken-wing): 3
    #: rounds of 4 left chicken-wing 3.5 mm short of its rows, so the SQP ran (1.9 ms/frame);
    #: 4 of 6 meet them on all four (0.5 ms/frame there), direction error within ±0.3°.
    outer_rounds = 4
    inner_iterations = 6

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
        from scipy.linalg import LinAlgError, solveh_banded

        p = self.p
        N, nq = Q.shape
        frames = np.arange(N)
        mu = collision_weight
        target = p.checker.margins + p.options.buffer_m  # (P,)
        multipliers = np.zeros((N, len(target)))

        def frame_terms(Qx: np.ndarray) -> tuple[Any, ...]:
            kin = p.kin.compute(Qx)
            return (kin, *p.frame_blocks(kin, frames))

        def evaluate(Qx: np.ndarray, terms: tuple[Any, ...], known: tuple[Any, ...] | None = None):
            """Augmented Gauss-Newton blocks at Qx; ``known``: the near pairs of Qx found with
            a larger reach (the same arrays, filtered, without a new contact query)."""
            kin, H, g, cost = terms
            H, g = H.copy(), g.copy()
            # only pairs whose augmented term can be active need rows: c + λ/μ > 0
            reach = p.options.buffer_m + float(np.max(multipliers, initial=0.0)) / mu + 1e-3
            if known is not None and reach <= known[4]:
                keep = known[2] - p.checker.margins[known[1]] < reach
                n, i, d, grad = (x[keep] for x in known[:4])
            else:
                n, i, d, grad = p.checker.contact_arrays(Qx, reach, kin)
            c = target[i] - d  # > 0: violated
            r = c + multipliers[n, i] / mu
            on = r > 0
            n_on, r_on, grad_on = n[on], r[on], grad[on]
            np.add.at(H, n_on, mu * grad_on[:, :, None] * grad_on[:, None, :])
            np.add.at(g, n_on, -mu * r_on[:, None] * grad_on)
            Hq = self.H_path @ Qx.ravel()
            merit = float(np.sum(cost) + 0.5 * mu * np.sum(r_on * r_on) + 0.5 * Qx.ravel() @ Hq)
            return H, g.ravel() + Hq, merit, (n, i, c, d, grad, reach)

        Q = np.clip(np.asarray(Q, dtype=float).copy(), p.lower, p.upper)
        lower_flat, upper_flat, n_var = np.tile(p.lower, N), np.tile(p.upper, N), N * nq
        terms = frame_terms(Q)
        H, g, merit, near = evaluate(Q, terms)
        lam = 1e-3
        steps = 0
        cols = {u: (frames[:, None] * nq + np.arange(nq - u)[None]).ravel() for u in range(nq)}
        for round_ in range(outer + 1):
            for _ in range(iterations):
                ab = self.ab_path.copy()
                for u in range(nq):  # the frame blocks' lower diagonals
                    i = np.arange(nq - u)
                    ab[u, cols[u]] += H[:, i + u, i].ravel()
                ab[0] += lam
                # projected Newton (Bertsekas): joints at a limit that the gradient pushes
                # outward are held this step (clipping them after the solve would spoil the
                # other joints' step)
                q_flat = Q.ravel()
                held = ((q_flat <= lower_flat + 1e-9) & (g > 0)) | ((q_flat >= upper_flat - 1e-9) & (g < 0))
                rhs = -g
                if held.any():
                    free = (~held).astype(float)
                    for u in range(1, min(self.bandwidth, n_var - 1) + 1):  # short paths: fewer diagonals
                        ab[u, : n_var - u] *= free[: n_var - u] * free[u:]
                    ab[0, held] = 1.0
                    rhs = np.where(held, 0.0, rhs)
                try:
                    dQ = solveh_banded(ab, rhs, lower=True, check_finite=False).reshape(N, nq)
                except (LinAlgError, ValueError):
                    break
                steps += 1
                dQ = np.clip(dQ, -p.options.trust_region_rad, p.options.trust_region_rad)
                Q_new = np.clip(Q + dQ, p.lower, p.upper)
                terms_new = frame_terms(Q_new)
                H_new, g_new, merit_new, near_new = evaluate(Q_new, terms_new)
                if merit_new < merit:
                    decrease = (merit - merit_new) / max(abs(merit), 1e-12)
                    Q, H, g, merit, near, terms = Q_new, H_new, g_new, merit_new, near_new, terms_new
                    lam /= 3.0
                    if decrease < rtol or np.max(np.abs(dQ)) < p.options.step_tolerance_rad:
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
        return Q, steps, worst

    def run(self) -> tuple[np.ndarray, list[FrameReport], dict[str, Any]]:
        """SQP with per-frame trust regions, then the exact check and repair.

        Each frame has its own trust-region radius: after a step, frames whose actual
        improvement fell well short of the QP's prediction (the linearisation over-promised,
        typically sliding along a collision surface) get a smaller radius, frames that
        behaved get a larger one. A step is kept only if the whole merit decreased.
        """
        p, opt = self.p, self.p.options
        t0 = time.perf_counter()
        N, nq = p.N, p.nq
        # the rows ask for margin + buffer (the buffer absorbs linearisation error); evaluated at
        # true distances, half the buffer is enough, the exact check decides anyway
        tolerance = 0.5 * opt.buffer_m
        Q, warm_steps, worst = self.smoothed_warm_start(
            warm_start(p, p.initial_guess(), iterations=self.frame_warm_iterations), outer=self.outer_rounds,
            iterations=self.inner_iterations, tolerance_m=tolerance)
        extra_rows: list[list[DistanceRow]] = [[] for _ in range(N)]
        active_pairs: list[set[str]] = [set() for _ in range(N)]
        status, iterations, reason = "max_iterations", 0, ""
        radius = np.full(N, opt.trust_region_rad)
        rejected = 0
        sqp_needed = True
        if not opt.always_sqp and worst <= tolerance:
            violations = self._violations(Q)
            if not violations:
                # every distance row holds at the augmented-Lagrangian optimum and the exact
                # check of frames and segments passes: the SQP would only confirm it
                status, sqp_needed = "solved", False
            elif not opt.sqp_on_segment_violations and all(row.t_b > 0.0 for _k, row in violations):
                # the frames hold; only some segments between them cross a collision: the
                # repair below re-solves just those frames (see Options.sqp_on_segment_violations)
                status, sqp_needed = "solved", False
        # the first linearisation skips the segment check: the first steps move the path a lot
        if sqp_needed:
            self._build_qp()
        lin = self._linearise(Q, extra_rows, segments=False) if sqp_needed else None
        for it in range(opt.max_iterations if sqp_needed else 0):
            iterations = it + 1
            for k, pair in lin["active"]:
                active_pairs[k].add(p.checker.pair_name(pair))
            r = np.repeat(radius, nq)
            q_flat = Q.ravel()
            lo = np.maximum(np.tile(p.lower, N) - q_flat, -r)
            hi = np.minimum(np.tile(p.upper, N) - q_flat, r)
            lbx = np.concatenate([np.minimum(lo, 0), np.zeros(self.m)])
            ubx = np.concatenate([np.maximum(hi, 0), np.full(self.m, INF)])
            try:
                res = self.qp.solve(lin["H"], lin["g"], lin["A"], lin["lba"], None, lbx, ubx)
            except QPError as exc:
                status, reason = "qp_failed", str(exc)
                break
            dQ = res.x[: self.n].reshape(N, nq)
            frame_step = np.max(np.abs(dQ), axis=1)
            Q_new = np.clip(Q + dQ, p.lower, p.upper)
            if frame_step.max() < opt.step_tolerance_rad:
                Q = Q_new
                lin = self._exact_or_relinearise(Q, extra_rows)
                if lin is None:
                    status = "solved"
                    break
                continue
            lin_new = self._linearise(Q_new, extra_rows)
            predicted = lin["value"] - self._predicted_value(lin, dQ, res.x[self.n:])
            actual = lin["value"] - lin_new["value"]
            poor = actual < 0.25 * predicted - 1e-12
            good = (actual > 0.75 * predicted) & (frame_step > 0.9 * radius)
            if lin_new["merit"] <= lin["merit"] + 1e-12 * abs(lin["merit"]):
                stalled = lin["merit"] - lin_new["merit"] < opt.merit_rtol * abs(lin["merit"])
                # the QP model was accurate and no trust region bound: the next step would be
                # tiny (as in streaming), so converged pending the exact check
                total_pred, total_act = float(np.sum(predicted)), float(np.sum(actual))
                stalled |= (total_act >= 0.9 * total_pred) and bool(np.all(frame_step < 0.9 * radius))
                Q, lin = Q_new, lin_new
                if stalled:  # creeping along a flat valley: the path no longer changes the cost
                    lin = self._exact_or_relinearise(Q, extra_rows)
                    if lin is None:
                        status = "solved"
                        break
                    continue
                radius = np.where(poor, 0.5 * frame_step, radius)
                radius = np.where(good, np.minimum(2.0 * radius, opt.trust_region_rad), radius)
            else:
                rejected += 1
                shrink = poor if poor.any() else np.ones(N, dtype=bool)
                radius = np.where(shrink, 0.25 * frame_step, radius)
            radius = np.maximum(radius, 0.5 * opt.step_tolerance_rad)
        Q, reports = self._verify_and_repair(Q, status, iterations, reason, active_pairs)
        elapsed = (time.perf_counter() - t0) * 1e3
        for rep in reports:
            rep.time_ms = elapsed / N
        return Q, reports, {"sqp_iterations": iterations, "sqp_status": status, "qp_solver": opt.trajectory_solver,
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
            self._memo["clearances"] = (key, self.p.checker.clearances(Q, exact=exact)[0])
        return self._memo["clearances"][1]

    def _segment_rows(self, Q: np.ndarray, endpoint_clearance: np.ndarray | None = None
                      ) -> list[tuple[int, DistanceRow]]:
        """Rows at the worst interior point of every segment that is not certified clear."""
        p = self.p
        seg, where = self._segments(Q)
        bad = np.flatnonzero((seg < 0.0) & (where > 0.0) & (where < 1.0))
        out: list[tuple[int, DistanceRow]] = []
        if bad.size:
            t = where[bad]
            Qt = Q[bad] + t[:, None] * (Q[bad + 1] - Q[bad])
            for k, tk, contacts in zip(bad, t, p.checker.contacts_batch(Qt, 0.0)):
                out += [(int(k), DistanceRow(int(k), x.pair, x.distance, x.margin, x.gradient, 1 - tk, tk))
                        for x in contacts]
        return out

    def _exact_or_relinearise(self, Q: np.ndarray, extra_rows: list[list[DistanceRow]]) -> dict | None:
        """None when ``Q`` passes the exact check; otherwise the violated pairs join
        ``extra_rows`` (in place) and the path is linearised again with them."""
        violations = self._violations(Q)
        if not violations:
            return None
        for k, row in violations:
            extra_rows[k].append(row)
        return self._linearise(Q, extra_rows)

    def _violations(self, Q: np.ndarray) -> list[tuple[int, DistanceRow]]:
        """Exact check of frames and segments; each violation as a linearised row."""
        p, opt = self.p, self.p.options
        c = self._clearances(Q)
        out: list[tuple[int, DistanceRow]] = []
        bad = np.flatnonzero(c < 0.0)
        if bad.size:
            for k, contacts in zip(bad, p.checker.contacts_batch(Q[bad], 0.0)):
                out += [(int(k), DistanceRow(int(k), x.pair, x.distance, x.margin, x.gradient)) for x in contacts]
        out += self._segment_rows(Q, c)
        return out

    def _verify_and_repair(self, Q: np.ndarray, status: str, iterations: int, reason: str,
                           active_pairs: list[set[str]]) -> tuple[np.ndarray, list[FrameReport]]:
        """Exact check of every frame and segment; failures re-solved in time order.

        From the first unsafe frame on, every frame whose configuration or segment from its
        (already safe) predecessor fails is re-solved by the streaming solver (one-frame SQP
        with the segment as a constraint, warm-started at the trajectory's value); that
        solver's own last resort is the nearest safe configuration on the segment.
        """
        from retarget.mapping.optimised.streaming import StreamingSolver

        p = self.p
        c = self._clearances(Q, exact=True)
        seg, _ = self._segments(Q)
        reports = [FrameReport(status=status, iterations=iterations, active_pairs=sorted(active_pairs[k]),
                               reason=reason, min_clearance_m=float(c[k])) for k in range(p.N)]
        unsafe = (c < 0.0) | np.concatenate([[False], seg < 0.0])
        if not unsafe.any():
            return Q, reports
        first = int(np.argmax(unsafe))
        # bounded steps keep each re-solved frame near its safe predecessor, so the repaired
        # stretch slides along the obstacle instead of jumping through it
        # (with the best-pose seed: its continuity bound, so that the stretch does not lag
        # behind and jump back when the trajectory's frames are safe again)
        seeded = p.options.initial == "seed"
        repair = StreamingSolver(p, respect_velocity=not seeded)
        repair.q_previous = Q[first - 1].copy() if first > 0 else None
        repair.t_previous = float(p.times[first - 1]) if first > 0 else None
        q_prev = repair.q_previous
        for k in range(first, p.N):
            safe, ck, why = frame_is_safe(p.checker, Q[k], q_prev)
            if safe:
                reports[k].min_clearance_m = float(ck)
                repair.q_previous, repair.t_previous = Q[k].copy(), float(p.times[k])
            else:
                Q[k], rep = repair.step(k)  # warm start: the safe predecessor
                rep.reason = f"trajectory solution unsafe ({why}); re-solved alone" + (
                    f": {rep.reason}" if rep.reason else "")
                if rep.status != "fallback":
                    rep.status = "repaired"
                rep.active_pairs = sorted(set(rep.active_pairs) | set(reports[k].active_pairs))
                reports[k] = rep
            q_prev = Q[k]
        return Q, reports
