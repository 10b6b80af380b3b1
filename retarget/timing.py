"""Timing of robot motions: JointPath in, timed JointPath out (see :mod:`solvers.timing`).

A timed motion on disk is its dense samples at a uniform step (5 ms by
default, ``diagnostics["timing"]["dt"]``) plus the limits it was timed under
(``velocity_limits``, ``acceleration_limits``, rad/s and rad/s^2 in
``joint_names`` order). Velocities are the first divided differences of the
samples and accelerations twice the second divided differences, so
:func:`verify_motion` reproduces from the file exactly the numbers that
:func:`time_motion` reported.

Transitions: :func:`transition` is a timed move, at rest at both ends, between
two poses; :func:`with_transitions` brackets a motion with a move from a start
pose (home, or the robot's current pose) to its first frame and back home.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.errors import InputError, RetargetError, VerificationError
from retarget.motion import JointPath
from retarget.robot import QT_JOINT_NAMES

#: How the stored samples are to be read back (recorded in every timed motion).
INTERPOLATION_RULE = (
    "uniform samples; position linear between samples; velocity = first divided "
    "difference; acceleration = 2 x second divided difference"
)

#: SRDF home pose (QTROBOT_FACTS.md §1), used only when retarget.robot has no home_pose().
_SRDF_HOME = {
    "HeadYaw": 0.0, "HeadPitch": 0.0,
    "RightShoulderPitch": -1.57, "RightShoulderRoll": -0.9599, "RightElbowRoll": -0.6108,
    "LeftShoulderPitch": 1.57, "LeftShoulderRoll": -0.9599, "LeftElbowRoll": -0.6108,
}


@dataclass(frozen=True)
class Limits:
    """Per-joint limits in ``names`` order: positions rad, velocity rad/s, acceleration rad/s^2."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def reordered(self, names: Sequence[str]) -> "Limits":
        try:
            idx = [self.names.index(n) for n in names]
        except ValueError as exc:
            raise VerificationError(f"limits lack a joint ({exc}); have: {', '.join(self.names)}") from None
        return Limits(tuple(names), self.lower[idx], self.upper[idx], self.velocity[idx], self.acceleration[idx])


def robot_limits(variant: str = "v1") -> Limits:
    """Servo limits of a robot variant (from ``retarget.robot.load_limits``)."""
    import retarget.robot as robot

    loader = getattr(robot, "load_limits", None)
    if loader is None:
        raise RetargetError("robot limits are not available (retarget.robot.load_limits missing)")
    lim = loader(variant)
    return Limits(tuple(lim.names), np.asarray(lim.lower, float), np.asarray(lim.upper, float),
                  np.asarray(lim.velocity, float), np.asarray(lim.acceleration, float))


def home(joint_names: Sequence[str] = QT_JOINT_NAMES) -> np.ndarray:
    """The home pose (arms down), radians, in ``joint_names`` order."""
    import retarget.robot as robot

    if hasattr(robot, "home_pose"):
        q = dict(zip(QT_JOINT_NAMES, np.asarray(robot.home_pose(), dtype=float)))
    else:
        q = dict(_SRDF_HOME)
    return np.array([q[n] for n in joint_names])


def _variant(robot_name: str) -> str:
    return robot_name.split("-")[-1] if "-" in robot_name else robot_name


def motion_limits(path: JointPath, limits: Limits | None = None) -> Limits:
    """``limits`` (default: the motion's robot variant's servo limits) in the motion's joint order."""
    lim = limits if limits is not None else robot_limits(_variant(path.robot))
    return lim.reordered(path.joint_names)


