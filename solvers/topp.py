"""Time-optimal path parameterisation by reachability, for joint velocity/acceleration boxes.

The problem TOPPRA solves (Pham & Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", IEEE T-RO 2018), specialised to
the constraints our timing uses, so that each step has a closed form instead of a
small LP solved in Python (toppra's seidel wrapper: ~100-300 µs per gridpoint; this:
a few µs, which makes 10^5-frame recordings time in seconds).

Discretisation (TOPPRA's collocation): on gridpoints ``s_0 < ... < s_N`` the state is
``x_i = sd_i^2`` and the control ``u_i = sdd_i`` with ``x_{i+1} = x_i + 2 Δ_i u_i``;
at each gridpoint, for every joint ``j`` (``q'``, ``q''`` the path derivatives there):

* velocity: ``|q'_ij| sqrt(x_i) <= v_j``, and the path-speed bound ``x_i <= sd_max_i^2``;
* acceleration: ``-a_j <= q'_ij u_i + q''_ij x_i <= a_j``.

For a fixed ``x`` the acceleration rows bound ``u`` between lines in ``x``
(``u <= a_j/|q'_j| + β_j x`` and ``u >= -a_j/|q'_j| + β_j x``, ``β_j = -q''_j/q'_j``), so
the largest ``x`` with a feasible ``u`` is the smallest crossing of an upper and a
lower line: the backward pass (controllable sets ``[0, K_i]``) is a minimum over
joint pairs, the part independent of ``K_{i+1}`` vectorised over all gridpoints. The
forward pass takes the largest feasible ``u`` at each step (greedy = time-optimal).
``x = 0`` (rest) is always feasible, so a rest-to-rest problem is always controllable.
"""

from __future__ import annotations

import numpy as np

#: |q'| below this (per unit of path parameter) leaves ``u`` unconstrained by that joint.
TINY_DERIVATIVE = 1e-12
#: gridpoints per block of rows (bounds memory: the pair minimum holds block x (2n)^2 floats, the
#: scalar passes block x 2n Python floats).
BLOCK = 8192


def reachability_sd(grid: np.ndarray, d1: np.ndarray, d2: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
                    sd_max: np.ndarray | None = None, *, interpolate: bool = True) -> np.ndarray:
    """Path speeds ``sd (N+1,)`` at the gridpoints of the time-optimal rest-to-rest law.

    Args:
        grid: ``(N+1,)`` strictly increasing path parameter values.
        d1, d2: ``(N+1, n)`` first and second derivatives of the path at ``grid``.
        vmax, amax: ``(n,)`` positive joint velocity and acceleration limits.
        sd_max: optional ``(N+1,)`` upper bound of ``ds/dt`` per gridpoint.
        interpolate: also bound the acceleration at each interval's far end with the
            interval's ``u`` (toppra's default for joint accelerations; fewer overshoots
            between gridpoints); else collocation only.

    Memory: the rows of :data:`BLOCK` gridpoints at a time (built in each pass), so
    beyond the inputs only a few ``(N+1,)`` arrays grow with the path; every number is the
    one the whole-path computation gives (each row depends on its gridpoint and the next only).
    """
    grid = np.asarray(grid, dtype=float)
    d1 = np.asarray(d1, dtype=float)
    d2 = np.asarray(d2, dtype=float)
    vmax = np.asarray(vmax, dtype=float)
    amax = np.asarray(amax, dtype=float)
    bound = None if sd_max is None else np.asarray(sd_max, dtype=float)
    M = grid.size
    if M < 2:
        return np.zeros(M)
    delta2 = 2.0 * np.diff(grid)  # (N,) 2 Δ_i
    blocks = [(lo, min(lo + BLOCK, M)) for lo in range(0, M, BLOCK)]

    # backward: K_i = min(xloc_i, min_k (K_{i+1} + 2Δ a_k/|c_k|) / (1 + 2Δ β_k) over 1 + 2Δ β_k > 0);
    # each term grows with K_{i+1} >= 0, so a row whose value at K = 0 is >= xloc_i never binds
    K = np.zeros(M)  # K_N = 0: the law ends at rest
    for lo, hi in reversed(blocks):
        alpha, beta, moving, xloc = _rows(grid, d1, d2, delta2, vmax, amax, bound, interpolate, lo, hi)
        m = min(hi, M - 1) - lo  # intervals i = lo .. lo + m - 1
        if m <= 0:
            continue
        P = delta2[lo:lo + m, None] * alpha[:m]
        Q = 1.0 + delta2[lo:lo + m, None] * beta[:m]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            binds = moving[:m] & (Q > 0) & (P / np.where(Q > 0, Q, 1.0) < xloc[:m, None])
        start, P_flat, Q_flat = _ragged(binds, P, Q)
        xl = xloc[:m].tolist()
        out = [0.0] * m
        k_next = float(K[lo + m])
        for r in range(m - 1, -1, -1):
            best = xl[r]
            for j in range(start[r], start[r + 1]):
                v = (k_next + P_flat[j]) / Q_flat[j]
                if v < best:
                    best = v
            k_next = best if best > 0.0 else 0.0
            out[r] = k_next
        K[lo:lo + m] = out

    # forward: the largest u keeping x_{i+1} in [0, K_{i+1}] and the acceleration rows; a row
    # u <= α + β x binds only if it is below (K_{i+1} - x) / (2Δ) somewhere on x in [0, K_i]
    x = np.zeros(M)
    xi = 0.0
    for lo, hi in blocks:
        m = min(hi, M - 1) - lo
        if m <= 0:
            continue
        alpha, beta, moving, _ = _rows(grid, d1, d2, delta2, vmax, amax, bound, interpolate, lo, hi, xloc=False)
        up = np.where(moving, alpha, np.inf)[:m]
        bet = beta[:m]
        k0, k1s, d2b = K[lo:lo + m], K[lo + 1:lo + m + 1], delta2[lo:lo + m]
        with np.errstate(invalid="ignore"):
            h0 = up - (k1s / d2b)[:, None]  # row minus the K line at x = 0
            h1 = up + bet * k0[:, None] - ((k1s - k0) / d2b)[:, None]  # at x = K_i
        binds = moving[:m] & ((h0 < 0) | (h1 < 0))
        start, A_flat, B_flat = _ragged(binds, up, bet)
        d2l, k1l = d2b.tolist(), k1s.tolist()
        out = [0.0] * m
        for r in range(m):
            k1 = k1l[r]
            u = (k1 - xi) / d2l[r]
            for j in range(start[r], start[r + 1]):
                v = A_flat[j] + B_flat[j] * xi
                if v < u:
                    u = v
            nxt = xi + d2l[r] * u
            xi = 0.0 if nxt < 0.0 else (k1 if nxt > k1 else nxt)
            out[r] = xi
        x[lo + 1:lo + m + 1] = out
    x[-1] = 0.0
    return np.sqrt(x)


