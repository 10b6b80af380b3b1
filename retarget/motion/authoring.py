"""Authoring operations on timed motions; each returns a new, checked, timed motion.

* :func:`trim` / :func:`segment`: cut by time; each piece is re-timed with the
  "demonstrated" policy so that it starts and ends at rest without going faster
  than the original.
* :func:`loop`: repeat, with a safe transition from the last frame to the first.
* :func:`join`: two motions with a safe transition between them.
* :func:`speed_scale`: play ``factor`` times faster (or slower); where the servos
  cannot follow the result is slowed, and the report says so.
* :func:`mirror`: swap the arms (left <-> right) and the head's yaw.

Every result passes :func:`retarget.motion.timing.verify_motion`; with a collision model
it is also playback-checked (``diagnostics["playback"]``) and a result inside a pair's margin
raises :class:`~retarget.errors.VerificationError` unless ``allow_collision`` (the command then
judges what it writes by the one verdict, :func:`retarget.checks.verdict.check`).
The list of operations applied is kept in ``diagnostics["authoring"]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.motion.path import JointPath
from retarget.motion.timing import Limits, concatenate, motion_limits, time_motion, verify_motion
from retarget.motion.transitions import transition

#: Re-timing uses the samples at most this often as waypoints (s).
WAYPOINT_STEP_S = 0.02

#: Mirror map: joint -> (source joint, sign).
MIRROR: dict[str, tuple[str, float]] = {
    "HeadYaw": ("HeadYaw", -1.0),
    "HeadPitch": ("HeadPitch", 1.0),
    "RightShoulderPitch": ("LeftShoulderPitch", -1.0),
    "RightShoulderRoll": ("LeftShoulderRoll", 1.0),
    "RightElbowRoll": ("LeftElbowRoll", 1.0),
    "LeftShoulderPitch": ("RightShoulderPitch", -1.0),
    "LeftShoulderRoll": ("RightShoulderRoll", 1.0),
    "LeftElbowRoll": ("RightElbowRoll", 1.0),
}


def _require_timed(m: JointPath) -> None:
    if not m.is_timed:
        raise InputError("authoring needs a timed motion (run retarget time first)")


def _history(m: JointPath, op: dict[str, Any]) -> list[dict[str, Any]]:
    return list(m.diagnostics.get("authoring", [])) + [op]


def _finish(out: JointPath, op: dict[str, Any], parent: JointPath, limits: Limits,
            collision_model: Any | None, allow_collision: bool) -> JointPath:
    check = verify_motion(out, limits)
    if not check.ok:
        raise VerificationError(f"{op['op']} produced a motion outside the limits: {check.as_dict()}")
    from retarget.motion.timed import TimingRecord, timing_of, with_timing

    rec = timing_of(out) or TimingRecord(policy="", method="", dt=_dt(parent))
    out = with_timing(out, rec.replace(check=check.as_dict()), authoring=_history(parent, op))
    if collision_model is not None:
        from retarget.checks.playback import with_playback_check

        out, rep = with_playback_check(out, collision_model)
        if rep.margin_violation_samples and not allow_collision:  # the one verdict's definition of unsafe
            raise VerificationError(f"{op['op']} produced a motion inside a margin: clearance "
                                    f"{1000 * rep.min_clearance_m:+.1f} mm at t={rep.min_clearance_time_s:.3f} s "
                                    f"({'|'.join(rep.min_clearance_pair)})")
    return out


def _retime(times: np.ndarray, q: np.ndarray, parent: JointPath, limits: Limits) -> JointPath:
    """Time samples anew with the demonstrated policy (start and end at rest)."""
    step = max(1, int(round(WAYPOINT_STEP_S / max(np.median(np.diff(times)), 1e-9)))) if times.size > 1 else 1
    idx = np.unique(np.append(np.arange(0, times.size, step), times.size - 1))
    src = JointPath(parent.joint_names, times[idx] - times[0], q[idx], method=parent.method,
                    source=parent.source, robot=parent.robot)
    # the chosen robot's limits, never the ones the file claims (docs/safety.md)
    lim = motion_limits(parent, limits)
    out = time_motion(src, policy="demonstrated", limits=lim, smooth_sigma=0.0, dt=_dt(parent))
    diag = {k: v for k, v in parent.diagnostics.items() if k not in ("timing", "playback")}
    diag["timing"] = out.diagnostics["timing"]
    return out.replace(diagnostics=diag)


def _dt(m: JointPath) -> float:
    from retarget.motion.timed import timing_of

    rec = timing_of(m)
    return rec.dt if rec is not None else 0.005


def _sample(m: JointPath, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, m.times, m.positions[:, j]) for j in range(m.positions.shape[1])])


def trim(motion: JointPath, start_s: float, end_s: float, *, limits: Limits,
         collision_model: Any | None = None, allow_collision: bool = False) -> JointPath:
    """The part of ``motion`` between ``start_s`` and ``end_s`` (s from its start), re-timed."""
    _require_timed(motion)
    T = motion.duration_s
    if not (0 <= start_s < end_s <= T + 1e-9):
        raise InputError(f"trim range [{start_s}, {end_s}] s must lie inside [0, {T:.3f}] s and be non-empty")
    t0 = motion.times[0]
    inner = motion.times[(motion.times > t0 + start_s) & (motion.times < t0 + end_s)]
    t = np.concatenate([[t0 + start_s], inner, [t0 + min(end_s, T)]])
    out = _retime(t, _sample(motion, t), motion, limits)
    return _finish(out, {"op": "trim", "start_s": start_s, "end_s": end_s}, motion, limits,
                   collision_model, allow_collision)


def segment(motion: JointPath, cut_times_s: Sequence[float], **kwargs: Any) -> list[JointPath]:
    """Cut at ``cut_times_s`` (s from the start) into consecutive, re-timed pieces."""
    cuts = sorted(float(c) for c in cut_times_s)
    edges = [0.0] + [c for c in cuts if 0 < c < motion.duration_s] + [motion.duration_s]
    return [trim(motion, a, b, **kwargs) for a, b in zip(edges[:-1], edges[1:]) if b - a > 1e-6]


def join(first: JointPath, second: JointPath, *, limits: Limits, collision_model: Any | None = None,
         allow_collision: bool = False, speed_fraction: float = 0.5) -> JointPath:
    """``first``, a safe transition from its last frame to ``second``'s first, then ``second``."""
    _require_timed(first)
    _require_timed(second)
    second = second.reordered(first.joint_names)
    lim = motion_limits(first, limits)  # the chosen robot's (docs/safety.md)
    # planned: a route through safe intermediate poses where the straight move collides
    tr = transition(first.positions[-1], second.positions[0], joint_names=first.joint_names, limits=lim,
                    robot=first.robot, collision_model=collision_model, speed_fraction=speed_fraction)
    out = concatenate([first, tr, second])
    return _finish(out, {"op": "join", "second": second.source, "transition_s": tr.duration_s},
                   first, limits, collision_model, allow_collision)


