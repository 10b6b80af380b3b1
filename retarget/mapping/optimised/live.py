"""Live use of the optimised mapping: one skeleton frame in, one safe robot pose out.

:class:`LiveRetargeter` is the streaming mode of :func:`~retarget.mapping.optimised.
retarget_optimised` fed one frame at a time: the same :class:`~.streaming.StreamingSolver`
(warm-started from the previous output, previous-frame smoothing, per-step velocity
bounds from the servo limits × the time since the previous step, collision rows, the exact
check of the pose and of the joint-space segment from the previous pose, and the safe
fallback). Only the per-frame cost targets change between steps (:meth:`Problem.
set_demonstration`); the kinematics, collision checker and QP are built once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.skeleton.demonstration import Demonstration


@dataclass(frozen=True)
class LiveStep:
    """One live output.

    Attributes:
        q: ``(8,)`` joint positions, radians, QT_JOINT_NAMES order; inside the limits and
            clear of self-collision, as is the straight joint-space move from the previous q.
        status: ``solved``, ``max_iterations`` (budget spent, output still verified),
            ``qp_failed`` or ``fallback`` (held at the nearest safe pose toward the solution).
        sqp_iterations: SQP iterations spent on this frame.
        min_clearance_m: exact smallest clearance (distance − margin) of ``q``, metres.
        active_pairs: collision pairs that got distance rows ("a|b").
        solve_ms: wall time of the step, milliseconds.
        lag_ms: how far the output is behind the performer because of the velocity bound: the
            time the servos need, at their velocity limits, to cover what is left to this
            frame's best reachable pose (0 where the bound did not bind), milliseconds.
    """

    q: np.ndarray
    status: str
    sqp_iterations: int
    min_clearance_m: float
    active_pairs: tuple[str, ...]
    solve_ms: float
    lag_ms: float = 0.0


def one_frame_demonstration(positions: np.ndarray, joint_names: Sequence[str], t: float) -> Demonstration:
    """A one-frame performer-frame demonstration; non-finite joints are marked untracked.

    Raises:
        InputError: wrong shape, or a joint name count that does not match the rows.
    """
    P = np.asarray(positions, dtype=float)
    names = tuple(joint_names)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] != len(names):
        raise InputError(f"live frame must be ({len(names)}, 3) positions for joints {names}, got {P.shape}")
    if not np.isfinite(t):
        raise InputError(f"live frame time must be finite, got {t!r}")
    valid = np.isfinite(P).all(axis=1)[None]
    return Demonstration(positions=np.where(valid[..., None], P[None], 0.0), joint_names=names,
                         times=[float(t)], valid=valid, confidence=valid.astype(float), format="live")


class LiveRetargeter:
    """Stateful, warm-started optimised retargeting of a skeleton stream.

    Build with :func:`live_retargeter`. Each :meth:`step` solves one frame, starting from
    the previous output; :meth:`reset` forgets it (the next step starts from the linear
    mapping, with no velocity bound and no segment check).
    """

    def __init__(self, problem: Any, *, mirror: bool, velocity_bounds: bool,
                 neutral_head: str | float = "off") -> None:
        from retarget.mapping.optimised.streaming import StreamingSolver

        self.problem = problem
        self.mirror = bool(mirror)
        #: "off" or a given neutral head lean (deg): a live stream has no recording median
        self.neutral_head = neutral_head
        self.solver = StreamingSolver(problem, respect_velocity=velocity_bounds)
        self.solver.prepare()  # the first live frame should not pay for building it
        #: the previous frame's best reachable pose (model order): the seed continues from it
        self._seed_previous: np.ndarray | None = None
        #: the previous frame's arm link directions (ARM_LINKS order, torso frame; NaN untracked)
        self._directions_previous: np.ndarray | None = None
        self._order = [list(problem.model.joint_names).index(n) for n in QT_JOINT_NAMES]
        self._model_order = [QT_JOINT_NAMES.index(n) for n in problem.model.joint_names]

    def reset(self, q: np.ndarray | None = None, *, t: float | None = None) -> None:
        """Forget the stream; with ``q`` (QT_JOINT_NAMES order, rad) continue from that pose.

        With ``t`` (s, the time at which the robot was at ``q``) the next step is velocity
        bounded from there; without it the next step has no time reference and is only
        checked for collision along the way (as the first step of a stream).

        Raises:
            InputError: ``q`` is not 8 finite values inside the limits and clear of collision.
        """
        self.solver.t_previous = None
        self.solver._cache = None
        self._seed_previous = None
        self._directions_previous = None
        if q is None:
            self.solver.q_previous = None
            return
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (len(QT_JOINT_NAMES),) or not np.all(np.isfinite(q)):
            raise InputError(f"reset pose must be {len(QT_JOINT_NAMES)} finite angles ({QT_JOINT_NAMES})")
        qm = q[self._model_order]
        p = self.problem
        if np.any(qm < p.lower - 1e-9) or np.any(qm > p.upper + 1e-9):
            raise InputError("reset pose is outside the joint limits")
        if p.checker.clearance(qm) < 0.0:
            raise InputError("reset pose is in self-collision")
        self.solver.q_previous = np.clip(qm, p.lower, p.upper)
        self._seed_previous = self.solver.q_previous.copy()
        if t is not None:
            if not np.isfinite(t):
                raise InputError(f"reset time must be finite, got {t!r}")
            self.solver.t_previous = float(t)

    def step(self, positions: np.ndarray, joint_names: tuple[str, ...], t: float) -> LiveStep:
        """Retarget one skeleton frame.

        Args:
            positions: ``(J, 3)`` joint positions, performer (sensor) frame, metres; NaN rows
                are untracked joints.
            joint_names: the ``J`` canonical joint names.
            t: the frame's time, seconds (the velocity bound uses the time since the previous
                step; a non-increasing time counts as one 30 Hz frame).

        Raises:
            InputError: malformed frame, or joints needed for the torso frame missing.
        """
        from retarget.mapping.links import prepare
        from retarget.mapping.arm_seed import optimiser_start

        t0 = time.perf_counter()
        p = self.problem
        from retarget.skeleton.neutral_head import apply_neutral_head

        torso = prepare(one_frame_demonstration(positions, joint_names, t), mirror=self.mirror)
        hp = list(p.model.joint_names).index("HeadPitch")
        torso, _neutral = apply_neutral_head(torso, self.neutral_head, head_range_deg=(
            float(np.degrees(p.lower[hp])), float(np.degrees(p.upper[hp]))))
        # the frame's best reachable arm pose, continuous with the previous output (as offline)
        prev_t = self.solver.t_previous
        from retarget.mapping.links import ALL_LINKS, human_directions

        directions = human_directions(torso, ALL_LINKS)  # the seed's arms and the frame costs
        q_start, seed = optimiser_start(torso, p.model, previous=self._seed_previous,
                                         previous_dt_s=math.nan if prev_t is None else float(t) - prev_t,
                                         previous_directions=self._directions_previous, directions=directions)
        self._seed_previous = q_start[0].copy()
        self._directions_previous = seed.directions[0]  # the seed's step bound follows the links' turn
        p.set_demonstration(torso, q_start, directions)
        q_before = self.solver.q_previous
        q, report = self.solver.step(0, guess=q_start[0])
        lag_ms = self._lag_ms(q_before, q, q_start[0], prev_t, float(t))
        if not (np.all(q >= p.lower) and np.all(q <= p.upper)) or not report.min_clearance_m >= 0.0:
            raise VerificationError("live optimised pose left the limits or collides (solver bug)")
        return LiveStep(q=q[self._order].copy(), status=report.status, sqp_iterations=report.iterations,
                        min_clearance_m=float(report.min_clearance_m),
                        active_pairs=tuple(report.active_pairs), solve_ms=(time.perf_counter() - t0) * 1e3,
                        lag_ms=lag_ms)

    def _lag_ms(self, q_before: np.ndarray | None, q: np.ndarray, target: np.ndarray,
                t_before: float | None, t: float) -> float:
        """See :attr:`LiveStep.lag_ms` (model joint order in, milliseconds out)."""
        if q_before is None or t_before is None or not self.solver.respect_velocity:
            return 0.0
        v = self.problem.velocity
        dt = t - t_before if t > t_before else 1.0 / 30.0
        bound = np.abs(q - q_before) >= v * dt * (1.0 - 1e-6)
        if not bound.any():
            return 0.0
        return float(np.max(np.abs(target - q) / v)) * 1e3

    def __call__(self, positions: np.ndarray, joint_names: Sequence[str], t: float) -> np.ndarray:
        """``retarget.backends.ros`` StreamingRetargeter protocol: the pose only."""
        return self.step(positions, tuple(joint_names), t).q


def live_retargeter(robot: Robot, *, model: Any = None, collision: Any = None, weights: dict[str, float] | Any = None,
                    options: dict[str, Any] | Any = None, velocity_bounds: bool = True,
                    mirror: bool = False, neutral_head: str | float = "off") -> LiveRetargeter:
    """A :class:`LiveRetargeter` (streaming mode, collision constraints on).

    Args:
        robot: the robot to map onto (its model, collision model, home and limits).
        model / collision: overrides of ``robot``'s models (tests' variants).
        weights / options: as for :func:`~retarget.mapping.optimised.retarget_optimised`.
        velocity_bounds: bound each step by the servo velocity limits × time since the
            previous step.
        mirror: reflect the performer (robot's left arm follows their right).
        neutral_head: ``"off"`` or the performer's neutral head lean in degrees
            (:mod:`retarget.skeleton.neutral_head`; ``"auto"`` needs a recording).
    """
    from retarget.mapping.optimised.costs import Weights
    from retarget.mapping.optimised.problem import Options, Problem, robot_parts

    model, collision, q_home, limits = robot_parts(robot, model, collision)
    w = Weights.from_mapping(weights)
    opt = Options.from_mapping(options)
    # a placeholder frame until the first step: the robot at home, seen as a skeleton
    from retarget.mapping.optimised.synthetic import demonstration_from_robot
    from retarget.mapping.links import prepare

    seed = prepare(demonstration_from_robot(model, q_home[None]))
    problem = Problem(seed, model=model, collision=collision, weights=w, options=opt,
                      q_linear=q_home[None], q_home=q_home, limits=limits)
    return LiveRetargeter(problem, mirror=mirror, velocity_bounds=velocity_bounds, neutral_head=neutral_head)
