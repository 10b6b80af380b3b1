"""Optimised, collision-aware retargeting (SQP over CasADi conic QPs + python-fcl).

:func:`retarget_optimised` turns a demonstration into a robot motion whose link
directions follow the performer's (see :mod:`.costs`), inside the joint limits
and with every non-allowed collision pair at least its margin apart, at every
frame and along the path between frames (see :mod:`.constraints`). Two modes:

* ``"trajectory"`` (default, offline): all frames in one sparse QP per SQP
  iteration, with velocity and acceleration smoothing (:mod:`.trajectory`).
* ``"streaming"`` (live): one frame at a time, warm-started, with per-step
  velocity bounds from the servo limits (:mod:`.streaming`). Live, frame by frame:
  :func:`live_retargeter` (the same solver, state kept between calls, :mod:`.live`).

Key-pose sets (``demo.kind == "key_poses"``, e.g. the paper authors' one pose per
participant and action) are not paths: every pose is solved on its own, whatever
the mode (``diagnostics["independent_poses"]``).

Per-frame diagnostics go into ``JointPath.diagnostics["frames"]``: solve status
(``solved``; ``max_iterations`` = iteration budget spent, output still verified;
``repaired`` = the path's frame failed the exact check and was re-solved on its own;
``qp_failed``; ``fallback`` = moved to the nearest safe configuration), SQP iterations,
minimum clearance (m, exact: closed form for sphere/capsule pairs, FCL otherwise), active collision pairs (those close enough to get
distance rows) and time (ms). Fallback frames are listed with the reason under
``"fallbacks"``. Whatever the status, every returned frame is inside the limits and
every frame and every segment between frames has clearance ≥ 0 (checked, not assumed).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from retarget.errors import InputError, UnknownNameError, VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.skeleton.demonstration import Demonstration

MODES: tuple[str, ...] = ("trajectory", "streaming")


def live_retargeter(*args: Any, **kwargs: Any) -> Any:
    """A stateful live retargeter for a robot (see :func:`retarget.mapping.optimised.live.live_retargeter`)."""
    from retarget.mapping.optimised.live import live_retargeter as make

    return make(*args, **kwargs)


def _linear_guess(robot: Robot, demo: Demonstration, model: Any) -> np.ndarray:
    from retarget.mapping.linear import retarget_linear

    lin = retarget_linear(robot, demo, model=model, neutral_head="off")  # torso-frame, mirrored, neutral head applied
    return lin.reordered(tuple(model.joint_names)).positions


def _solve(problem: Any, mode: str, independent: bool) -> tuple[np.ndarray, list[Any], dict[str, Any]]:
    """The mode's solver on ``problem``: configurations, per-frame reports, solver summary."""
    if mode == "streaming" or independent:
        from retarget.mapping.optimised.streaming import StreamingSolver

        Q, reports = StreamingSolver(problem).run(independent=independent)
        return Q, reports, {"qp_solver": problem.options.streaming.streaming_solver,
                            "independent_poses": independent}
    from retarget.mapping.optimised.trajectory import TrajectorySolver

    return TrajectorySolver(problem).run()


def _verified_diagnostics(problem: Any, Q: np.ndarray, reports: list[Any], head: dict[str, Any],
                          elapsed_ms: float) -> dict[str, Any]:
    """The final net (limits, per-frame clearance: nothing leaves unchecked) and the
    diagnostics built from the reports, after the entries of ``head``."""
    if not problem.model.within_limits(Q):
        raise VerificationError("optimised motion left the joint limits (solver bug)")
    clearances = np.array([r.min_clearance_m for r in reports])
    if np.any(clearances < 0) or not np.all(np.isfinite(clearances)):
        bad = np.flatnonzero(~(clearances >= 0))
        raise VerificationError(f"optimised motion collides (or is unchecked) at frames {bad[:10]}")
    statuses: dict[str, int] = {}
    for r in reports:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    return {
        **head,
        "status_counts": statuses,
        "fallbacks": [{"frame": k, "reason": r.reason} for k, r in enumerate(reports) if r.status == "fallback"],
        "min_clearance_m": float(np.min(clearances)),
        "time_ms": elapsed_ms,
        "ms_per_frame": elapsed_ms / problem.N,
        "frames": [r.as_dict() for r in reports],
    }


