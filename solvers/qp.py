"""Convex quadratic programmes built once, re-solved with new numbers.

The problem solved is::

    minimise    ½ xᵀ H x + gᵀ x
    subject to  lba ≤ A x ≤ uba,   lbx ≤ x ≤ ubx

:class:`ConicQP` creates a CasADi ``conic`` for one *sparsity pattern* of
``H`` (upper or full; CasADi reads it as symmetric) and ``A``. Building the
plugin is the expensive part (symbolic set-up, factorisation structure), so a
solver loop creates it once and then only passes numbers; numbers outside the
pattern are an error rather than silently dropped.

Solvers (CasADi conic plugins): ``osqp`` (ADMM, sparse; best for large sparse
problems such as whole trajectories), ``qpoases`` (active set, dense; small
problems), ``proxqp``, ``daqp`` (dual active set, dense; small problems),
``highs``, ``qrqp``. Each gets quiet, accurate default options.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import QPError, UnknownNameError

#: Conic plugins this wrapper knows how to configure.
SOLVERS: tuple[str, ...] = ("osqp", "qpoases", "proxqp", "daqp", "highs", "qrqp")

#: Bound magnitude treated as "no bound" (solvers dislike literal infinities).
INF = 1e20


def _default_options(solver: str) -> dict[str, Any]:
    if solver == "osqp":
        # Tighter than OSQP's 1e-3 defaults: SQP steps need accurate directions. (Polishing
        # is off: it prints even with verbose off, and these tolerances make it unnecessary.)
        return {"osqp": {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "polish": False,
                         "max_iter": 20000}, "warm_start_primal": True, "warm_start_dual": True}
    if solver == "qpoases":
        return {"printLevel": "none", "sparse": False}
    if solver == "highs":
        return {"highs": {"output_flag": False}}
    if solver == "qrqp":
        return {"print_iter": False, "print_header": False, "print_info": False}
    if solver == "proxqp":
        return {"proxqp": {"eps_abs": 1e-7}}
    return {}


@dataclass(frozen=True)
class QPResult:
    """One solution of a :class:`ConicQP`.

    Attributes:
        x: ``(n,)`` primal solution.
        cost: objective value at ``x``.
        lam_a: ``(m,)`` multipliers of the linear constraints (CasADi sign convention:
            negative when a lower bound is active).
        lam_x: ``(n,)`` multipliers of the variable bounds.
        status: the solver's own status text.
        iterations: solver iterations if the plugin reports them, else -1.
        solve_time_s: wall time of the call, seconds.
    """

    x: np.ndarray
    cost: float
    lam_a: np.ndarray
    lam_x: np.ndarray
    status: str
    iterations: int
    solve_time_s: float


def _to_sparse_pattern(pattern: Any, shape: tuple[int, int], what: str):
    """A casadi Sparsity from a dense boolean/numeric mask, a scipy matrix or a Sparsity."""
    import casadi as ca

    if isinstance(pattern, ca.Sparsity):
        sp = pattern
    elif hasattr(pattern, "tocsc"):  # scipy.sparse
        m = pattern.tocsc()
        m.sort_indices()
        sp = ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist())
    else:
        mask = np.asarray(pattern)
        if mask.ndim != 2:
            raise QPError(f"{what} pattern must be 2-D, got shape {mask.shape}")
        cols, rows = np.nonzero(mask.T)  # column-major order, as CasADi stores non-zeros
        sp = ca.Sparsity.triplet(mask.shape[0], mask.shape[1], rows.tolist(), cols.tolist())
    if (sp.size1(), sp.size2()) != shape:
        raise QPError(f"{what} pattern is {sp.size1()}x{sp.size2()}, expected {shape[0]}x{shape[1]}")
    return sp


class ConicQP:
    """A QP of fixed size and sparsity, re-solvable with new numbers.

    Args:
        h_pattern: ``(n, n)`` structural non-zeros of ``H`` (dense mask, scipy sparse
            matrix or ``casadi.Sparsity``). Must be symmetric.
        a_pattern: ``(m, n)`` structural non-zeros of ``A`` (``m`` may be 0).
        solver: one of :data:`SOLVERS`.
        options: plugin options merged over the quiet defaults (nested dicts for the
            plugin's own options, e.g. ``{"osqp": {"max_iter": 500}}``).

    Raises:
        solvers.errors.UnknownNameError: unknown solver name.
        QPError: inconsistent patterns or the plugin cannot be created.
    """

    def __init__(
        self,
        h_pattern: Any,
        a_pattern: Any,
        *,
        solver: str = "osqp",
        options: Mapping[str, Any] | None = None,
    ) -> None:
        import casadi as ca

        if solver not in SOLVERS:
            raise UnknownNameError("QP solver", solver, SOLVERS)
        a_shape = np.shape(a_pattern) if not isinstance(a_pattern, ca.Sparsity) else (
            a_pattern.size1(), a_pattern.size2())
        n = (h_pattern.size1() if isinstance(h_pattern, ca.Sparsity) else np.shape(h_pattern)[0])
        self.n = int(n)
        self.m = int(a_shape[0])
        self.h_sparsity = _to_sparse_pattern(h_pattern, (self.n, self.n), "H")
        if not self.h_sparsity.is_symmetric():
            raise QPError("H pattern must be symmetric")
        self.a_sparsity = _to_sparse_pattern(a_pattern, (self.m, self.n), "A")
        self.solver = solver
        # Failures are reported through stats so that QPError can carry the status text.
        opts = {"error_on_fail": False, **_default_options(solver)}
        for key, value in (options or {}).items():
            if isinstance(value, Mapping) and isinstance(opts.get(key), Mapping):
                opts[key] = {**opts[key], **value}
            else:
                opts[key] = value
        self.options = opts
        try:
            self._conic = ca.conic("qp", solver, {"h": self.h_sparsity, "a": self.a_sparsity}, opts)
        except RuntimeError as exc:
            raise QPError(f"cannot create the {solver} QP: {str(exc).splitlines()[-1]}") from None
        # Row/column index arrays of the structural non-zeros, CasADi's (column-major) order.
        self._h_rows, self._h_cols = _triplets(self.h_sparsity)
        self._a_rows, self._a_cols = _triplets(self.a_sparsity)
        self._x0: np.ndarray | None = None
        self._lam_a0: np.ndarray | None = None
        self._lam_x0: np.ndarray | None = None

    @property
    def h_nnz(self) -> int:
        return int(self.h_sparsity.nnz())

    @property
    def a_nnz(self) -> int:
        return int(self.a_sparsity.nnz())

    def h_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of H's structural non-zeros, in the order :meth:`solve` takes values."""
        return self._h_rows, self._h_cols

    def a_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of A's structural non-zeros, in the order :meth:`solve` takes values."""
        return self._a_rows, self._a_cols

    def solve(
        self,
        H: Any,
        g: np.ndarray,
        A: Any = None,
        lba: np.ndarray | None = None,
        uba: np.ndarray | None = None,
        lbx: np.ndarray | None = None,
        ubx: np.ndarray | None = None,
        *,
        warm_start: bool = True,
    ) -> QPResult:
        """Solve with new numbers.

        ``H`` and ``A`` are either dense ``(n, n)``/``(m, n)`` arrays, scipy sparse
        matrices, or 1-D arrays of the non-zero *values* in the order of
        :meth:`h_index` / :meth:`a_index` (fastest). Missing bounds mean unbounded.
        With ``warm_start`` the previous solution and multipliers seed the solver.

        Raises:
            QPError: the solver did not report success (message has its status text),
                or the numbers do not fit the pattern.
        """
        h_vals = self._values(H, self._h_rows, self._h_cols, (self.n, self.n), "H")
        a_vals = self._values(A, self._a_rows, self._a_cols, (self.m, self.n), "A")
        n, m = self.n, self.m
        vectors = [self._vector(g, n, 0.0), self._vector(lba, m, -INF), self._vector(uba, m, INF),
                   self._vector(lbx, n, -INF), self._vector(ubx, n, INF)]
        numbers = np.concatenate(vectors)
        if np.isnan(numbers).any():
            what = next(w for w, v in zip(("g", "lba", "uba", "lbx", "ubx"), vectors) if np.isnan(v).any())
            raise QPError(f"{what} contains NaN")
        numbers = np.minimum(np.maximum(numbers, -INF), INF)
        o = n
        lba_, uba_, lbx_, ubx_ = numbers[o: o + m], numbers[o + m: o + 2 * m], numbers[o + 2 * m: o + 2 * m + n], \
            numbers[o + 2 * m + n:]
        if np.any(lbx_ > ubx_) or np.any(lba_ > uba_):
            raise QPError("infeasible bounds: some lower bound exceeds its upper bound")
        warm = (self._x0, self._lam_x0, self._lam_a0) if warm_start and self._x0 is not None else (
            np.zeros(n), np.zeros(n), np.zeros(m))  # CasADi's defaults
        flat = self._flat_function()
        t0 = time.perf_counter()
        try:
            out = np.asarray(flat(np.concatenate([h_vals, numbers[:n], a_vals, numbers[n:], *warm]))).ravel()
        except RuntimeError as exc:
            raise QPError(f"{self.solver} failed: {str(exc).splitlines()[-1]}") from None
        elapsed = time.perf_counter() - t0
        stats = flat.stats()
        status = str(stats.get("return_status", "unknown"))
        x, cost, lam_a, lam_x = out[:n], float(out[n]), out[n + 1: n + 1 + m], out[n + 1 + m:]
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            raise QPError(f"{self.solver} did not solve the QP (status: {status})")
        self._x0, self._lam_a0, self._lam_x0 = x, lam_a, lam_x
        iters = stats.get("iter_count", stats.get("iter", -1))
        return QPResult(
            x=x,
            cost=cost,
            lam_a=lam_a,
            lam_x=lam_x,
            status=status,
            iterations=int(iters) if isinstance(iters, (int, float)) else -1,
            solve_time_s=elapsed,
        )

    def _flat_function(self) -> Any:
        """The conic behind one flat input vector and one flat output vector.

        Building seven CasADi matrices per call costs ~15 µs each from Python, several times
        the solve of a small QP; this wrapper takes (H nz, g, A nz, lba, uba, lbx, ubx, x0,
        lam_x0, lam_a0) stacked and returns (x, cost, lam_a, lam_x) stacked: one conversion
        each way. Its ``stats()`` report the conic's (success, return_status).
        """
        if getattr(self, "_flat", None) is None:
            import casadi as ca

            n, m = self.n, self.m
            sizes = [self.h_nnz, n, self.a_nnz, m, m, n, n, n, n, m]
            z = ca.MX.sym("z", int(sum(sizes)))
            offsets = [int(v) for v in np.cumsum([0] + sizes)]
            parts = ca.vertsplit(z, offsets)
            res = self._conic(h=ca.MX(self.h_sparsity, parts[0]), g=parts[1], a=ca.MX(self.a_sparsity, parts[2]),
                              lba=parts[3], uba=parts[4], lbx=parts[5], ubx=parts[6], x0=parts[7],
                              lam_x0=parts[8], lam_a0=parts[9])
            self._flat = ca.Function(f"{self.solver}_flat", [z],
                                     [ca.vertcat(res["x"], res["cost"], res["lam_a"], res["lam_x"])])
        return self._flat

    # ---------------------------------------------------------------- helpers
    @staticmethod
    def _vector(v: Any, size: int, default: float) -> np.ndarray:
        if v is None:
            return np.full(size, default)
        out = np.asarray(v, dtype=float)
        return out if out.shape == (size,) else np.broadcast_to(out, (size,))

    @staticmethod
    def _values(M: Any, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int], what: str) -> np.ndarray:
        if M is None:
            return np.zeros(rows.size)
        if hasattr(M, "tocoo"):
            M = M.toarray()
        arr = np.asarray(M, dtype=float)
        if arr.ndim == 1:
            if arr.size != rows.size:
                raise QPError(f"{what} has {arr.size} values for {rows.size} structural non-zeros")
            vals = arr
        else:
            if arr.shape != shape:
                raise QPError(f"{what} is {arr.shape}, expected {shape}")
            vals = arr[rows, cols]
            # the pattern's positions are distinct, so any extra non-zero lies outside it
            if np.count_nonzero(arr) != np.count_nonzero(vals):
                raise QPError(f"{what} has non-zeros outside its sparsity pattern")
        if not np.all(np.isfinite(vals)):
            raise QPError(f"{what} contains non-finite values")
        return vals


def _triplets(sp) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = sp.get_triplet()
    return np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)

