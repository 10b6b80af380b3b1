"""Hand edits and repairs of the working motion: joint keys with easing, and the fixes for a
failing stretch (re-solve against the margin, slow down, re-time with transitions).

Every function returns a new :class:`~retarget.studio.session.Working`; the session checks it by
the one verdict (:func:`retarget.studio.checks.check_motion`) before it is shown. Times are seconds
from the motion's start, angles in the request degrees (``_deg``), radians inside.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.motion.path import JointPath
from retarget.mapping import get_method
from retarget.motion import authoring
from retarget.motion.timed import timing_of, with_timing
from retarget.motion.timing import motion_limits, verify_motion

#: Easing between keys: "smooth" (ease in/out: zero slope at every key, so the edited curve
#: keeps a continuous velocity) or "linear".
EASES = ("smooth", "linear")
#: Repairs a failing stretch may be offered.
REPAIRS = ("resolve", "slow", "retime")
#: Frames blended at each end of a re-solved stretch (into and out of the original).
BLEND_FRAMES = 6


def ease_weights(u: np.ndarray, ease: str) -> np.ndarray:
    """Weight 0..1 along a segment for ``u`` in [0, 1]: smoothstep (3u^2 - 2u^3) or linear."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u) if ease == "smooth" else u


def key_offsets(times: np.ndarray, knots_t: np.ndarray, knots_d: np.ndarray, ease: str) -> np.ndarray:
    """Offset (rad) at ``times`` interpolated between knots ``(t, d)`` (sorted, ends included);
    zero outside the knots."""
    out = np.zeros_like(times, dtype=float)
    for (ta, da), (tb, db) in zip(zip(knots_t[:-1], knots_d[:-1]), zip(knots_t[1:], knots_d[1:])):
        inside = (times >= ta) & (times <= tb)
        if tb > ta and inside.any():
            out[inside] = da + (db - da) * ease_weights((times[inside] - ta) / (tb - ta), ease)
    return out


