"""What both solve modes share: options (:class:`StreamingOptions`, :class:`TrajectoryOptions`),
the cost terms built from a demonstration, the initial-guess hook, the kinematics, the
collision checker, and the per-frame diagnostics record."""

from __future__ import annotations

from collections.abc import Callable, Sequence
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
from retarget.mapping.links import ALL_LINKS, human_directions, robot_arm_length, robot_frames
from retarget.skeleton.demonstration import Demonstration
from solvers.batch_kinematics import BatchKinematics


@dataclass(frozen=True)
class SQPOptions:
    """Settings both solve modes share (units in the names).

    Attributes:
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
        initial: start (and pull target) of the SQP: ``"seed"`` (default: each arm's best
            reachable pose per frame, chosen continuously: :mod:`retarget.mapping.arm_seed`),
            ``"linear"`` (the paper's mapping) or ``"home"`` (see :meth:`Problem.initial_guess`
            for the hook that replaces them).
        merit_buffer: the merit penalises distances below margin + merit_buffer·buffer.
        merit_rtol: also converged when an accepted step lowers the merit by less than this
            fraction (and the exact check passes); 0 = off.
        shrink_below / grow_above: trust-region ratio tests: a step whose actual merit
            decrease is below ``shrink_below`` × the QP's prediction halves the radius
            (to half the step); one above ``grow_above`` that hit the radius doubles it.
        accurate_ratio: an accepted step with actual ≥ this × predicted that did not hit the
            trust region (step < this × radius) ends the SQP, pending the exact check.
        rejected_shrink: a rejected step sets the radius to this × the step.
    """

    max_iterations: int = 12
    trust_region_rad: float = 0.6
    step_tolerance_rad: float = 5e-3
    trigger_m: float = 0.04
    buffer_m: float = 0.004
    max_rows_per_frame: int = 4
    segment_tolerance_m: float = 1e-4
    initial: str = "seed"
    merit_buffer: float = 1.0
    merit_rtol: float = 0.0
    shrink_below: float = 0.25
    grow_above: float = 0.75
    accurate_ratio: float = 0.9
    rejected_shrink: float = 0.25


@dataclass(frozen=True)
class StreamingOptions(SQPOptions):
    """Streaming mode (one frame at a time; also the trajectory's frame repair).

    Attributes:
        streaming_solver: CasADi conic plugin, chosen by measurement
            (``benchmarks/retarget_speed.py --solvers``): 12 variables (8 steps + 4 slacks,
            dense), every plugin costs about the same ~0.15-0.2 ms, dominated by CasADi's
            call overhead; ``daqp`` (dual active set) is the most robust of the fast ones
            and gains nothing from warm starts.
        respect_velocity: bound each step by the servo velocity limits × frame interval. Off by
            default: offline, speed is the timing stage's job (it lagged the performer by 8°
            mean direction error on robot round trips, 38° on a fast MSRC-12 clip); the live
            retargeter turns it on and reports its lag in ms instead.
        compiled_streaming: linearise each frame by one CasADi function generated from the
            terms (same numbers, ~5× less Python; :mod:`.compiled`) when every term has a
            symbolic form and every pair is a sphere/capsule pair.
        merit_buffer: 0.5: a step that the linearisation lets end slightly inside the buffer
            (sliding along an obstacle) is not rejected for it (the exact check still asks
            for the margin).
        batch_checks: offline (``run --mode streaming``), check every frame and the segment
            into it in one batch after the pass instead of inside each frame's SQP (the
            single-frame check was ~30 % of a step); frames that fail, and successors that
            then step too far or collide, are re-solved in time order with the check. The
            frames after a re-solved one may then differ (by up to the SQP's step tolerance)
            from what the live retargeter, which checks every frame as it goes, would give;
            ``False`` gives exactly the live result.
    """

    streaming_solver: str = "daqp"
    respect_velocity: bool = False
    compiled_streaming: bool = True
    merit_buffer: float = 0.5
    batch_checks: bool = True


