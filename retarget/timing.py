"""Timing of robot motions: JointPath in, timed JointPath out (see :mod:`solvers.timing`).

A timed motion on disk is its dense samples at a uniform step (5 ms by
default, ``diagnostics["timing"]["dt"]``) plus the limits it was timed under
(``velocity_limits``, ``acceleration_limits``, rad/s and rad/s^2 in
``joint_names`` order). Velocities are the first divided differences of the
samples and accelerations twice the second divided differences, so
:func:`verify_motion` reproduces from the file exactly the numbers that
:func:`time_motion` reported.

Collisions: with a collision model, :func:`time_motion` plays the timed samples
back and reduces the smoothing where smoothing alone brought a contact.

Transitions: :func:`transition` is a timed move, at rest at both ends, between
two poses (with a collision model: collision-free, through home if the straight
move is not); :func:`with_transitions` brackets a motion with a move from a start
pose (home, or the robot's current pose) to its first frame and back home.
Limits and the home pose come from :mod:`retarget.robot` (one source).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.motion import JointPath
from retarget.robot import QT_JOINT_NAMES
from solvers.errors import UnknownNameError as SolverUnknownNameError
from solvers.robot_model import JointLimits

#: How the stored samples are to be read back (recorded in every timed motion).
INTERPOLATION_RULE = (
    "uniform samples; position linear between samples; velocity = first divided "
    "difference; acceleration = 2 x second divided difference"
)

#: Per-joint limits in ``names`` order (positions rad, velocity rad/s, acceleration
#: rad/s^2): the robot model's type, so limits from :func:`retarget.robot.load_limits`
#: pass through unchanged. Construction validates (finite, lower < upper, speeds > 0).
Limits = JointLimits


def robot_limits(variant: str | None = None) -> Limits:
    """Servo limits of a robot variant (default: the active robot context's), QT_JOINT_NAMES order."""
    from retarget.robot import load_limits

    return load_limits(variant)


def home(joint_names: Sequence[str] = QT_JOINT_NAMES) -> np.ndarray:
    """:func:`retarget.robot.home_pose` (arms down, radians) in ``joint_names`` order."""
    from retarget.robot import home_pose

    q = dict(zip(QT_JOINT_NAMES, np.asarray(home_pose(), dtype=float)))
    try:
        return np.array([q[n] for n in joint_names])
    except KeyError as exc:
        raise VerificationError(f"no home angle for joint {exc}; valid: {', '.join(QT_JOINT_NAMES)}") from None


def motion_limits(path: JointPath, limits: Limits | None = None) -> Limits:
    """``limits`` in the motion's joint order; default: the active robot context's limits
    (:func:`retarget.robot.load_limits`), never limits the motion file records.

    Raises:
        VerificationError: the limits lack a joint of the motion (the message lists theirs).
    """
    if limits is None:
        limits = robot_limits()
    lim = limits
    try:
        return lim.reordered(path.joint_names)
    except SolverUnknownNameError as exc:
        raise VerificationError(f"limits lack a joint ({exc.name!r}); have: {', '.join(lim.names)}") from None


def _guard_size(path: JointPath, dt: float, duration_s: float | None = None) -> None:
    """Refuse before allocating: too many waypoints, or too many dense samples (retarget.bounds)."""
    from retarget.bounds import MAX_FRAMES, MAX_TIMING_SAMPLES

    MAX_FRAMES.check(path.n_frames, file=path.source or None)
    if not dt > 0:
        raise InputError(f"timing step must be > 0 s, got {dt}")
    duration = path.duration_s if duration_s is None else duration_s
    MAX_TIMING_SAMPLES.check(duration / dt, file=path.source or None,
                             hint=f"{duration:.6g} s at a {dt:g} s step")


def _timed_path(path: JointPath, timed, dt: float, lim: Limits, extra: dict[str, Any]) -> JointPath:
    _guard_size(path, dt, float(timed.duration))
    times, q = timed.dense(dt)
    diag = dict(path.diagnostics)
    diag.pop("playback", None)  # it described the untimed samples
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


#: Smoothing (frames) tried in turn by :func:`time_motion` with a collision model when the
#: smoothed motion collides and the unsmoothed one does not (values below the requested one).
SMOOTHING_RETRY_SIGMAS: tuple[float, ...] = (1.0, 0.5, 0.0)
#: Step (s) of the cheap pre-check that rejects a grossly colliding smoothing before the 5 ms check.
COARSE_CHECK_STEP_S = 0.02


def time_motion(
    path: JointPath,
    *,
    policy: str = "optimal",
    limits: Limits | None = None,
    dt: float = 0.005,
    smooth_sigma: float = 2.0,
    collision_model: Any | None = None,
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
        collision_model: a ``solvers.collision.CollisionModel``. Smoothing cuts corners and
            can push an arm into the body, so with a model the timed samples are played
            back (:func:`retarget.playback.check_playback`, 5 ms) and, if they collide
            while ``path`` (its frames, linear in between) does not, the motion is re-timed
            with less smoothing (:data:`SMOOTHING_RETRY_SIGMAS`, down to 0). Each rejected
            sigma is listed in ``diagnostics["timing"]["rejected_smoothing"]``; the sigma
            used is ``diagnostics["timing"]["smooth_sigma"]`` and the playback summary is
            ``diagnostics["playback"]``. A colliding ``path`` is timed once, as asked, and
            ``diagnostics["timing"]["source_collides"]`` says so.

    Raises:
        VerificationError: the timing fails its own check (names the motion).
    """
    lim = motion_limits(path, limits)
    _guard_size(path, dt)
    if collision_model is None:
        return _time_once(path, policy, lim, dt, smooth_sigma)
    from retarget.playback import check_playback

    source = check_playback(path, collision_model)
    sigmas = [smooth_sigma]
    if not source.collides:
        sigmas += [s for s in SMOOTHING_RETRY_SIGMAS if s < smooth_sigma]
    rejected: list[dict[str, Any]] = []
    for k, sigma in enumerate(sigmas):
        timed = _time_once(path, policy, lim, dt, sigma)
        last = k == len(sigmas) - 1
        if not last:
            coarse = _coarse_playback(timed, collision_model)
            if coarse.collides:
                rejected.append(_rejection(sigma, coarse))
                continue
        report = check_playback(timed, collision_model)
        if not report.collides or last:
            break
        rejected.append(_rejection(sigma, report))
    tim = dict(timed.diagnostics["timing"])
    tim["smooth_sigma"] = float(sigma)
    tim["source_collides"] = source.collides
    tim["rejected_smoothing"] = rejected
    notes = [f"smoothing sigma {r['smooth_sigma']:g} rejected: the timed motion collides although the "
             f"untimed one does not ({r['collision_samples']} samples at {1e3 * r['step_s']:.0f} ms, first "
             f"contact {' / '.join(r['first_contact_pair'])} at {r['first_contact_time_s']:.2f} s)" for r in rejected]
    if source.collides:
        notes.append(f"the untimed motion itself collides ({source.collision_samples} samples, first contact "
                     f"{' / '.join(source.first_contact_pair or ())} at {source.first_contact_time_s:.2f} s): "
                     "smoothing not reduced")
    elif report.collides:
        notes.append(f"the timed motion collides even without smoothing ({report.collision_samples} samples, "
                     f"first contact {' / '.join(report.first_contact_pair or ())} at "
                     f"{report.first_contact_time_s:.2f} s)")
    tim["report"] = list(tim["report"]) + notes
    return timed.replace(diagnostics={**timed.diagnostics, "timing": tim, "playback": report.summary()})


def _coarse_playback(timed: JointPath, collision_model: Any):
    """Playback of every ``COARSE_CHECK_STEP_S`` only (a cheap filter; a pass proves nothing)."""
    from retarget.playback import check_playback

    step = float(timed.times[1] - timed.times[0]) if timed.n_frames > 1 else COARSE_CHECK_STEP_S
    every = max(1, int(round(COARSE_CHECK_STEP_S / step)))
    if every == 1 or timed.n_frames <= 2:
        return check_playback(timed, collision_model)
    idx = np.unique(np.r_[np.arange(0, timed.n_frames, every), timed.n_frames - 1])
    thin = timed.replace(times=timed.times[idx], positions=timed.positions[idx])
    return check_playback(thin, collision_model, max_step_s=COARSE_CHECK_STEP_S)


def _rejection(sigma: float, report: Any) -> dict[str, Any]:
    return {"smooth_sigma": float(sigma), "collision_samples": report.collision_samples,
            "first_contact_time_s": report.first_contact_time_s,
            "first_contact_pair": list(report.first_contact_pair or ()), "step_s": report.max_step_s}


def _time_once(path: JointPath, policy: str, lim: Limits, dt: float, smooth_sigma: float) -> JointPath:
    from solvers.errors import TimingError
    from solvers.timing import TimingOptions, time_parameterise

    q = np.clip(path.positions, lim.lower, lim.upper)
    extra: dict[str, Any] = {"smooth_sigma": float(smooth_sigma)}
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
        raise VerificationError(f"timing {path.source or 'motion'} failed (smoothing sigma {smooth_sigma:g}): "
                                f"{exc}") from None
    if clipped:
        timed = dataclasses.replace(timed, report=timed.report + (f"clipped {clipped} values to position limits",))
    return _timed_path(path, timed, dt, lim, extra)


def verify_motion(path: JointPath, limits: Limits | None = None):
    """Re-verify a timed motion from its samples -> :class:`solvers.timing.TimingCheck`.

    All limits (position, velocity, acceleration) come from ``limits`` (default: the active
    robot context's), never from the limits the motion file claims (docs/safety.md).
    """
    from solvers.timing import verify_samples

    if not path.is_timed:
        raise InputError("motion is not timed (no velocity_limits / acceleration_limits)", file=path.source or None)
    lim = motion_limits(path, limits)
    if path.n_frames > 1 and np.any(np.diff(path.times) <= 0):
        raise InputError("timed motion has repeated sample times", file=path.source or None)
    return verify_samples(path.times, path.positions, lim.velocity, lim.acceleration, lim.lower, lim.upper)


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
    """A joint-space move from rest to rest, timed at ``speed_fraction`` of the limits.

    Without ``collision_model`` it is the straight move. With one, the move is played
    back (:func:`retarget.playback.check_playback`, every sample) and must not bring
    a contact of its own: contact that runs on into an end pose which itself collides
    belongs to that pose (the motion being joined), not to the move. If the straight
    move collides, it is routed through the home pose (two straight moves, resting at
    home); ``diagnostics["transition"]`` says which route was taken.

    Raises:
        VerificationError: no collision-free route; names the pair, the time and the poses.
    """
    names = tuple(joint_names)
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    kw = dict(joint_names=names, limits=limits, dt=dt, speed_fraction=speed_fraction, robot=robot)
    straight = _straight_move(q_from, q_to, **kw)
    if collision_model is None:
        return straight
    contact = _own_contact(straight, collision_model)
    if contact is None:
        return _with_route(straight, None, collision_model)
    q_home = home(names)
    routes = [] if (np.allclose(q_from, q_home) or np.allclose(q_to, q_home)) else [("home", q_home)]
    for via, q_via in routes:
        legs = [_straight_move(q_from, q_via, **kw), _straight_move(q_via, q_to, **kw)]
        if all(_own_contact(leg, collision_model) is None for leg in legs):
            return _with_route(concatenate(legs, method="transition"), via, collision_model)
    t, pair = contact
    tried = "the straight move" + (" and the route through home" if routes else "")
    raise VerificationError(
        f"transition from {np.round(np.degrees(q_from), 1).tolist()} deg to "
        f"{np.round(np.degrees(q_to), 1).tolist()} deg collides: {tried} collide "
        f"(straight move: {pair[0]} / {pair[1]} at t={t:.3f} s)")


def _straight_move(q_from: np.ndarray, q_to: np.ndarray, *, joint_names: tuple[str, ...], limits: Limits | None,
                   dt: float, speed_fraction: float, robot: str) -> JointPath:
    base = JointPath(joint_names, np.array([0.0, 1.0]), np.vstack([q_from, q_to]), method="transition", robot=robot)
    lim = motion_limits(base, limits)
    slow = Limits(lim.names, lim.lower, lim.upper, lim.velocity * speed_fraction, lim.acceleration * speed_fraction)
    out = time_motion(base, policy="optimal", limits=slow, dt=dt, smooth_sigma=0.0)
    return out.replace(method="transition", velocity_limits=lim.velocity, acceleration_limits=lim.acceleration)


def _own_contact(move: JointPath, collision_model: Any) -> tuple[float, tuple[str, str]] | None:
    """First contact of ``move`` that is not the contact of an end pose running on into it.

    Returns ``(time s, pair)`` or None. The colliding run touching a colliding first or last
    sample is the joined motion's contact: a move into (or out of) a colliding pose must
    end (or start) in it.
    """
    from retarget.playback import check_playback

    rep = check_playback(move, collision_model)
    hit = rep.distance_m <= 0.0
    if not hit.any():
        return None
    own = hit.copy()
    if hit[0]:
        own[: int(np.argmin(hit)) if not hit.all() else hit.size] = False
    if hit[-1]:
        own[hit.size - (int(np.argmin(hit[::-1])) if not hit.all() else hit.size):] = False
    if not own.any():
        return None
    k = int(np.argmax(own))
    names = tuple(getattr(getattr(collision_model, "model", None), "joint_names", ()) or move.joint_names)
    m = move.reordered(names) if tuple(move.joint_names) != names else move
    q = np.array([np.interp(rep.times[k], m.times, m.positions[:, j]) for j in range(len(names))])
    worst = min(collision_model.distances(q), key=lambda pd: pd.distance)
    return float(rep.times[k]), (worst.pair.a, worst.pair.b)


def _with_route(move: JointPath, via: str | None, collision_model: Any) -> JointPath:
    return move.replace(diagnostics={**move.diagnostics, "transition": {"via": via, "collision_checked": True}})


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
    # a transition has no source: the motion keeps the first recording it came from
    source = next((p.source for p in parts if p.source), "")
    return JointPath(first.joint_names, np.concatenate(times), np.vstack(qs), method=method, diagnostics=diag,
                     source=source, robot=first.robot, velocity_limits=vel, acceleration_limits=acc)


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
    and from its last frame to ``end`` (default home; ``False`` for none). Verified.

    With ``collision_model`` only the added moves are checked (see :func:`transition`:
    routed through home if the straight move collides, else :class:`VerificationError`);
    whether ``motion`` itself collides is for the playback check to report
    (:func:`retarget.playback.check_playback`). ``diagnostics["timing"]["transition_routes"]``
    lists the route of each move (``None``: straight; ``"home"``: through home).
    """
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
    # the motion's own diagnostics (mapping, observed joints, ...) still describe it
    diag = {**{k: v for k, v in motion.diagnostics.items() if k not in ("timing", "playback")}, **out.diagnostics}
    routes = [p.diagnostics.get("transition", {}).get("via") for p in parts if p is not motion]
    diag["timing"] = {**dict(motion.diagnostics.get("timing", {})), "transitions": True,
                      "transition_routes": routes, "transitions_collision_checked": collision_model is not None}
    diag["timing"].pop("waypoint_times", None)
    out = out.replace(diagnostics=diag)
    check = verify_motion(out, limits)
    if not check.ok:
        raise VerificationError(f"motion with transitions fails its check: {check.as_dict()}")
    diag["timing"]["check"] = check.as_dict()
    return out.replace(diagnostics=diag)