def retarget_optimised(
    robot: Robot,
    demo: Demonstration,
    *,
    mode: str = "trajectory",
    mirror: bool = False,
    weights: dict[str, float] | Any = None,
    model: Any = None,
    collision: Any = None,
    options: dict[str, Any] | Any = None,
    initial_guess: Any = None,
    extra_terms: Any = (),
    neutral_head: str | float | None = None,
) -> JointPath:
    """Collision-free robot motion whose link directions follow the demonstration.

    Args:
        robot: the robot to map onto (its model, collision model, home and limits).
        demo: a cleaned demonstration (any frame; expressed in its torso frame here).
        mode: ``"trajectory"`` or ``"streaming"``.
        mirror: reflect the performer first (robot's left arm follows their right).
        weights: cost weights overriding :class:`~.costs.Weights` (mapping or instance).
        model: a ``solvers.robot_model.RobotModel`` overriding ``robot.model`` (tests' variants).
        collision: a ``solvers.collision.CollisionModel`` overriding ``robot``'s (default: for ``model``).
        options: solver options (a flat mapping of names of :class:`~.problem.StreamingOptions`
            and :class:`~.problem.TrajectoryOptions`, or an :class:`~.problem.Options`).
        initial_guess: optional hook ``(problem, frames) -> (n, nq)`` starting configurations
            (rad, model joint order) replacing ``options["initial"]``
            (:meth:`~.problem.Problem.initial_guess`).
        extra_terms: further cost terms (:class:`~.costs.FrameTerm` objects) on every frame.
        neutral_head: ``"auto"`` (default; off for key-pose sets), ``"off"`` or the performer's
            neutral head lean in degrees (:mod:`retarget.skeleton.neutral_head`).

    Returns:
        A :class:`JointPath` (radians, QT_JOINT_NAMES order, ``method="optimised"``), every
        frame inside the limits and clear of self-collision, with per-frame diagnostics.

    Raises:
        InputError: an empty demonstration.
        UnknownNameError: unknown mode, weight or option name.
        VerificationError: only if the safety net itself is broken (never expected).
    """
    from retarget.mapping.optimised.costs import Weights
    from retarget.mapping.optimised.problem import Options, Problem, robot_parts
    from retarget.mapping.links import ALL_LINKS, human_directions, prepare
    from retarget.mapping.arm_seed import optimiser_start, seed_collisions

    if mode not in MODES:
        raise UnknownNameError("optimised mode", mode, MODES)
    if demo.n_frames == 0:
        raise InputError("demonstration has zero frames", file=demo.source or None)
    model, collision, q_home, limits = robot_parts(robot, model, collision)
    w = Weights.from_mapping(weights)
    opt = Options.from_mapping(options)
    t0 = time.perf_counter()
    torso = prepare(demo, mirror=mirror)
    from retarget.skeleton.neutral_head import apply_neutral_head

    if neutral_head is None:
        neutral_head = "off" if demo.kind == "key_poses" else "auto"
    hp = list(model.joint_names).index("HeadPitch")
    torso, head_neutral = apply_neutral_head(torso, neutral_head, head_range_deg=(
        float(np.degrees(model.lower[hp])), float(np.degrees(model.upper[hp]))))
    # the performer's link directions, for the seed's arms and the problem's costs and step bounds
    directions = human_directions(torso, ALL_LINKS)
    # start and pull target: each arm's global per-frame optimum, chosen continuously
    q_start, seed = optimiser_start(torso, model, directions=directions)
    if opt.initial == "linear":  # the paper's mapping as start and pull target (as before the seed)
        q_start = _linear_guess(robot, torso, model)
    problem = Problem(torso, model=model, collision=collision, weights=w, options=opt,
                      q_linear=q_start, q_home=q_home, limits=limits,
                      initial_guess=initial_guess, extra_terms=extra_terms, directions=directions)
    independent = demo.kind == "key_poses"
    Q, reports, summary = _solve(problem, mode, independent)
    start_collisions = summary.pop("start_collision_frames", None)  # of q_start, if the solver saw them
    if start_collisions is None:
        start_collisions = seed_collisions(problem.checker, q_start)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    diagnostics = _verified_diagnostics(problem, Q, reports, {
        "mode": mode,
        "mirrored": bool(mirror),
        "weights": {k: getattr(w, k) for k in w.__dataclass_fields__},
        "options": opt.as_dict(),
        **summary,
    }, elapsed_ms)
    diagnostics["neutral_head"] = head_neutral.as_dict()
    # where even the best reachable arm pose violates a collision margin: there the
    # margins, not the mapping, cost accuracy
    diagnostics["best_pose"] = seed.diagnostics()
    diagnostics["best_pose_collision_frames"] = [int(k) for k in start_collisions]
    path = JointPath(joint_names=tuple(model.joint_names), times=torso.times, positions=Q,
                     method="optimised", diagnostics=diagnostics, source=demo.source, labels=demo.labels)
    return path.reordered(QT_JOINT_NAMES)