@dataclass(frozen=True)
class TrajectoryOptions(SQPOptions):
    """Trajectory mode (all frames in one sparse QP per SQP iteration).

    Attributes:
        trajectory_solver: CasADi conic plugin. 154 frames: 1848 variables, sparse:
            ``osqp`` ~10-20 ms per solve, ``proxqp`` 1.2-2.9 s and ``highs`` 1.8-4.7 s (both
            effectively dense here), ``qrqp`` fails on the elastic rows; so ``osqp``, warm-started.
        merit_rtol: 5 % since the smoothed warm start: on an MSRC-12 clip (600 frames) the
            third SQP iteration lowered the merit 2.5 % and the mean direction error 0.01°.
        always_sqp: run the SQP even when the augmented-Lagrangian warm start already
            satisfies every distance row and the exact check (by default it is then the
            result). Measured on four recordings (MSRC-12 P1_1_1, P1_1_10, Kinect v2
            wave-hand, chicken-wing): mean direction error 8.70/17.73/10.74/31.48° without,
            8.69/17.65/10.23/31.48° with, at 1.1-2.8× the time.
        sqp_on_segment_violations: when the warm start's frames all hold but the exact check
            finds segments between frames that cross a collision (fast motions), run the SQP
            with segment rows (True) or go straight to the frame-by-frame repair of the
            failing frames (False, default). Measured on 8 MSRC-12 clips that hit this
            (P1_1_4, 6, 7, 8, 9, 12): the SQP often spent its 12 iterations there (3-7
            ms/frame), the repair 0.3-1.3 ms/frame; mean direction error within 0.1° except
            P1_1_8 (+0.6°). The output is verified and collision-free either way.
        warm_start_rounds / warm_start_iterations: multiplier updates of the
            augmented-Lagrangian warm start and Gauss-Newton steps per round. Measured
            (MSRC-12 P1_1_1 and P1_1_10, Kinect v2 wave-hand and chicken-wing): 3 rounds of
            4 left chicken-wing 3.5 mm short of its rows, so the SQP ran (1.9 ms/frame); 4 of
            6 meet them on all four (0.5 ms/frame there), direction error within ±0.3°.
        warm_start_weight: the augmented term's first penalty μ (per m²); ×10 per round.
    """

    trajectory_solver: str = "osqp"
    merit_rtol: float = 5e-2
    always_sqp: bool = False
    sqp_on_segment_violations: bool = False
    warm_start_rounds: int = 4
    warm_start_iterations: int = 6
    warm_start_weight: float = 3e3


_SHARED = tuple(f.name for f in fields(SQPOptions))


