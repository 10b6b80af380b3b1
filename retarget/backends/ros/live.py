"""Live teaching: ``/qt_nuitrack_app/skeletons`` in, safe joint commands out; and recording.

:class:`LiveSession` converts each ``qt_nuitrack_app/Skeletons`` message to
the performer frame (metres), retargets it in streaming mode and commands the
robot through :class:`~retarget.backends.ros.backend.RosRobot` (limits clipped,
velocity bounded). It also keeps every frame it saw, so the same session can
save the demonstration (``retarget record``).

Retargeting runs frame by frame (:data:`LIVE_METHODS`): by default the paper's
linear mapping, or the optimised QP mapping, or a closed-form inverse of
QTrobot's arm kinematics (the known-answer reference of the tests) — always
behind a :class:`CollisionFilter` that checks each pose and the step to it,
with the robot backend bounding joint speed. Before retargeting, the skeleton
positions pass a causal One Euro filter
(:class:`retarget.skeleton.filters.OneEuroFilter`) that removes the tracker's
jitter; the recorded demonstration keeps the raw positions.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from retarget.errors import InputError, UnknownNameError
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.execution.tracking import StopMotion
from retarget.backends.ros.limits import CommandLimits
from retarget.backends.ros.safety import Watchdog, WatchdogConfig
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.filters import OneEuroFilter, OneEuroParams
from retarget.mapping.linear import retarget_linear
from retarget.mapping.optimised import live_retargeter
from retarget.mapping.optimised.live import one_frame_demonstration
from retarget.skeleton.body_frame import torso_rotation
from retarget.skeleton.readers import load, save_canonical
from retarget.backends.ros.messages import SKELETONS_TOPIC, nuitrack_msgs, skeleton_frames

#: Joints the live path needs in every frame.
LIVE_JOINTS: tuple[str, ...] = (
    "head", "neck", "collar", "torso", "pelvis",
    "right_shoulder", "right_elbow", "right_wrist", "right_hand",
    "left_shoulder", "left_elbow", "left_wrist", "left_hand",
)  # fmt: skip
REQUIRED: tuple[str, ...] = ("right_shoulder", "right_elbow", "left_shoulder", "left_elbow")


class StreamingRetargeter(Protocol):
    """One frame in, one configuration out (called in time order)."""

    def __call__(self, positions: np.ndarray, joint_names: Sequence[str], t: float) -> np.ndarray:
        """``positions`` ``(joints, 3)`` performer-frame metres (NaN = missing) -> radians, QT_JOINT_NAMES order."""
        ...


# ------------------------------------------------------------ analytic arms
def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return None if not np.isfinite(n) or n < 1e-9 else v / n


def arm_angles(upper: np.ndarray, fore: np.ndarray, side: str, previous_pitch: float = 0.0) -> tuple[float, float, float]:
    """(ShoulderPitch, ShoulderRoll, ElbowRoll) in radians from unit arm directions in the torso frame.

    Inverts QTrobot's FK: the left upper arm points along
    ``(-sin r cos p, cos r, sin r sin p)``; the right arm along ``(-sin r cos p, -cos r, -sin r sin p)``.
    The roll ≤ 0 branch is taken (the joint range is [-75°, 7°]). With the arm
    lateral (roll ≈ 0) pitch is undefined and ``previous_pitch`` is kept.
    """
    ux, uy, uz = upper
    if side == "right":
        uy, uz = -uy, -uz
    roll = -float(np.arccos(np.clip(uy, -1.0, 1.0)))
    pitch = float(np.arctan2(-uz, ux)) if np.hypot(ux, uz) > 1e-6 else previous_pitch
    elbow = -float(np.arccos(np.clip(np.dot(upper, fore), -1.0, 1.0)))
    return pitch, roll, elbow


class AnalyticArmRetargeter:
    """Closed-form streaming retargeting (arms by direction, head pitch by the neck-head line).

    Args:
        limits: the result is clipped to these (radians, e.g. ``robot.limits``).
    """

    def __init__(self, limits: CommandLimits) -> None:
        self.limits = limits
        self._prev = np.zeros(len(QT_JOINT_NAMES))

    def __call__(self, positions: np.ndarray, joint_names: Sequence[str], t: float) -> np.ndarray:
        demo = live_frame(positions, joint_names, t)
        pos = {n: p for n, p, ok in zip(demo.joint_names, demo.positions[0], demo.valid[0]) if ok}
        R = torso_rotation(demo)[0]
        q = self._prev.copy()
        idx = {n: i for i, n in enumerate(QT_JOINT_NAMES)}
        for side, prefix in (("right", "Right"), ("left", "Left")):
            end = next((pos[f"{side}_{n}"] for n in ("wrist", "hand") if f"{side}_{n}" in pos), None)
            upper = _unit(R.T @ (pos[f"{side}_elbow"] - pos[f"{side}_shoulder"]))
            fore = None if end is None else _unit(R.T @ (end - pos[f"{side}_elbow"]))
            if upper is None:
                continue
            if fore is None:
                fore = upper
            p, r, e = arm_angles(upper, fore, side, self._prev[idx[f"{prefix}ShoulderPitch"]])
            q[idx[f"{prefix}ShoulderPitch"]], q[idx[f"{prefix}ShoulderRoll"]], q[idx[f"{prefix}ElbowRoll"]] = p, r, e
        if "head" in pos and "neck" in pos:
            h = _unit(R.T @ (pos["head"] - pos["neck"]))
            if h is not None:
                q[idx["HeadPitch"]] = float(np.arctan2(h[0], h[2]))  # leaning forward = look down = +pitch
        q[idx["HeadYaw"]] = 0.0  # Nuitrack reports no head orientation
        q = self.limits.clip(q)
        self._prev = q
        return q


class CollisionFilter:
    """Keeps every streamed configuration, and the joint-space step to it, clear of self-collision.

    Wraps a retargeter. The step from the previous output to the new target is
    walked in joint-space increments of at most ``step_rad``; at the first
    sample with clearance < 0 the output stops at the last clear sample (refined
    by a few bisections), so the robot slides along, never into, the body.
    If the previous pose itself collides (e.g. the robot was started there), a
    clear target is accepted directly, so the filter can get out.

    Args:
        inner: the retargeter whose outputs are filtered.
        collision: ``solvers.collision.CollisionModel`` (the robot's ``robot.collision_model``);
            only its ``min_clearance(q)`` is used.
        step_rad: largest joint-space spacing of the checks along a step.
        refinements: bisections between the last clear and the first colliding sample.
        max_speed: rad/s per joint (e.g. the velocity limits); if given, each step is first
            shortened (all joints by one factor) to what the robot can move in the time since
            the previous frame (at least ``min_dt``). The robot's guard would shorten it anyway;
            shortening here keeps the walk short while the robot lags a fast performer.
        min_dt: seconds; the smallest frame interval assumed for ``max_speed``.
    """

    def __init__(self, inner: StreamingRetargeter, collision: Any, *, step_rad: float = 0.02,
                 refinements: int = 4, max_speed: np.ndarray | None = None, min_dt: float = 1.0 / 30.0) -> None:
        self.inner = inner
        self.collision = collision
        self.step_rad = step_rad
        self.refinements = refinements
        self.max_speed = None if max_speed is None else np.asarray(max_speed, dtype=float)
        self.min_dt = min_dt
        self.previous: np.ndarray | None = None
        self._t: float | None = None
        self.filtered = 0
        self.checks = 0

    def clearance(self, q: np.ndarray) -> float:
        self.checks += 1
        c = self.collision.min_clearance(np.asarray(q, dtype=float))
        return float(c[0] if isinstance(c, tuple) else c)

    def reset(self, q: np.ndarray | None) -> None:
        """Start from ``q`` (e.g. the measured pose); a stateful inner retargeter starts there too.

        An inner retargeter that refuses ``q`` (e.g. a pose in collision) is reset
        without a pose instead.
        """
        self.previous = None if q is None else np.asarray(q, dtype=float)
        self._t = None
        inner_reset = getattr(self.inner, "reset", None)
        if inner_reset is not None:
            try:
                inner_reset(self.previous)
            except InputError:
                inner_reset(None)

    def commanded(self, q: np.ndarray) -> None:
        """The pose actually sent (after the robot's guard): the next step is walked from it.

        The guard may shorten a step; walking from what was sent keeps every sent
        pose on a segment this filter checked.
        """
        self.previous = np.asarray(q, dtype=float).copy()

    def safe_step(self, q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, bool]:
        """The furthest clear point of ``q0 -> q1`` reached without crossing a collision; True if it is ``q1``."""
        d = q1 - q0
        n = max(1, int(np.ceil(np.max(np.abs(d)) / self.step_rad)))
        lo = 0.0
        for k in range(1, n + 1):
            f = k / n
            if self.clearance(q0 + f * d) < 0.0:
                hi = f
                for _ in range(self.refinements):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if self.clearance(q0 + mid * d) >= 0.0 else (lo, mid)
                return q0 + lo * d, False
            lo = f
        return q1, True

    def __call__(self, positions: np.ndarray, joint_names: Sequence[str], t: float) -> np.ndarray:
        q = np.asarray(self.inner(positions, joint_names, t), dtype=float)
        if self.max_speed is not None and self.previous is not None:
            dt = self.min_dt if self._t is None else max(float(t) - self._t, self.min_dt)
            d = q - self.previous
            scale = float(np.min(np.where(np.abs(d) > self.max_speed * dt,
                                          self.max_speed * dt / np.maximum(np.abs(d), 1e-300), 1.0)))
            q = self.previous + scale * d if scale < 1.0 else q
        self._t = float(t)
        if self.previous is None or self.clearance(self.previous) < 0.0:
            if self.clearance(q) < 0.0:
                raise InputError("streamed pose collides and there is no safe pose to fall back to")
        else:
            q, whole = self.safe_step(self.previous, q)
            self.filtered += not whole
        self.previous = q
        return q


def live_frame(positions: np.ndarray, joint_names: Sequence[str], t: float = 0.0) -> Demonstration:
    """One live frame as a Demonstration (:func:`retarget.mapping.optimised.live.one_frame_demonstration`),
    refused with one line when a joint of :data:`REQUIRED` is missing."""
    demo = one_frame_demonstration(positions, joint_names, t)
    for name in REQUIRED:
        if name not in demo.joint_names or not demo.valid[0, demo.joint_names.index(name)]:
            raise InputError("joint missing from the skeleton", joint=name)
    return demo


class LinearFrameRetargeter:
    """The paper's linear mapping (:func:`retarget.mapping.linear.retarget_linear`) on each frame.

    Deterministic per frame (no state, no local minima); outputs are clipped to
    the joint limits. Collisions are the job of the :class:`CollisionFilter` around it.
    """

    def __init__(self, robot: Robot, preset: str | None = None, mirror: bool = False,
                 neutral_head: str | float | None = None) -> None:
        self.robot = robot
        self.options: dict[str, Any] = {"mirror": mirror}
        if preset is not None:
            self.options["preset"] = preset
        if neutral_head is not None:  # "off" or a lean in degrees (retarget.skeleton.neutral_head)
            self.options["neutral_head"] = neutral_head

    def __call__(self, positions: np.ndarray, joint_names: Sequence[str], t: float) -> np.ndarray:
        path = retarget_linear(self.robot, live_frame(positions, joint_names, t), **self.options)
        return path.reordered(QT_JOINT_NAMES).positions[0]


#: ``retarget live --method``: name -> factory of the inner (unfiltered) retargeter.
LIVE_METHODS: dict[str, str] = {
    "linear": "the paper's linear mapping, frame by frame",
    "optimised": "the optimised QP mapping, live: warm-started, velocity-bounded, collision-constrained "
                 "(retarget.mapping.optimised.live_retargeter)",
    "analytic": "closed-form inverse of QTrobot's arm kinematics (no dependencies)",
}


def make_retargeter(robot: Robot, method: str = "linear", limits: CommandLimits | None = None, *,
                    collision: bool = True, neutral_head: str | float | None = None) -> tuple[StreamingRetargeter, str]:
    """A streaming retargeter by name (see :data:`LIVE_METHODS`) for ``robot``, wrapped in a
    :class:`CollisionFilter` on its collision model whose steps are bounded by the velocity
    limits of ``limits`` (default: the robot's).

    ``neutral_head`` (linear and optimised): ``"off"`` or the performer's neck->head lean when
    looking ahead, degrees (:mod:`retarget.skeleton.neutral_head`); None: the method's default.
    """
    if neutral_head is not None and method == "analytic":
        raise InputError("--neutral-head applies to the linear and optimised live methods, not analytic")
    inner: StreamingRetargeter
    limits = robot.limits if limits is None else limits
    if method == "linear":
        inner, name = LinearFrameRetargeter(robot, neutral_head=neutral_head), "linear (per frame)"
    elif method == "optimised":
        # stateful, warm-started; velocity bounds and collision constraints on
        inner = live_retargeter(robot, velocity_bounds=True,
                                **({} if neutral_head is None else {"neutral_head": neutral_head}))
        name = "optimised (live)"
    elif method == "analytic":
        inner, name = AnalyticArmRetargeter(limits), "analytic"
    else:
        raise UnknownNameError("live method", method, LIVE_METHODS)
    if collision:
        return CollisionFilter(inner, robot.collision_model, max_speed=limits.velocity), f"{name} + collision filter"
    return inner, name


def default_retargeter(robot: Robot, limits: CommandLimits | None = None, *,
                       collision: bool = True) -> tuple[StreamingRetargeter, str]:
    """:func:`make_retargeter` with the default method (``"linear"``)."""
    return make_retargeter(robot, "linear", limits, collision=collision)


# ------------------------------------------------------- demonstration files
def save_demonstration(demo: Demonstration, path: str | Path) -> Path:
    """Save a recorded demonstration in the canonical ``.skel.json`` format (lossless, atomic)."""
    return save_canonical(demo, path)


def load_demonstration(path: str | Path) -> Demonstration:
    """Read a demonstration in any format the skeleton readers know (canonical included)."""
    return load(path)


# ------------------------------------------------------------------ session
@dataclass
class LiveStats:
    """Counters and latencies (seconds, message receive -> command published); ``stopped``:
    why the watchdog stopped the commands (None: it did not)."""

    messages: int = 0
    commanded: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    latency_s: list[float] = field(default_factory=list)
    stopped: str | None = None

    def skip(self, reason: str) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1


class LiveSession:
    """Subscribes to the skeletons; imitates (if a robot is given) and records.

    Args:
        robot: a :class:`~retarget.backends.ros.backend.RosRobot` (or any ``command(q)``), or None to only record.
        chosen: the chosen :class:`retarget.robot.Robot` (its limits, models for the retargeter).
        limits: command limits overriding the chosen robot's (default: ``robot.limits`` of a
            RosRobot, else ``chosen.limits``).
        retargeter: streaming retargeter (default: :func:`make_retargeter` of ``method``).
        method: see :data:`LIVE_METHODS` (used when ``retargeter`` is None).
        person: Nuitrack person id to follow (None: the lowest id in each message).
        on_command: called with ``(t, q_sent)`` after each command (tests, plots).
        smoothing: parameters of the One Euro filter applied to the skeleton positions
            before retargeting, on the receive times (default :class:`OneEuroParams`);
            None retargets the raw positions. Recording always keeps the raw positions.
        neutral_head: see :func:`make_retargeter` (used when ``retargeter`` is None).
        watchdog: bounds of the :class:`~retarget.backends.ros.safety.Watchdog` checked before every
            command, as ``retarget play`` does (stale joint states, a reading outside the limits,
            tracking error against the previous command); on a stop no further command is sent
            (the robot keeps the last one) and ``stats.stopped`` says why. None: unwatched.
    """

    def __init__(
        self,
        robot: Any | None = None,
        *,
        chosen: Robot | None = None,
        retargeter: StreamingRetargeter | None = None,
        method: str = "linear",
        person: int | None = None,
        on_command: Callable[[float, np.ndarray], None] | None = None,
        limits: CommandLimits | None = None,
        smoothing: OneEuroParams | None = OneEuroParams(),
        neutral_head: str | float | None = None,
        watchdog: WatchdogConfig | None = WatchdogConfig(),
    ) -> None:

        from retarget.backends.ros.env import init_node

        self.rospy = rospy = init_node("retarget_live")
        self.robot = robot
        if limits is None:  # the chosen robot's, else a RosRobot's own (the chosen robot's command limits)
            limits = chosen.limits if chosen is not None else getattr(robot, "limits", None)
        if robot is not None and limits is None:
            raise ValueError("LiveSession needs the chosen robot (chosen=) or its limits (limits=)")
        self.limits = limits  # None only when recording (no robot)
        if retargeter is None:
            if robot is not None and chosen is None:
                raise ValueError("LiveSession needs the chosen robot (chosen=) to build its retargeter")
            retargeter, self.method = (make_retargeter(chosen, method, self.limits, neutral_head=neutral_head)
                                       if robot is not None else (None, "none"))
        else:
            self.method = type(retargeter).__name__
        self.retargeter = retargeter
        if robot is not None and hasattr(retargeter, "reset") and hasattr(robot, "read"):
            retargeter.reset(self.limits.clip(robot.read()))  # the first step starts from where the robot is
        self.person = person
        self.smoother = None if smoothing is None else OneEuroFilter(smoothing)
        self.on_command = on_command
        self.stats = LiveStats()
        can_watch = robot is not None and hasattr(robot, "read")
        mode = getattr(robot, "motor_mode", None)  # measured at connect: the staleness bound follows the state rate
        if watchdog is not None and mode is not None:
            watchdog = mode.watchdog(watchdog)
        self.watchdog = Watchdog(watchdog, self.limits, ()) if watchdog is not None and can_watch else None
        #: ``(t, command)`` sent within the watchdog's state age, and the last one before (see _watched)
        self._recent: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self._lock = threading.Lock()
        self._t0: float | None = None
        self.times: list[float] = []
        self.frames: list[np.ndarray] = []
        self.confidences: list[np.ndarray] = []
        self.commands: list[np.ndarray] = []
        self.command_frames: list[int] = []  # index into frames of the frame each command came from
        # Imitating: only the newest frame matters (queue 1 drops stale ones). Recording: keep all.
        queue = 1 if robot is not None else 1000
        self._sub = rospy.Subscriber(SKELETONS_TOPIC, nuitrack_msgs().Skeletons, self._on_skeletons, queue_size=queue)

    def _on_skeletons(self, msg: Any) -> None:

        received = time.monotonic()
        with self._lock:
            self.stats.messages += 1
            try:
                people = skeleton_frames(msg, LIVE_JOINTS)
            except InputError:
                self.stats.skip("malformed")
                return
            if self.person is not None:
                people = [p for p in people if p.person_id == self.person]
            if not people:
                self.stats.skip("nobody")
                return
            frame = min(people, key=lambda p: p.person_id)
            positions = np.where(frame.valid[:, None], frame.positions, np.nan)
            if self._t0 is None:
                self._t0 = received
            t = received - self._t0
            self.times.append(t)
            self.frames.append(positions)
            self.confidences.append(frame.confidence)
            if self.robot is None:
                return
            if self.stats.stopped is not None:
                self.stats.skip("stopped")
                return
            if self.smoother is not None:
                positions = self.smoother(positions, t)
            try:
                q = self.retargeter(positions, LIVE_JOINTS, t)
            except InputError:
                self.stats.skip("missing_joints")
                return
            if not self._watched(t):
                return
            gate = getattr(self.robot, "gate", None)
            if gate is not None and getattr(self.robot, "max_velocity_scale", None) is None:
                # a robot that does not shape for live itself (RosRobot(max_velocity_scale=...) does):
                # shape onto what the gate passes - the velocity limits from the last command sent,
                # and a clear move (the collision filter checks its walk at 0.02 rad, the gate at
                # 5 ms / 0.1 deg: a move that grazes a margin between its samples is shortened or skipped)
                if gate.last_sent is None:
                    gate.arm()  # a new motion (nothing sent since the robot's own controller moved it)
                q = gate.fit(q, 1.0)
                q = None if q is None else gate.fit_clear(q)
                if q is None:
                    self.stats.skip("unclear_move")
                    return
            try:
                sent = self.robot.command(q)
            except StopMotion as exc:  # the gate refused it: the motion stops, the robot holds
                self.stats.stopped = str(exc)
                return
            if sent is None:
                self.stats.skip("refused")
                return
            self.stats.latency_s.append(time.monotonic() - received)
            if hasattr(self.retargeter, "commanded"):
                self.retargeter.commanded(sent)
            self.stats.commanded += 1
            self.commands.append(np.asarray(sent, dtype=float))
            self._recent.append((t, self.commands[-1]))
            self.command_frames.append(len(self.frames) - 1)
            if self.on_command is not None:
                self.on_command(t, np.asarray(sent))

    def _watched(self, t: float) -> bool:
        """The watchdog's checks on the newest joint state before a command at ``t`` (s); False: stopped.

        The robot is tracked against the commands of the last ``max_state_age_s`` (and the one
        it was heading for when they began): a state that old is accepted, so it may show the
        robot still at any of them."""
        if self.watchdog is None:
            return True
        window_start = t - self.watchdog.config.max_state_age_s
        while len(self._recent) > 1 and self._recent[1][0] <= window_start:
            self._recent.popleft()
        age_of = getattr(self.robot, "state_age_s", None)
        commands = [q for _, q in self._recent]
        try:
            self.watchdog.check(np.asarray(self.robot.read(), dtype=float), float(age_of()) if age_of else 0.0,
                                commands[-1] if commands else None, np.asarray(commands[:-1]))
        except StopMotion as exc:
            self.stats.stopped = str(exc)
            return False
        return True

    def demonstration(self) -> Demonstration:
        """Every frame seen so far as a performer-frame :class:`Demonstration`.

        Raises:
            InputError: no frame was received.
        """
        with self._lock:
            if not self.frames:
                raise InputError(f"no skeleton received on /qt_nuitrack_app/skeletons ({self.stats.messages} messages)")
            pos = np.asarray(self.frames)
            valid = np.isfinite(pos).all(axis=2)
            return Demonstration(
                positions=pos, joint_names=LIVE_JOINTS, times=np.asarray(self.times), valid=valid,
                confidence=np.asarray(self.confidences), source="ros:/qt_nuitrack_app/skeletons",
                format="qt_nuitrack_app", frame="performer",
                metadata={"units_on_wire": "mm, Nuitrack sensor frame", "messages": self.stats.messages},
            )

    def close(self) -> None:
        self._sub.unregister()
