"""The one trust-region SQP driver of both modes, and the QP layouts it solves.

:func:`trust_region_sqp` runs the loop: linearise (a :class:`Linearisation`), solve the QP
inside the step box, accept the step if the merit did not rise, grow or shrink each frame's
trust region by how well the QP predicted the change, and stop when steps are small or the
model is accurate and unconstrained by the region — in both cases only once the exact check
(every frame, and the segments between frames) passes; a failing check adds its violations
as rows and the loop goes on. What differs between modes is behind :class:`SQPModel`:

* streaming (:mod:`.streaming`): one frame, a dense 8-joint :class:`QPLayout` (N = 1);
* trajectory (:mod:`.trajectory`): every frame, a banded sparse :class:`QPLayout` (frame
  blocks + the velocity/acceleration band).

:class:`QPLayout` is the QP's fixed pattern: variables are the per-frame steps ``Δq``
(``N·nq``) then one elastic slack per distance-row slot (``max_rows_per_frame`` per frame,
each spanning frames k and k+1), built once; :meth:`QPLayout.numbers` puts new numbers in it
from the frame terms' Gauss-Newton blocks and typed :class:`~.constraints.Rows`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from retarget.mapping.optimised.constraints import SLACK_LINEAR, SLACK_QUADRATIC, Box, Rows
from solvers.errors import QPError
from solvers.qp import INF, ConicQP


class QPNumbers(NamedTuple):
    """Numbers of one QP in a :class:`QPLayout`'s pattern (values in its non-zero order)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lba: np.ndarray
    rows: Rows  # the rows placed (their own-frame gradients check an unconstrained step)


class Linearisation(NamedTuple):
    """The SQP's model at configurations ``Q`` and the merit there.

    Attributes:
        Q: ``(N, nq)`` configurations, rad.
        cost: ``(N,)`` frame costs (½-scaled).
        value: ``(N,)`` the non-quadratic part of the merit per frame: cost + collision penalty
            ``SLACK_LINEAR · Σ max(0, margin + merit_buffer·buffer − d)``.
        merit: ``Σ value`` + the path terms ``½ qᵀ H_path q`` (quadratic: predicted exactly).
        blocks: ``(H (N, nq, nq), g (N, nq))`` Gauss-Newton blocks, None for a merit-only point.
        qp: the QP's numbers, None for a merit-only point.
        active: ``(frame, pair)`` index arrays of the pairs that got rows (diagnostics).
        state: the mode's own data (kinematics, contacts) reused when the model is added.
    """

    Q: np.ndarray
    cost: np.ndarray
    value: np.ndarray
    merit: float
    blocks: tuple[np.ndarray, np.ndarray] | None
    qp: QPNumbers | None
    active: tuple[np.ndarray, np.ndarray]
    state: Any = None


@dataclass(frozen=True)
class SQPResult:
    """What :func:`trust_region_sqp` ends with.

    Attributes:
        Q: ``(N, nq)`` the last accepted configurations (rad).
        status: ``solved`` (converged and the exact check passed), ``max_iterations`` or
            ``qp_failed``.
        iterations: SQP iterations spent; rejected: steps rejected; reason: the QP's error.
    """

    Q: np.ndarray
    status: str
    iterations: int
    rejected: int
    reason: str = ""


class SQPModel(Protocol):
    """What one solve mode gives :func:`trust_region_sqp`."""

    layout: "QPLayout"
    lower: np.ndarray
    upper: np.ndarray

    def linearise(self, Q: np.ndarray, *, model: bool) -> Linearisation:
        """The merit at ``Q`` and, with ``model``, the QP's numbers."""
        ...

    def with_model(self, lin: Linearisation) -> Linearisation:
        """``lin`` with its QP numbers (computed now if it was a merit-only point)."""
        ...

    def step_box(self, Q: np.ndarray, radius: np.ndarray) -> Box:
        """``(N·nq,)`` bounds of the steps: limits ∩ trust region (∩ mode bounds), 0 always inside."""
        ...

    def exact_check(self, Q: np.ndarray) -> Linearisation | None:
        """None when ``Q`` passes the exact check of frames and segments; otherwise the
        violations join the rows and ``Q`` is linearised again with them."""
        ...

    def note(self, lin: Linearisation) -> None:
        """Record diagnostics of a linearisation about to be solved (active pairs)."""
        ...


def _daqp_module() -> Any:
    """The daqp package, or None (then CasADi's daqp plugin solves the QP)."""
    try:
        import daqp
    except ImportError:
        return None
    return daqp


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


