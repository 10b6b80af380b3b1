"""The best reachable arm pose of every frame, found globally, chosen continuously.

Each QTrobot arm has three joints (shoulder pitch, shoulder roll, elbow roll) and two
link-direction targets (upper arm, forearm; see :data:`retarget.metrics.pose.ARM_LINKS`).
A local solver started from the linear mapping can settle in the wrong branch (forearm
180° off in a goalpost pose) because the direction cost has several minima. Here the
minimum is found globally instead:

1. **Grid, separable.** The robot's own forward kinematics of a grid over shoulder pitch ×
   roll inside their limits (:data:`GRID_STEP_DEG`; ~1 k cells per arm, computed once per
   model) gives each cell's unit upper-arm direction ``U`` and the forearm as a function of
   the elbow ``e``: ``F(e)`` turns rigidly about the elbow axis, so ``f·F(e) = C0 + A cos e +
   B sin e`` with ``C0, A, B`` linear in the target ``f``. The cost of a cell against targets
   ``u, f`` is ``(1 − u·U) + (1 − max_e f·F(e))`` (≈ half the sum of squared angle errors),
   the maximum over the elbow's limits in closed form (:func:`_best_on_interval`): the
   elbow is exact, not on the grid, and ~1 k cells are scored instead of ~17 k poses.
2. **Continuity.** The best cell per pitch value, then a Viterbi pass over the pitch
   column: cost + :data:`PITCH_CHANGE_WEIGHT` · Δpitch², with pitch changes larger than
   :func:`max_pitch_step_rad` forbidden. Among near-equal solutions the one continuous with
   the previous frame wins; where the performer's arm passes through the sector the robot
   cannot reach (behind the back, pitch beyond ±140°), the path holds at the limit or goes
   round over several frames - it never jumps the long way round in one frame. Roll is
   chosen at that pitch by the same kind of pass (same bound and change cost); the elbow is
   the cell's closed-form optimum, held at the last observed value where the forearm target
   hardly depends on it (:data:`ELBOW_FLAT`: along the elbow axis, or untracked).
3. **Refinement.** A few box-constrained Gauss-Newton steps on the three joints (the
   direction residuals' Jacobians from the same kinematics) polish the grid pose to the
   local - now global - optimum (within 1.5 grid steps of the grid pose).

Speed: the scores, the continuity passes and the step clamp are compiled C loops where a
compiler is present (:mod:`solvers.chain_kernels`: the same IEEE operations as the NumPy code
here, which remains the fallback), the refinement generated C of the same steps
(:func:`_refine_function`); a single continuous frame (a live step) goes through
:mod:`retarget.mapping.arm_seed_frame`, the same seed in scalar arithmetic. A whole recording's
scores are reduced per frame in C to what the passes read (each pitch row's best score, the
best cell; :class:`_CellScores`), never stored; both arms share the continuity passes and the
frame-wise arithmetic after them (:func:`_arm_optima`). ``benchmarks/seed_speed.py`` times it.

Collision margins are not considered here: the optimiser starts from this pose and keeps the
margins; :func:`seed_collisions` lists the frames where the best pose itself violates one
(there the robot cannot be as faithful as :attr:`ArmOptimum.error_deg` says).

Units: radians for joints, degrees for the reported errors; directions in ``base_link``
(= the torso frame's axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Arm joints per side, in chain order.
ARM_JOINTS: dict[str, tuple[str, str, str]] = {
    "right": ("RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll"),
    "left": ("LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll"),
}
#: Grid spacing of the global search, degrees (~17 k poses per arm; 4° gave the same canonical
#: errors at twice the scoring time).
GRID_STEP_DEG = 5.0
#: Cost per rad² of pitch change between frames in the Viterbi pass: 0.02 rad² cost ≈ the
#: direction cost of a 8° link error, so a 1 rad swing is taken only for a clear gain.
PITCH_CHANGE_WEIGHT = 0.2
#: Fastest pitch change between two frames the continuous path allows, rad/s, and its cap
#: per frame (a branch flip in the issue's sense is > 45° in one frame).
MAX_PITCH_RATE_RAD_S = 12.0
MAX_PITCH_STEP_RAD = math.radians(34.0)
#: Gauss-Newton refinement iterations (with the exact elbow of the cell search, two gave the
#: same seed errors as six on the speed benchmark's clips, ±0.01°; none: +0.3° mean).
REFINE_ITERATIONS = 2
#: Refinement prior toward the grid pose, per rad²: a 1 rad drift costs as much as a 1.8° link
#: error, so well-observed joints move freely (< 2° to go) and unobserved ones stay.
REFINE_PRIOR = 1e-3


#: Issue 24 (needless steps): an arm joint steps at most this many times the performer's arm
#: link turn in a frame (:func:`retarget.metrics.faithfulness.needless_steps` flags steps above
#: 20° of more than 3× the turn: a joint spinning where the links hold still) ...
LINK_TURN_STEP_FACTOR = 2.5
#: ... and is always allowed this much per frame (rad; 10° = 300°/s at 30 Hz, 5x QTrobot's
#: servos, 75°/s at 7.5 Hz): where the best pose moves although the performer's links hold
#: still (a singular pose, the pitch of an arm along the shoulder line) it moves there over a
#: few frames, started early by the non-causal continuity pass, instead of in one.
MIN_ARM_STEP_RAD = math.radians(10.0)


def link_turn_rad(upper: np.ndarray, fore: np.ndarray, previous: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> np.ndarray:
    """``(N,)`` angle (rad) the arm's links turn into each frame: the larger of the upper arm's
    and the forearm's, from unit directions ``(N, 3)`` (NaN where unknown: turn 0); entry 0
    from ``previous`` (the directions before frame 0) or 0."""
    links = np.stack([np.asarray(upper, dtype=float), np.asarray(fore, dtype=float)])  # (2, N, 3)
    turn = _link_turns(links, None if previous is None else np.asarray(previous, dtype=float).reshape(2, 3))
    return np.maximum(turn[0], turn[1])


def _link_turns(links: np.ndarray, first: np.ndarray | None) -> np.ndarray:
    """``(L, N)`` angle (rad) each of ``L`` links (unit directions ``(L, N, 3)``, NaN unknown:
    turn 0) turns into each frame, the first from ``first`` (``(L, 3)``; None or NaN rows: 0)."""
    L, N = links.shape[:2]
    cosine = np.empty((L, N))
    cosine[:, 1:] = np.einsum("kij,kij->ki", links[:, :-1], links[:, 1:])
    if N:
        cosine[:, 0] = np.nan if first is None else np.einsum("kj,kj->k", first, links[:, 0])
    return _turn_of_cosines(cosine)


def _link_turns_between(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``(L, n)`` angle (rad) between the unit directions ``before`` and ``after`` (``(L, n, 3)``;
    NaN unknown: 0), as :func:`_link_turns` takes it between consecutive frames."""
    return _turn_of_cosines(np.einsum("kij,kij->ki", before, after))


def _turn_of_cosines(cosine: np.ndarray) -> np.ndarray:
    cosine[np.isnan(cosine)] = 1.0  # unknown on either side: turn 0 (= arccos 1), no NaN reaches clip
    return np.arccos(np.clip(cosine, -1.0, 1.0, out=cosine), out=cosine)


def _zero_nan(x: Any) -> np.ndarray:
    """A float copy of ``x`` with NaN as 0 (``np.nan_to_num`` for arrays without infinities,
    a fifth of its overhead on one frame)."""
    out = np.array(x, dtype=float)
    out[np.isnan(out)] = 0.0
    return out


