"""What the studio computes with the library: checks, mapping, timing, execution summaries.

Every function here calls the library's public functions (mapping registry, metrics,
playback, timing, authoring, execution); results are JSON-ready dicts with numbers in
SI units unless a key says otherwise (``_deg``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.motion.path import JointPath
from retarget.backends.ros.backend import DryRunRobot
from retarget.backends.ros.driver_sim import home_pose
from retarget.backends.ros.limits import command_limits
from retarget.backends.ros.player import play
from retarget.checks.playback import check_playback
from retarget.checks.verdict import check, check_with_playback
from retarget.errors import InputError, UnknownNameError, VerificationError
from retarget.execution.tracking import execute_timed
from retarget.mapping import get_method
from retarget.metrics.pose import evaluate, limit_violations, summarise_evaluations
from retarget.motion.timing import motion_limits, time_motion, verify_motion
from retarget.motion.transitions import with_transitions

#: Curves sent to the page are decimated to at most this many points.
MAX_PLOT_POINTS = 1500


def decimate_index(n: int, limit: int = MAX_PLOT_POINTS) -> np.ndarray:
    """Indices of at most ``limit`` evenly spread samples of ``n`` (first and last kept)."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(int))


def finite_list(x: Any, digits: int = 5) -> list:
    """Array as (nested) lists rounded to ``digits``, non-finite values as None (JSON has no NaN)."""
    a = np.round(np.asarray(x, dtype=float), digits)
    obj = a.astype(object)
    obj[~np.isfinite(a)] = None
    return obj.tolist()


def binding(check: Any, joint_names: tuple[str, ...]) -> dict[str, Any]:
    """Which joint and which limit bind a timed motion (the larger ratio of its dense check)."""
    d = check.as_dict() if hasattr(check, "as_dict") else dict(check)
    v, a = float(d.get("max_velocity_ratio") or 0.0), float(d.get("max_acceleration_ratio") or 0.0)
    kind = "velocity" if v >= a else "acceleration"
    j = d.get("worst_velocity_joint" if kind == "velocity" else "worst_acceleration_joint")
    joint = joint_names[int(j)] if j is not None and 0 <= int(j) < len(joint_names) else None
    return {"joint": joint, "limit": kind, "ratio": v if kind == "velocity" else a,
            "velocity_ratio": v, "acceleration_ratio": a}


def check_motion(robot: Any, motion: JointPath) -> dict[str, Any]:
    """The one verdict (:func:`retarget.checks.verdict.check` for ``robot``: limits, speeds, clearance
    >= margin at <= 5 ms, the move from home) with what the page draws: the clearance curve and
    the intervals inside a margin. ``ok`` is the verdict's; save, export and play honour it."""
    model = robot.model
    q = motion.reordered(model.joint_names).positions
    out: dict[str, Any] = {"position_violations": int(limit_violations(q, model.lower, model.upper)),
                           "timed": motion.is_timed}
    if motion.is_timed:
        chk = verify_motion(motion, robot.limits)
        out["limits"] = chk.as_dict()
        out["binding"] = binding(chk, motion.joint_names)

    verdict, rep = check_with_playback(robot, motion)
    if rep is None:  # joints missing or not finite: the verdict says so; the curve needs a playable motion
        rep = check_playback(motion, robot.collision_model)
    out["playback"] = rep.summary()
    idx = decimate_index(rep.times.size)
    out["clearance"] = {"times": finite_list(rep.times[idx] - motion.times[0], 4),
                        "clearance_m": finite_list(rep.clearance_m[idx])}
    out["collision_intervals"] = intervals(rep.times - motion.times[0], rep.clearance_m < 0.0)
    out["limits_ok"] = not any(("limit" in p and "clearance" not in p) for p in verdict.problems)
    out["verdict"] = verdict.as_dict()
    out["ok"] = verdict.ok
    return out