class QPLayout:
    """The fixed pattern of the SQP's QP over ``N`` frames, and where every number goes.

    Args:
        n_frames, nq: frames and joints (``N·nq`` step variables).
        rows_per_frame: distance-row slots per frame (one elastic slack each).
        block_mask: ``(nq, nq)`` structural non-zeros of one frame's Gauss-Newton block.
        H_path: optional sparse ``(N·nq, N·nq)`` Hessian of the path terms (banded).
        solver: CasADi conic plugin; warm_start: seed each solve with the previous one.
    """

    def __init__(self, n_frames: int, nq: int, rows_per_frame: int, block_mask: np.ndarray, *,
                 H_path: Any = None, solver: str = "osqp", warm_start: bool = True) -> None:
        import scipy.sparse as sps

        N, S = n_frames, rows_per_frame
        self.N, self.nq, self.S = N, nq, S
        self.n, self.m = N * nq, N * S
        self.warm_start = warm_start
        n, m = self.n, self.m
        H_path = sps.csr_matrix((n, n)) if H_path is None else sps.csr_matrix(H_path)
        self.H_path = H_path
        self._has_path = bool(H_path.nnz)
        self._g_slack = np.full(m, SLACK_LINEAR)
        self._zeros_m, self._inf_m = np.zeros(m), np.full(m, INF)
        #: one frame with DAQP: the dense QP goes to the daqp library directly (~9 µs a solve,
        #: against ~200 µs through CasADi's plugin for the same problem), see :meth:`_solve_dense`
        self._daqp = _daqp_module() if N == 1 and solver == "daqp" else None
        if self._daqp is None:  # (the sparse pattern and CasADi's QP: ~3 ms, unused with daqp)
            self._build_pattern(block_mask, solver)

    def _build_pattern(self, block_mask: np.ndarray, solver: str) -> None:
        """The sparse QP (CasADi conic) and where every number goes in it."""
        import scipy.sparse as sps

        N, S, nq, n, m, H_path = self.N, self.S, self.nq, self.n, self.m, self.H_path
        blocks = sps.kron(sps.eye(N), np.asarray(block_mask, dtype=float), format="csc")
        pattern = sps.block_diag([blocks + abs(H_path) + sps.eye(n), sps.eye(m)], format="csc")
        pattern.data[:] = 1.0
        # distance-row slots: row (k, s) spans the columns of frames k and k+1
        k_of_row = np.repeat(np.arange(N), S)
        width = np.where(k_of_row + 1 < N, 2 * nq, nq)
        a_rows = np.concatenate([np.repeat(np.arange(m), width), np.arange(m)])
        a_cols = np.concatenate([np.concatenate([k * nq + np.arange(w) for k, w in zip(k_of_row, width)]
                                                if m else [np.empty(0, int)]), n + np.arange(m)])
        a_pattern = sps.csc_matrix((np.ones(a_rows.size), (a_rows, a_cols)), shape=(m, n + m))
        self.qp = ConicQP(pattern, a_pattern, solver=solver)
        find_h = _position_lookup(*self.qp.h_index(), n + m)
        bi, bj = np.nonzero(block_mask)
        kk = np.repeat(np.arange(N), bi.size)
        self.block_ij = (bi, bj)
        self._dense_blocks = bool(np.all(block_mask))  # nonzero() then lists them in ravel order
        self.h_block_pos = find_h(kk * nq + np.tile(bi, N), kk * nq + np.tile(bj, N))
        coo = H_path.tocoo()
        self.h_base = np.zeros(self.qp.h_nnz)
        if coo.nnz:
            np.add.at(self.h_base, find_h(coo.row, coo.col), coo.data)
        slack = n + np.arange(m)
        self.h_base[find_h(slack, slack)] += SLACK_QUADRATIC
        find_a = _position_lookup(*self.qp.a_index(), n + m)
        self.a_base = np.zeros(self.qp.a_nnz)
        self.a_base[find_a(np.arange(m), slack)] = 1.0
        # positions of slot row (k, s)'s coefficients on frame k and on frame k+1 (-1: none)
        self.a_pos = np.full((m, 2, nq), -1, dtype=np.int64)
        rows = np.repeat(np.arange(m), nq)
        frame_of_row = rows // S
        cols = frame_of_row * nq + np.tile(np.arange(nq), m)
        self.a_pos[:, 0, :] = find_a(rows, cols).reshape(m, nq)
        has_next = frame_of_row < N - 1
        self.a_pos[:, 1, :].flat[np.flatnonzero(has_next)] = find_a(rows[has_next], cols[has_next] + nq)

    def place(self, rows: Rows) -> tuple[np.ndarray, np.ndarray, np.ndarray, Rows]:
        """The ``rows_per_frame`` tightest rows of each frame in their slots:
        ``(A values, lba, slots, the rows kept)``."""
        N, S = self.N, self.S
        A = self.a_base.copy()
        lba = np.full(self.m, -INF)
        if rows.frame.size == 0:
            return A, lba, np.empty(0, int), rows
        if N == 1:  # one frame (streaming): the tightest rows, no next frame
            if rows.frame.size > S:
                keep = np.argsort(-rows.lb)[:S]
                rows = Rows(*(x[keep] for x in rows))
            M = rows.frame.size
            A[self.a_pos[:M, 0].ravel()] = (rows.a[:, None] * rows.G).ravel()
            lba[:M] = rows.lb
            return A, lba, np.arange(M), rows
        else:
            order = np.lexsort((-rows.lb, rows.frame))  # by frame, tightest (largest lb) first
            f = rows.frame[order]
            rank = np.arange(f.size) - np.searchsorted(f, f, side="left")
            keep, rank = order[rank < S], rank[rank < S]
            kept = Rows(*(x[keep] for x in rows))
            slot = kept.frame * S + rank
        A[self.a_pos[slot, 0].ravel()] = (kept.a[:, None] * kept.G).ravel()
        nxt = self.a_pos[slot, 1]
        ok = (nxt[:, 0] >= 0) & (kept.b != 0.0)
        if ok.any():
            A[nxt[ok].ravel()] = (kept.b[ok, None] * kept.G[ok]).ravel()
        lba[slot] = kept.lb
        return A, lba, slot, kept

    def numbers(self, H_blocks: np.ndarray, g_blocks: np.ndarray, Q: np.ndarray, rows: Rows
                ) -> tuple[QPNumbers, Rows]:
        """The QP at ``Q``: frame blocks, path terms, rows; and the rows kept."""
        if self._daqp is not None:  # dense one-frame QP: built in _solve_dense from the blocks
            if rows.frame.size > self.S:  # the same rows place() keeps
                keep = np.argsort(-rows.lb)[: self.S]
                rows = Rows(*(x[keep] for x in rows))
            return QPNumbers(None, None, None, None, rows), rows
        H = self.h_base.copy()
        H[self.h_block_pos] += (H_blocks.ravel() if self._dense_blocks
                                else H_blocks[:, self.block_ij[0], self.block_ij[1]].ravel())
        g = g_blocks.ravel()
        if self._has_path:
            g = g + self.H_path @ Q.ravel()
        A, lba, _slot, kept = self.place(rows)
        return QPNumbers(H, np.concatenate([g, self._g_slack]), A, lba, kept), kept

    def solve(self, lin: Linearisation, box: Box) -> np.ndarray:
        """The QP's solution ``x`` (steps then slacks) inside ``box``.

        One frame: the Gauss-Newton step ``Δq = −H⁻¹g`` (zero slacks) minimises the strictly
        convex QP without constraints; if it lies in the box and satisfies every row, it is
        the constrained optimum too (all multipliers zero), so the QP call (~0.1 ms) is
        skipped. (A box-only active set in NumPy was measured slower than the QP call.)

        Raises:
            QPError: the QP solver failed.
        """
        numbers = lin.qp
        if self.N == 1:
            dq = -np.linalg.solve(lin.blocks[0][0], lin.blocks[1][0])
            rows = numbers.rows
            if (np.all(dq >= box.lower) and np.all(dq <= box.upper)
                    and np.all((rows.a[:, None] * rows.G) @ dq >= rows.lb)):
                return np.concatenate([dq, self._zeros_m])
            if self._daqp is not None:
                return self._solve_dense(lin.blocks[0][0], lin.blocks[1][0], rows, box)
        lbx = np.concatenate([box.lower, self._zeros_m])
        ubx = np.concatenate([box.upper, self._inf_m])
        return self.qp.solve(numbers.H, numbers.g, numbers.A, numbers.lba, None, lbx, ubx,
                             warm_start=self.warm_start).x

    def _solve_dense(self, Hb: np.ndarray, gb: np.ndarray, rows: Rows, box: Box) -> np.ndarray:
        """One frame's QP by the daqp library: the same problem as the pattern's without the
        unused row slots (their rows are unbounded and their slacks zero at the optimum)."""
        nq, M = self.nq, rows.frame.size
        n = nq + M
        H = np.zeros((n, n))
        H[:nq, :nq] = Hb
        f = np.empty(n)
        f[:nq] = gb
        A = np.zeros((M, n))
        if M:
            H[nq:, nq:].flat[:: M + 1] = SLACK_QUADRATIC
            f[nq:] = SLACK_LINEAR
            A[:, :nq] = rows.a[:, None] * rows.G
            A[:, nq:].flat[:: M + 1] = 1.0
        upper = np.concatenate([box.upper, np.full(2 * M, np.inf)])
        lower = np.concatenate([box.lower, np.zeros(M), rows.lb])
        x, _fval, exitflag, _info = self._daqp.solve(H, f, A, upper, lower)
        if exitflag < 1 or not np.all(np.isfinite(x)):
            raise QPError(f"daqp did not solve the QP (exit flag {exitflag})")
        out = np.zeros(self.n + self.m)
        out[:n] = x
        return out

    def predicted_value(self, lin: Linearisation, x: np.ndarray) -> np.ndarray:
        """``(N,)`` per-frame value the QP model predicts after step ``x``."""
        N, nq = self.N, self.nq
        Hb, gb = lin.blocks
        if N == 1:
            dq = x[:nq]
            return lin.cost + (gb[0] @ dq + 0.5 * dq @ Hb[0] @ dq + SLACK_LINEAR * x[nq:].sum())
        dQ = x[: self.n].reshape(N, nq)
        quad = np.einsum("ni,ni->n", gb + 0.5 * (Hb @ dQ[..., None])[..., 0], dQ)  # gᵀΔq + ½ΔqᵀHΔq
        return lin.cost + quad + SLACK_LINEAR * x[self.n:].reshape(N, self.S).sum(axis=1)


