"""What both solve modes share: options, the cost terms built from a demonstration,
the kinematics, the collision checker, and the per-frame diagnostics record."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.mapping.optimised.constraints import CollisionChecker
from retarget.mapping.optimised.costs import (
    AccelerationCost,
    DirectionCost,
    KeypointCost,
    PostureCost,
    VelocityCost,
    Weights,
    link_weights,
)
from retarget.metrics.pose import ALL_LINKS, human_directions, robot_arm_length, robot_frames
from retarget.skeleton.demonstration import Demonstration
from solvers.batch_kinematics import BatchKinematics


@dataclass(frozen=True)
class Options:
    """Solver settings (units in the names).

    Attributes:
        streaming_solver / trajectory_solver: CasADi conic plugin per mode, chosen by
            measurement (``benchmarks/retarget_speed.py --solvers``). Streaming (12
            variables: 8 steps + 4 slacks, dense): every plugin costs about the same
            ~0.15-0.2 ms, dominated by CasADi's call overhead; ``daqp`` (dual active set)
            is the most robust of the fast ones and gains nothing from warm starts.
            Trajectory (154 frames: 1848 variables, sparse): ``osqp`` ~10-20 ms per solve,
            ``proxqp`` 1.2-2.9 s and ``highs`` 1.8-4.7 s (both effectively dense here),
            ``qrqp`` fails on the elastic rows; so ``osqp``, warm-started.
        max_iterations: SQP iterations per frame (streaming) or per path (trajectory).
        trust_region_rad: largest per-joint step of one SQP iteration.
        step_tolerance_rad: converged when the largest step is below this and every
            linearised distance holds at the true distances.
        merit_rtol: trajectory mode: also converged when an accepted step lowers the merit
            by less than this fraction (and the exact check passes). 5 % since the smoothed
            warm start: on an MSRC-12 clip (600 frames) the third SQP iteration lowered the
            merit 2.5 % and the mean direction error 0.01°.
        trigger_m: broad phase: pairs whose bounding spheres come within this distance
            (beyond their margin) get distance rows.
        buffer_m: distance rows ask for margin + buffer, so that linearisation error does
            not leave the true distance just below the margin.
        max_rows_per_frame: distance-row slots per frame in the fixed QP pattern (the
            closest pairs are used; the next SQP iteration sees any that were left out).
        segment_tolerance_m: the continuous collision check between frames is exact to
            this distance (bisection with a motion bound).
        initial: start of the SQP: ``"linear"`` (the paper's mapping) or ``"home"``.
        respect_velocity: streaming: bound each step by the servo velocity limits × frame
            interval (offline, timing is the timing stage's job, so never in trajectory mode).
        compiled_streaming: streaming: linearise each frame by one CasADi function (same
            numbers, ~5× less Python; :mod:`.compiled`) when the problem allows it.
        always_sqp: trajectory: run the SQP even when the augmented-Lagrangian warm start
            already satisfies every distance row and the exact check (by default it is then
            the result). Measured on four recordings (MSRC-12 P1_1_1, P1_1_10, Kinect v2
            wave-hand, chicken-wing): mean direction error 8.70/17.73/10.74/31.48° without,
            8.69/17.65/10.23/31.48° with, at 1.1-2.8× the time.
        sqp_on_segment_violations: trajectory: when the warm start's frames all hold but the
            exact check finds segments between frames that cross a collision (fast motions),
            run the SQP with segment rows (True) or go straight to the frame-by-frame repair
            of the failing frames (False, default). Measured on 8 MSRC-12 clips that hit this
            (P1_1_4, 6, 7, 8, 9, 12): the SQP often spent its 12 iterations there (3-7 ms/frame),
            the repair 0.3-1.3 ms/frame; mean direction error within 0.1° except P1_1_8
            (+0.6°). The output is verified and collision-free either way.
    """

    streaming_solver: str = "daqp"
    trajectory_solver: str = "osqp"
    max_iterations: int = 12
    trust_region_rad: float = 0.6
    step_tolerance_rad: float = 5e-3
    merit_rtol: float = 5e-2
    trigger_m: float = 0.04
    buffer_m: float = 0.004
    max_rows_per_frame: int = 4
    segment_tolerance_m: float = 1e-4
    initial: str = "linear"
    respect_velocity: bool = True
    always_sqp: bool = False
    sqp_on_segment_violations: bool = False
    compiled_streaming: bool = True

    @classmethod
    def from_mapping(cls, values: dict[str, Any] | None) -> "Options":
        if not values:
            return cls()
        if isinstance(values, Options):
            return values
        names = [f.name for f in fields(cls)]
        for key in values:
            if key not in names:
                raise UnknownNameError("optimiser option", key, names)
        if values.get("initial", "linear") not in ("linear", "home"):
            raise UnknownNameError("initial guess", values["initial"], ("linear", "home"))
        return cls(**values)


@dataclass
class FrameReport:
    """Diagnostics of one output frame (JSON-serialisable through ``as_dict``)."""

    status: str = "solved"  # solved | max_iterations | qp_failed | fallback
    iterations: int = 0
    min_clearance_m: float = float("nan")
    active_pairs: list[str] = field(default_factory=list)
    time_ms: float = 0.0
    reason: str = ""

    def as_dict(self) -> dict[str, Any]:
        d = {"status": self.status, "iterations": self.iterations,
             "min_clearance_m": self.min_clearance_m, "active_pairs": list(self.active_pairs),
             "time_ms": self.time_ms}
        if self.reason:
            d["reason"] = self.reason
        return d


class Problem:
    """The optimisation problem of one demonstration (both modes).

    Args:
        demo: the demonstration in the torso frame, already mirrored if asked.
        model: ``solvers.robot_model.RobotModel`` (joints in QT_JOINT_NAMES order).
        collision: ``solvers.collision.CollisionModel``.
        weights, options: see :class:`Weights`, :class:`Options`.
        q_linear: ``(N, nq)`` the linear mapping of ``demo`` (the pull target and,
            with ``initial="linear"``, the starting guess), in model joint order.
        q_home: a collision-free configuration, the last-resort fallback.
        limits: ``JointLimits`` (velocity used in streaming), model joint order.
    """

    def __init__(self, demo: Demonstration, *, model: Any, collision: Any, weights: Weights,
                 options: Options, q_linear: np.ndarray, q_home: np.ndarray, limits: Any) -> None:
        if demo.n_frames == 0:
            raise InputError("demonstration has zero frames", file=demo.source or None)
        self.model = model
        self.weights = weights
        self.options = options
        self.nq = len(model.joint_names)
        self.lower = np.asarray(model.lower, dtype=float)
        self.upper = np.asarray(model.upper, dtype=float)
        self.velocity = np.asarray(limits.velocity, dtype=float)
        self.q_home = np.asarray(q_home, dtype=float)
        self.checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model,
                                        segment_tolerance_m=options.segment_tolerance_m)
        # one kinematics pass serves the costs and the collision rows
        frames = tuple(dict.fromkeys(robot_frames() + self.checker.links))
        self.kin = BatchKinematics(model.pinocchio_model, model.joint_names, frames)
        self.set_demonstration(demo, q_linear)
        self.path_costs: list[Any] = []
        if weights.velocity > 0:
            self.path_costs.append(VelocityCost(weights.velocity))
        if weights.acceleration > 0:
            self.path_costs.append(AccelerationCost(weights.acceleration))

    def set_demonstration(self, demo: Demonstration, q_linear: np.ndarray) -> None:
        """Replace the frames to solve (and their frame costs), keeping the robot side.

        The kinematics, collision checker, limits and path terms stay: live use calls this
        once per incoming skeleton frame with a one-frame demonstration.
        """
        if demo.n_frames == 0:
            raise InputError("demonstration has zero frames", file=demo.source or None)
        weights, model = self.weights, self.model
        self.demo = demo
        self.N = demo.n_frames
        self.times = np.asarray(demo.times, dtype=float)
        self.q_linear = np.clip(np.asarray(q_linear, dtype=float), self.lower, self.upper)
        targets, valid = human_directions(demo, ALL_LINKS)
        self.frame_costs: list[Any] = [
            DirectionCost(targets, valid, link_weights(weights), ALL_LINKS, weight=1.0)]
        if weights.keypoints > 0:
            lengths = {s: robot_arm_length(model, s) for s in ("right", "left")}
            self.frame_costs.append(KeypointCost(demo, lengths, weights.keypoints))
        if weights.linear_pull > 0:
            self.frame_costs.append(PostureCost("linear_pull", self.q_linear, weights.linear_pull))
        if weights.head_yaw_hold > 0 and "HeadYaw" in model.joint_names:
            mask = np.array([n == "HeadYaw" for n in model.joint_names], dtype=float)
            self.frame_costs.append(PostureCost("head_yaw_hold", self.q_linear, weights.head_yaw_hold, mask))
        if weights.head_pitch_hold > 0 and "HeadPitch" in model.joint_names:
            mask = np.array([n == "HeadPitch" for n in model.joint_names], dtype=float)
            self.frame_costs.append(PostureCost("head_pitch_hold", self.q_linear, weights.head_pitch_hold, mask))

    def initial_guess_frame(self, k: int) -> np.ndarray:
        return self.q_home.copy() if self.options.initial == "home" else self.q_linear[k].copy()

    def initial_guess(self) -> np.ndarray:
        if self.options.initial == "home":
            return np.broadcast_to(self.q_home, (self.N, self.nq)).copy()
        return self.q_linear.copy()

    def frame_values(self, kin: Any, frames: np.ndarray, extra: list[Any] = ()) -> np.ndarray:
        """``(n,)`` frame costs alone (no Jacobians), same scaling as :meth:`frame_blocks`."""
        cost = np.zeros(len(frames))
        for term in (*self.frame_costs, *extra):
            r = term.values(kin, frames)
            cost += 0.5 * term.weight * np.einsum("nm,nm->n", r, r)
        return cost

    def frame_blocks(self, kin: Any, frames: np.ndarray, extra: list[Any] = ()
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Newton blocks of the frame costs: ``H_k (n, nq, nq)``, ``g_k (n, nq)`` and the
        cost ``(n,)``, all in the QP's ½-scaling (``½ Σ w‖r + JΔq‖²`` ≈ ``cost + gᵀΔq + ½ΔqᵀHΔq``)."""
        n = len(frames)
        H = np.zeros((n, self.nq, self.nq))
        g = np.zeros((n, self.nq))
        cost = np.zeros(n)
        for term in (*self.frame_costs, *extra):
            if isinstance(term, PostureCost):  # J is the (masked) identity: no products needed
                r = term.offsets(kin, frames)
                diag = term.weight * (np.ones(self.nq) if term.joints is None else term.joints)
                H[:, range(self.nq), range(self.nq)] += diag
                g += diag * r
                cost += 0.5 * term.weight * np.einsum("nm,nm->n", r, r)
                continue
            r, J = term.residuals(kin, frames)
            w = term.weight
            Jt = J.transpose(0, 2, 1)
            H += w * (Jt @ J)
            g += w * (Jt @ r[..., None])[..., 0]
            cost += 0.5 * w * np.einsum("nm,nm->n", r, r)
        H += self.weights.damping * np.eye(self.nq)
        return H, g, cost


def robot_defaults(model: Any = None, collision: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
    """``(model, collision, q_home, limits)`` for a :class:`Problem`.

    ``model`` / ``collision`` default to QTrobot's (loaded here); ``q_home`` is the home
    pose (rad) in ``model.joint_names`` order; ``limits`` are the model's own, else the
    default joint limits reordered to ``model.joint_names``.
    """
    from retarget.robot import QT_JOINT_NAMES, active_context

    ctx = active_context()  # one source: the command's robot context (its files are read once there)
    if model is None:
        model = ctx.model
    if collision is None:
        collision = ctx.collision_model if model is ctx.model else _collision_for(model)
    key = tuple(model.joint_names)
    q_home = np.asarray(ctx.home, dtype=float)[[QT_JOINT_NAMES.index(n) for n in key]]
    return model, collision, q_home, getattr(model, "limits", None) or ctx.limits.reordered(key)


def _collision_for(model: Any) -> Any:
    from retarget.robot import load_collision_model

    return load_collision_model(model)


def violation(contacts: list[Any], buffer_m: float) -> float:
    """Σ max(0, margin + buffer − distance) over contacts, metres (the merit's penalty)."""
    return float(sum(max(0.0, c.margin + buffer_m - c.distance) for c in contacts))


def collision_blocks(problem: Problem, Q: np.ndarray, kin: Any, weight: float, extra_m: float = 0.0
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Soft collision penalty ``½ w Σ max(0, margin + buffer + extra − d)²`` as Gauss-Newton
    blocks. A soft penalty settles where it balances the other costs, short of its target by a
    few millimetres: ``extra_m`` aims beyond the hard rows' target so that it lands past it."""
    N, nq = Q.shape
    H = np.zeros((N, nq, nq))
    g = np.zeros((N, nq))
    cost = np.zeros(N)
    buffer = problem.options.buffer_m + extra_m
    n, i, d, grad = problem.checker.contact_arrays(Q, buffer, kin)
    r = problem.checker.margins[i] + buffer - d
    on = r > 0
    n, r, grad = n[on], r[on], grad[on]
    np.add.at(H, n, weight * grad[:, :, None] * grad[:, None, :])
    np.add.at(g, n, -weight * r[:, None] * grad)
    np.add.at(cost, n, 0.5 * weight * r * r)
    return H, g, cost


def warm_start(problem: Problem, Q: np.ndarray, iterations: int = 6, collision_weight: float = 1e4) -> np.ndarray:
    """Per-frame Levenberg-Marquardt on the frame costs plus a soft collision penalty.

    No smoothing and no hard constraints: a cheap, vectorised way (one batched 8×8
    solve per frame and iteration, closed-form capsule contacts) to bring the SQP's
    starting point close to the collision-free direction optimum, so that the path QP
    needs few iterations. Each frame keeps its own damping: raised ×10 when its step
    made its cost worse (step undone), lowered ×3 when it helped. Steps stay within
    the limits.
    """
    N, nq = Q.shape
    frames = np.arange(N)
    Q = np.clip(np.asarray(Q, dtype=float).copy(), problem.lower, problem.upper)
    if iterations <= 0:
        return Q
    lam = np.full(N, 1e-3)

    def blocks(Qx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kin = problem.kin.compute(Qx)
        H, g, cost = problem.frame_blocks(kin, frames)
        Hc, gc, cc = collision_blocks(problem, Qx, kin, collision_weight)
        return H + Hc, g + gc, cost + cc

    H, g, cost = blocks(Q)
    eye = np.eye(nq)
    for _ in range(iterations):
        dQ = -np.linalg.solve(H + lam[:, None, None] * eye, g[..., None])[..., 0]
        dQ = np.clip(dQ, -problem.options.trust_region_rad, problem.options.trust_region_rad)
        Q_new = np.clip(Q + dQ, problem.lower, problem.upper)
        H_new, g_new, cost_new = blocks(Q_new)
        better = cost_new < cost
        Q[better], H[better], g[better], cost[better] = Q_new[better], H_new[better], g_new[better], cost_new[better]
        lam = np.where(better, lam / 3.0, lam * 10.0)
        if np.max(np.abs(dQ[better]), initial=0.0) < problem.options.step_tolerance_rad:
            break
    return Q
