"""The best reachable arm pose of every frame, found globally, chosen continuously.

Each QTrobot arm has three joints (shoulder pitch, shoulder roll, elbow roll) and two
link-direction targets (upper arm, forearm; see :data:`retarget.metrics.pose.ARM_LINKS`).
A local solver started from the linear mapping can settle in the wrong branch (forearm
180° off in a goalpost pose) because the direction cost has several minima. Here the
minimum is found globally instead:

1. **Grid.** The robot's own forward kinematics of a grid over the three joints inside
   their limits (:data:`GRID_STEP_DEG`; ~20 k poses per arm, computed once per model) gives
   unit upper-arm and forearm directions ``U, F``. The cost of a grid pose against targets
   ``u, f`` is ``(1 − u·U) + (1 − f·F)`` (≈ half the sum of squared angle errors): one matrix
   product per frame batch.
2. **Continuity.** The best grid pose per pitch value, then a Viterbi pass over the pitch
   column: cost + :data:`PITCH_CHANGE_WEIGHT` · Δpitch², with pitch changes larger than
   :func:`max_pitch_step_rad` forbidden. Among near-equal solutions the one continuous with
   the previous frame wins; where the performer's arm passes through the sector the robot
   cannot reach (behind the back, pitch beyond ±140°), the path holds at the limit or goes
   round over several frames - it never jumps the long way round in one frame. Roll, then
   elbow, are chosen at that pitch by the same kind of pass (same bound and change cost).
3. **Refinement.** A few box-constrained Gauss-Newton steps on the three joints (the
   direction residuals' Jacobians from the same kinematics) polish the grid pose to the
   local - now global - optimum (within 1.5 grid steps of the grid pose).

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
#: Gauss-Newton refinement iterations.
REFINE_ITERATIONS = 6
#: Refinement prior toward the grid pose, per rad²: a 1 rad drift costs as much as a 1.8° link
#: error, so well-observed joints move freely (< 2° to go) and unobserved ones stay.
REFINE_PRIOR = 1e-3


def max_pitch_step_rad(dt_s: float) -> float:
    """Largest pitch change allowed between two frames ``dt_s`` apart (radians)."""
    if not math.isfinite(dt_s) or dt_s <= 0:
        dt_s = 1.0 / 30.0
    return min(MAX_PITCH_RATE_RAD_S * dt_s, MAX_PITCH_STEP_RAD)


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
        self.U, self.F = self._grid_directions(axes)
        # scoring in float32: the grid only has to pick the right cell
        # (one contiguous (6, G) operand: one product with K = 6 measured ~7x faster than two with K = 3)
        self.UF32 = np.ascontiguousarray(np.concatenate([self.U, self.F], axis=1).T.astype(np.float32))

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
        e = axes[2][None, :, None]
        av = np.cross(a, v)[:, None]
        f = (v[:, None] * np.cos(e) + av * np.sin(e)
             + a[:, None] * np.sum(a * v, axis=1)[:, None, None] * (1.0 - np.cos(e)))
        U = np.broadcast_to(u[:, None], f.shape).reshape(-1, 3).copy()
        return U, f.reshape(-1, 3)

    def full(self, arm_q: np.ndarray) -> np.ndarray:
        Q = np.zeros((arm_q.shape[0], self.nq))
        Q[:, self.cols] = arm_q
        return Q

    def directions(self, arm_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit upper-arm and forearm directions ``(n, 3)`` of arm poses ``(n, 3)``."""
        out_u, out_f = [], []
        for start in range(0, arm_q.shape[0], 1024):
            p = self.kin.compute(self.full(arm_q[start:start + 1024])).positions
            u, f = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1]
            out_u.append(u / np.linalg.norm(u, axis=1, keepdims=True))
            out_f.append(f / np.linalg.norm(f, axis=1, keepdims=True))
        return np.concatenate(out_u), np.concatenate(out_f)


_GRIDS: dict[tuple[int, str, float], _ArmGrid] = {}


def arm_grid(model: Any, side: str, step_deg: float = GRID_STEP_DEG) -> _ArmGrid:
    """The (cached) grid of one arm of ``model``."""
    key = (id(model.pinocchio_model), side, float(step_deg))
    if key not in _GRIDS:
        _GRIDS[key] = _ArmGrid(model, side, step_deg)
    return _GRIDS[key]