def trust_region_sqp(model: SQPModel, lin: Linearisation, options: Any) -> SQPResult:
    """SQP with a trust region per frame, from the linearisation ``lin`` (with its QP).

    After a step, frames whose actual improvement fell well short of the QP's prediction
    (the linearisation over-promised, typically sliding along a collision surface) get a
    smaller radius, frames that behaved and hit their radius a larger one. A step is kept
    only if the whole merit did not rise. See the module docstring for when it stops.
    ``options``: an :class:`~.problem.SQPOptions`.
    """
    opt = options
    layout = model.layout
    Q = lin.Q
    N, nq = Q.shape
    radius = np.full(N, opt.trust_region_rad)
    status, reason, rejected, iterations = "max_iterations", "", 0, 0
    for it in range(opt.max_iterations):
        iterations = it + 1
        lin = model.with_model(lin)
        model.note(lin)
        try:
            x = layout.solve(lin, model.step_box(Q, np.repeat(radius, nq)))
        except QPError as exc:
            status, reason = "qp_failed", str(exc)
            break
        dQ = x[: N * nq].reshape(N, nq)
        frame_step = np.max(np.abs(dQ), axis=1)
        Q_new = np.clip(Q + dQ, model.lower, model.upper)
        if frame_step.max() < opt.step_tolerance_rad:
            Q, check = Q_new, True
        else:
            lin_new = model.linearise(Q_new, model=False)
            predicted = lin.value - layout.predicted_value(lin, x)
            actual = lin.value - lin_new.value
            total_pred, total_act = float(np.sum(predicted)), float(np.sum(actual))
            poor = actual < opt.shrink_below * predicted - 1e-12
            good = (actual > opt.grow_above * predicted) & (frame_step > opt.accurate_ratio * radius)
            if lin_new.merit <= lin.merit + 1e-12 * abs(lin.merit):
                # creeping along a flat valley (the merit no longer changes), or the QP model was
                # accurate and no trust region bound (the next step would be tiny): converged,
                # pending the exact check
                check = opt.merit_rtol > 0 and lin.merit - lin_new.merit < opt.merit_rtol * abs(lin.merit)
                check |= total_act >= opt.accurate_ratio * total_pred and bool(
                    np.all(frame_step < opt.accurate_ratio * radius))
                Q, lin = Q_new, lin_new
                if not check:
                    radius = np.where(poor, 0.5 * frame_step, radius)
                    radius = np.where(good, np.minimum(2.0 * radius, opt.trust_region_rad), radius)
            else:
                rejected += 1
                # the model promised (next to) nothing and the step made it worse: Q is already
                # a stationary point up to round-off
                check = total_pred <= 1e-6 * (1e-3 + abs(lin.merit))
                shrink = poor if poor.any() else np.ones(N, dtype=bool)
                radius = np.where(shrink, opt.rejected_shrink * frame_step, radius)
            radius = np.maximum(radius, 0.5 * opt.step_tolerance_rad)
        if check:
            checked = model.exact_check(Q)
            if checked is None:
                status = "solved"
                break
            lin = checked  # the violations are rows now: the next step sees them
    return SQPResult(Q=Q, status=status, iterations=iterations, rejected=rejected, reason=reason)
