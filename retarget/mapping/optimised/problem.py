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
from retarget.mapping.optimised.kinematics import BatchKinematics
from retarget.metrics.pose import ALL_LINKS, human_directions, robot_arm_length, robot_frames
from retarget.skeleton.demonstration import Demonstration


@dataclass(frozen=True)
class Options:
    """Solver settings (units in the names).

    Attributes:
        streaming_solver / trajectory_solver: CasADi conic plugin per mode (see
            ``benchmarks/retarget_speed.py`` for the measurement behind the defaults:
            dense active-set ``daqp`` for the 8-variable streaming QP, sparse ``osqp``
            for whole trajectories).
        max_iterations: SQP iterations per frame (streaming) or per path (trajectory).
        trust_region_rad: largest per-joint step of one SQP iteration.
        step_tolerance_rad: converged when the largest step is below this and every
            linearised distance holds at the true distances.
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
    """

    streaming_solver: str = "daqp"
    trajectory_solver: str = "osqp"
    max_iterations: int = 12
    trust_region_rad: float = 0.6
    step_tolerance_rad: float = 2e-3
    trigger_m: float = 0.04
    buffer_m: float = 0.004
    max_rows_per_frame: int = 4
    segment_tolerance_m: float = 1e-4
    initial: str = "linear"
    respect_velocity: bool = True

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
        self.demo = demo
        self.model = model
        self.weights = weights
        self.options = options
        self.nq = len(model.joint_names)
        self.N = demo.n_frames
        self.times = np.asarray(demo.times, dtype=float)
        self.lower = np.asarray(model.lower, dtype=float)
        self.upper = np.asarray(model.upper, dtype=float)
        self.velocity = np.asarray(limits.velocity, dtype=float)
        self.q_linear = np.clip(np.asarray(q_linear, dtype=float), self.lower, self.upper)
        self.q_home = np.asarray(q_home, dtype=float)
        self.kin = BatchKinematics(model.pinocchio_model, model.joint_names, robot_frames())
        self.checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model,
                                        segment_tolerance_m=options.segment_tolerance_m)

        targets, valid = human_directions(demo, ALL_LINKS)
        self.frame_costs: list[Any] = [
            DirectionCost(targets, valid, link_weights(weights), ALL_LINKS, weight=1.0)]
        if weights.keypoints > 0:
            lengths = {s: robot_arm_length(model, s) for s in ("right", "left")}
            self.frame_costs.append(KeypointCost(demo, lengths, weights.keypoints))
        if weights.linear_pull > 0:
            self.frame_costs.append(PostureCost("linear_pull", self.q_linear, weights.linear_pull))
        self.path_costs: list[Any] = []
        if weights.velocity > 0:
            self.path_costs.append(VelocityCost(weights.velocity))
        if weights.acceleration > 0:
            self.path_costs.append(AccelerationCost(weights.acceleration))

    def initial_guess(self) -> np.ndarray:
        if self.options.initial == "home":
            return np.broadcast_to(self.q_home, (self.N, self.nq)).copy()
        return self.q_linear.copy()

    def frame_blocks(self, kin: Any, frames: np.ndarray, extra: list[Any] = ()
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Newton blocks of the frame costs: ``H_k (n, nq, nq)``, ``g_k (n, nq)`` and the
        cost ``(n,)``, all in the QP's ½-scaling (``½ Σ w‖r + JΔq‖²`` ≈ ``cost + gᵀΔq + ½ΔqᵀHΔq``)."""
        n = len(frames)
        H = np.zeros((n, self.nq, self.nq))
        g = np.zeros((n, self.nq))
        cost = np.zeros(n)
        for term in (*self.frame_costs, *extra):
            r, J = term.residuals(kin, frames)
            w = term.weight
            H += w * np.einsum("nmi,nmj->nij", J, J)
            g += w * np.einsum("nmi,nm->ni", J, r)
            cost += 0.5 * w * np.einsum("nm,nm->n", r, r)
        H += self.weights.damping * np.eye(self.nq)
        return H, g, cost


def violation(contacts: list[Any], buffer_m: float) -> float:
    """Σ max(0, margin + buffer − distance) over contacts, metres (the merit's penalty)."""
    return float(sum(max(0.0, c.margin + buffer_m - c.distance) for c in contacts))