def intervals(times: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """``[[start, end], ...]`` times of the runs where ``mask`` holds."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return []
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return [[round(float(times[a]), 4), round(float(times[b - 1]), 4)] for a, b in zip(edges[::2], edges[1::2])]


def map_demonstration(robot: Any, demo: Any, linear: dict | None, optimised: dict | None, report: Any) -> dict[str, Any]:
    """Map a cleaned demonstration with the chosen methods and evaluate each against it.

    Returns ``{"motions": {method: JointPath}, "evaluations": {method: {summary, per-frame curves}}}``.
    """
    if not linear and not optimised:
        raise InputError("choose at least one mapping: linear and/or optimised")
    model, cm = robot.model, robot.collision_model
    motions: dict[str, JointPath] = {}
    evaluations: dict[str, Any] = {}
    runs = []
    if linear:
        opts = {"mirror": bool(linear.get("mirror")), "model": model}
        if linear.get("preset"):
            opts["preset"] = str(linear["preset"])
        runs.append(("linear", opts))
    if optimised:
        opts = {"mirror": bool(optimised.get("mirror", linear.get("mirror") if linear else False)),
                "model": model, "collision": cm, "mode": str(optimised.get("mode") or "trajectory")}
        runs.append(("optimised", opts))
    for k, (name, opts) in enumerate(runs):
        report(0.05 + 0.8 * k / len(runs), f"mapping: {name}")
        path = robot.stamp(get_method(name)(robot, demo, **opts))
        report(0.05 + 0.8 * (k + 0.7) / len(runs), f"evaluating: {name}")
        ev = evaluate(demo, path, model=model, collision=cm, mirror=opts["mirror"])
        motions[name] = path
        t = path.times - path.times[0]
        evaluations[name] = {
            "summary": summarise_evaluations([ev]),
            "options": {k2: v for k2, v in opts.items() if k2 in ("mirror", "preset", "mode")},
            "times": finite_list(t, 4),
            "pose_error_deg": finite_list(np.nanmean(np.where(np.isfinite(ev.pose_error_deg), ev.pose_error_deg, np.nan), axis=1)
                                          if np.isfinite(ev.pose_error_deg).any() else np.full(len(t), np.nan), 3),
            "clearance_m": finite_list(ev.clearance_m),
            "collision_intervals": intervals(t, ev.clearance_m < 0.0),
            "collision_frames": [int(i) for i in np.flatnonzero(ev.clearance_m < 0.0)],
        }
    return {"motions": motions, "evaluations": evaluations}


def time_path(robot: Any, motion: JointPath, policy: str, transitions: bool, report: Any) -> tuple[JointPath, dict[str, Any]]:
    """Time under the servo limits (collision-safe smoothing), optional transitions from/to home
    (collision-checked), PID-tracked execution on the simulated servo. The 5 ms playback check of
    the result is :func:`check_motion`'s (the caller's)."""
    if policy not in ("optimal", "demonstrated"):
        raise UnknownNameError("timing policy", policy, ("optimal", "demonstrated"))
    cm = robot.collision_model
    profile = robot.profile
    limits = motion_limits(motion, robot.limits)
    report(0.1, f"timing ({policy}) under the servo limits")
    timed = time_motion(motion, policy=policy, limits=limits, collision_model=cm)
    core_s = timed.duration_s
    if transitions:
        report(0.55, "transitions from and to home (collision-checked)")
        timed = with_transitions(timed, limits=limits, collision_model=cm)
    timed = profile.stamp(timed, timed=True)
    report(0.8, "executing on the simulated servo (PID + feed-forward)")
    res = execute_timed(timed, limits=robot.limits)  # the studio's robot, in every job thread
    idx = decimate_index(res.times.size)
    tim = timed.diagnostics.get("timing", {})
    info = {"policy": policy, "transitions": bool(transitions), "duration_s": timed.duration_s,
            "motion_s": core_s, "source_duration_s": motion.duration_s, "samples": timed.n_frames,
            "report": list(tim.get("report", [])), "smooth_sigma": tim.get("smooth_sigma"),
            "execution": {k: v for k, v in res.to_dict().items() if k not in ("playback", "plot")},
            "executed": {"times": finite_list(res.times[idx] - res.times[0], 4),
                         "joint_names": list(res.joint_names),
                         "reference_deg": finite_list(np.degrees(res.reference[idx]), 3),
                         "measured_deg": finite_list(np.degrees(res.measured[idx]), 3)}}
    return timed, info


def play_motion(robot: Any, motion: JointPath, report: Any, *, force: bool = False,
                stop: Any = None) -> dict[str, Any]:
    """Play on QTrobot when a ROS master answers at ``ROS_MASTER_URI``, else a dry run
    (:class:`retarget.backends.ros.backend.DryRunRobot`: what would be sent, nothing moves).
    ``stop`` (a ``threading.Event``): when set, the robot stops and holds its pose (the page's Stop)."""
    import os


    limits = command_limits(robot)
    cm = robot.collision_model
    verdict = check(robot, motion)
    if not verdict.ok and not force:
        raise VerificationError(f"not played: {verdict.line()}")
    mode, note = "dry-run", "no ROS master configured (ROS_MASTER_URI unset)"
    if os.environ.get("ROS_MASTER_URI"):
        from retarget.backends.ros.env import MasterUnreachableError, check_master

        try:
            check_master(timeout=1.0)
            mode, note = "ros", f"ROS master at {os.environ['ROS_MASTER_URI']}"
        except (MasterUnreachableError, Exception) as exc:  # noqa: BLE001 - any failure: dry run, said so
            note = f"ROS master unreachable ({exc}); dry run instead"
    report(0.2, f"playing ({mode})")
    if mode == "ros":
        from retarget.backends.ros.backend import RosRobot

        device = RosRobot(node_name="retarget_studio", limits=limits, robot=robot)
        device.wait_for_state()
    else:
        device = DryRunRobot(home_pose(robot), limits=limits, robot=robot)
    rep = play(device, motion, limits=limits, collision_model=cm, stop=stop)
    out = {"mode": mode, "note": note, "notes": list(verdict.notes), "verdict": verdict.as_dict(), **rep.summary()}
    if mode == "dry-run":
        out["commands_sent"] = len(device.sent)
    return out
