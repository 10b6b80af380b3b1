"""How well a robot motion reproduces a human demonstration, and whether it is safe.

Every pose metric of the project is defined here once:

* **link directions** (:data:`ARM_LINKS`, :data:`HEAD_LINK`): the human segment
  directions in the torso frame against the robot's link directions in
  ``base_link`` (both frames have x forward, y left, z up, so directions compare
  directly). Upper arm = shoulder→elbow vs ``*ShoulderRoll_link``→``*ElbowRoll_link``;
  forearm = elbow→wrist (hand if there is no wrist) vs ``*ElbowRoll_link``→``*Hand_link``;
  head = neck→head (collar→head) vs the z axis of ``HeadPitch_link``, both projected
  onto the sagittal (x-z) plane: head pitch is matched, sideways tilt is not chased.
* :func:`pose_error_deg`: angle between robot and human directions of the upper
  arms and forearms, degrees, per frame and link.
* :func:`hand_error_norm`: hand position relative to the shoulder, each divided by
  its own arm length (upper arm + forearm), robot minus human, norm — in arm
  lengths. The optimiser matches directions, not this, so it is an independent check.
* :func:`frame_clearance`: per frame, the smallest (distance − margin) over all
  collision pairs, metres; a frame with clearance < 0 counts in ``collision_frames``.
* :func:`limit_violations`: joint values outside the position limits (count of
  frame × joint entries beyond a 1e-6 rad tolerance).
* :func:`jerk_rms`: RMS over frames and joints of the third time derivative,
  rad/s³ (finite differences on the median frame interval).

"Mirror-aware": with ``mirror=True`` the demonstration is reflected first
(:func:`retarget.skeleton.body_frame.mirror`), exactly as the mappings do, so
the robot's left arm is compared with the performer's right arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.mapping.links import (  # noqa: F401  (re-exported: the metrics' link definitions)
    ALL_LINKS,
    ARM_LINKS,
    HEAD_LINK,
    HUMAN_ARM_JOINTS,
    ROBOT_ARM_FRAMES,
    SAGITTAL,
    MIN_SEGMENT_M,
    LinkCorrespondence,
    arm_length,
    human_directions,
    pick_joint,
    prepare,
    require_torso_frame,
    robot_arm_length,
    robot_directions,
    robot_frames,
)
from retarget.motion.path import JointPath
from retarget.robot import clearance_engine
from retarget.skeleton.demonstration import Demonstration
from solvers.batch_kinematics import BatchKinematics


LIMIT_TOLERANCE_RAD = 1e-6


def _kinematics(model: Any, q: np.ndarray):
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, robot_frames())
    return kin.compute(q)


def _path_q(path: JointPath, model: Any) -> np.ndarray:
    return path.reordered(tuple(model.joint_names)).positions


def _check_frames(demo: Demonstration, path: JointPath) -> None:
    if demo.n_frames != path.n_frames:
        raise ValueError(f"demonstration has {demo.n_frames} frames, motion has {path.n_frames}")


def pose_error_deg(demo: Demonstration, path: JointPath, *, model: Any, mirror: bool = False) -> np.ndarray:
    """``(N, 4)`` angle (deg) between robot and human directions of the arm links.

    Order of :data:`ARM_LINKS`; NaN where the human link is invalid.
    """
    _check_frames(demo, path)
    human, valid = human_directions(prepare(demo, mirror=mirror), ARM_LINKS)
    robot = robot_directions(_kinematics(model, _path_q(path, model)), ARM_LINKS)
    cos = np.clip(np.sum(human * robot, axis=2), -1.0, 1.0)
    err = np.degrees(np.arccos(cos))
    return np.where(valid, err, np.nan)


def hand_error_norm(demo: Demonstration, path: JointPath, *, model: Any, mirror: bool = False) -> np.ndarray:
    """``(N, 2)`` hand error in arm lengths, columns (right, left); NaN where untracked."""
    _check_frames(demo, path)
    human = prepare(demo, mirror=mirror)
    kin = _kinematics(model, _path_q(path, model))
    out = np.full((human.n_frames, 2), np.nan)
    for c, side in enumerate(("right", "left")):
        s, _e, h = (pick_joint(human, names) for names in HUMAN_ARM_JOINTS[side])
        length_h = arm_length(human, side)
        if s is None or h is None or not np.isfinite(length_h):
            continue
        fs, _fe, fh = ROBOT_ARM_FRAMES[side]
        rel_r = (kin.positions[:, kin.index(fh)] - kin.positions[:, kin.index(fs)]) / robot_arm_length(model, side)
        rel_h = (h[0] - s[0]) / length_h
        ok = s[1] & h[1]
        out[ok, c] = np.linalg.norm(rel_r - rel_h, axis=1)[ok]
    return out


def frame_clearance(q: np.ndarray, collision: Any) -> np.ndarray:
    """``(N,)`` smallest (distance − margin) over every collision pair per configuration, m.

    Exactly ``collision.min_clearance(q)`` for each row (FCL distances), computed in a
    batch: the vectorised capsule bound skips every pair it proves farther than the
    current minimum (see ``solvers.clearance.BatchClearance.clearances``).
    """
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    batch = clearance_engine(collision)
    if batch is not None:
        return batch.clearances(Q)[0]
    out = np.empty(Q.shape[0])
    for k, qk in enumerate(Q):
        c = collision.min_clearance(qk)
        out[k] = float(c[0] if isinstance(c, tuple) else getattr(c, "clearance", c))
    return out


def limit_violations(q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                     tol: float = LIMIT_TOLERANCE_RAD) -> int:
    """Number of (frame, joint) values outside ``[lower − tol, upper + tol]`` (radians)."""
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    return int(np.sum((Q < np.asarray(lower) - tol) | (Q > np.asarray(upper) + tol)))


def _jerk(path: JointPath) -> np.ndarray:
    """Third finite differences of the joint positions over the median frame interval, rad/s³.

    Key-pose sets (independent poses) and paths of fewer than 4 frames have no jerk.
    """
    if path.n_frames < 4:
        return np.empty(0)
    dt = np.diff(path.times)
    dt = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 0.0
    if dt <= 0:
        return np.empty(0)
    return np.diff(path.positions, n=3, axis=0) / dt**3


def jerk_rms(path: JointPath) -> float:
    """RMS third derivative of the joint positions, rad/s³ (0 when there is none)."""
    jerk = _jerk(path)
    return float(np.sqrt(np.mean(jerk**2))) if jerk.size else 0.0


@dataclass(frozen=True)
class PoseEvaluation:
    """Per-frame pose metrics of one motion (pooled over files by :func:`summarise_evaluations`).

    Attributes:
        pose_error_deg: ``(N, 4)`` arm link direction errors (NaN where untracked).
        hand_error: ``(N, 2)`` hand errors in arm lengths (right, left).
        clearance_m: ``(N,)`` smallest clearance per frame.
        limit_violations: out-of-limit (frame, joint) values.
        jerk_sq_sum: sum of squared jerk values (rad²/s⁶) and ``jerk_count`` their number.
        seconds: time the mapping took (None if not measured).
    """

    pose_error_deg: np.ndarray
    hand_error: np.ndarray
    clearance_m: np.ndarray
    limit_violations: int
    jerk_sq_sum: float
    jerk_count: int
    seconds: float | None = None

    @property
    def frames(self) -> int:
        return int(self.clearance_m.shape[0])


def evaluate(demo: Demonstration, path: JointPath, *, model: Any, collision: Any, mirror: bool = False,
             seconds: float | None = None) -> PoseEvaluation:
    """Every per-frame pose metric of ``path`` against ``demo``."""
    q = _path_q(path, model)
    jerk = _jerk(path) if demo.kind != "key_poses" else np.empty(0)  # independent poses: no path
    return PoseEvaluation(
        pose_error_deg=pose_error_deg(demo, path, model=model, mirror=mirror),
        hand_error=hand_error_norm(demo, path, model=model, mirror=mirror),
        clearance_m=frame_clearance(q, collision),
        limit_violations=limit_violations(q, model.lower, model.upper),
        jerk_sq_sum=float(np.sum(jerk**2)),
        jerk_count=int(jerk.size),
        seconds=seconds,
    )


def summarise_evaluations(evaluations: Sequence[PoseEvaluation]) -> dict[str, float | int | None]:
    """The metrics object of the compare JSON, pooled over frames of all ``evaluations``.

    Keys: frames, pose_error_deg_mean, pose_error_deg_p95, hand_error_norm (mean),
    collision_frames (clearance < 0), min_clearance_m, limit_violations, jerk_rms (rad/s³),
    ms_per_frame (None unless every evaluation was timed).
    """
    evaluations = list(evaluations)
    errs = np.concatenate([e.pose_error_deg.ravel() for e in evaluations]) if evaluations else np.empty(0)
    errs = errs[np.isfinite(errs)]
    hands = np.concatenate([e.hand_error.ravel() for e in evaluations]) if evaluations else np.empty(0)
    hands = hands[np.isfinite(hands)]
    clear = np.concatenate([e.clearance_m for e in evaluations]) if evaluations else np.empty(0)
    frames = int(sum(e.frames for e in evaluations))
    jerk_n = sum(e.jerk_count for e in evaluations)
    timed = evaluations and all(e.seconds is not None for e in evaluations)
    return {
        "frames": frames,
        "pose_error_deg_mean": float(np.mean(errs)) if errs.size else None,
        "pose_error_deg_p95": float(np.percentile(errs, 95)) if errs.size else None,
        "hand_error_norm": float(np.mean(hands)) if hands.size else None,
        "collision_frames": int(np.sum(clear < 0.0)),
        "min_clearance_m": float(np.min(clear)) if clear.size else None,
        "limit_violations": int(sum(e.limit_violations for e in evaluations)),
        "jerk_rms": float(np.sqrt(sum(e.jerk_sq_sum for e in evaluations) / jerk_n)) if jerk_n else 0.0,
        "ms_per_frame": (1e3 * sum(e.seconds for e in evaluations) / frames) if timed and frames else None,
    }


def summarise(
    demo: Demonstration,
    path: JointPath,
    *,
    model: Any,
    collision: Any,
    mirror: bool = False,
    seconds: float | None = None,
) -> dict[str, float | int | None]:
    """Every pose metric of one motion against its demonstration (the compare JSON object)."""
    return summarise_evaluations([evaluate(demo, path, model=model, collision=collision, mirror=mirror,
                                           seconds=seconds)])
