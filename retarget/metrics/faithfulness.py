"""Is a robot motion a faithful rendering of the performer's? Checks of issue 12.

* :func:`branch_flips`: frames where an arm joint of the robot moves more than
  :data:`FLIP_JOINT_DEG` between two frames while the performer's arm links (upper arm and
  forearm, torso frame) turn by less than half of that: the robot swings the long way round
  although the performer barely moved.
* :func:`needless_steps`: frames where an arm joint steps more than :data:`NEEDLESS_JOINT_DEG`
  while that arm's links turn by less than :data:`NEEDLESS_RATIO` of the step - the robot's own
  links (the joint spun the arm about itself: the shoulder pitch of an arm along the shoulder
  line, the elbow of a straight arm) or the performer's (the robot moved although the performer
  did not). Issue 24: such steps make timing slow the whole motion for a spin nobody asked for.
* :func:`head_limit_fraction`: share of frames with HeadPitch within
  :data:`NEAR_LIMIT_DEG` of one of its limits (a head pinned to the floor or the ceiling).
* :func:`facing_angle_deg`: the median angle between the performer's chest normal and the
  performer frame's forward axis (x: towards the sensor for the depth formats): below
  :data:`FACING_DEG` the performer faces the sensor.

All functions take a :class:`~retarget.skeleton.demonstration.Demonstration` (any frame) and
a :class:`~retarget.motion.path.JointPath` (radians); degrees out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.motion.path import JointPath
from retarget.skeleton.demonstration import Demonstration
from retarget.mapping.links import ROBOT_ARM_FRAMES, robot_frames
from retarget.metrics.pose import ARM_LINKS, human_directions, prepare
from retarget.skeleton.body_frame import torso_origin_and_rotation
from solvers.batch_kinematics import BatchKinematics

FLIP_JOINT_DEG = 45.0
NEEDLESS_JOINT_DEG = 20.0
NEEDLESS_RATIO = 1.0 / 3.0
NEAR_LIMIT_DEG = 1.0
FACING_DEG = 45.0

_ARM = {"right": ("RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll"),
        "left": ("LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll")}


def _link_turn_deg(dirs: np.ndarray) -> np.ndarray:
    """``(N-1,)`` angle (deg) each unit direction ``(N, 3)`` turns between frames (NaN-safe: 0)."""
    c = np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1.0, 1.0)
    return np.nan_to_num(np.degrees(np.arccos(c)))


def branch_flips(demo: Demonstration, path: JointPath, *, mirror: bool = False) -> list[dict[str, Any]]:
    """Every branch flip: ``{"frame", "joint", "joint_step_deg", "link_turn_deg"}``.

    ``frame`` is the later of the two frames; the link turn is the larger of the upper arm's
    and the forearm's turn of the arm that drives the joint (after mirroring, if asked). It is
    measured on the positions as recorded, low-confidence joints included: a tracker's guess
    for an occluded arm is still where the performer's arm was drawn, and what a mapping that
    follows positions follows; masking it (turn 0) would count every re-acquisition of a
    moving arm as a flip. Where a position is missing (NaN) the turn counts as 0.
    """
    torso = prepare(demo, mirror=mirror)
    dirs, _valid = human_directions(torso.replace(valid=np.ones_like(torso.valid, dtype=bool)), ARM_LINKS)
    q = np.degrees(path.reordered(tuple(path.joint_names)).positions)
    names = list(path.joint_names)
    out: list[dict[str, Any]] = []
    for k, side in enumerate(("right", "left")):
        turn = np.maximum(_link_turn_deg(dirs[:, 2 * k]), _link_turn_deg(dirs[:, 2 * k + 1]))
        for joint in _ARM[side]:
            step = np.abs(np.diff(q[:, names.index(joint)]))
            for f in np.flatnonzero((step > FLIP_JOINT_DEG) & (turn < 0.5 * step)):
                out.append({"frame": int(f + 1), "joint": joint, "joint_step_deg": float(step[f]),
                            "link_turn_deg": float(turn[f])})
    return sorted(out, key=lambda d: d["frame"])


def needless_steps(demo: Demonstration, path: JointPath, *, model: Any,
                   mirror: bool = False) -> list[dict[str, Any]]:
    """Every needless step: ``{"frame", "joint", "joint_step_deg", "robot_link_turn_deg",
    "link_turn_deg"}``.

    A step of an arm joint into ``frame`` (the later frame) is needless when it is larger than
    :data:`NEEDLESS_JOINT_DEG` while the smaller of two link turns is below
    :data:`NEEDLESS_RATIO` of it: the robot arm's own links (upper arm and forearm by ``model``'s
    forward kinematics: the larger of the two turns) and the performer's (as in
    :func:`branch_flips`: positions as recorded, after mirroring if asked). ``model`` is a
    ``solvers.robot_model.RobotModel`` (``pinocchio_model``, ``joint_names``).
    """
    from retarget.mapping.links import ARM_LINKS, human_directions, prepare, robot_directions

    if demo.n_frames != path.n_frames:
        raise ValueError(f"demonstration has {demo.n_frames} frames, motion has {path.n_frames}")
    torso = prepare(demo, mirror=mirror)
    human, _valid = human_directions(torso.replace(valid=np.ones_like(torso.valid, dtype=bool)), ARM_LINKS)
    q_model = path.reordered(tuple(model.joint_names)).positions
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, robot_frames(ARM_LINKS)).compute(q_model)
    robot = robot_directions(kin, ARM_LINKS)
    q = np.degrees(q_model)
    names = list(model.joint_names)
    out: list[dict[str, Any]] = []
    for k, side in enumerate(("right", "left")):
        h_turn = np.maximum(_link_turn_deg(human[:, 2 * k]), _link_turn_deg(human[:, 2 * k + 1]))
        r_turn = np.maximum(_link_turn_deg(robot[:, 2 * k]), _link_turn_deg(robot[:, 2 * k + 1]))
        for joint in _ARM[side]:
            step = np.abs(np.diff(q[:, names.index(joint)]))
            bad = (step > NEEDLESS_JOINT_DEG) & (np.minimum(h_turn, r_turn) < NEEDLESS_RATIO * step)
            for f in np.flatnonzero(bad):
                out.append({"frame": int(f + 1), "joint": joint, "joint_step_deg": float(step[f]),
                            "robot_link_turn_deg": float(r_turn[f]), "link_turn_deg": float(h_turn[f])})
    return sorted(out, key=lambda d: d["frame"])


def needless_step_frames(demo: Demonstration, path: JointPath, *, model: Any, mirror: bool = False) -> np.ndarray:
    """``(N,)`` bool per frame: some arm joint took a needless step into it (:func:`needless_steps`)."""
    out = np.zeros(path.n_frames, dtype=bool)
    for d in needless_steps(demo, path, model=model, mirror=mirror):
        out[d["frame"]] = True
    return out


def head_limit_fraction(path: JointPath, lower_rad: float, upper_rad: float) -> float:
    """Fraction of frames with HeadPitch within :data:`NEAR_LIMIT_DEG` of ``lower``/``upper``."""
    hp = path.positions[:, list(path.joint_names).index("HeadPitch")]
    tol = np.radians(NEAR_LIMIT_DEG)
    near = (hp <= lower_rad + tol) | (hp >= upper_rad - tol)
    return float(np.mean(near)) if near.size else 0.0


def facing_angle_deg(demo: Demonstration) -> float:
    """Median angle (deg) between the torso's forward axis and the performer frame's x axis."""
    if demo.frame == "torso":
        return 0.0
    _o, R = torso_origin_and_rotation(demo)
    fwd = R[:, :, 0]
    horiz = np.hypot(fwd[:, 0], fwd[:, 1])
    ok = horiz > 1e-6
    if not ok.any():
        return float("nan")
    return float(np.median(np.degrees(np.arccos(np.clip(fwd[ok, 0] / horiz[ok], -1.0, 1.0)))))


def best_reachable_arm_error(model: Any, directions: np.ndarray, step_deg: float = 3.0) -> np.ndarray:
    """``(P, 2)`` per pose and arm (right, left), the smallest upper-arm + forearm direction error
    (deg) the robot can reach, by brute force over a ``step_deg`` grid of the arm's three joints.

    ``directions`` is ``(P, 4, 3)`` unit vectors in base_link: right upper arm, right forearm,
    left upper arm, left forearm. Uses the robot's full forward kinematics and nothing of the
    mapping, so it is an independent reference for the mapping's per-frame optimum.
    """
    names = list(model.joint_names)
    out = np.empty((directions.shape[0], 2))
    for k, side in enumerate(("right", "left")):
        prefix = "Right" if side == "right" else "Left"
        cols = [names.index(prefix + j) for j in ("ShoulderPitch", "ShoulderRoll", "ElbowRoll")]
        axes = [np.arange(model.lower[c], model.upper[c] + 1e-9, np.radians(step_deg)) for c in cols]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        kin = BatchKinematics(model.pinocchio_model, model.joint_names, ROBOT_ARM_FRAMES[side])
        best = np.full(directions.shape[0], np.inf)
        for s in range(0, grid.shape[0], 2048):  # chunks keep the (P, chunk) error table small
            q = np.zeros((min(2048, grid.shape[0] - s), len(names)))
            q[:, cols] = grid[s:s + 2048]
            p = kin.compute(q).positions
            u = p[:, 1] - p[:, 0]
            f = p[:, 2] - p[:, 1]
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            f /= np.linalg.norm(f, axis=1, keepdims=True)
            e = (np.degrees(np.arccos(np.clip(directions[:, 2 * k] @ u.T, -1, 1)))
                 + np.degrees(np.arccos(np.clip(directions[:, 2 * k + 1] @ f.T, -1, 1))))
            best = np.minimum(best, e.min(axis=1))
        out[:, k] = best
    return out