def _direction_errors_deg(u: np.ndarray, f: np.ndarray, tu: np.ndarray, tf: np.ndarray,
                          wu: np.ndarray, wf: np.ndarray) -> np.ndarray:
    cu = np.clip(np.einsum("ij,ij->i", u, tu), -1.0, 1.0)
    cf = np.clip(np.einsum("ij,ij->i", f, tf), -1.0, 1.0)
    return np.degrees(wu * np.arccos(cu) + wf * np.arccos(cf))


def _viterbi(cost: np.ndarray, pitch: np.ndarray, max_step: np.ndarray, start: int | None) -> np.ndarray:
    """Pitch indices minimising Σ cost + weight·Δpitch² with |Δpitch| ≤ max_step per frame."""
    N, P = cost.shape
    d = pitch[:, None] - pitch[None, :]
    trans = PITCH_CHANGE_WEIGHT * d * d
    total = cost[0].copy()
    if start is not None:
        total = total + trans[:, start] + np.where(np.abs(d[:, start]) > max_step[0], np.inf, 0.0)
    back = np.zeros((N, P), dtype=np.int32)
    absd = np.abs(d)
    masked: dict[float, np.ndarray] = {}  # per step bound (usually one value): the transition costs
    rows = np.arange(P)
    for k in range(1, N):
        step = float(max_step[k])
        if step not in masked:
            masked[step] = np.where(absd > step, np.inf, trans)
        cand = masked[step] + total[None, :]  # (to, from)
        b = cand.argmin(axis=1)
        back[k] = b
        total = cand[rows, b] + cost[k]
    path = np.empty(N, dtype=np.int32)
    path[-1] = int(np.argmin(total))
    for k in range(N - 1, 0, -1):
        path[k - 1] = back[k, path[k]]
    return path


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
    N = target_upper.shape[0]
    wu = np.asarray(valid_upper, dtype=float)
    wf = np.asarray(valid_fore, dtype=float)
    tu = np.nan_to_num(np.asarray(target_upper, dtype=float)) * wu[:, None]
    tf = np.nan_to_num(np.asarray(target_fore, dtype=float)) * wf[:, None]
    nP, nR, nE = g.shape
    per_pitch = np.empty((N, nP))
    per_pitch_arg = np.empty((N, nP), dtype=np.int64)
    best_cost = np.empty(N)
    chunk = max(1, 2_000_000 // g.poses.shape[0])
    for s in range(0, N, chunk):
        T = np.concatenate([tu[s:s + chunk], tf[s:s + chunk]], axis=1).astype(np.float32)
        c = np.dot(T, g.UF32)
        np.subtract((wu[s:s + chunk, None] + wf[s:s + chunk, None]).astype(np.float32), c, out=c)
        c = c.reshape(-1, nP, nR * nE)
        per_pitch_arg[s:s + chunk] = np.argmin(c, axis=2)
        per_pitch[s:s + chunk] = np.take_along_axis(c, per_pitch_arg[s:s + chunk, :, None], axis=2)[..., 0]
        del c
        best_cost[s:s + chunk] = per_pitch[s:s + chunk].min(axis=1)
    global_idx = np.argmin(per_pitch, axis=1)
    global_flat = global_idx * nR * nE + per_pitch_arg[np.arange(N), global_idx]
    if continuous and N > 0:
        dt = np.diff(np.asarray(times, dtype=float), prepend=np.nan)
        steps = np.array([max_pitch_step_rad(x) for x in dt])
        start = None if previous is None else int(np.argmin(np.abs(g.pitch - previous[0])))
        steps[0] = max_pitch_step_rad(previous_dt_s)
        pitch_idx = _viterbi(per_pitch, g.pitch, steps, start)
        flat = _continuous_roll_elbow(g, pitch_idx, tu, tf, wu, wf, steps, previous)
    else:
        flat = global_flat
    q = _refine(g, g.poses[flat].copy(), tu, tf, wu, wf)
    u, f = g.directions(q)
    err = _direction_errors_deg(u, f, tu, tf, wu, wf)
    # the global optimum at grid resolution (only reported: the grid cell of the refined pose)
    gerr = np.minimum(_direction_errors_deg(g.U[global_flat], g.F[global_flat], tu, tf, wu, wf), err)
    untracked = (wu + wf) == 0
    if untracked.any():  # hold the last tracked pose
        tracked = np.flatnonzero(~untracked)
        fill = np.zeros(3) if tracked.size == 0 else q[tracked[0]]
        for k in range(N):
            if untracked[k]:
                q[k] = q[k - 1] if k > 0 else fill
        err[untracked] = gerr[untracked] = 0.0
    return ArmOptimum(q=q, error_deg=err, global_error_deg=gerr, held=err > gerr + 5.0)


def _continuous_roll_elbow(g: _ArmGrid, pitch_idx: np.ndarray, tu: np.ndarray, tf: np.ndarray,
                           wu: np.ndarray, wf: np.ndarray, steps: np.ndarray,
                           previous: np.ndarray | None) -> np.ndarray:
    """Flat grid indices: at each frame's chosen pitch, a Viterbi pass over the roll (elbow at
    its best), then one over the elbow at the chosen roll, with the same step bound and
    change cost as the pitch: continuous among near-equal solutions."""
    nP, nR, nE = g.shape
    N = pitch_idx.size
    U = g.U.reshape(nP, nR, nE, 3)[pitch_idx]  # (N, R, E, 3)
    F = g.F.reshape(nP, nR, nE, 3)[pitch_idx]
    C = (wu + wf)[:, None, None] - np.einsum("nrec,nc->nre", U, tu) - np.einsum("nrec,nc->nre", F, tf)
    roll_axis = g.poses.reshape(nP, nR, nE, 3)[0, :, 0, 1]
    elbow_axis = g.poses.reshape(nP, nR, nE, 3)[0, 0, :, 2]
    start_r = None if previous is None else int(np.argmin(np.abs(roll_axis - previous[1])))
    r_idx = _viterbi(C.min(axis=2), roll_axis, steps, start_r)
    start_e = None if previous is None else int(np.argmin(np.abs(elbow_axis - previous[2])))
    e_idx = _viterbi(C[np.arange(N), r_idx], elbow_axis, steps, start_e)
    return (pitch_idx * nR + r_idx) * nE + e_idx


def _unit_jacobian(v: np.ndarray, Jv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``u = v/|v|`` and ``du/dq = (I − u uᵀ) Jv / |v|`` for ``v (n, 3)``, ``Jv (n, 3, k)``."""
    norm = np.linalg.norm(v, axis=1)
    u = v / norm[:, None]
    P = np.eye(3) - u[:, :, None] * u[:, None, :]
    return u, (P @ Jv) / norm[:, None, None]


def _refine(g: _ArmGrid, q: np.ndarray, tu: np.ndarray, tf: np.ndarray, wu: np.ndarray, wf: np.ndarray,
            iterations: int = REFINE_ITERATIONS) -> np.ndarray:
    """Box-constrained Gauss-Newton on ``‖u(q) − tu‖² + ‖f(q) − tf‖² + μ‖q − q_grid‖²`` per
    frame (batched), each joint within 1.5 grid steps of the grid pose. The small prior
    (:data:`REFINE_PRIOR`) and the box keep a joint the targets hardly observe (the pitch of an
    arm along the shoulder line, or any joint of a pose the robot cannot reach) where the
    continuous grid choice put it, instead of letting it slide along a flat valley."""
    if q.shape[0] == 0:
        return q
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
            return np.concatenate([(u - tu) * wu[:, None], (f - tf) * wf[:, None], mu * (qa - q_grid)], axis=1), None
        Jl = kin.jac_linear[..., cols]
        u, Ju = _unit_jacobian(vu, Jl[:, 1] - Jl[:, 0])
        f, Jf = _unit_jacobian(vf, Jl[:, 2] - Jl[:, 1])
        r = np.concatenate([(u - tu) * wu[:, None], (f - tf) * wf[:, None], mu * (qa - q_grid)], axis=1)
        J = np.concatenate([Ju * wu[:, None, None], Jf * wf[:, None, None],
                            np.broadcast_to(mu * np.eye(3), (qa.shape[0], 3, 3))], axis=1)
        return r, J

    r, J = residual(q, True)
    cost = np.einsum("ij,ij->i", r, r)
    for _ in range(iterations):
        Jt = J.transpose(0, 2, 1)
        H = Jt @ J + lam * np.eye(3)
        step = -np.linalg.solve(H, (Jt @ r[..., None]))[..., 0]
        step = np.clip(step, -0.2, 0.2)
        q_new = np.clip(np.clip(q + step, q_grid - reach, q_grid + reach), g.lower, g.upper)
        r_new, J_new = residual(q_new, True)
        cost_new = np.einsum("ij,ij->i", r_new, r_new)
        better = cost_new < cost
        q[better], r[better], J[better], cost[better] = q_new[better], r_new[better], J_new[better], cost_new[better]
        # no early stop: a fixed count makes a frame's result the same in a batch and alone (live)
    return q


@dataclass(frozen=True)
class Seed:
    """Start of the optimiser: the linear mapping's head, each arm's best reachable pose.

    Attributes:
        q: ``(N, nq)`` radians, model joint order.
        arms: per side the :class:`ArmOptimum`.
    """

    q: np.ndarray
    arms: dict[str, ArmOptimum]

    def diagnostics(self) -> dict[str, Any]:
        """JSON-able summary: per arm the mean/max best reachable error and held frames."""
        out: dict[str, Any] = {}
        for side, a in self.arms.items():
            out[side] = {"best_error_deg_mean": float(np.mean(a.error_deg)) if a.error_deg.size else 0.0,
                         "best_error_deg_max": float(np.max(a.error_deg, initial=0.0)),
                         "held_frames": [int(k) for k in np.flatnonzero(a.held)]}
        return out


def seed_path(demo: Any, model: Any, q_base: np.ndarray, *, continuous: bool = True,
              previous: np.ndarray | None = None, previous_dt_s: float = math.nan) -> Seed:
    """Both arms' best reachable poses laid into ``q_base`` (``(N, nq)``, model order).

    Args:
        demo: torso-frame demonstration (mirrored already if asked).
        q_base: the configuration whose head (and any other non-arm) joints are kept.
        previous: ``(nq,)`` the configuration before frame 0 (live), or None.
    """
    from retarget.metrics.pose import ARM_LINKS, human_directions

    targets, valid = human_directions(demo, ARM_LINKS)
    Q = np.array(q_base, dtype=float, copy=True)
    arms = {}
    for k, side in enumerate(("right", "left")):
        g = arm_grid(model, side)
        prev = None if previous is None else np.asarray(previous, dtype=float)[g.cols]
        opt = best_arm_poses(model, side, targets[:, 2 * k], targets[:, 2 * k + 1], valid[:, 2 * k],
                             valid[:, 2 * k + 1], demo.times, continuous=continuous, previous=prev,
                             previous_dt_s=previous_dt_s)
        Q[:, g.cols] = opt.q
        arms[side] = opt
    return Seed(q=Q, arms=arms)


def seed_collisions(checker: Any, Q: np.ndarray) -> np.ndarray:
    """Frames (indices) where the seed violates a collision margin (clearance < 0)."""
    c, _ = checker.clearances(np.asarray(Q, dtype=float), exact=True)
    return np.flatnonzero(np.asarray(c) < 0.0)


def optimiser_start(demo: Any, model: Any, *, continuous: bool = True, previous: np.ndarray | None = None,
                    previous_dt_s: float = math.nan) -> tuple[np.ndarray, Seed]:
    """The optimiser's start and pull target: ``(N, nq)`` (model order) and its :class:`Seed`.

    The head (and HeadYaw) comes from the linear ``calibrated`` mapping of ``demo`` (torso
    frame, mirrored already, neutral head already applied: not applied again), the arms from :func:`seed_path`.
    """
    from retarget.mapping.linear import retarget_linear

    lin = retarget_linear(demo, model=model, neutral_head="off").reordered(tuple(model.joint_names)).positions
    seed = seed_path(demo, model, lin, continuous=continuous, previous=previous, previous_dt_s=previous_dt_s)
    return seed.q, seed