def loop(motion: JointPath, repeats: int = 2, **kwargs: Any) -> JointPath:
    """``motion`` played ``repeats`` times, joined by transitions from its end back to its start."""
    if repeats < 1:
        raise InputError(f"repeats must be >= 1, got {repeats}")
    out = motion
    for _ in range(repeats - 1):
        out = join(out, motion, **kwargs)
    diag = dict(out.diagnostics)
    diag["authoring"] = _history(motion, {"op": "loop", "repeats": repeats})
    return out.replace(diagnostics=diag)


def speed_scale(motion: JointPath, factor: float, *, limits: Limits,
                collision_model: Any | None = None, allow_collision: bool = False) -> JointPath:
    """Play ``factor`` times as fast (``factor < 1``: slower), slowed where the servos cannot follow."""
    _require_timed(motion)
    if not (np.isfinite(factor) and factor > 0):
        raise InputError(f"speed factor must be > 0, got {factor}")
    t = (motion.times - motion.times[0]) / factor
    out = _retime(t, motion.positions, motion, limits)
    achieved = motion.duration_s / out.duration_s if out.duration_s > 0 else factor
    return _finish(out, {"op": "speed_scale", "factor": factor, "achieved_factor": achieved,
                         "reason": _speed_reason(out, factor, achieved)},
                   motion, limits, collision_model, allow_collision)


def _speed_reason(out: JointPath, factor: float, achieved: float) -> str:
    """Why ``achieved`` differs from the asked ``factor`` (or that it does not)."""
    from retarget.motion.timed import binding_limit

    if achieved >= factor * 0.99:
        return f"reached {achieved:.2f}x as asked"
    b = binding_limit(out)
    what = f"{b.joint} {b.limit} limit" if b is not None else "the servo limits"
    return (f"reached {achieved:.2f}x of the asked {factor:g}x: faster would exceed the {what} "
            "(the motion already runs at the limits there)")


def mirror(motion: JointPath, *, limits: Limits, collision_model: Any | None = None,
           allow_collision: bool = False) -> JointPath:
    """Left and right arms swapped (shoulder pitch sign flipped: QTrobot's pitch signs are mirrored),
    head yaw negated. Re-timed only if the mirrored limits differ."""
    _require_timed(motion)
    names = motion.joint_names
    missing = [n for n in names if n not in MIRROR]
    if missing:
        raise InputError(f"cannot mirror joints {missing}; mirrorable: {', '.join(MIRROR)}")
    cols = [names.index(MIRROR[n][0]) for n in names]
    signs = np.array([MIRROR[n][1] for n in names])
    q = motion.positions[:, cols] * signs
    out = motion.replace(positions=q, diagnostics={k: v for k, v in motion.diagnostics.items() if k != "playback"})
    if not verify_motion(out, limits).ok:
        out = _retime(out.times, q, motion, limits)
    return _finish(out, {"op": "mirror"}, motion, limits, collision_model, allow_collision)
