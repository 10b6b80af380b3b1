"""The best-pose seed of one frame (a live step), in scalar arithmetic.

:func:`retarget.mapping.arm_seed._best_arms` of a single frame, continuous with the previous
one: the same grid scores (one C loop), the same entry costs into the pitch and roll
columns, the same closed-form elbow, unobserved-elbow hold, refinement (generated C), step
clamp and errors. For one frame NumPy's per-call overhead (~1-2 µs on arrays of three)
was most of the seed's time; here the three-vectors are Python floats. Equal to the
batch path to round-off (``math`` against NumPy's transcendental functions: ~1e-16 in the
elbow; the tests compare whole live streams to 1e-9).

Units: radians for joints, degrees for the reported errors; directions in ``base_link``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from retarget.mapping import arm_seed as S


def _dot(a: Any, b: Any) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _acos_clipped(c: float) -> float:
    return math.acos(_clip(c, -1.0, 1.0))


def _link_turn(cur: list[np.ndarray], before: tuple[np.ndarray, np.ndarray] | None) -> float:
    """:func:`~retarget.mapping.arm_seed.link_turn_rad` of one frame: the larger link turn (rad)
    from ``before`` (None or untracked: 0)."""
    if before is None:
        return 0.0
    out = 0.0
    for c, b in zip(cur, before):
        d = _dot(np.asarray(b, dtype=float).reshape(3).tolist(), c)
        if d == d:  # not NaN (an untracked link on either side: turn 0)
            out = max(out, _acos_clipped(d))
    return out


def _best_index(total: np.ndarray, trans: np.ndarray, absd: np.ndarray, start: int | None, bound: float) -> int:
    """The continuity pass of one frame: argmin of ``total`` plus the entry cost from ``start``."""
    if start is not None:  # (the tables are symmetric: row ``start`` is column ``start``, contiguous)
        total = total + (trans[start] + np.where(absd[start] > bound, np.inf, 0.0))
        total = total.astype(np.float32)
    return int(np.argmin(total))


def _elbow(g: Any, cell: int, tu: list[float], tf: list[float]) -> tuple[float, float, float, float]:
    """Closed-form best elbow of a cell (:func:`~retarget.mapping.arm_seed._cells_elbow`): the
    elbow, the upper-arm and forearm cosines, and the amplitude ``hypot(A, B)``."""
    v, a, av = g.cell_v[cell].tolist(), g.cell_a[cell].tolist(), g.cell_axv[cell].tolist()
    dot_av = float(g.cell_dot[cell])
    C0 = _dot(tf, a) * dot_av
    A = _dot(tf, v) - C0
    B = _dot(tf, av)
    lo, hi = g.elbow_range
    cl, sl, ch, sh = math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi)
    amplitude = math.hypot(A, B)
    if cl * B - sl * A >= 0 and A * sh - B * ch >= 0:  # the peak lies inside the limits
        value, elbow = amplitude, _clip(math.atan2(B, A), lo, hi)
    else:
        end_lo, end_hi = A * cl + B * sl, A * ch + B * sh
        value, elbow = max(end_lo, end_hi), (lo if end_lo >= end_hi else hi)
    return elbow, _dot(tu, g.cell_uu[cell].tolist()), C0 + value, amplitude


def _frame_cells(g: Any) -> Any:
    """The grid's :class:`solvers.chain_kernels.FrameCells` (built once per grid)."""
    fc = getattr(g, "_frame_cells", None)
    if fc is None:
        from solvers.chain_kernels import FrameCells

        fc = g._frame_cells = FrameCells(
            g.cell_u, g.cell_f, g.elbow_range, g.pitch, g.roll,
            S._transition_tables(g.pitch, S.PITCH_CHANGE_WEIGHT)[:2],
            S._transition_tables(g.roll, S.PITCH_CHANGE_WEIGHT)[:2])
    return fc