def _float(value: Any, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise InputError(f"{what} must be finite, got {value!r}")
    return x


def _stretch(m: JointPath, p: dict[str, Any]) -> tuple[float, float]:
    T = float(m.times[-1] - m.times[0])
    a = _float(p.get("start_s", 0.0), "start_s")
    b = _float(p.get("end_s", T), "end_s")
    a, b = max(0.0, a), min(T, b)
    if not b - a > 1e-6:
        raise InputError(f"the stretch [{a:.2f}, {b:.2f}] s is empty: select a stretch inside [0, {T:.2f}] s")
    return a, b


def _retimed_if_needed(robot: Any, m: JointPath) -> tuple[JointPath, str]:
    """A timed motion that left the servo limits is re-timed (slowed only where it must)."""
    if not m.is_timed:
        return m, ""
    limits = motion_limits(m, robot.limits)
    if verify_motion(m, limits).ok:
        return m, ""
    before = m.duration_s
    out = authoring.speed_scale(m, 1.0, limits=limits)
    return out, f"; re-timed under the limits ({before:.2f} -> {out.duration_s:.2f} s)"


def carry_performer(demo: Any, old: JointPath, new: JointPath, to_source: Any) -> Any:
    """The performer beside ``old`` (``demo``, on ``old``'s clock) placed on ``new``'s clock, or None.

    ``new`` was timed from ``old``'s samples; ``to_source(t)`` gives, for ``old``'s times ``t`` (s from
    its start), the source times ``new``'s timing record maps to its own (``clock_source``). Frames
    outside what ``new`` keeps are dropped."""
    rec = timing_of(new) if new.is_timed else None
    if demo is None or rec is None or not rec.clock_source or len(rec.clock_source) != len(rec.waypoint_times):
        return None
    src = np.asarray(to_source(np.asarray(demo.times, dtype=float) - old.times[0]), dtype=float)
    lo, hi = rec.clock_source[0], rec.clock_source[-1]
    inside = np.flatnonzero((src >= lo - 1e-9) & (src <= hi + 1e-9))
    if inside.size < 2:
        return None
    t = rec.robot_time(src[inside])
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    return demo.select_frames(inside[keep]).replace(times=t[keep])


def keys(robot: Any, cur: Any, p: dict[str, Any]) -> Any:
    """``{"joint", "start_s", "end_s", "keys": [{"t", "deg"}...], "ease"}``: move ``joint`` through
    the keys inside the stretch, eased from and back to the curve at its ends; re-timed under the
    limits where the result is too fast. Keys outside the joint's limits are refused."""
    from retarget.studio.session import Working

    m = cur.motion
    joint = str(p.get("joint", ""))
    if joint not in m.joint_names:
        raise InputError(f"unknown joint {joint!r}; this motion has {', '.join(m.joint_names)}")
    ease = str(p.get("ease", "smooth"))
    if ease not in EASES:
        raise InputError(f"ease must be one of {', '.join(EASES)}, got {ease!r}")
    a, b = _stretch(m, p)
    raw = p.get("keys")
    if not isinstance(raw, list) or not raw or len(raw) > 64:
        raise InputError("keys needs 'keys': a list of 1-64 {t (s), deg} inside the stretch")
    j = m.joint_names.index(joint)
    lim = robot.limits.reordered(m.joint_names)
    t = m.times - m.times[0]
    pts = []
    for k, key in enumerate(raw):
        if not isinstance(key, dict):
            raise InputError(f"key {k + 1} must be an object {{t, deg}}")
        tk, deg = _float(key.get("t"), f"key {k + 1} t"), _float(key.get("deg"), f"key {k + 1} deg")
        if not a < tk < b:
            raise InputError(f"key {k + 1} at {tk:.2f} s is not inside the stretch [{a:.2f}, {b:.2f}] s")
        q = np.radians(deg)
        if not lim.lower[j] - 1e-9 <= q <= lim.upper[j] + 1e-9:
            raise InputError(f"{joint} key at {tk:.2f} s: {deg:.1f} deg is outside its limits "
                             f"[{np.degrees(lim.lower[j]):.1f}, {np.degrees(lim.upper[j]):.1f}] deg")
        pts.append((tk, q - float(np.interp(tk, t, m.positions[:, j]))))
    pts.sort()
    knots_t = np.array([a] + [x for x, _ in pts] + [b])
    knots_d = np.array([0.0] + [d for _, d in pts] + [0.0])
    q = m.positions.copy()
    q[:, j] = np.clip(q[:, j] + key_offsets(t, knots_t, knots_d, ease), lim.lower[j], lim.upper[j])
    op = {"op": "keys", "joint": joint, "start_s": a, "end_s": b, "ease": ease,
          "keys": [{"t": x, "deg": float(np.degrees(np.interp(x, t, q[:, j])))} for x, _ in pts]}
    diag = {k: v for k, v in m.diagnostics.items() if k != "playback"}
    diag["authoring"] = list(m.diagnostics.get("authoring", [])) + [op]
    edited = _with_edited_source(m.replace(positions=q, diagnostics=diag), m, knots_t, knots_d, ease, j,
                                 (float(lim.lower[j]), float(lim.upper[j])))
    out, note = _retimed_if_needed(robot, edited)
    label = f"keys {joint} {a:.2f}-{b:.2f} s ({ease}){note}"
    demo = cur.demo if not note else carry_performer(cur.demo, m, out, lambda t: t)
    return Working(label, out, demo)


def _with_edited_source(out: JointPath, before: JointPath, knots_t: np.ndarray, knots_d: np.ndarray,
                        ease: str, j: int, bounds: tuple[float, float]) -> JointPath:
    """A timed motion keeps the untimed source it was timed from (Time re-times that source, not
    the samples): the same key offsets go into the source, at the robot times its frames are
    reached, so timing the edited motion again keeps the edit."""
    rec = timing_of(before) if before.is_timed else None
    if rec is None or not rec.source_positions or len(rec.source_positions) != len(rec.waypoint_times):
        return out
    src = np.array(rec.source_positions, dtype=float)
    wt = np.asarray(rec.waypoint_times, dtype=float) - before.times[0]
    src[:, j] = np.clip(src[:, j] + key_offsets(wt, knots_t, knots_d, ease), *bounds)
    return with_timing(out, rec.replace(source_positions=tuple(tuple(r) for r in src)))


# ---------------------------------------------------------------------- fix it
def failing_stretches(check: dict[str, Any], duration_s: float, pad_s: float = 0.25) -> list[list[float]]:
    """The stretches to repair: the clearance intervals inside a margin, padded and merged."""
    out: list[list[float]] = []
    for a, b in sorted(check.get("collision_intervals") or []):
        a, b = max(0.0, a - pad_s), min(duration_s, b + pad_s)
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


def offered(session: Any, cur: Any) -> list[dict[str, Any]]:
    """The repairs that exist for the working motion, each with why it is offered."""
    check = cur.check or {}
    problems = " ".join((check.get("verdict") or {}).get("problems") or [])
    clearance = bool(check.get("collision_intervals"))
    speed = "velocity" in problems or "acceleration" in problems
    out = []
    if clearance and cur.demo is not None:  # the performer on the motion's clock: its frames can be solved again
        out.append({"repair": "resolve", "label": "Re-solve the stretch against the margin",
                    "why": "the optimised solver maps the performer's frames there again, clear of every margin"})
    if cur.motion.is_timed and speed:  # slowing changes speeds, never where the arm passes
        out.append({"repair": "slow", "label": "Slow the stretch down",
                    "why": "the stretch plays at half speed, re-timed under the limits"})
    if not check.get("ok", True) and (speed or not cur.motion.is_timed or "home" in problems):
        out.append({"repair": "retime", "label": "Time with transitions from and to home",
                    "why": "times the motion under the servo limits, with collision-checked moves from and to home"})
    return out


def repair(session: Any, cur: Any, which: str, p: dict[str, Any], report: Any) -> Any:
    """One repair of ``cur`` (not yet checked; the caller checks and previews it)."""
    from retarget.studio.session import Working

    if which not in REPAIRS:
        raise InputError(f"unknown repair {which!r}; there are {', '.join(REPAIRS)}")
    m = cur.motion
    if which == "retime":
        from retarget.studio import checks
        from retarget.studio.session import _timing_source

        source, note = _timing_source(m)  # as the Time button: a timed motion's own source
        timed, info = checks.time_path(session.robot, source, "optimal", True, report)
        return Working(f"fix: time with transitions ({timed.duration_s:.2f} s){note}", timed, None, timing=info)
    a, b = _stretch(m, p)
    if which == "slow":
        return _slow(session.robot, cur, a, b)
    return _resolve(session, cur, a, b, report)


def _slow(robot: Any, cur: Any, a: float, b: float, factor: float = 0.5) -> Any:
    """The stretch ``[a, b]`` played ``factor`` times as fast, the whole re-timed under the limits."""
    from retarget.studio.session import Working

    m = cur.motion
    if not m.is_timed:
        raise InputError("slowing a stretch works on a timed motion: press Time first")
    t = m.times - m.times[0]
    # time warp: inside the stretch time runs 1/factor as long; after it, shifted
    stretched = np.where(t <= a, t, np.where(t <= b, a + (t - a) / factor, a + (b - a) / factor + (t - b)))
    warped = m.replace(times=stretched + m.times[0])
    out = authoring.speed_scale(warped, 1.0, limits=motion_limits(m, robot.limits))

    def warp(x: np.ndarray) -> np.ndarray:
        return np.where(x <= a, x, np.where(x <= b, a + (x - a) / factor, a + (b - a) / factor + (x - b)))
    return Working(f"fix: slow {a:.2f}-{b:.2f} s (x{factor:g}): {out.duration_s:.2f} s", out,
                   carry_performer(cur.demo, m, out, warp))


def _resolve(session: Any, cur: Any, a: float, b: float, report: Any) -> Any:
    """Frames of ``[a, b]`` mapped again from the performer by the optimised streaming solver
    (every frame solved against the collision margins), blended into the motion at both ends."""
    from retarget.studio.session import Working

    m, demo = cur.motion, cur.demo
    if demo is None:
        raise InputError("re-solving needs the performer beside the robot: undo to a motion that has it")
    if demo.n_frames != m.n_frames:
        return _resolve_timed(session, cur, a, b, report)
    t = m.times - m.times[0]
    idx = np.flatnonzero((t >= a - 1e-9) & (t <= b + 1e-9))
    if idx.size < 2:
        raise InputError(f"the stretch [{a:.2f}, {b:.2f}] s holds fewer than 2 frames")
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    mirror = any(bool((e.get("options") or {}).get("mirror")) for e in session.evaluations.values())
    report(0.2, f"re-solving {a:.2f}-{b:.2f} s against the margins (optimised, streaming)")
    robot = session.robot
    solved = get_method("optimised")(robot, demo.select_frames(sl), mode="streaming", model=robot.model,
                                     collision=robot.collision_model, mirror=mirror)
    new = solved.reordered(m.joint_names).positions
    n = new.shape[0]
    w = np.ones(n)
    k = min(BLEND_FRAMES, n // 3)
    if k and sl.start > 0:
        w[:k] = ease_weights(np.arange(1, k + 1) / (k + 1), "smooth")
    if k and sl.stop < m.n_frames:
        w[n - k:] = np.minimum(w[n - k:], ease_weights(np.arange(k, 0, -1) / (k + 1), "smooth"))
    q = m.positions.copy()
    q[sl] = (1 - w[:, None]) * q[sl] + w[:, None] * new
    diag = {kk: v for kk, v in m.diagnostics.items() if kk != "playback"}
    diag["authoring"] = list(m.diagnostics.get("authoring", [])) + [{"op": "resolve", "start_s": a, "end_s": b}]
    return Working(f"fix: re-solve {a:.2f}-{b:.2f} s", m.replace(positions=q, diagnostics=diag), demo)


def _resolve_timed(session: Any, cur: Any, a: float, b: float, report: Any) -> Any:
    """A timed motion's stretch ``[a, b]`` re-solved from the performer's frames placed on its clock:
    the solver's correction at those frames, interpolated over the motion's samples and eased in
    and out at the stretch's ends; re-timed under the limits when the result is too fast."""
    from retarget.studio.session import Working

    m, demo, robot = cur.motion, cur.demo, session.robot
    t = m.times - m.times[0]
    td = np.asarray(demo.times, dtype=float) - m.times[0]
    idx = np.flatnonzero((td >= a - 1e-9) & (td <= b + 1e-9))
    if idx.size < 3:
        raise InputError(f"the performer has fewer than 3 frames in [{a:.2f}, {b:.2f}] s: widen the stretch")
    mirror = any(bool((e.get("options") or {}).get("mirror")) for e in session.evaluations.values())
    report(0.2, f"re-solving {a:.2f}-{b:.2f} s against the margins (optimised, streaming)")
    solved = get_method("optimised")(robot, demo.select_frames(idx), mode="streaming", model=robot.model,
                                     collision=robot.collision_model, mirror=mirror)
    new = solved.reordered(m.joint_names).positions
    at = td[idx]
    old = np.column_stack([np.interp(at, t, m.positions[:, j]) for j in range(m.positions.shape[1])])
    inside = (t >= at[0]) & (t <= at[-1])
    delta = np.column_stack([np.interp(t[inside], at, (new - old)[:, j]) for j in range(new.shape[1])])
    ramp = max(min(0.2, 0.3 * (at[-1] - at[0])), 1e-6)  # seconds eased in and out
    u = np.minimum((t[inside] - at[0]) / ramp, (at[-1] - t[inside]) / ramp)
    w = ease_weights(np.clip(u, 0.0, 1.0), "smooth")
    lim = robot.limits.reordered(m.joint_names)
    q = m.positions.copy()
    q[inside] = np.clip(q[inside] + w[:, None] * delta, lim.lower, lim.upper)
    diag = {k: v for k, v in m.diagnostics.items() if k != "playback"}
    diag["authoring"] = list(m.diagnostics.get("authoring", [])) + [{"op": "resolve", "start_s": a, "end_s": b}]
    out, note = _retimed_if_needed(robot, m.replace(positions=q, diagnostics=diag))
    kept = demo if not note else carry_performer(demo, m, out, lambda x: x)
    return Working(f"fix: re-solve {a:.2f}-{b:.2f} s{note}", out, kept)