def arm_step_bounds(turn_rad: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
    """Largest step (rad) of an arm joint into each frame: :data:`LINK_TURN_STEP_FACTOR` × the
    performer's link turn (:func:`link_turn_rad`), at least :data:`MIN_ARM_STEP_RAD`, at most
    :func:`max_pitch_step_rad` of the frame interval ``dt_s`` (same shape, or broadcast:
    ``(arms, N)`` turns of ``(N,)`` intervals)."""
    cap = max_pitch_steps_rad(dt_s)
    return np.minimum(np.maximum(LINK_TURN_STEP_FACTOR * np.asarray(turn_rad, dtype=float), MIN_ARM_STEP_RAD), cap)


def continuity_bounds(demo: Any, model: Any, directions: tuple[np.ndarray, np.ndarray] | None = None
                      ) -> np.ndarray:
    """``(N, nq)`` largest change (rad) of each joint into each frame from its predecessor
    (entry 0 unused): arm joints by :func:`arm_step_bounds` of their arm's link turn (positions
    as recorded, low-confidence joints included, as the needless-step metric sees them), other
    joints :data:`MAX_PITCH_STEP_RAD` (the head's cap before issue 24). ``demo``: torso frame,
    mirrored already if asked. ``directions``: ``human_directions(demo, links)`` for links that
    start with ``ARM_LINKS``, if the caller has it (used where every joint is tracked: then
    they are the directions as recorded)."""
    from retarget.mapping.links import ARM_LINKS, human_directions

    names = list(model.joint_names)
    out = np.full((demo.n_frames, len(names)), MAX_PITCH_STEP_RAD)
    if demo.n_frames < 2:  # only entry 0, unused (a live frame)
        return out
    if directions is not None and np.all(demo.valid):
        dirs = directions[0][:, :len(ARM_LINKS)]
    else:
        dirs, _ = human_directions(demo.replace(valid=np.ones_like(demo.valid, dtype=bool)), ARM_LINKS)
    times = np.asarray(demo.times, dtype=float)
    dt = np.empty(times.size)  # (np.diff's subtraction; the first unused)
    dt[0], dt[1:] = np.nan, times[1:] - times[:-1]
    turn = _link_turns(np.ascontiguousarray(dirs[:, :4].transpose(1, 0, 2)), None)  # (4 links, N)
    b = arm_step_bounds(np.maximum(turn[0::2], turn[1::2]), dt)  # (right, left)
    for k, side in enumerate(("right", "left")):
        for j in ARM_JOINTS[side]:
            out[:, names.index(j)] = b[k]
    return out


#: A step above this (rad) that turns the robot arm's own links by less than 1/:data:`ROBOT_TURN_RATIO`
#: of it is needless on the robot side (a joint spinning the arm about itself: the pitch of an
#: arm along the shoulder line); its bound drops to :data:`MIN_ARM_STEP_RAD` (below the metric's
#: 20° and 1/3, so that what passes here passes there).
NEEDLESS_GUARD_RAD = math.radians(18.0)
ROBOT_TURN_RATIO = 2.9


def robot_needless(step: np.ndarray, robot_turn: np.ndarray) -> np.ndarray:
    """``(N,)`` frames whose largest arm-joint step ``step (N,)`` (rad) exceeds
    :data:`NEEDLESS_GUARD_RAD` while the robot arm's links turn (``robot_turn``, rad) by less
    than 1/:data:`ROBOT_TURN_RATIO` of it."""
    return (step > NEEDLESS_GUARD_RAD) & (robot_turn * ROBOT_TURN_RATIO < step)


def tighten_needless(model: Any, Q: np.ndarray, bounds: np.ndarray, kin: Any = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``bounds (N, nq)`` with the arm joints of every frame of ``Q (N, nq)`` (model order, rad)
    that takes a robot-side needless step (:func:`robot_needless`, by ``model``'s forward
    kinematics) lowered to :data:`MIN_ARM_STEP_RAD`; and those frames ``(N,)``. ``kin``: a
    KinematicState of ``Q`` with the arm frames, if the caller has one."""
    from retarget.mapping.links import ROBOT_ARM_FRAMES
    from solvers.batch_kinematics import BatchKinematics

    Q = np.asarray(Q, dtype=float)
    names = list(model.joint_names)
    frames = ROBOT_ARM_FRAMES["right"] + ROBOT_ARM_FRAMES["left"]
    out = np.array(bounds, dtype=float, copy=True)
    flagged = np.zeros(Q.shape[0], dtype=bool)
    if Q.shape[0] < 2:
        return out, flagged
    if kin is not None and all(f in kin.frame_names for f in frames):
        positions = kin.positions[:, [kin.frame_names.index(f) for f in frames]]
    else:
        arms = model.derived(("arm_kinematics", tuple(names)),  # kept with the model it computes
                             lambda: BatchKinematics(model.pinocchio_model, names, frames))
        positions = arms.compute(Q).positions
    for k, side in enumerate(("right", "left")):
        P = positions[:, 3 * k: 3 * k + 3]
        u, f = P[:, 1] - P[:, 0], P[:, 2] - P[:, 1]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        f /= np.linalg.norm(f, axis=1, keepdims=True)
        cols = [names.index(j) for j in ARM_JOINTS[side]]
        step = np.zeros(Q.shape[0])
        step[1:] = np.max(np.abs(np.diff(Q[:, cols], axis=0)), axis=1)
        bad = robot_needless(step, link_turn_rad(u, f))
        bad[0] = False
        for c in cols:
            out[bad, c] = np.minimum(out[bad, c], MIN_ARM_STEP_RAD)
        flagged |= bad
    return out, flagged


def max_pitch_step_rad(dt_s: float) -> float:
    """Largest pitch change allowed between two frames ``dt_s`` apart (radians)."""
    if not math.isfinite(dt_s) or dt_s <= 0:
        dt_s = 1.0 / 30.0
    return min(MAX_PITCH_RATE_RAD_S * dt_s, MAX_PITCH_STEP_RAD)


def max_pitch_steps_rad(dt_s: Any) -> np.ndarray:
    """:func:`max_pitch_step_rad` of every frame interval in ``dt_s`` (s, any shape), at once
    (the same operations on each element)."""
    dt = np.asarray(dt_s, dtype=float)
    dt = np.where(np.isfinite(dt) & (dt > 0), dt, 1.0 / 30.0)
    return np.minimum(MAX_PITCH_RATE_RAD_S * dt, MAX_PITCH_STEP_RAD)


@dataclass(frozen=True)
class ArmOptimum:
    """The chosen best reachable pose of one arm per frame.

    Attributes:
        q: ``(N, 3)`` pitch, roll, elbow (rad) of the arm, inside the joint limits.
        error_deg: ``(N,)`` upper-arm + forearm direction error of ``q`` (deg; tracked links only).
        global_error_deg: ``(N,)`` the same for the per-frame global optimum without the
            continuity preference, at grid resolution (≤ ``error_deg``).
        held: ``(N,)`` frames whose chosen pose is more than 5° worse than the global optimum
            (the arm holds or goes round instead of jumping).
    """

    q: np.ndarray
    error_deg: np.ndarray
    global_error_deg: np.ndarray
    held: np.ndarray


class _ArmGrid:
    """Grid poses of one arm and their unit link directions."""

    def __init__(self, model: Any, side: str, step_deg: float) -> None:
        from retarget.metrics.pose import ROBOT_ARM_FRAMES
        from solvers.batch_kinematics import BatchKinematics

        names = list(model.joint_names)
        self.cols = np.array([names.index(j) for j in ARM_JOINTS[side]])
        lo = np.asarray(model.lower, dtype=float)[self.cols]
        hi = np.asarray(model.upper, dtype=float)[self.cols]
        self.lower, self.upper = lo, hi
        self.step_deg = float(step_deg)
        axes = [np.linspace(a, b, max(2, int(math.ceil(math.degrees(b - a) / step_deg)) + 1)) for a, b in zip(lo, hi)]
        self.pitch = axes[0]
        P, R, E = np.meshgrid(*axes, indexing="ij")
        self.shape = P.shape
        self.poses = np.stack([P.ravel(), R.ravel(), E.ravel()], axis=1)  # (G, 3)
        self.frames = ROBOT_ARM_FRAMES[side]
        self.kin = BatchKinematics(model.pinocchio_model, model.joint_names, self.frames)
        self.nq = len(names)
        self.roll = axes[1]
        #: the pitch and roll axes as bytes: grids with equal keys share their continuity passes
        self.axes_key = (self.pitch.tobytes(), self.roll.tobytes())
        self.elbow_range = (float(axes[2][0]), float(axes[2][-1]))
        self.U, self.F = self._grid_directions(axes)
        self.stacked_alone = _StackedCells([self])  # (its cell vectors as _arm_optima reads them)

    def _grid_directions(self, axes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Directions of every grid pose from the FK of the pitch × roll grid alone: the
        upper arm does not depend on the elbow, and the forearm turns rigidly about the
        elbow axis (Rodrigues), so ~1.5 k FK evaluations instead of ~30 k (checked against
        the full FK in the tests)."""
        P2, R2 = np.meshgrid(axes[0], axes[1], indexing="ij")
        base = np.stack([P2.ravel(), R2.ravel(), np.zeros(P2.size)], axis=1)
        kin = self.kin.compute(self.full(base))
        p = kin.positions
        u = p[:, 1] - p[:, 0]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        v = p[:, 2] - p[:, 1]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        a = kin.jac_angular[:, 2, :, self.cols[2]]  # elbow axis, world
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        # per (pitch, roll) cell, for the closed-form elbow (:func:`_score_cells`); float32:
        # the scores only have to pick the right cell
        # f·F(e) = f·k0 + (f·vp) cos e + (f·(a × v)) sin e with k0 = (a·v) a, vp = v − k0
        self.cell_uu, self.cell_v, self.cell_a, self.cell_axv = u, v, a, np.cross(a, v)
        self.cell_dot = np.sum(a * v, axis=1)
        k0 = self.cell_dot[:, None] * a

        def f32(x: np.ndarray) -> np.ndarray:  # (3, C)
            return np.ascontiguousarray(x.T.astype(np.float32))

        self.cell_u = f32(u)
        self.cell_f = np.concatenate([f32(v - k0), f32(self.cell_axv), f32(k0)], axis=1)  # A | B | C0 terms
        from solvers.chain_kernels import roll_major

        #: the same with the cells in roll-major order (:func:`solvers.chain_kernels.sinusoid_reduced`)
        self.cell_u_rolls, self.cell_f_rolls = roll_major(self.cell_u, self.cell_f, (len(axes[0]), len(axes[1])))
        e = axes[2][None, :, None]
        av = np.cross(a, v)[:, None]
        f = (v[:, None] * np.cos(e) + av * np.sin(e)
             + a[:, None] * np.sum(a * v, axis=1)[:, None, None] * (1.0 - np.cos(e)))
        U = np.broadcast_to(u[:, None], f.shape).reshape(-1, 3).copy()
        return U, f.reshape(-1, 3)

    def refine_kernel(self) -> Any:
        """:func:`_refine` as generated C (:func:`_refine_function`), or None (no compiler, code
        generation off, or still compiling: the NumPy path, same numbers to ~1e-12)."""
        lazy = getattr(self, "_refine_lazy", None)
        if lazy is None:
            from solvers import codegen

            key = "\n".join([self.kin.fingerprint(), repr(self.cols.tolist()), self.lower.tobytes().hex(),
                             self.upper.tobytes().hex(),
                             repr((self.step_deg, REFINE_ITERATIONS, REFINE_PRIOR, self.frames, "v1"))])
            # run over every frame of a recording: optimised code (the same bits, no contraction)
            lazy = self._refine_lazy = codegen.Lazy(name="arm_refine", key=key,
                                                    build=lambda: _refine_function(self, REFINE_ITERATIONS),
                                                    flags=codegen.HOT_CFLAGS)
        return lazy.get()

    def full(self, arm_q: np.ndarray) -> np.ndarray:
        Q = np.zeros((arm_q.shape[0], self.nq))
        Q[:, self.cols] = arm_q
        return Q

    def directions(self, arm_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit upper-arm and forearm directions ``(n, 3)`` of arm poses ``(n, 3)``."""
        from retarget.mapping.links import row_norms

        out_u, out_f = [], []
        for start in range(0, arm_q.shape[0], 1024):
            p = self.kin.compute(self.full(arm_q[start:start + 1024])).positions
            u, f = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1]
            out_u.append(u / row_norms(u)[:, None])
            out_f.append(f / row_norms(f)[:, None])
        if len(out_u) == 1:
            return out_u[0], out_f[0]
        return np.concatenate(out_u), np.concatenate(out_f)


def arm_grid(model: Any, side: str, step_deg: float = GRID_STEP_DEG) -> _ArmGrid:
    """The grid of one arm of ``model`` (a ``solvers.robot_model.RobotModel``: it spans the
    model's limits), built once and kept with the model."""
    return model.derived(("arm_grid", side, float(step_deg)), lambda: _ArmGrid(model, side, step_deg))


def _direction_errors_deg(u: np.ndarray, f: np.ndarray, tu: np.ndarray, tf: np.ndarray,
                          wu: np.ndarray, wf: np.ndarray) -> np.ndarray:
    cu = np.clip(np.einsum("ij,ij->i", u, tu), -1.0, 1.0)
    cf = np.clip(np.einsum("ij,ij->i", f, tf), -1.0, 1.0)
    return np.degrees(wu * np.arccos(cu) + wf * np.arccos(cf))


def _viterbi(cost: np.ndarray, axis: np.ndarray, max_step: np.ndarray, starts: list[int | None],
             weight: float = PITCH_CHANGE_WEIGHT) -> np.ndarray:
    """Indices into ``axis`` minimising Σ cost + weight·Δ² with |Δ| ≤ max_step per frame.

    ``cost`` is ``(S, N, P)``: S independent sequences (both arms) in one pass over the
    frames; ``max_step`` ``(N,)`` for all of them or ``(S, N)`` per sequence (rad, entry k:
    the step into frame k); ``starts`` the index before frame 0 per sequence (or None).
    Returns ``(S, N)``."""
    S, N, P = cost.shape
    max_step = np.asarray(max_step, dtype=float)
    if max_step.shape != (S, N):
        max_step = np.broadcast_to(max_step, (S, N))
    tables = _bounded_tables(axis, weight)
    trans, absd, levels = tables.trans, tables.absd, tables.levels
    total = cost[:, 0].copy()
    for i, start in enumerate(starts):
        if start is not None:
            total[i] += trans[:, start] + np.where(absd[:, start] > max_step[i, 0], np.inf, 0.0)
    if N == 1:  # one frame (live): its best state, no pass
        return np.argmin(total, axis=1)[:, None]
    # per step bound, the bounded transition costs laid out (to, from), keyed by how many
    # distinct differences the bound allows (the bounds take few distinct grid widths):
    # np.unique(level, return_inverse=True), by a table of the levels present
    level = np.searchsorted(levels, max_step, side="right")
    present = np.zeros(levels.size + 1, dtype=bool)
    present[level] = True
    keys = np.flatnonzero(present)
    which = (np.cumsum(present) - 1)[level]
    masked, band = tables.bounded(keys)
    # the pass over the frames is sequential: one compiled C loop (NumPy until it is built)
    from solvers.chain_kernels import bounded_viterbi

    return bounded_viterbi(cost, total, masked, which, band=band)


class _BoundedTables:
    """An axis's transition costs ``weight·Δ²`` and ``|Δ|`` (``(to, from)``), its distinct
    ``|Δ|`` levels, and per level count ``k`` the costs with every ``|Δ|`` above the k-th level
    forbidden (``inf``; k = 0: all) and their rows' finite bands, each built once."""

    def __init__(self, axis: np.ndarray, weight: float) -> None:
        d = axis[:, None] - axis[None, :]
        self.absd = np.abs(d)
        self.trans = weight * d * d
        self.levels = np.unique(self.absd)
        self._bounded: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._stacked: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}

    def bounded(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(K, P, P)`` bounded tables of the level counts ``keys`` and ``(K, P, 2)`` their bands
        (read only: kept for the next call with the same ``keys``)."""
        from solvers.chain_kernels import table_bands

        chosen = tuple(keys.tolist())
        if chosen not in self._stacked:
            for k in chosen:
                if k not in self._bounded:
                    t = (np.where(self.absd > self.levels[k - 1], np.inf, self.trans) if k > 0
                         else np.full_like(self.trans, np.inf))
                    self._bounded[k] = (t, table_bands(t[None])[0])
            if len(self._stacked) > 32:
                self._stacked.clear()
            tables = np.stack([self._bounded[k][0] for k in chosen])
            bands = np.stack([self._bounded[k][1] for k in chosen])
            tables.flags.writeable = bands.flags.writeable = False
            self._stacked[chosen] = (tables, bands)
        return self._stacked[chosen]


_TRANSITIONS: dict[tuple[bytes, float], _BoundedTables] = {}


def _bounded_tables(axis: np.ndarray, weight: float) -> _BoundedTables:
    """The :class:`_BoundedTables` of ``axis`` (rad) and ``weight``, per grid axis once (a live
    frame would otherwise rebuild them twice per arm)."""
    key = (np.asarray(axis, dtype=float).tobytes(), float(weight))
    if key not in _TRANSITIONS:
        if len(_TRANSITIONS) > 64:
            _TRANSITIONS.clear()
        _TRANSITIONS[key] = _BoundedTables(np.asarray(axis, dtype=float), float(weight))
    return _TRANSITIONS[key]


def _transition_tables(axis: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``weight·Δ²`` and ``|Δ|`` between the values of ``axis`` (``(to, from)``) and the distinct
    ``|Δ|`` (:func:`_bounded_tables`' arrays)."""
    t = _bounded_tables(axis, weight)
    return t.trans, t.absd, t.levels


#: Below this amplitude of the forearm cost's elbow dependence (≈ sine of the angle between the
#: forearm target and the elbow axis) the elbow is unobserved: it holds the previous frame's value.
ELBOW_FLAT = 0.05


def _elbow_terms(tf: np.ndarray, v: np.ndarray, a: np.ndarray, av: np.ndarray, dot_av):
    """``f·F(e) = C0 + A cos e + B sin e`` (forearm ``F`` = ``v`` turned about ``a`` by ``e``):
    ``(C0, A, B)`` for targets ``tf (n, 3)`` against one cell's vectors per row."""
    fa = np.einsum("ij,ij->i", tf, a)
    C0 = fa * dot_av
    return C0, np.einsum("ij,ij->i", tf, v) - C0, np.einsum("ij,ij->i", tf, av)


def _best_on_interval(A: np.ndarray, B: np.ndarray, lo: float, hi: float, want_angle: bool):
    """Max of ``A cos e + B sin e`` over ``e ∈ [lo, hi]`` (hi − lo < π): the value, and the
    angle if ``want_angle``. Inside the interval the peak ``hypot(A, B)``, else the better end."""
    cl, sl, ch, sh = math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi)
    inside = (cl * B - sl * A >= 0) & (A * sh - B * ch >= 0)
    end_lo, end_hi = A * cl + B * sl, A * ch + B * sh
    value = np.where(inside, np.hypot(A, B), np.maximum(end_lo, end_hi))
    if not want_angle:
        return value, None
    angle = np.where(inside, np.clip(np.arctan2(B, A), lo, hi), np.where(end_lo >= end_hi, lo, hi))
    return value, angle


def _project(t: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``t (n, 3) @ M (3, C)`` by NumPy's own einsum loop: a K = 3 BLAS product measured
    4-40x slower (thread start-up on a shared machine), broadcasting ~2x slower."""
    return np.einsum("nk,kc->nc", t, M)


def _score_cells(g: _ArmGrid, tu: np.ndarray, tf: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``(N, pitch, roll)`` direction cost of every (pitch, roll) cell with its best elbow
    inside the limits, in closed form: the upper arm does not depend on the elbow, the
    forearm is a sinusoid in it (:func:`_best_on_interval`). ~1 k cells instead of the
    ~17 k poses of the 3-D grid, and the elbow is exact instead of on the grid."""
    nP, nR, _ = g.shape
    from solvers.chain_kernels import sinusoid_scores

    # the same float32 operations as _score_chunk in one C loop (bit-identical; tests), if built
    scores = sinusoid_scores(tu, tf, w, g.cell_u, g.cell_f, g.elbow_range)
    if scores is not None:
        return scores.reshape(-1, nP, nR)
    out = np.empty((tu.shape[0], nP, nR), dtype=np.float32)
    # in chunks of frames whose (chunk, C) temporaries stay in cache: measured 3x faster than
    # the whole batch at once (600 frames)
    for s in range(0, tu.shape[0], SCORE_CHUNK):
        out[s:s + SCORE_CHUNK] = _score_chunk(g, tu[s:s + SCORE_CHUNK], tf[s:s + SCORE_CHUNK],
                                              w[s:s + SCORE_CHUNK]).reshape(-1, nP, nR)
    return out


class _CellScores:
    """What the continuity passes use of one arm's :func:`_score_cells` over ``N`` frames:
    :attr:`row_min` ``(N, pitch)`` each pitch row's best score, :attr:`best_cell` ``(N,)`` each
    frame's best (pitch, roll) cell (flat index), :meth:`row` the scores along a chosen pitch
    row. With the C library the ``(N, pitch, roll)`` scores are never stored (reduced per frame
    while in cache, the chosen rows scored again: :func:`solvers.chain_kernels.sinusoid_reduced`);
    without it NumPy reduces the full scores. Either way the same numbers (tests)."""

    def __init__(self, g: _ArmGrid, tu: np.ndarray, tf: np.ndarray, w: np.ndarray) -> None:
        from solvers.chain_kernels import sinusoid_reduced

        self._g, self._targets = g, (tu, tf, w)
        reduced = sinusoid_reduced(tu, tf, w, g.cell_u_rolls, g.cell_f_rolls, g.elbow_range, g.shape[:2])
        self._scores: np.ndarray | None = None
        if reduced is None:
            self._scores = _score_cells(g, tu, tf, w)
            self.row_min = self._scores.min(axis=2)
            self.best_cell = np.argmin(self._scores.reshape(self._scores.shape[0], -1), axis=1)
        else:
            self.row_min, self.best_cell = reduced

    def row(self, pitch_index: np.ndarray) -> np.ndarray:
        """``(N, roll)`` float32 scores of the cells in pitch row ``pitch_index[k]`` of frame k."""
        from solvers.chain_kernels import sinusoid_row_scores

        g, (tu, tf, w) = self._g, self._targets
        out = None if self._scores is not None else sinusoid_row_scores(
            tu, tf, w, g.cell_u, g.cell_f, g.elbow_range, g.shape[:2], pitch_index)
        if out is None:
            if self._scores is None:
                self._scores = _score_cells(g, tu, tf, w)
            out = self._scores[np.arange(self._scores.shape[0]), pitch_index]
        return out


#: Frames scored at once (see :func:`_score_cells`).
SCORE_CHUNK = 128


def _score_chunk(g: _ArmGrid, tu: np.ndarray, tf: np.ndarray, w: np.ndarray) -> np.ndarray:
    """:func:`_score_cells` of a few frames, ``(n, C)``."""
    nP, nR, _ = g.shape
    lo, hi = g.elbow_range
    cl, sl, ch, sh = math.cos(lo), math.sin(lo), math.cos(hi), math.sin(hi)
    tu32, tf32 = tu.astype(np.float32), tf.astype(np.float32)
    # cost = w − u·tu − C0 − max over the elbow interval of (A cos e + B sin e)
    C = nP * nR
    X = _project(tf32, g.cell_f)  # (n, 3C): A | B | C0
    A, B, C0 = X[:, :C], X[:, C:2 * C], X[:, 2 * C:]
    end = np.maximum(A * np.float32(cl) + B * np.float32(sl), A * np.float32(ch) + B * np.float32(sh))
    inside = (np.float32(cl) * B >= np.float32(sl) * A) & (np.float32(sh) * A >= np.float32(ch) * B)
    A *= A
    B *= B
    A += B
    np.sqrt(A, out=A)
    np.copyto(end, A, where=inside)
    cost = _project(tu32, g.cell_u)
    cost += C0
    cost += end
    np.subtract(w.astype(np.float32)[:, None], cost, out=cost)
    return cost


def best_arm_poses(model: Any, side: str, target_upper: np.ndarray, target_fore: np.ndarray,
                   valid_upper: np.ndarray, valid_fore: np.ndarray, times: np.ndarray, *,
                   continuous: bool = True, previous: np.ndarray | None = None,
                   previous_dt_s: float = math.nan, step_deg: float = GRID_STEP_DEG) -> ArmOptimum:
    """Best reachable pose of one arm per frame (see the module docstring).

    Args:
        model: robot model (``pinocchio_model``, ``joint_names``, ``lower``, ``upper``).
        side: ``"right"`` or ``"left"``.
        target_upper / target_fore: ``(N, 3)`` unit human link directions, torso frame.
        valid_upper / valid_fore: ``(N,)`` which links are tracked; a frame with neither
            keeps the previous frame's pose (the first tracked pose for leading frames).
        times: ``(N,)`` seconds (the pitch step bound uses the frame intervals).
        continuous: choose continuously across frames (False: each frame's own optimum).
        previous: ``(3,)`` the arm pose before frame 0 (live use), or None.
        previous_dt_s: time from ``previous`` to frame 0 (s; NaN: one 30 Hz frame).
    """
    g = arm_grid(model, side, step_deg)
    return _best_arms([g], [(target_upper, target_fore, valid_upper, valid_fore)], times, continuous,
                      [previous], previous_dt_s)[0]


#: One continuous frame (live) takes :func:`retarget.mapping.arm_seed_frame.one_frame_arms`
#: (the same seed in scalar arithmetic; False: the batch path, as the tests compare them).
ONE_FRAME_PATH = True


def _best_arms(grids: list[_ArmGrid], targets: list[tuple], times: np.ndarray, continuous: bool,
               previous: list[np.ndarray | None], previous_dt_s: float,
               previous_targets: list[tuple[np.ndarray, np.ndarray] | None] | None = None) -> list[ArmOptimum]:
    """:func:`best_arm_poses` of several arms (``targets``: per arm upper, fore, valid upper,
    valid fore), their continuity passes in one loop over the frames where the grids agree.
    Every joint's step into a frame is bounded by :func:`arm_step_bounds` of the arm's link
    turn (from ``previous_targets``, the arm's directions before frame 0, for the first)."""
    if continuous and ONE_FRAME_PATH and targets and np.shape(targets[0][0])[0] == 1:  # a live step
        from retarget.mapping.arm_seed_frame import one_frame_arms

        return one_frame_arms(grids, targets, previous, previous_dt_s, previous_targets)
    weighted = []
    for target_upper, target_fore, valid_upper, valid_fore in targets:
        wu = np.asarray(valid_upper, dtype=float)
        wf = np.asarray(valid_fore, dtype=float)
        tu = _zero_nan(target_upper) * wu[:, None]
        tf = _zero_nan(target_fore) * wf[:, None]
        weighted.append((tu, tf, wu, wf))
    scores = [_CellScores(g, tu, tf, wu + wf) for g, (tu, tf, wu, wf) in zip(grids, weighted)]
    N = scores[0].best_cell.shape[0]
    global_cells = [s.best_cell for s in scores]  # each frame's own optimum
    cells = list(global_cells)
    if continuous and N > 0:
        times = np.asarray(times, dtype=float)
        dt = np.empty(N)  # the frame intervals (np.diff's subtraction), the first from the previous frame
        dt[1:] = times[1:] - times[:-1]
        dt[0] = previous_dt_s
        # every arm's link turns at once: (arms, N) step bounds, one row per arm
        links = np.stack([np.asarray(t[j], dtype=float) for t in targets for j in (0, 1)])
        first = None
        if previous_targets is not None and any(p is not None for p in previous_targets):
            first = np.full((links.shape[0], 3), np.nan)
            for i, prev_t in enumerate(previous_targets):
                if prev_t is not None:
                    first[2 * i:2 * i + 2] = np.asarray(prev_t, dtype=float).reshape(2, 3)
        turn = _link_turns(links, first)
        all_bounds = arm_step_bounds(np.maximum(turn[0::2], turn[1::2]), dt)
        bounds = list(all_bounds)
        same = all(g.axes_key == grids[0].axes_key for g in grids)
        groups = [list(range(len(grids)))] if same else [[i] for i in range(len(grids))]
        for group in groups:
            g0 = grids[group[0]]
            starts = [None if previous[i] is None else int(np.argmin(np.abs(g0.pitch - previous[i][0])))
                      for i in group]
            steps = all_bounds if len(group) == len(grids) else all_bounds[group]
            p_idx = _viterbi(np.stack([scores[i].row_min for i in group]), g0.pitch, steps, starts)
            starts = [None if previous[i] is None else int(np.argmin(np.abs(g0.roll - previous[i][1])))
                      for i in group]
            r_idx = _viterbi(np.stack([scores[i].row(p_idx[j]) for j, i in enumerate(group)]),
                             g0.roll, steps, starts)
            for j, i in enumerate(group):
                cells[i] = p_idx[j] * g0.shape[1] + r_idx[j]
    else:
        bounds = [None] * len(grids)
    return _arm_optima(grids, cells, global_cells, weighted, continuous, previous, bounds)


def _arm_optima(grids: list[_ArmGrid], cells: list[np.ndarray], global_cells: list[np.ndarray],
                weighted: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], continuous: bool,
                previous: list[np.ndarray | None], bounds: list[np.ndarray | None]) -> list[ArmOptimum]:
    """Per arm: the chosen cells' closed-form elbows, refined, with their errors and the global
    one's (``weighted``: the arm's ``tu, tf, wu, wf`` of :func:`_best_arms`).

    With ``bounds`` (``(N,)`` rad, continuous only) every joint's step into frame k is at most
    ``bounds[k]`` (from ``previous`` for frame 0), and at most :data:`MIN_ARM_STEP_RAD` where a
    larger one would hardly turn the robot arm's links (:func:`robot_needless`): in time order,
    causal, so live and offline agree. Arms whose grids share their axes and elbow range go
    through the frame-wise arithmetic together (their frames one after another: the same
    numbers per frame, half the NumPy calls); the refinement and the step bounds per arm."""
    g0 = grids[0]
    if any(g.axes_key != g0.axes_key or g.elbow_range != g0.elbow_range for g in grids[1:]):
        return [_arm_optima([g], [c], [gc], [w], continuous, [p], [b])[0]
                for g, c, gc, w, p, b in zip(grids, cells, global_cells, weighted, previous, bounds)]
    K, N, nR = len(grids), cells[0].size, g0.shape[1]
    stacked = _stacked_cells(grids)

    def joined(parts: list[np.ndarray]) -> np.ndarray:
        return parts[0] if K == 1 else np.concatenate(parts)

    arms = [slice(k * N, (k + 1) * N) for k in range(K)]
    tu, tf, wu, wf = (joined([w[j] for w in weighted]) for j in range(4))
    cell = joined(cells)
    # the chosen cells' elbows and cosines, and after them the global cells' cosines where those
    # differ (only reported: the grid cell, its best elbow): one pass over both
    other = np.flatnonzero(cell != joined(global_cells))
    rows, tu_x, tf_x = stacked.rows(cells), tu, tf
    if other.size:
        rows = np.concatenate([rows, stacked.rows(global_cells)[other]])
        tu_x, tf_x = np.concatenate([tu, tu[other]]), np.concatenate([tf, tf[other]])
    elbow, (cu, cf), (A, B) = _cells_elbow(stacked, rows, tu_x, tf_x, g0.elbow_range)
    M = K * N
    elbow, A, B = elbow[:M], A[:M], B[:M]
    if continuous and N > 0:
        observed = np.hypot(A, B) >= ELBOW_FLAT
        for k, g in enumerate(grids):
            elbow[arms[k]] = _hold_unobserved_elbow(g, elbow[arms[k]], previous[k], observed[arms[k]])
    q = np.stack([g0.pitch[cell // nR], g0.roll[cell % nR], elbow], axis=1)
    u, f = np.empty_like(tu), np.empty_like(tf)
    for k, g in enumerate(grids):
        a = arms[k]
        qk, uk, fk = _refine(g, q[a], tu[a], tf[a], wu[a], wf[a])  # and the refined pose's link directions
        if continuous and bounds[k] is not None and N == 1:  # one frame (live): no step inside to judge
            qk, moved = _clamp_steps(qk, np.asarray(bounds[k], dtype=float), previous[k])
            if moved.any():
                uk, fk = g.directions(qk)
        elif continuous and bounds[k] is not None and N > 0:
            qk, uk, fk = _bounded_steps(g, qk, uk, fk, np.asarray(bounds[k], dtype=float), previous[k])
        q[a], u[a], f[a] = qk, uk, fk
    err = _direction_errors_deg(u, f, tu, tf, wu, wf)
    # the global optimum at grid resolution: the chosen cell's numbers where it is the global one
    if other.size:
        cu_g, cf_g = cu[:M].copy(), cf[:M].copy()
        cu_g[other], cf_g[other] = cu[M:], cf[M:]
        cu, cf = cu_g, cf_g
    gerr = np.degrees(wu * np.arccos(np.clip(cu, -1, 1)) + wf * np.arccos(np.clip(cf, -1, 1)))
    gerr = np.minimum(gerr, err)
    untracked = (wu + wf) == 0
    out = []
    for a in arms:
        qa, ea, ga, ua = q[a].copy(), err[a].copy(), gerr[a].copy(), untracked[a]
        if ua.any():  # hold the last tracked pose
            tracked = np.flatnonzero(~ua)
            fill = np.zeros(3) if tracked.size == 0 else qa[tracked[0]]
            for k in range(N):
                if ua[k]:
                    qa[k] = qa[k - 1] if k > 0 else fill
            ea[ua] = ga[ua] = 0.0
        out.append(ArmOptimum(q=qa, error_deg=ea, global_error_deg=ga, held=ea > ga + 5.0))
    return out


class _StackedCells:
    """The per-cell vectors of several grids (:meth:`_ArmGrid._grid_directions`) one grid after
    another: grid k's cell c is row ``offset[k] + c``."""

    def __init__(self, grids: list[_ArmGrid]) -> None:
        self.grids = tuple(grids)
        self.offset = [0]
        for g in grids[:-1]:
            self.offset.append(self.offset[-1] + g.cell_v.shape[0])

        def joined(name: str) -> np.ndarray:
            parts = [getattr(g, name) for g in grids]
            return parts[0] if len(parts) == 1 else np.concatenate(parts)

        self.v, self.a, self.axv, self.dot, self.uu = (joined(n) for n in ("cell_v", "cell_a", "cell_axv",
                                                                           "cell_dot", "cell_uu"))

    def rows(self, cells: list[np.ndarray]) -> np.ndarray:
        """The rows of each grid's cells (one array per grid, in order), one after another."""
        if len(cells) == 1:
            return cells[0]
        return np.concatenate([c + o for c, o in zip(cells, self.offset)])


def _stacked_cells(grids: list[_ArmGrid]) -> _StackedCells:
    """:class:`_StackedCells` of ``grids``, kept on the first grid (the others are its model's)."""
    if len(grids) == 1:
        return grids[0].stacked_alone
    kept = grids[0].__dict__.setdefault("_stacked_with", {})
    key = tuple(id(g) for g in grids[1:])
    entry = kept.get(key)
    if entry is None or any(a is not b for a, b in zip(entry.grids, grids)):
        entry = kept[key] = _StackedCells(grids)
    return entry


def _bounded_steps(g: _ArmGrid, q: np.ndarray, u: np.ndarray, f: np.ndarray, bounds: np.ndarray,
                   previous: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arm poses ``q (N, 3)`` (link directions ``u``, ``f``) with every step into frame k within
    ``bounds[k]`` (rad; from ``previous`` for frame 0), and within :data:`MIN_ARM_STEP_RAD`
    where a larger one would hardly turn the robot arm's links (:func:`robot_needless`); the
    clamped poses' link directions by the grid's kinematics."""
    N = q.shape[0]
    bounds = bounds.copy()
    q_free, u_free, f_free = q, u, f
    for _round in range(8):  # each round lowers the bounds of the needless steps it finds
        q, moved = _clamp_steps(q_free, bounds, previous)
        u, f = u_free, f_free
        if moved.any():
            u, f = u_free.copy(), f_free.copy()
            u[moved], f[moved] = g.directions(q[moved])
        step = np.zeros(N)
        d = np.abs(q[1:] - q[:-1])  # each joint's step; the largest of the three (np.max's value)
        np.maximum(np.maximum(d[:, 0], d[:, 1], out=step[1:]), d[:, 2], out=step[1:])
        big = np.flatnonzero(step > NEEDLESS_GUARD_RAD)  # a step is needless only above the guard
        if not big.size:
            break
        turn = np.zeros(N)  # the robot arm's link turn into those frames (elsewhere unused)
        links = np.stack([u, f])
        turn[big] = np.max(_link_turns_between(links[:, big - 1], links[:, big]), axis=0)
        bad = robot_needless(step, turn)
        bad[0] = False
        if not bad.any() or np.all(bounds[bad] <= MIN_ARM_STEP_RAD):
            break
        bounds[bad] = np.minimum(bounds[bad], MIN_ARM_STEP_RAD)
    return q, u, f


def _cells_elbow(cells: _StackedCells, rows: np.ndarray, tu: np.ndarray, tf: np.ndarray,
                 elbow_range: tuple[float, float]):
    """Best elbow (rad, within ``elbow_range``) of each frame's (pitch, roll) cell (``rows`` of
    ``cells``), the cosines of its upper-arm and forearm errors (targets ``tu``/``tf`` as
    weighted in :func:`best_arm_poses`), and the forearm cost's elbow terms ``(A, B)``
    (:func:`_elbow_terms`)."""
    v, a, av, dot_av = cells.v[rows], cells.a[rows], cells.axv[rows], cells.dot[rows]
    C0, A, B = _elbow_terms(tf, v, a, av, dot_av)
    value, elbow = _best_on_interval(A, B, *elbow_range, True)
    return elbow, (np.einsum("ij,ij->i", tu, cells.uu[rows]), C0 + value), (A, B)


def _hold_unobserved_elbow(g: _ArmGrid, elbow: np.ndarray, previous: np.ndarray | None,
                           observed: np.ndarray) -> np.ndarray:
    """Frames whose forearm target hardly depends on the elbow (along its axis, or untracked:
    not ``observed``, the amplitude ``hypot(A, B)`` of the chosen cells' :func:`_elbow_terms`
    below :data:`ELBOW_FLAT`) keep the last observed frame's elbow (``previous`` before the
    first, else the first observed one): continuous where the choice is free."""
    if observed.all():
        return elbow
    idx = np.maximum.accumulate(np.where(observed, np.arange(elbow.size), -1))
    if observed.any():
        first = float(elbow[np.argmax(observed)])
    else:
        first = float(np.clip(-math.pi / 2, *g.elbow_range))
    lead = first if previous is None else float(np.clip(previous[2], *g.elbow_range))
    return np.where(idx >= 0, elbow[np.maximum(idx, 0)], lead)


def _clamp_steps(q: np.ndarray, bounds: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``q (N, 3)`` with every step into frame k within ``bounds[k]`` (rad), in time order from
    ``previous`` (the refinement may add up to 1.5 grid steps to the passes' bounded steps);
    and which frames moved."""
    from solvers.chain_kernels import clamp_steps

    return clamp_steps(q, bounds, previous)


def _unit_jacobian(v: np.ndarray, Jv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``u = v/|v|`` and ``du/dq = (I − u uᵀ) Jv / |v|`` for ``v (n, 3)``, ``Jv (n, 3, k)``."""
    norm = np.linalg.norm(v, axis=1)
    u = v / norm[:, None]
    P = np.eye(3) - u[:, :, None] * u[:, None, :]
    return u, (P @ Jv) / norm[:, None, None]


def _refine(g: _ArmGrid, q: np.ndarray, tu: np.ndarray, tf: np.ndarray, wu: np.ndarray, wf: np.ndarray,
            iterations: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Box-constrained Gauss-Newton on ``‖u(q) − tu‖² + ‖f(q) − tf‖² + μ‖q − q_grid‖²`` per
    frame (batched), each joint within 1.5 grid steps of the grid pose. The small prior
    (:data:`REFINE_PRIOR`) and the box keep a joint the targets hardly observe (the pitch of an
    arm along the shoulder line, or any joint of a pose the robot cannot reach) where the
    continuous grid choice put it, instead of letting it slide along a flat valley."""
    if q.shape[0] == 0:
        return q, np.zeros((0, 3)), np.zeros((0, 3))
    iterations = REFINE_ITERATIONS if iterations is None else iterations
    fn = g.refine_kernel() if iterations == REFINE_ITERATIONS else None
    if fn is not None:  # generated C of the same steps (below), all frames in one C loop
        X = np.concatenate([q, tu, tf, wu[:, None], wf[:, None]], axis=1)
        out = fn(X[0])[None] if X.shape[0] == 1 else fn.many(X)
        return out[:, :3].copy(), out[:, 3:6].copy(), out[:, 6:9].copy()
    return _refine_numpy(g, q, tu, tf, wu, wf, iterations)


def _refine_numpy(g: _ArmGrid, q: np.ndarray, tu: np.ndarray, tf: np.ndarray, wu: np.ndarray, wf: np.ndarray,
                  iterations: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_refine` in NumPy (the reference of :func:`_refine_function`'s generated C)."""
    q = np.array(q, dtype=float, copy=True)
    lam = 1e-3
    cols = g.cols
    q_grid = q.copy()
    mu = math.sqrt(REFINE_PRIOR)
    # within its grid cell's neighbourhood: the refinement polishes, it does not choose again
    reach = 1.5 * np.radians(g.step_deg)

    def residual(qa: np.ndarray, jac: bool):
        kin = g.kin.compute(g.full(qa))
        P = kin.positions
        vu, vf = P[:, 1] - P[:, 0], P[:, 2] - P[:, 1]
        if not jac:
            u = vu / np.linalg.norm(vu, axis=1, keepdims=True)
            f = vf / np.linalg.norm(vf, axis=1, keepdims=True)
            return np.concatenate([(u - tu) * wu[:, None], (f - tf) * wf[:, None], mu * (qa - q_grid)], axis=1), None, u, f
        Jl = kin.jac_linear[..., cols]
        u, Ju = _unit_jacobian(vu, Jl[:, 1] - Jl[:, 0])
        f, Jf = _unit_jacobian(vf, Jl[:, 2] - Jl[:, 1])
        r = np.concatenate([(u - tu) * wu[:, None], (f - tf) * wf[:, None], mu * (qa - q_grid)], axis=1)
        J = np.concatenate([Ju * wu[:, None, None], Jf * wf[:, None, None],
                            np.broadcast_to(mu * np.eye(3), (qa.shape[0], 3, 3))], axis=1)
        return r, J, u, f

    r, J, u, f = residual(q, True)
    cost = np.einsum("ij,ij->i", r, r)
    for _ in range(iterations):
        Jt = J.transpose(0, 2, 1)
        H = Jt @ J + lam * np.eye(3)
        step = -np.linalg.solve(H, (Jt @ r[..., None]))[..., 0]
        step = np.clip(step, -0.2, 0.2)
        q_new = np.clip(np.clip(q + step, q_grid - reach, q_grid + reach), g.lower, g.upper)
        r_new, J_new, u_new, f_new = residual(q_new, True)
        cost_new = np.einsum("ij,ij->i", r_new, r_new)
        better = cost_new < cost
        q[better], r[better], J[better], cost[better] = q_new[better], r_new[better], J_new[better], cost_new[better]
        u[better], f[better] = u_new[better], f_new[better]
        # no early stop: a fixed count makes a frame's result the same in a batch and alone (live)
    return q, u, f


def _refine_function(g: _ArmGrid, iterations: int) -> Any:
    """:func:`_refine_numpy` of one frame as a CasADi function ``[q_grid (3), tu (3), tf (3), wu,
    wf] -> [q (3), u (3), f (3)]``: the same residuals (the FK of :meth:`BatchKinematics.symbolic
    <solvers.batch_kinematics.BatchKinematics.symbolic>`, Jacobians by differentiation instead of
    the kinematic Jacobian), steps, clips and accept-if-better, unrolled."""
    import casadi as ca

    lam, mu, reach = 1e-3, math.sqrt(REFINE_PRIOR), 1.5 * math.radians(g.step_deg)
    x = ca.SX.sym("x", 11)
    qg, tu, tf, wu, wf = x[0:3], x[3:6], x[6:9], x[9], x[10]
    qs = ca.SX.sym("q", 3)
    full = ca.SX.zeros(g.nq)
    for j, c in enumerate(g.cols):
        full[int(c)] = qs[j]
    fk = g.kin.symbolic(full)
    p0, p1, p2 = (fk.position(name) for name in g.frames)
    vu, vf = p1 - p0, p2 - p1
    u, f = vu / ca.norm_2(vu), vf / ca.norm_2(vf)
    r = ca.vertcat((u - tu) * wu, (f - tf) * wf, mu * (qs - qg))
    residual = ca.Function("arm_residual", [qs, x], [r, ca.jacobian(r, qs), u, f])
    lo, hi = ca.DM(g.lower), ca.DM(g.upper)

    def clip(v: Any, a: Any, b: Any) -> Any:
        return ca.fmin(ca.fmax(v, a), b)

    q = qg
    r, J, u, f = residual(q, x)
    cost = ca.dot(r, r)
    for _ in range(iterations):
        H = J.T @ J + lam * ca.SX.eye(3)
        step = clip(-ca.solve(H, J.T @ r), -0.2, 0.2)
        q_new = clip(clip(q + step, qg - reach, qg + reach), lo, hi)
        r_new, J_new, u_new, f_new = residual(q_new, x)
        cost_new = ca.dot(r_new, r_new)
        better = cost_new < cost
        q, r, J, u, f = (ca.if_else(better, a, b) for a, b in ((q_new, q), (r_new, r), (J_new, J), (u_new, u),
                                                               (f_new, f)))
        cost = ca.if_else(better, cost_new, cost)
    return ca.Function("arm_refine", [x], [ca.vertcat(q, u, f)])


@dataclass(frozen=True)
class Seed:
    """Start of the optimiser: the linear mapping's head, each arm's best reachable pose.

    Attributes:
        q: ``(N, nq)`` radians, model joint order.
        arms: per side the :class:`ArmOptimum`.
    """

    q: np.ndarray
    arms: dict[str, ArmOptimum]
    #: ``(N, 4, 3)`` the performer's arm link directions the arms were fitted to
    #: (:func:`~retarget.mapping.links.human_directions` of ``ARM_LINKS``; NaN untracked)
    directions: np.ndarray | None = None

    def diagnostics(self) -> dict[str, Any]:
        """JSON-able summary: per arm the mean/max best reachable error and held frames."""
        out: dict[str, Any] = {}
        for side, a in self.arms.items():
            out[side] = {"best_error_deg_mean": float(np.mean(a.error_deg)) if a.error_deg.size else 0.0,
                         "best_error_deg_max": float(np.max(a.error_deg, initial=0.0)),
                         "held_frames": [int(k) for k in np.flatnonzero(a.held)]}
        return out


def seed_path(demo: Any, model: Any, q_base: np.ndarray, *, continuous: bool = True,
              previous: np.ndarray | None = None, previous_dt_s: float = math.nan,
              previous_directions: np.ndarray | None = None,
              directions: tuple[np.ndarray, np.ndarray] | None = None) -> Seed:
    """Both arms' best reachable poses laid into ``q_base`` (``(N, nq)``, model order).

    Args:
        demo: torso-frame demonstration (mirrored already if asked).
        q_base: the configuration whose head (and any other non-arm) joints are kept.
        previous: ``(nq,)`` the configuration before frame 0 (live), or None.
        previous_directions: ``(4, 3)`` the performer's arm link directions before frame 0
            (:data:`~retarget.mapping.links.ARM_LINKS` order; live), or None: the step
            bound into frame 0 follows their turn.
        directions: ``human_directions(demo, links)`` already computed for links that start
            with ``ARM_LINKS`` (live: ``ALL_LINKS``, shared with the frame costs), or None.
    """
    from retarget.metrics.pose import ARM_LINKS, human_directions

    if directions is None:
        targets, valid = human_directions(demo, ARM_LINKS)
    else:
        targets, valid = directions[0][:, :len(ARM_LINKS)], directions[1][:, :len(ARM_LINKS)]
    Q = np.array(q_base, dtype=float, copy=True)
    sides = ("right", "left")
    grids = [arm_grid(model, side) for side in sides]
    prev = [None if previous is None else np.asarray(previous, dtype=float)[g.cols] for g in grids]
    opts = _best_arms(grids, [(targets[:, 2 * k], targets[:, 2 * k + 1], valid[:, 2 * k], valid[:, 2 * k + 1])
                              for k in range(len(sides))], demo.times, continuous, prev, previous_dt_s,
                      None if previous_directions is None else
                      [(previous_directions[2 * k], previous_directions[2 * k + 1]) for k in range(len(sides))])
    arms = {}
    for side, g, opt in zip(sides, grids, opts):
        Q[:, g.cols] = opt.q
        arms[side] = opt
    return Seed(q=Q, arms=arms, directions=targets)


def seed_collisions(checker: Any, Q: np.ndarray) -> np.ndarray:
    """Frames (indices) where the seed violates a collision margin (clearance < 0)."""
    c, _ = checker.clearances(np.asarray(Q, dtype=float), exact=True)
    return np.flatnonzero(np.asarray(c) < 0.0)


def optimiser_start(demo: Any, model: Any, *, continuous: bool = True, previous: np.ndarray | None = None,
                    previous_dt_s: float = math.nan, previous_directions: np.ndarray | None = None,
                    directions: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, Seed]:
    """The optimiser's start and pull target: ``(N, nq)`` (model order) and its :class:`Seed`.

    HeadPitch comes from the linear ``calibrated`` mapping of ``demo`` (torso frame, mirrored
    already, neutral head already applied: not applied again), HeadYaw from where the performer
    looks (:func:`retarget.mapping.head.model_head_yaw`), the arms from :func:`seed_path`.
    """
    from retarget.mapping.head import model_head_yaw
    from retarget.mapping.linear import linear_head

    names = list(model.joint_names)
    base = np.zeros((demo.n_frames, len(names)))
    head = linear_head(demo, model=model)
    base[:, names.index("HeadYaw")] = model_head_yaw(demo, model).yaw_rad
    base[:, names.index("HeadPitch")] = head[:, 1]
    seed = seed_path(demo, model, base, continuous=continuous, previous=previous, previous_dt_s=previous_dt_s,
                     previous_directions=previous_directions, directions=directions)
    return seed.q, seed