def _timed_path(path: JointPath, timed, dt: float, lim: Limits, extra: dict[str, Any]) -> JointPath:
    times, q = timed.dense(dt)
    diag = dict(path.diagnostics)
    diag["timing"] = {
        "policy": timed.policy,
        "method": timed.method,
        "report": list(timed.report),
        "check": timed.check.as_dict(),
        "dt": float(times[1] - times[0]) if times.size > 1 else dt,
        "interpolation": INTERPOLATION_RULE,
        "waypoint_times": timed.waypoint_times,
        "source_method": path.method,
        "source_duration_s": path.duration_s,
        **extra,
    }
    return JointPath(
        joint_names=path.joint_names, times=times, positions=q, method="timed",
        diagnostics=diag, source=path.source, robot=path.robot,
        velocity_limits=lim.velocity, acceleration_limits=lim.acceleration,
    )


def time_motion(
    path: JointPath,
    *,
    policy: str = "optimal",
    limits: Limits | None = None,
    dt: float = 0.005,
    smooth_sigma: float = 2.0,
) -> JointPath:
    """Time ``path`` under the servo limits; the result is verified (``diagnostics["timing"]``).

    Args:
        path: untimed (or timed) motion; for ``policy="demonstrated"`` its
            ``times`` are the human's timing.
        policy: ``"optimal"`` or ``"demonstrated"``.
        limits: per-joint limits; default: the robot variant's servo limits.
        dt: sampling step (s) of the stored samples, <= the control period.
        smooth_sigma: Gaussian smoothing (frames) before timing; recordings are noisy and
            every wiggle costs a slow-down (on ../shared data, sigma 2 makes optimal
            timings 2-4x shorter). 0 disables.
    """
    from solvers.errors import TimingError
    from solvers.timing import TimingOptions, time_parameterise

    lim = motion_limits(path, limits)
    q = np.clip(path.positions, lim.lower, lim.upper)
    extra: dict[str, Any] = {}
    clipped = int(np.count_nonzero(np.abs(q - path.positions) > 1e-12))
    if clipped:
        extra["clipped_to_position_limits"] = clipped
    try:
        timed = time_parameterise(
            q, lim.velocity, lim.acceleration, policy=policy,  # type: ignore[arg-type]
            demo_times=path.times if policy == "demonstrated" else None,
            lower=lim.lower, upper=lim.upper,
            options=TimingOptions(dt=dt, smooth_sigma=smooth_sigma),
        )
    except TimingError as exc:
        raise VerificationError(f"timing {path.source or 'motion'} failed: {exc}") from None
    if clipped:
        timed = dataclasses.replace(timed, report=timed.report + (f"clipped {clipped} values to position limits",))
    return _timed_path(path, timed, dt, lim, extra)


def verify_motion(path: JointPath, limits: Limits | None = None):
    """Re-verify a timed motion from its samples and stored limits -> :class:`solvers.timing.TimingCheck`.

    Position limits come from ``limits`` (default: the robot variant's, if available).
    """
    from solvers.timing import verify_samples

    if not path.is_timed:
        raise InputError("motion is not timed (no velocity_limits / acceleration_limits)", file=path.source or None)
    lower = upper = None
    try:
        lim = motion_limits(path, limits)
        lower, upper = lim.lower, lim.upper
    except RetargetError:
        pass
    if path.n_frames > 1 and np.any(np.diff(path.times) <= 0):
        raise InputError("timed motion has repeated sample times", file=path.source or None)
    return verify_samples(path.times, path.positions, path.velocity_limits, path.acceleration_limits, lower, upper)


def transition(
    q_from: np.ndarray,
    q_to: np.ndarray,
    *,
    joint_names: Sequence[str] = QT_JOINT_NAMES,
    limits: Limits | None = None,
    dt: float = 0.005,
    speed_fraction: float = 0.5,
    robot: str = "qtrobot-v1",
    collision_model: Any | None = None,
) -> JointPath:
    """A straight joint-space move from rest to rest, timed at ``speed_fraction`` of the limits.

    With ``collision_model`` the move is checked at every sample (see
    :func:`retarget.playback.check_playback`); a colliding move raises
    :class:`VerificationError` naming the pair.
    """
    names = tuple(joint_names)
    base = JointPath(names, np.array([0.0, 1.0]), np.vstack([q_from, q_to]), method="transition", robot=robot)
    lim = motion_limits(base, limits)
    slow = Limits(lim.names, lim.lower, lim.upper, lim.velocity * speed_fraction, lim.acceleration * speed_fraction)
    out = time_motion(base, policy="optimal", limits=slow, dt=dt, smooth_sigma=0.0)
    out = out.replace(method="transition", velocity_limits=lim.velocity, acceleration_limits=lim.acceleration)
    if collision_model is not None:
        from retarget.playback import check_playback

        report = check_playback(out, collision_model)
        if report.collision_samples:
            raise VerificationError(
                f"transition collides: first contact at t={report.first_contact_time_s:.3f} s "
                f"between {report.first_contact_pair}")
    return out