@dataclass(frozen=True)
class Options:
    """The options of both modes (a trajectory run repairs frames with the streaming solver).

    :meth:`from_mapping` takes one flat mapping of option names, as callers and the CLI pass
    them: a name of :class:`SQPOptions` sets both modes, a mode's own name only that mode.
    Reading a name (``options.max_iterations``) gives the trajectory value, else the streaming one.
    """

    streaming: StreamingOptions = field(default_factory=StreamingOptions)
    trajectory: TrajectoryOptions = field(default_factory=TrajectoryOptions)

    @staticmethod
    def names() -> list[str]:
        """Every accepted option name."""
        return list(dict.fromkeys([f.name for f in fields(TrajectoryOptions)]
                                  + [f.name for f in fields(StreamingOptions)]))

    @classmethod
    def from_mapping(cls, values: Any) -> "Options":
        """Defaults overridden by ``values`` (flat mapping, Options, or one mode's options)."""
        if not values:
            return cls()
        if isinstance(values, Options):
            return values
        if isinstance(values, SQPOptions):  # one mode's options: the names it changed
            default = type(values)()
            values = {f.name: getattr(values, f.name) for f in fields(values)
                      if getattr(values, f.name) != getattr(default, f.name)}
        names = cls.names()
        for key in values:
            if key not in names:
                raise UnknownNameError("optimiser option", key, names)
        if values.get("initial", "seed") not in ("seed", "linear", "home"):
            raise UnknownNameError("initial guess", values["initial"], ("seed", "linear", "home"))
        pick = {mode: {f.name for f in fields(mode)} for mode in (StreamingOptions, TrajectoryOptions)}
        return cls(streaming=StreamingOptions(**{k: v for k, v in values.items() if k in pick[StreamingOptions]}),
                   trajectory=TrajectoryOptions(**{k: v for k, v in values.items()
                                                   if k in pick[TrajectoryOptions]}))

    def as_dict(self) -> dict[str, Any]:
        """Flat ``{name: value}`` (the trajectory's value for shared names), for diagnostics."""
        out = {f.name: getattr(self.streaming, f.name) for f in fields(self.streaming)}
        out.update({f.name: getattr(self.trajectory, f.name) for f in fields(self.trajectory)})
        return out

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        for mode in (self.trajectory, self.streaming):
            if hasattr(mode, name):
                return getattr(mode, name)
        raise AttributeError(name)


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
        initial_guess: optional hook ``(problem, frames (n,)) -> (n, nq)`` (rad, model
            order): the SQP's starting configurations of those frames, replacing
            ``options.initial`` (see :meth:`initial_guess`).
        extra_terms: further :class:`~.costs.FrameTerm` objects, added to the frame costs of
            every demonstration this problem is given (both solver paths use them).
        directions: ``human_directions(demo, ALL_LINKS)`` if the caller has it already (the
            seed's), else None.
    """

    def __init__(self, demo: Demonstration, *, model: Any, collision: Any, weights: Weights,
                 options: Options, q_linear: np.ndarray, q_home: np.ndarray, limits: Any,
                 initial_guess: Callable[["Problem", np.ndarray], np.ndarray] | None = None,
                 extra_terms: Sequence[Any] = (), directions: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        if demo.n_frames == 0:
            raise InputError("demonstration has zero frames", file=demo.source or None)
        self.model = model
        self.weights = weights
        self.options = Options.from_mapping(options)
        self.nq = len(model.joint_names)
        self.lower = np.asarray(model.lower, dtype=float)
        self.upper = np.asarray(model.upper, dtype=float)
        self.velocity = np.asarray(limits.velocity, dtype=float)
        self.q_home = np.asarray(q_home, dtype=float)
        self.initial_guess_hook = initial_guess
        self.extra_terms = list(extra_terms)
        self.checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model,
                                        segment_tolerance_m=self.options.segment_tolerance_m)
        self.set_demonstration(demo, q_linear, directions)
        # one kinematics pass serves the costs and the collision rows
        frames = tuple(dict.fromkeys(robot_frames() + tuple(f for t in self.frame_costs for f in t.frames)
                                     + self.checker.links))
        self.kin = _shared_kinematics(model, frames)
        self.path_costs: list[Any] = []
        if weights.velocity > 0:
            self.path_costs.append(VelocityCost(weights.velocity))
        if weights.acceleration > 0:
            self.path_costs.append(AccelerationCost(weights.acceleration))

    def set_demonstration(self, demo: Demonstration, q_linear: np.ndarray,
                          directions: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Replace the frames to solve (and their frame costs), keeping the robot side.

        The kinematics, collision checker, limits and path terms stay: live use calls this
        once per incoming skeleton frame with a one-frame demonstration. ``directions``:
        ``human_directions(demo, ALL_LINKS)`` if the caller has it already.
        """
        if demo.n_frames == 0:
            raise InputError("demonstration has zero frames", file=demo.source or None)
        weights, model = self.weights, self.model
        self.demo = demo
        self.N = demo.n_frames
        self.times = np.asarray(demo.times, dtype=float)
        self.q_linear = np.clip(np.asarray(q_linear, dtype=float), self.lower, self.upper)
        from retarget.mapping.arm_seed import continuity_bounds

        #: ``(N, nq)`` rad: the largest step of each joint into each frame the seeded modes allow
        #: (:func:`retarget.mapping.arm_seed.continuity_bounds`; entry 0 unused)
        if directions is None:
            directions = human_directions(demo, ALL_LINKS)
        self.step_bounds = continuity_bounds(demo, model, directions)
        targets, valid = directions
        self.frame_costs: list[Any] = [
            DirectionCost(targets, valid, link_weights(weights), ALL_LINKS, weight=1.0)]
        if weights.keypoints > 0:
            lengths = {s: robot_arm_length(model, s) for s in ("right", "left")}
            self.frame_costs.append(KeypointCost(demo, lengths, weights.keypoints))
        if weights.linear_pull > 0:
            self.frame_costs.append(PostureCost("linear_pull", self.q_linear, weights.linear_pull))
        for joint, name, weight in (("HeadYaw", "head_yaw_hold", weights.head_yaw_hold),
                                    ("HeadPitch", "head_pitch_hold", weights.head_pitch_hold)):
            if weight > 0 and joint in model.joint_names:
                mask = np.array([n == joint for n in model.joint_names], dtype=float)
                self.frame_costs.append(PostureCost(name, self.q_linear, weight, mask))
        self.frame_costs += self.extra_terms

    def initial_guess(self, frames: np.ndarray | None = None) -> np.ndarray:
        """``(n, nq)`` starting configurations of ``frames`` (default: every frame), rad.

        The one hook for the SQP's start: the ``initial_guess`` callable given to the
        problem if any, else ``options.initial`` (the linear mapping or the home pose).
        Always inside the joint limits.
        """
        frames = np.arange(self.N) if frames is None else np.asarray(frames, dtype=int)
        if self.initial_guess_hook is not None:
            q0 = np.asarray(self.initial_guess_hook(self, frames), dtype=float).reshape(len(frames), self.nq)
        elif self.options.initial == "home":
            q0 = np.broadcast_to(self.q_home, (len(frames), self.nq))
        else:
            q0 = self.q_linear[frames]
        return np.clip(q0, self.lower, self.upper)

    def initial_guess_frame(self, k: int) -> np.ndarray:
        return self.initial_guess(np.array([k]))[0]

    def frame_values(self, kin: Any, frames: np.ndarray, terms: Sequence[Any] | None = None) -> np.ndarray:
        """``(n,)`` frame costs alone (no Jacobians), same scaling as :meth:`frame_blocks`."""
        cost = np.zeros(len(frames))
        for term in self.frame_costs if terms is None else terms:
            if term.weight > 0:
                r = term.values(kin, frames)
                cost += 0.5 * term.weight * np.einsum("nm,nm->n", r, r)
        return cost

    def frame_blocks(self, kin: Any, frames: np.ndarray, terms: Sequence[Any] | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Newton blocks of the frame terms (default: :attr:`frame_costs`): ``H_k (n, nq,
        nq)``, ``g_k (n, nq)`` and the cost ``(n,)``, all in the QP's ½-scaling
        (``½ Σ w‖r + JΔq‖²`` ≈ ``cost + gᵀΔq + ½ΔqᵀHΔq``), damping included."""
        n = len(frames)
        H = np.zeros((n, self.nq, self.nq))
        g = np.zeros((n, self.nq))
        cost = np.zeros(n)
        for term in self.frame_costs if terms is None else terms:
            if term.weight > 0:
                Ht, gt, ct = term.blocks(kin, frames)
                H += Ht
                g += gt
                cost += ct
        H += self.weights.damping * np.eye(self.nq)
        return H, g, cost


def _shared_kinematics(model: Any, frames: tuple[str, ...]) -> BatchKinematics:
    """The :class:`BatchKinematics` of ``model`` at ``frames``, kept with the model where it keeps
    derived values (:mod:`solvers.derived`): every problem of one model and frame set shares it
    (~0.2 ms to build from the Pinocchio model, once per run before)."""
    def build() -> BatchKinematics:
        return BatchKinematics(model.pinocchio_model, model.joint_names, frames)

    if not hasattr(model, "derived"):
        return build()
    return model.derived(("problem_kinematics", tuple(model.joint_names), frames), build)


def robot_parts(robot: Any, model: Any = None, collision: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
    """``(model, collision, q_home, limits)`` of ``robot`` (a :class:`retarget.robot.Robot`) for a :class:`Problem`.

    ``model`` / ``collision`` override the robot's (a test's variant of the kinematics; a
    collision model is then built for ``model``); ``q_home`` is the robot's home pose (rad) in
    ``model.joint_names`` order; ``limits`` are the model's own, else the robot's reordered.
    """
    from retarget.robot import collision_model_for

    if model is None:
        model = robot.model
    if collision is None:
        collision = robot.collision_model if model is robot.model else collision_model_for(model)
    key = tuple(model.joint_names)
    return model, collision, robot.home_in(key), getattr(model, "limits", None) or robot.limits.reordered(key)