def one_frame_arms(grids: list[Any], targets: list[tuple], previous: list[np.ndarray | None],
                   previous_dt_s: float, previous_targets: list[tuple[np.ndarray, np.ndarray] | None] | None
                   ) -> list[S.ArmOptimum]:
    """``_best_arms(grids, targets, times, True, previous, previous_dt_s, previous_targets)``
    of a one-frame ``targets`` (per arm: upper ``(1, 3)``, fore ``(1, 3)``, valid upper
    ``(1,)``, valid fore ``(1,)``)."""
    out = []
    for i, (g, (t_up, t_fore, v_up, v_fore)) in enumerate(zip(grids, targets)):
        raw_u = np.asarray(t_up, dtype=float).reshape(3)
        raw_f = np.asarray(t_fore, dtype=float).reshape(3)
        wu, wf = float(np.asarray(v_up).reshape(-1)[0]), float(np.asarray(v_fore).reshape(-1)[0])
        tu = [0.0 if x != x else x * wu for x in raw_u.tolist()]
        tf = [0.0 if x != x else x * wf for x in raw_f.tolist()]
        tu_a, tf_a = np.array([tu]), np.array([tf])
        nR = g.shape[1]
        prev = previous[i]
        prev_t = None if previous_targets is None else previous_targets[i]
        turn = _link_turn([raw_u.tolist(), raw_f.tolist()], prev_t)
        bound = min(max(S.LINK_TURN_STEP_FACTOR * turn, S.MIN_ARM_STEP_RAD), S.max_pitch_step_rad(previous_dt_s))
        chosen = _frame_cells(g)(tu, tf, wu + wf, prev, bound)  # all of the below in one C call
        if chosen is not None:
            global_cell, p, r = chosen
        else:
            cost = S._score_cells(g, tu_a, tf_a, np.array([wu + wf]))[0]  # (nP, nR) float32
            global_cell = int(np.argmin(cost))
            trans, absd, _levels = S._transition_tables(g.pitch, S.PITCH_CHANGE_WEIGHT)
            start = None if prev is None else int(np.argmin(np.abs(g.pitch - prev[0])))
            p = _best_index(cost.min(axis=1), trans, absd, start, bound)
            trans, absd, _levels = S._transition_tables(g.roll, S.PITCH_CHANGE_WEIGHT)
            start = None if prev is None else int(np.argmin(np.abs(g.roll - prev[1])))
            r = _best_index(cost[p].copy(), trans, absd, start, bound)
        cell = p * nR + r
        elbow, cu, cf, amplitude = _elbow(g, cell, tu, tf)
        if amplitude < S.ELBOW_FLAT:  # unobserved: hold the previous elbow
            lo, hi = g.elbow_range
            elbow = _clip(-math.pi / 2, lo, hi) if prev is None else _clip(float(prev[2]), lo, hi)
        q0 = np.array([[g.pitch[p], g.roll[r], elbow]])
        q, u, f = S._refine(g, q0, tu_a, tf_a, np.array([wu]), np.array([wf]))
        if prev is not None:
            prev_a = np.asarray(prev, dtype=float)
            clamped = np.minimum(np.maximum(q, prev_a - bound), prev_a + bound)  # np.clip's order
            if np.any(clamped != q):
                q = clamped
                u, f = g.directions(q)
        uu, ff = u[0].tolist(), f[0].tolist()
        err = math.degrees(wu * _acos_clipped(_dot(uu, tu)) + wf * _acos_clipped(_dot(ff, tf)))
        if global_cell != cell:
            _e, cu, cf, _amp = _elbow(g, global_cell, tu, tf)
        gerr = min(math.degrees(wu * _acos_clipped(cu) + wf * _acos_clipped(cf)), err)
        if wu + wf == 0:  # untracked: as the batch path's leading untracked frames
            q = np.zeros((1, 3))
            err = gerr = 0.0
        out.append(S.ArmOptimum(q=q, error_deg=np.array([err]), global_error_deg=np.array([gerr]),
                                held=np.array([err > gerr + 5.0])))
    return out
