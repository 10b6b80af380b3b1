"""Timing of robot motions: JointPath in, timed JointPath out (see :mod:`solvers.timing`).

A timed motion on disk is its dense samples at a uniform step (5 ms by
default, ``diagnostics["timing"]["dt"]``) plus the limits it was timed under
(``velocity_limits``, ``acceleration_limits``, rad/s and rad/s^2 in
``joint_names`` order). Velocities are the first divided differences of the
samples and accelerations twice the second divided differences, so
:func:`verify_motion` reproduces from the file exactly the numbers that
:func:`time_motion` reported.

What timing did is the motion's :class:`retarget.motion.timed.TimingRecord` (policy, check,
smoothing, parts, binding limit, clock mapping robot time to the performer's time),
stored as ``diagnostics["timing"]`` and read with :func:`retarget.motion.timed.timing_of`.

Collisions: with a collision model, :func:`time_checked` plays the timed samples
back once (whole batches) and reduces the smoothing where smoothing alone brought a
contact. Transitions (planned, collision-free moves from rest to rest) are in
:mod:`retarget.motion.transitions` (which builds on this module); :mod:`retarget.motion.pipeline` composes time -> transitions ->
playback check for every command. Limits and the home pose come from
:mod:`retarget.robot` (one source).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES
from solvers.errors import UnknownNameError as SolverUnknownNameError
from solvers.robot_model import JointLimits

#: How the stored samples are to be read back (recorded in every timed motion).
INTERPOLATION_RULE = (
    "uniform samples; position linear between samples; velocity = first divided "
    "difference; acceleration = 2 x second divided difference"
)

#: Per-joint limits in ``names`` order (positions rad, velocity rad/s, acceleration
#: rad/s^2): the robot model's type, so a robot's limits (``Robot.limits``)
#: pass through unchanged. Construction validates (finite, lower < upper, speeds > 0).
Limits = JointLimits


def home(joint_names: Sequence[str] = QT_JOINT_NAMES) -> np.ndarray:
    """QTrobot's home pose (arms down, radians; ``poses.yaml``, the same for every profile) in
    ``joint_names`` order."""
    from retarget.robot import named_pose

    q = dict(zip(QT_JOINT_NAMES, named_pose("home")))
    try:
        return np.array([q[n] for n in joint_names])
    except KeyError as exc:
        raise VerificationError(f"no home angle for joint {exc}; valid: {', '.join(QT_JOINT_NAMES)}") from None


def motion_limits(path: JointPath, limits: Limits) -> Limits:
    """``limits`` (the chosen robot's, e.g. ``robot.limits``) in the motion's joint order; never
    limits the motion file records (docs/safety.md).

    Raises:
        VerificationError: the limits lack a joint of the motion (the message lists theirs).
    """
    if limits is None:  # a caller bug, not an input: there is no default robot
        raise TypeError("motion_limits needs the robot's limits (robot.limits), got None")
    try:
        return limits.reordered(path.joint_names)
    except SolverUnknownNameError as exc:
        raise VerificationError(f"limits lack a joint ({exc.name!r}); have: {', '.join(limits.names)}") from None


def _guard_size(path: JointPath, dt: float, duration_s: float | None = None) -> None:
    """Refuse before allocating: too many waypoints, or too many dense samples (retarget.bounds)."""
    from retarget.bounds import MAX_FRAMES, MAX_TIMING_SAMPLES

    MAX_FRAMES.check(path.n_frames, file=path.source or None)
    if not dt > 0:
        raise InputError(f"timing step must be > 0 s, got {dt}")
    duration = path.duration_s if duration_s is None else duration_s
    MAX_TIMING_SAMPLES.check(duration / dt, file=path.source or None,
                             hint=f"{duration:.6g} s at a {dt:g} s step")


def _timed_path(path: JointPath, timed, dt: float, lim: Limits, smooth_sigma: float, report: tuple[str, ...]
                ) -> JointPath:
    from retarget.motion.timed import TimingRecord, binding_limit, with_timing

    _guard_size(path, dt, float(timed.duration))
    times, q = timed.dense(dt)
    diag = dict(path.diagnostics)
    diag.pop("playback", None)  # it described the untimed samples
    diag.pop("timing", None)
    out = JointPath(
        joint_names=path.joint_names, times=times, positions=q, method="timed",
        diagnostics=diag, source=path.source, robot=path.robot,
        velocity_limits=lim.velocity, acceleration_limits=lim.acceleration,
    )
    performer = path.duration_s if path.n_frames > 1 and np.all(np.diff(path.times) >= 0) else None
    record = TimingRecord(
        policy=timed.policy, method=timed.method, dt=float(times[1] - times[0]) if times.size > 1 else dt,
        check=timed.check.as_dict(), report=tuple(timed.report) + report, smooth_sigma=float(smooth_sigma),
        source_method=path.method, source_duration_s=path.duration_s,
        waypoint_times=tuple(float(x) for x in timed.waypoint_times),
        clock_source=tuple(float(x) for x in path.times - path.times[0]),
        binding=binding_limit(out, performer), interpolation=INTERPOLATION_RULE,
        source_positions=tuple(tuple(float(x) for x in r) for r in path.positions),  # re-timing starts here
    )
    return with_timing(out, record)




def time_motion(
    path: JointPath,
    *,
    policy: str = "optimal",
    limits: Limits,
    dt: float = 0.005,
    smooth_sigma: float = 2.0,
    collision_model: Any | None = None,
) -> JointPath:
    """Time ``path`` under the servo limits; the result is verified (:func:`retarget.motion.timed.timing_of`).

    Args:
        path: untimed (or timed) motion; for ``policy="demonstrated"`` its
            ``times`` are the human's timing.
        policy: ``"optimal"`` (shortest time) or ``"demonstrated"`` (the performer's speed
            wherever the servos can follow it, slowed only where they cannot).
        limits: per-joint limits of the chosen robot (``robot.limits``; any joint order).
        dt: sampling step (s) of the stored samples, <= the control period.
        smooth_sigma: Gaussian smoothing (frames) before timing; recordings are noisy and
            every wiggle costs a slow-down (on ../shared data, sigma 2 makes optimal
            timings 2-4x shorter). 0 disables.
        collision_model: a ``solvers.collision.CollisionModel``: see :func:`time_checked`.

    Raises:
        VerificationError: the timing fails its own check (names the motion).
    """
    return time_checked(path, policy=policy, limits=limits, dt=dt, smooth_sigma=smooth_sigma,
                        collision_model=collision_model)[0]


def time_checked(path: JointPath, *, policy: str = "optimal", limits: Limits, dt: float = 0.005,
                 smooth_sigma: float = 2.0, collision_model: Any | None = None):
    """:func:`time_motion`, also returning the 5 ms playback report (None without a model).

    Timing keeps the one verdict's clearance (distance - margin >= 0 for every pair, see
    :mod:`retarget.checks.verdict`) wherever the untimed ``path`` (its frames, linear in between)
    keeps it. Smoothing cuts corners and the spline between waypoints bulges, either of which can
    push an arm inside a margin, so with a model the timed samples are played back once
    (:func:`retarget.checks.playback.check_playback`, whole batches) and, if they violate a margin
    while ``path`` does not, the motion is repaired in steps, each tried only if the last failed:

    1. smoothing off near the violations only (the rest keeps it; ``extra["unsmoothed_frames"]``);
    2. no smoothing at all;
    3. the waypoints densified along the straight segments near the violations
       (:data:`DENSIFY_FACTORS`), so the timed spline follows the checked linear path closely
       (``extra["densified_frames"]``).

    The record lists each rejected attempt (``rejected_smoothing``) and whether the source
    violates a margin itself (``source_collides``; then it is timed once, as asked, and the
    verdict refuses the result). The playback summary is ``diagnostics["playback"]``.
    """
    lim = motion_limits(path, limits)
    _guard_size(path, dt)
    if collision_model is None:
        return _time_once(path, policy, lim, dt, smooth_sigma), None
    from retarget.checks.playback import check_playback
    from retarget.motion.timed import timing_of, with_timing

    rejected: list[dict[str, Any]] = []
    local: list[tuple[int, int]] = []
    source = None
    if smooth_sigma > 0 and path.n_frames > 4:
        # cheap first look, at the frames only: smoothing that moves a frame inside a margin is
        # switched off around it before timing (saves a timing and a 5 ms check per violation)
        frames_raw, frames_smooth = _frame_contacts(path, lim, smooth_sigma, collision_model)
        new = frames_smooth & ~frames_raw
        if new.any() and not frames_raw.any():  # a violating source is timed as asked
            local = _windows(np.flatnonzero(new), path.n_frames, 6 * smooth_sigma)
            rejected.append({"smooth_sigma": float(smooth_sigma), "collision_samples": int(new.sum()),
                             "first_contact_time_s": float(path.times[np.argmax(new)] - path.times[0]),
                             "first_contact_pair": list(_frame_pair(path, lim, smooth_sigma, collision_model,
                                                                    int(np.argmax(new)))),
                             "step_s": 0.0, "frames": True})
    timed = (_time_once(_locally_smoothed(path, lim, smooth_sigma, local), policy, lim, dt, 0.0) if local
             else _time_once(path, policy, lim, dt, smooth_sigma))
    report = check_playback(timed, collision_model)
    # whether the untimed motion violates a margin matters only when the timed one does (checked then)
    source = check_playback(path, collision_model) if _violates(report) else None
    densified: list[tuple[int, int]] = []
    if _violates(report) and not _violates(source):
        sigma_used = 0.0
        if smooth_sigma > 0:
            rejected.append({**_rejection(smooth_sigma, report), "local": bool(local)})
            # smoothing off only around the violations (the rest keeps its smoothing and its speed),
            # then, if that still violates, off everywhere: at most three timings, usually two
            for widen in (1.0, None):
                local = [] if widen is None else sorted(set(local) | set(
                    _contact_frames(timed, report, path.n_frames, 6 * smooth_sigma)))
                trial = _time_once(_locally_smoothed(path, lim, smooth_sigma, local), policy, lim, dt, 0.0) \
                    if local else _time_once(path, policy, lim, dt, 0.0)
                timed, report = trial, check_playback(trial, collision_model)
                if not _violates(report):
                    break
                if local:
                    rejected.append({**_rejection(smooth_sigma, report), "local": True})
            sigma_used = smooth_sigma if local and not _violates(report) else 0.0
        if _violates(report):  # the spline itself bulges off the checked straight segments
            timed, report, densified = _densify_until_clear(path, timed, report, policy, lim, dt, collision_model,
                                                            rejected)
        timed = _with_sigma(timed, sigma_used, local if sigma_used else [], densified)
    elif local:
        timed = _with_sigma(timed, smooth_sigma, local)
    notes = [f"smoothing sigma {r['smooth_sigma']:g}{' (off near the violations)' if r.get('local') else ''} "
             "rejected: " + (f"it moves {r['collision_samples']} frames inside a margin" if r.get("frames") else
                             f"the timed motion comes inside a margin although the untimed one does not "
                             f"({r['collision_samples']} samples at {1e3 * r['step_s']:.0f} ms")
             + f"{'' if r.get('frames') else ','} first {' / '.join(r['first_contact_pair'])} at "
             f"{r['first_contact_time_s']:.2f} s" + ("" if r.get("frames") else ")")
             for r in rejected if "smooth_sigma" in r]
    if local and not _violates(report):
        notes.append(f"smoothing off near the violations only (frames {', '.join(f'{a}-{b - 1}' for a, b in local)})")
    if densified:
        notes.append("waypoints densified along the checked straight segments (frames "
                     f"{', '.join(f'{a}-{b - 1}' for a, b in densified)}) so the timed path keeps every margin")
    if source is not None and _violates(source):
        notes.append(f"the untimed motion itself comes inside a margin ({source.margin_violation_samples} samples, "
                     f"worst {1e3 * source.min_clearance_m:+.1f} mm {' / '.join(source.min_clearance_pair)} at "
                     f"{source.min_clearance_time_s - path.times[0]:.2f} s): smoothing not reduced")
    elif _violates(report):
        notes.append(f"the timed motion comes inside a margin even without smoothing and densified "
                     f"({report.margin_violation_samples} samples, worst {1e3 * report.min_clearance_m:+.1f} mm "
                     f"{' / '.join(report.min_clearance_pair)} at {report.min_clearance_time_s:.2f} s)")
    rec = timing_of(timed)
    rec = rec.replace(source_collides=False if source is None else _violates(source),
                      rejected_smoothing=tuple(r for r in rejected if "smooth_sigma" in r),
                      report=rec.report + tuple(notes))
    return with_timing(timed, rec, playback=report.summary()), report


#: Sub-segments per source segment tried, in order, when the spline through the frames leaves
#: a margin the straight segments keep: the spline's deviation from the polyline shrinks with
#: the spacing, and the straight segments themselves are clear (checked by the caller).
DENSIFY_FACTORS: tuple[int, ...] = (4, 16)


def _violates(report: Any) -> bool:
    """Some sample of the playback ``report`` lies inside a pair's margin (clearance < 0)."""
    return report is not None and report.margin_violation_samples > 0