def _rows(grid: np.ndarray, d1: np.ndarray, d2: np.ndarray, delta2: np.ndarray, vmax: np.ndarray,
          amax: np.ndarray, sd_max: np.ndarray | None, interpolate: bool, lo: int, hi: int, *, xloc: bool = True):
    """The acceleration rows of gridpoints ``lo .. hi-1``: ``(alpha, beta, moving)`` ``(hi-lo, rows)``
    and (if ``xloc``, else None) ``(hi-lo,)`` the largest ``x`` each gridpoint admits on its own."""
    M = grid.size
    a1, a2 = d1[lo:hi], d2[lo:hi]
    # acceleration rows c u + e x in [-a, a]: at gridpoint i (collocation) and, with the
    # same u_i, at gridpoint i+1 where x_{i+1} = x_i + 2Δ_i u_i (toppra's "interpolation"
    # scheme: the bound then also holds at the interval's far end)
    c, e, lim = a1, a2, amax
    if interpolate:
        top = min(hi + 1, M)
        c_next = d1[lo + 1:top] + delta2[lo:top - 1, None] * d2[lo + 1:top]
        e_next = d2[lo + 1:top]
        if hi == M:  # the last gridpoint has no next one: its own derivatives
            c_next, e_next = np.vstack([c_next, d1[-1:]]), np.vstack([e_next, d2[-1:]])
        c, e, lim = np.hstack([a1, c_next]), np.hstack([a2, e_next]), np.concatenate([amax, amax])
    absd = np.abs(c)
    moving = absd > TINY_DERIVATIVE
    safe = np.where(moving, absd, 1.0)
    alpha = np.where(moving, lim / safe, np.inf)  # half-width of the u band at x = 0
    beta = np.where(moving, -e / np.where(moving, c, 1.0), 0.0)
    if not xloc:
        return alpha, beta, moving, None
    with np.errstate(divide="ignore", over="ignore"):
        xmax = np.min((vmax / np.maximum(np.abs(a1), 1e-300)) ** 2, axis=1)
    if sd_max is not None:
        xmax = np.minimum(xmax, np.square(sd_max[lo:hi]))
    with np.errstate(divide="ignore"):
        # a row that does not involve u bounds x alone: |e| x <= a
        still = ~moving & (np.abs(e) > 0)
        xmax = np.minimum(xmax, np.min(np.where(still, lim / np.where(still, np.abs(e), 1.0), np.inf), axis=1))
    x_own = np.minimum(xmax, _pair_bound(alpha, beta, moving))
    # x_{i+1} >= 0: the lower line -x / (2Δ) against each upper line
    m = min(hi, M - 1) - lo
    w = beta[:m] + 1.0 / delta2[lo:lo + m, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where(moving[:m] & (w < 0), alpha[:m] / -w, np.inf)
    x_own[:m] = np.minimum(x_own[:m], cap.min(axis=1, initial=np.inf))
    return alpha, beta, moving, np.maximum(x_own, 0.0)


def _ragged(mask: np.ndarray, *values: np.ndarray) -> tuple[list[int], ...]:
    """Row offsets ``(M+1,)`` and the flat masked entries of each ``values`` array (as lists:
    the scalar loops above are several times faster on Python floats than on NumPy scalars)."""
    start = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).tolist()
    return (start, *(v[mask].tolist() for v in values))


def _pair_bound(alpha: np.ndarray, beta: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """``(M,)`` largest x at which every joint's upper u-line stays above every lower one:
    ``min over (j, k) with β_j < β_k of (α_j + α_k) / (β_k - β_j)`` (``inf`` if none)."""
    M = alpha.shape[0]
    out = np.full(M, np.inf)
    for lo in range(0, M, BLOCK):
        a = alpha[lo:lo + BLOCK]
        b = beta[lo:lo + BLOCK]
        m = moving[lo:lo + BLOCK]
        gap = b[:, None, :] - b[:, :, None]  # [.., j, k] = β_k - β_j
        ok = (gap > 0) & m[:, :, None] & m[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            val = np.where(ok, (a[:, :, None] + a[:, None, :]) / np.where(ok, gap, 1.0), np.inf)
        out[lo:lo + BLOCK] = val.reshape(val.shape[0], -1).min(axis=1)
    return out