def concatenate(parts: Sequence[JointPath], *, method: str = "timed") -> JointPath:
    """Join timed motions end to start (each must start and end at rest; poses must meet)."""
    if not parts:
        raise InputError("nothing to concatenate")
    first = parts[0]
    times = [first.times - first.times[0]]
    qs = [first.positions]
    offset = float(times[0][-1])
    seams = []
    for p in parts[1:]:
        p = p.reordered(first.joint_names)
        gap = float(np.max(np.abs(p.positions[0] - qs[-1][-1])))
        if gap > 1e-6:
            raise InputError(f"motions do not meet: {gap:.3g} rad apart at the seam; add a transition")
        t = p.times[1:] - p.times[0] + offset
        if t.size:
            times.append(t)
            qs.append(p.positions[1:])
            seams.append(offset)
            offset = float(t[-1])
    vel = first.velocity_limits
    acc = first.acceleration_limits
    for p in parts[1:]:
        if p.velocity_limits is not None and vel is not None:
            vel = np.minimum(vel, p.reordered(first.joint_names).velocity_limits)
            acc = np.minimum(acc, p.reordered(first.joint_names).acceleration_limits)
    diag = {"parts": [{"source": p.source, "method": p.method, "duration_s": p.duration_s} for p in parts],
            "seams_s": seams, "timing": dict(first.diagnostics.get("timing", {}))}
    diag["timing"].pop("waypoint_times", None)
    return JointPath(first.joint_names, np.concatenate(times), np.vstack(qs), method=method, diagnostics=diag,
                     source=first.source, robot=first.robot, velocity_limits=vel, acceleration_limits=acc)


def with_transitions(
    motion: JointPath,
    *,
    start: np.ndarray | None = None,
    end: np.ndarray | None | bool = None,
    limits: Limits | None = None,
    collision_model: Any | None = None,
    speed_fraction: float = 0.5,
) -> JointPath:
    """``motion`` (timed) bracketed by a move from ``start`` (default home) to its first frame
    and from its last frame to ``end`` (default home; ``False`` for none). Verified."""
    if not motion.is_timed:
        raise InputError("time the motion before adding transitions", file=motion.source or None)
    names = motion.joint_names
    q_home = home(names)
    q_start = q_home if start is None else np.asarray(start, dtype=float)
    kw = dict(joint_names=names, limits=limits, robot=motion.robot, collision_model=collision_model,
              speed_fraction=speed_fraction, dt=float(motion.diagnostics.get("timing", {}).get("dt", 0.005)))
    parts = [transition(q_start, motion.positions[0], **kw), motion]
    if end is not False:
        q_end = q_home if end is None or end is True else np.asarray(end, dtype=float)
        parts.append(transition(motion.positions[-1], q_end, **kw))
    out = concatenate(parts, method=motion.method)
    diag = dict(out.diagnostics)
    diag["timing"] = {**dict(motion.diagnostics.get("timing", {})), "transitions": True}
    diag["timing"].pop("waypoint_times", None)
    out = out.replace(diagnostics=diag)
    check = verify_motion(out, limits)
    if not check.ok:
        raise VerificationError(f"motion with transitions fails its check: {check.as_dict()}")
    diag["timing"]["check"] = check.as_dict()
    return out.replace(diagnostics=diag)
