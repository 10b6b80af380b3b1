"""Transitions: time-optimal, collision-free moves from rest to rest between two poses.

Each leg is a straight joint-space move timed exactly time-optimally at the robot's limits
(a trapezoid of path speed, :func:`solvers.timing_laws._trapezoid_law`; :func:`leg_time`
gives its duration in closed form, which also ranks the routes). "Collision-free" means
every pair keeps its margin (distance - margin >= 0) on the 5 ms playback.

:func:`plan_transition` tries the straight joint-space move first; if it loses a margin it
searches a route through one or two intermediate poses (home, poses between the ends
with a shoulder rolled outwards, random poses within the limits), each leg a straight
move checked geometrically in one batch (:class:`solvers.clearance.BatchClearance`),
picks the fastest collision-free route, times it (rest at each via pose) and plays it
back at 5 ms. It fails only when no route is found, naming the pair that blocks the
straight move. :func:`bracket` adds the moves from a start pose to a motion and back
home, joining the playback reports so no sample is checked twice.

Contact that runs on into an end pose which itself collides belongs to that pose (the
motion being joined), not to the move (:func:`_own_contact`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from retarget.errors import InputError, VerificationError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES
from retarget.motion.timing import Limits, concatenate, home, motion_limits, time_motion, verify_motion

#: Largest joint change (rad) between geometric samples of a leg in the route search.
SEARCH_STEP_RAD = np.radians(1.0)
#: Random via poses tried (deterministic: seeded) after home and the structured candidates.
RANDOM_VIAS = 160
#: Single-via candidates kept as first/last legs of two-via routes.
TWO_VIA_BEAM = 12


def transition(q_from: np.ndarray, q_to: np.ndarray, *, joint_names: Sequence[str] = QT_JOINT_NAMES,
               limits: Limits, dt: float = 0.005, speed_fraction: float = 1.0,
               robot: str = "qtrobot-v1", collision_model: Any | None = None) -> JointPath:
    """A timed move from rest to rest, at ``speed_fraction`` of the limits (see :func:`plan_transition`)."""
    return plan_transition(q_from, q_to, joint_names=joint_names, limits=limits, dt=dt,
                           speed_fraction=speed_fraction, robot=robot, collision_model=collision_model)[0]


def plan_transition(q_from: np.ndarray, q_to: np.ndarray, *, joint_names: Sequence[str] = QT_JOINT_NAMES,
                    limits: Limits, dt: float = 0.005, speed_fraction: float = 1.0,
                    robot: str = "qtrobot-v1", collision_model: Any | None = None):
    """``(move, playback report or None)``: the straight move, or a planned collision-free route.

    ``diagnostics["transition"]["via"]`` names the route: ``None`` (straight), ``"home"``,
    or ``"2 poses"`` etc.; ``["via_poses"]`` lists the intermediate poses (rad).

    Raises:
        VerificationError: no collision-free route; names the pair blocking the straight move.
    """
    from retarget.checks.playback import check_playback

    names = tuple(joint_names)
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    kw = dict(joint_names=names, limits=limits, dt=dt, speed_fraction=speed_fraction, robot=robot)
    straight = _straight_move(q_from, q_to, **kw)
    if collision_model is None:
        return straight, None
    rep = check_playback(straight, collision_model)
    contact = _own_contact(straight, rep)
    if contact is None:
        return _with_route(straight, None, ()), rep
    lim = motion_limits(straight, limits)
    for vias in _routes(q_from, q_to, names, lim, collision_model):
        legs = [_straight_move(a, b, **kw) for a, b in zip([q_from, *vias], [*vias, q_to])]
        move = concatenate(legs, method="transition")
        move_rep = check_playback(move, collision_model)
        if _own_contact(move, move_rep) is None:
            via = "home" if len(vias) == 1 and np.allclose(vias[0], home(names)) else f"{len(vias)} pose(s)"
            return _with_route(move, via, vias, blocked=contact), move_rep
    t, pair = contact
    raise VerificationError(
        f"no collision-free transition from {np.round(np.degrees(q_from), 1).tolist()} deg to "
        f"{np.round(np.degrees(q_to), 1).tolist()} deg: the straight move collides ({pair[0]} / {pair[1]} at "
        f"t={t:.3f} s) and no route through home or up to two intermediate poses is free")


def _straight_move(q_from: np.ndarray, q_to: np.ndarray, *, joint_names: tuple[str, ...], limits: Limits,
                   dt: float, speed_fraction: float, robot: str) -> JointPath:
    base = JointPath(joint_names, np.array([0.0, 1.0]), np.vstack([q_from, q_to]), method="transition", robot=robot)
    lim = motion_limits(base, limits)
    slow = Limits(lim.names, lim.lower, lim.upper, lim.velocity * speed_fraction, lim.acceleration * speed_fraction)
    out = time_motion(base, policy="optimal", limits=slow, dt=dt, smooth_sigma=0.0)
    if out.n_frames and not np.array_equal(out.positions[-1], q_to):
        # a move below the timing's stationary threshold (sub-microradian) comes back as the
        # start alone: it still ends exactly at the target, one sample later
        out = out.replace(times=np.append(out.times, out.times[-1] + dt), positions=np.vstack([out.positions, q_to]))
    return out.replace(method="transition", velocity_limits=lim.velocity, acceleration_limits=lim.acceleration)


def leg_time(q_from: np.ndarray, q_to: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Duration (s) of the time-optimal straight move from rest to rest (broadcasts over leading axes).

    On the line ``q_from + s (q_to - q_from)``, ``s`` in [0, 1], the path speed is bounded by
    ``c = min_j v_j / |dq_j|`` and its acceleration by ``b = min_j a_j / |dq_j|``: a trapezoid
    of ``1 / c + c / b``, or a triangle of ``2 / sqrt(b)`` when ``c^2 / b > 1`` (what
    :func:`solvers.timing_laws._trapezoid_law` times, before its small planning margin).
    """
    d = np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))
    with np.errstate(divide="ignore"):
        c = np.min(np.where(d > 0, vmax / np.where(d > 0, d, 1.0), np.inf), axis=-1)
        b = np.min(np.where(d > 0, amax / np.where(d > 0, d, 1.0), np.inf), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(c * c / b > 1.0, 2.0 / np.sqrt(b), 1.0 / c + c / b)
    return np.where(np.isfinite(c), t, 0.0)


def _own_run(hit: np.ndarray) -> np.ndarray:
    """``hit`` without the colliding runs that touch its first or last sample."""
    own = hit.copy()
    if hit.all():
        return np.zeros_like(hit)
    if hit[0]:
        own[: int(np.argmin(hit))] = False
    if hit[-1]:
        own[hit.size - int(np.argmin(hit[::-1])):] = False
    return own


def _own_contact(move: JointPath, rep: Any) -> tuple[float, tuple[str, str]] | None:
    """First contact ``(time s, pair)`` of ``move`` (from its playback report ``rep``) that is
    not the contact of an end pose running on into it; None if there is none."""
    own = _own_run(rep.clearance_m < 0.0)  # inside a margin: the one verdict's definition of unsafe
    if not own.any():
        return None
    k = int(np.argmax(own))
    return float(rep.times[k]), rep.pair_names[int(rep.worst_pair_index[k])]


def _with_route(move: JointPath, via: str | None, vias: Sequence[np.ndarray],
                blocked: tuple[float, tuple[str, str]] | None = None) -> JointPath:
    info = {"via": via, "collision_checked": True, "via_poses": [np.asarray(v).tolist() for v in vias]}
    if blocked is not None:  # why the straight move was not taken: its first loss of margin
        info["straight_blocked"] = {"time_s": float(blocked[0]), "pair": list(blocked[1])}
    return move.replace(diagnostics={**move.diagnostics, "transition": info})


# --------------------------------------------------------------------------- route search
def _candidates(q_from: np.ndarray, q_to: np.ndarray, names: tuple[str, ...], lim: Limits) -> np.ndarray:
    """Via poses to try, most promising first: home, the ends and their midpoint with one or
    both shoulders rolled across their range, then seeded random poses within the limits."""
    mid = 0.5 * (q_from + q_to)
    rolls = [i for i, n in enumerate(names) if n.endswith("ShoulderRoll")]
    out = [home(names)]
    for base in (mid, q_from, q_to):
        for frac in (0.0, 0.25, 0.75, 1.0):
            for cols in ([r] for r in rolls):
                q = base.copy()
                q[cols] = lim.lower[cols] + frac * (lim.upper[cols] - lim.lower[cols])
                out.append(q)
            q = base.copy()
            q[rolls] = lim.lower[rolls] + frac * (lim.upper[rolls] - lim.lower[rolls])
            out.append(q)
    rng = np.random.default_rng(0)
    out += list(lim.lower + rng.random((RANDOM_VIAS, len(names))) * (lim.upper - lim.lower))
    return np.clip(np.array(out), lim.lower, lim.upper)


def _legs_clear(batch: Any, A: np.ndarray, B: np.ndarray, exempt_start: bool, exempt_end: bool) -> np.ndarray:
    """``(C,)`` whether each straight leg ``A[c] -> B[c]`` keeps every pair outside its margin
    (clearance >= 0), sampled every :data:`SEARCH_STEP_RAD`; a violation running into an exempt end is allowed."""
    n = int(np.clip(np.ceil(np.max(np.abs(B - A)) / SEARCH_STEP_RAD), 2, 400)) + 1
    w = np.linspace(0.0, 1.0, n)
    Q = A[:, None, :] + w[None, :, None] * (B - A)[:, None, :]
    c = (batch.pair_distances(Q.reshape(-1, A.shape[1])) - batch.margins).min(axis=1).reshape(A.shape[0], n)
    hit = c < 0.0
    ok = np.empty(A.shape[0], dtype=bool)
    for c in range(A.shape[0]):
        h = hit[c]
        if exempt_start or exempt_end:
            own = _own_run(h)
            if not exempt_start and h[0]:
                own[0] = True
            if not exempt_end and h[-1]:
                own[-1] = True
            ok[c] = not own.any()
        else:
            ok[c] = not h.any()
    return ok


def _routes(q_from: np.ndarray, q_to: np.ndarray, names: tuple[str, ...], lim: Limits, collision_model: Any):
    """Via-pose lists of collision-free routes (geometric check), shortest first; one via, then two."""
    from retarget.robot import clearance_engine

    batch = clearance_engine(collision_model, names)
    if batch is None:  # a stand-in model: only the route through home
        if not (np.allclose(q_from, home(names)) or np.allclose(q_to, home(names))):
            yield [home(names)]
        return
    C = _candidates(q_from, q_to, names, lim)
    C = C[(batch.pair_distances(C) - batch.margins).min(axis=1) > 0.0]  # via poses themselves clear of every margin
    if C.size == 0:
        return

    def cost(*pts: np.ndarray) -> np.ndarray:  # total time of the legs, each time-optimal and from rest to rest
        return sum(leg_time(a, b, lim.velocity, lim.acceleration) for a, b in zip(pts[:-1], pts[1:]))

    start_ok = _legs_clear(batch, np.broadcast_to(q_from, C.shape).copy(), C, True, False)
    end_ok = _legs_clear(batch, C, np.broadcast_to(q_to, C.shape).copy(), False, True)
    both = np.flatnonzero(start_ok & end_ok)
    for i in both[np.argsort(cost(q_from, C[both], q_to))][:6]:
        yield [C[i]]
    first = np.flatnonzero(start_ok)
    last = np.flatnonzero(end_ok)
    first = first[np.argsort(cost(q_from, C[first]))][:TWO_VIA_BEAM]
    last = last[np.argsort(cost(C[last], q_to))][:TWO_VIA_BEAM]
    if first.size == 0 or last.size == 0:
        return
    ii, jj = np.meshgrid(first, last, indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    keep = ii != jj
    ii, jj = ii[keep], jj[keep]
    mid_ok = _legs_clear(batch, C[ii], C[jj], False, False)
    ii, jj = ii[mid_ok], jj[mid_ok]
    order = np.argsort(cost(q_from, C[ii], C[jj], q_to))
    for k in order[:6]:
        yield [C[ii[k]], C[jj[k]]]


# --------------------------------------------------------------------------- bracketing
def bracket(motion: JointPath, *, start: np.ndarray | None = None, end: np.ndarray | None | bool = None,
            limits: Limits, collision_model: Any | None = None, speed_fraction: float = 1.0,
            motion_report: Any | None = None):
    """``motion`` (timed) bracketed by moves from ``start`` (default home) and back to ``end``
    (default home; ``False``: none). Returns ``(motion, joined playback report or None)``.

    With ``collision_model`` each added move is planned (:func:`plan_transition`) and
    checked once; with ``motion_report`` (the motion's own playback) the reports are
    joined into one for the whole motion without checking any sample again.
    """
    from retarget.motion.timed import Part, TimingRecord, timing_of, with_timing

    if not motion.is_timed:
        raise InputError("time the motion before adding transitions", file=motion.source or None)
    names = motion.joint_names
    rec = timing_of(motion) or TimingRecord(policy="", method="", dt=0.005)
    q_home = home(names)
    q_start = q_home if start is None else np.asarray(start, dtype=float)
    kw = dict(joint_names=names, limits=limits, robot=motion.robot, collision_model=collision_model,
              speed_fraction=speed_fraction, dt=rec.dt)
    lead, lead_rep = plan_transition(q_start, motion.positions[0], **kw)
    parts, reports = [lead, motion], [lead_rep, motion_report]
    if end is not False:
        q_end = q_home if end is None or end is True else np.asarray(end, dtype=float)
        tail, tail_rep = plan_transition(motion.positions[-1], q_end, **kw)
        parts.append(tail)
        reports.append(tail_rep)
    out = concatenate(parts, method=motion.method)
    starts = np.concatenate([[0.0], np.cumsum([p.duration_s for p in parts])[:-1]])
    typed = tuple(Part("transition" if p is not motion else "motion", float(t0), p.duration_s,
                       "" if p is not motion else motion.source,
                       None if p is motion else (p.diagnostics.get("transition", {}).get("via") or "straight"))
                  for p, t0 in zip(parts, starts))
    check = verify_motion(out, limits)
    if not check.ok:
        raise VerificationError(f"motion with transitions fails its check: {check.as_dict()}")
    lead_s = lead.duration_s
    names_of = ["lead-in", "motion", "lead-out"]
    summary = "parts: " + "; ".join(f"{label} {p.duration_s:.2f} s ({_why(p, motion, rec)})"
                                    for label, p in zip(names_of, parts))
    record = rec.replace(parts=typed, check=check.as_dict(), report=rec.report + (summary,),
                         waypoint_times=tuple(lead_s + t for t in rec.waypoint_times),
                         extra={**rec.extra, "transitions_collision_checked": collision_model is not None})
    diag = {k: v for k, v in motion.diagnostics.items() if k not in ("timing", "playback")}
    diag.update({k: v for k, v in out.diagnostics.items() if k != "timing"})
    joined = None
    if collision_model is not None and all(r is not None for r in reports):
        from retarget.checks.playback import join_reports

        joined = join_reports(reports, [float(t) for t in starts])
        diag["playback"] = joined.summary()
    return with_timing(out.replace(diagnostics=diag), record), joined


def _why(part: JointPath, motion: JointPath, rec: Any) -> str:
    """Why a part of a bracketed motion takes as long as it does, in a few words."""
    from retarget.motion.timed import binding_limit

    if part is motion:
        b = rec.binding
        limit = (f"{b.joint} {b.limit} closest to its limit {100 * b.share:.0f} % of the time" if b is not None
                 else "no limit near binding")
        return f"{rec.policy or 'timed'}; {limit}"
    info = part.diagnostics.get("transition", {})
    via = info.get("via")
    if via is None:
        route = "straight, time-optimal"
    else:
        blocked = info.get("straight_blocked") or {}
        pair = " / ".join(blocked.get("pair") or ())
        route = f"via {via}, each leg time-optimal from rest" + (f": the straight move loses the margin of {pair}"
                                                                 if pair else "")
    b = binding_limit(part)
    return route + (f"; {b.joint} {b.limit} limit" if b is not None else "")


def with_transitions(motion: JointPath, *, start: np.ndarray | None = None, end: np.ndarray | None | bool = None,
                     limits: Limits, collision_model: Any | None = None,
                     speed_fraction: float = 1.0) -> JointPath:
    """:func:`bracket` without the report: ``motion`` from ``start`` (default home) and back
    to ``end`` (default home; ``False`` for none), verified; only the added moves are
    checked for collisions (whether ``motion`` itself collides is for the playback check)."""
    return bracket(motion, start=start, end=end, limits=limits, collision_model=collision_model,
                   speed_fraction=speed_fraction)[0]


def time_key_poses(poses: JointPath, *, hold_s: float = 1.0, limits: Limits, dt: float = 0.005,
                   collision_model: Any | None = None, speed_fraction: float = 1.0, progress: Any | None = None):
    """Independent key poses (e.g. one per person) timed as a sequence: from home to each pose
    in turn (a planned transition, :func:`plan_transition`), holding each ``hold_s`` seconds,
    and back home - never one trajectory through different people.

    Returns ``(timed motion, joined playback report or None)``; ``progress(k)`` is called per pose.
    """
    from retarget.checks.playback import join_reports
    from retarget.motion.timed import Part, TimingRecord, with_timing

    if hold_s < 0:
        raise InputError(f"hold must be >= 0 s, got {hold_s}")
    names = poses.joint_names
    lim = motion_limits(poses, limits)
    q = np.clip(poses.positions, lim.lower, lim.upper)
    kw = dict(joint_names=names, limits=lim, dt=dt, speed_fraction=speed_fraction, robot=poses.robot,
              collision_model=collision_model)
    pieces, reports, kinds = [], [], []
    current = home(names)
    for k, target in enumerate([*q, home(names)]):
        move, rep = plan_transition(current, target, **kw)
        pieces.append(move)
        reports.append(rep)
        kinds.append(("transition", move.diagnostics.get("transition", {}).get("via") or "straight"))
        if k < q.shape[0] and hold_s > 0:
            n = max(1, int(np.ceil(hold_s / dt)))
            hold = JointPath(names, np.linspace(0.0, hold_s, n + 1), np.repeat(target[None], n + 1, axis=0),
                             method="hold", robot=poses.robot, velocity_limits=lim.velocity,
                             acceleration_limits=lim.acceleration)
            pieces.append(hold)
            reports.append(None if collision_model is None else _hold_report(hold, collision_model))
            kinds.append(("hold", None))
        current = target
        if progress is not None:
            progress(k)
    out = concatenate(pieces, method="timed")
    starts = np.concatenate([[0.0], np.cumsum([p.duration_s for p in pieces])[:-1]])
    held = tuple(float(s) + (p.duration_s if kind == "hold" else 0.0) for s, p, (kind, _r) in
                 zip(starts, pieces, kinds) if kind == "hold")
    check = verify_motion(out, lim)
    if not check.ok:
        raise VerificationError(f"key-pose sequence fails its check: {check.as_dict()}")
    record = TimingRecord(
        policy="key-poses", method="transitions", dt=dt, check=check.as_dict(),
        report=(f"{q.shape[0]} independent key poses timed as a sequence: a transition to each, held "
                f"{hold_s:g} s, then home",),
        source_method=poses.method, source_duration_s=poses.duration_s,
        # pose k of the file is reached at the end of its transition and held until held[k]
        waypoint_times=tuple(h - hold_s for h in held) if held else (),
        clock_source=tuple(float(t) for t in poses.times - poses.times[0])[:len(held)],
        parts=tuple(Part(kind, float(s), p.duration_s, "", route) for s, p, (kind, route) in
                    zip(starts, pieces, kinds)))
    joined = None
    diag = {k: v for k, v in poses.diagnostics.items() if k not in ("timing", "playback")}
    if collision_model is not None:
        joined = join_reports(reports, [float(s) for s in starts])
        diag["playback"] = joined.summary()
    out = out.replace(diagnostics={**diag, "parts": out.diagnostics.get("parts"), "seams_s": out.diagnostics.get("seams_s")},
                      source=poses.source)
    return with_timing(out, record), joined


def _hold_report(hold: JointPath, collision_model: Any):
    """A hold's playback: one pose, checked once, repeated over the hold's samples."""
    import dataclasses

    from retarget.checks.playback import check_playback, playback_times

    one = check_playback(hold.replace(times=hold.times[:1], positions=hold.positions[:1]), collision_model)
    t = playback_times(hold)
    rep = lambda a: np.repeat(a, t.size)  # noqa: E731
    return dataclasses.replace(one, times=t, clearance_m=rep(one.clearance_m), distance_m=rep(one.distance_m),
                               worst_pair_index=rep(one.worst_pair_index),
                               collision_samples=one.collision_samples * t.size,
                               margin_violation_samples=one.margin_violation_samples * t.size,
                               max_step_s=float(np.max(np.diff(t))) if t.size > 1 else 0.0)