def _densify_until_clear(path: JointPath, timed: JointPath, report: Any, policy: str, lim: Limits, dt: float,
                         collision_model: Any, rejected: list) -> tuple[JointPath, Any, list[tuple[int, int]]]:
    """Re-time ``path`` (no smoothing) with extra waypoints on its straight segments near the violations."""
    from retarget.checks.playback import check_playback

    windows = _violation_windows(timed, report, path)
    for factor in DENSIFY_FACTORS:
        if not windows:
            break
        dense = _densified(path, windows, factor)
        trial = _time_once(dense, policy, lim, dt, 0.0)
        trial_report = check_playback(trial, collision_model)
        rejected.append({"densify": factor, "violations": trial_report.margin_violation_samples})
        timed, report = trial, trial_report
        if not _violates(report):
            return timed, report, windows
        windows = sorted(set(windows) | set(_violation_windows(timed, report, path)))
    return timed, report, windows


def _violation_windows(timed: JointPath, report: Any, path: JointPath) -> list[tuple[int, int]]:
    """Source-frame windows ``[a, b)`` around the samples of ``timed`` inside a margin (3 frames each side)."""
    from retarget.motion.timed import timing_of

    rec = timing_of(timed)
    hit = report.clearance_m < 0.0
    if rec is None or not hit.any():
        return []
    # waypoint_times map the (possibly densified) waypoints to robot time; clock_source holds their
    # performer times: through it, back to the source frames
    wt = np.asarray(rec.waypoint_times)
    src = np.asarray(rec.clock_source) + path.times[0]
    t_perf = np.interp(report.times[hit] - timed.times[0], wt - wt[0], src) if wt.size == src.size else None
    if t_perf is None:
        return [(0, path.n_frames)]
    frames = np.unique(np.clip(np.searchsorted(path.times, t_perf), 0, path.n_frames - 1))
    return _windows(frames, path.n_frames, 3)


def _densified(path: JointPath, windows: list[tuple[int, int]], factor: int) -> JointPath:
    """``path`` with ``factor - 1`` points inserted, linear in joints and time, inside every
    segment that touches a window (frames ``[a, b)``)."""
    n = path.n_frames
    subs = np.ones(max(n - 1, 0), dtype=int)
    for a, b in windows:
        subs[max(0, a - 1):min(n - 1, b)] = factor
    seg = np.repeat(np.arange(n - 1), subs)
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(subs) - subs, subs)) / np.repeat(subs, subs)
    t = np.concatenate([path.times[seg] + frac * np.diff(path.times)[seg], path.times[-1:]])
    q = np.vstack([path.positions[seg] + frac[:, None] * np.diff(path.positions, axis=0)[seg], path.positions[-1:]])
    return path.replace(times=t, positions=q)


def _frame_contacts(path: JointPath, lim: Limits, sigma: float, collision_model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per source frame: inside a margin (clearance < 0) as recorded, and after the timing's smoothing."""
    from retarget.checks.playback import check_playback

    raw = path.replace(positions=np.clip(path.positions, lim.lower, lim.upper))
    smooth = _locally_smoothed(path, lim, sigma, [])
    out = []
    for m in (raw, smooth):  # frames only: a step as long as the motion
        frames = m.replace(times=np.arange(m.n_frames, dtype=float))
        out.append(check_playback(frames, collision_model, max_step_s=float(m.n_frames)).clearance_m < 0.0)
    return out[0], out[1]


def _frame_pair(path: JointPath, lim: Limits, sigma: float, collision_model: Any, k: int) -> tuple[str, str]:
    from retarget.checks.playback import check_playback

    q = _locally_smoothed(path, lim, sigma, []).positions[k:k + 1]
    rep = check_playback(path.replace(times=np.zeros(1), positions=q), collision_model)
    return rep.min_clearance_pair


def _windows(frames: np.ndarray, n_frames: int, pad_frames: float) -> list[tuple[int, int]]:
    """Frame windows ``[a, b)`` covering ``frames`` widened by ``pad_frames`` each side."""
    pad = int(np.ceil(pad_frames))
    mask = np.zeros(n_frames, dtype=bool)
    for f in frames:
        mask[max(0, f - pad):f + pad + 1] = True
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _contact_frames(timed: JointPath, report: Any, n_frames: int, pad_frames: float) -> list[tuple[int, int]]:
    """Source-frame windows ``[a, b)`` around the timed motion's contacts (``pad_frames`` each side)."""
    from retarget.motion.timed import timing_of

    rec = timing_of(timed)
    wt = np.asarray(rec.waypoint_times if rec is not None else ())
    hit = report.clearance_m < 0.0
    if wt.size != n_frames or not hit.any():
        return []
    frames = np.unique(np.clip(np.searchsorted(wt, report.times[hit]), 0, n_frames - 1))
    return _windows(frames, n_frames, pad_frames)


def _locally_smoothed(path: JointPath, lim: Limits, sigma: float, windows: list[tuple[int, int]]) -> JointPath:
    """``path`` with the timing's smoothing applied except inside ``windows`` (blended over
    ``2 sigma`` frames at their edges), as waypoints to time without further smoothing."""
    from solvers.timing import TimingOptions, smooth_path

    q = np.clip(path.positions, lim.lower, lim.upper)
    cap = TimingOptions().smooth_max_change
    smooth = np.clip(q + np.clip(smooth_path(q, sigma) - q, -cap, cap), lim.lower, lim.upper)
    w = np.ones(path.n_frames)
    for a, b in windows:
        w[a:b] = 0.0
    ramp = max(1, int(np.ceil(2 * sigma)))
    kernel = np.ones(2 * ramp + 1) / (2 * ramp + 1)
    w = np.minimum(w, np.convolve(np.pad(w, ramp, mode="edge"), kernel, mode="valid"))  # soft edges, zeros kept
    return path.replace(positions=q + w[:, None] * (smooth - q))


def _with_sigma(timed: JointPath, sigma: float, windows: list[tuple[int, int]],
                densified: list[tuple[int, int]] = ()) -> JointPath:  # type: ignore[assignment]
    from retarget.motion.timed import timing_of, with_timing

    rec = timing_of(timed)
    extra = {**rec.extra, "unsmoothed_frames": [list(w) for w in windows]} if windows else dict(rec.extra)
    if densified:
        extra["densified_frames"] = [list(w) for w in densified]
    return with_timing(timed, rec.replace(smooth_sigma=float(sigma), extra=extra))


def _rejection(sigma: float, report: Any) -> dict[str, Any]:
    return {"smooth_sigma": float(sigma), "collision_samples": report.margin_violation_samples,
            "first_contact_time_s": report.min_clearance_time_s,
            "first_contact_pair": list(report.min_clearance_pair), "step_s": report.max_step_s}


def _time_once(path: JointPath, policy: str, lim: Limits, dt: float, smooth_sigma: float) -> JointPath:
    from solvers.errors import TimingError
    from solvers.timing import TimingOptions, time_parameterise

    q = np.clip(path.positions, lim.lower, lim.upper)
    clipped = int(np.count_nonzero(np.abs(q - path.positions) > 1e-12))
    try:
        timed = time_parameterise(
            q, lim.velocity, lim.acceleration, policy=policy,  # type: ignore[arg-type]
            demo_times=path.times,  # optimal: the recording's spacing is one more parameterisation to try
            lower=lim.lower, upper=lim.upper,
            options=TimingOptions(dt=dt, smooth_sigma=smooth_sigma),
        )
    except TimingError as exc:
        raise VerificationError(f"timing {path.source or 'motion'} failed (smoothing sigma {smooth_sigma:g}): "
                                f"{exc}") from None
    notes = (f"clipped {clipped} values to position limits",) if clipped else ()
    return _timed_path(path, timed, dt, lim, smooth_sigma, notes)


def verify_motion(path: JointPath, limits: Limits):
    """Re-verify a timed motion from its samples -> :class:`solvers.timing.TimingCheck`.

    All limits (position, velocity, acceleration) come from ``limits`` (the chosen robot's),
    never from the limits the motion file claims (docs/safety.md).
    """
    from solvers.timing import verify_samples

    if not path.is_timed:
        raise InputError("motion is not timed (no velocity_limits / acceleration_limits)", file=path.source or None)
    lim = motion_limits(path, limits)
    if path.n_frames > 1 and np.any(np.diff(path.times) <= 0):
        raise InputError("timed motion has repeated sample times", file=path.source or None)
    return verify_samples(path.times, path.positions, lim.velocity, lim.acceleration, lim.lower, lim.upper)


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
            "seams_s": seams}
    from retarget.motion.timed import Part, TimingRecord, timing_of

    rec = timing_of(first) or TimingRecord(policy="", method="", dt=float(times[0][1] - times[0][0])
                                           if times[0].size > 1 else 0.005)
    starts = [0.0] + seams
    typed = tuple(Part("transition" if p.method == "transition" else "motion", float(t0), p.duration_s,
                       p.source, (p.diagnostics.get("transition", {}).get("via") or "straight")
                       if p.method == "transition" else None) for p, t0 in zip(parts, starts))
    diag["timing"] = rec.replace(parts=typed, waypoint_times=(), clock_source=(), binding=None).to_dict()
    # a transition has no source: the motion keeps the first recording it came from
    source = next((p.source for p in parts if p.source), "")
    return JointPath(first.joint_names, np.concatenate(times), np.vstack(qs), method=method, diagnostics=diag,
                     source=source, robot=first.robot, velocity_limits=vel, acceleration_limits=acc)
