"""Demonstrations generated from the robot itself, for round-trip tests and benchmarks.

A smooth random joint trajectory (sums of sinusoids inside the limits, rejected
until every frame is collision-free) is put through the robot's forward
kinematics; the link *directions* are then laid onto a skeleton of human
proportions (shoulder width 0.36 m, upper arm 0.30 m, forearm 0.27 m, neck→head
0.15 m, the paper authors' median performer), optionally with tracker-like
noise on every joint. A perfect retargeting recovers the link directions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retarget.skeleton.demonstration import Demonstration

#: Human proportions (m) used for the synthetic performer.
SHOULDER_HALF_WIDTH_M = 0.18
UPPER_ARM_M = 0.30
FOREARM_M = 0.27
NECK_TO_HEAD_M = 0.15

_JOINTS = ("head", "neck", "collar", "torso", "pelvis", "right_shoulder", "right_elbow", "right_wrist",
           "left_shoulder", "left_elbow", "left_wrist")
_FRAMES = ("RightShoulderRoll_link", "RightElbowRoll_link", "RightHand_link",
           "LeftShoulderRoll_link", "LeftElbowRoll_link", "LeftHand_link", "HeadPitch_link")


def random_joint_path(model: Any, collision: Any, n_frames: int, *, fps: float = 30.0, seed: int = 0,
                      min_clearance_m: float = 0.005, speed: float = 1.0, attempts: int = 200) -> np.ndarray:
    """``(n_frames, nq)`` smooth random configurations (model joint order), all clear.

    Each joint follows a sum of two sinusoids (0.05–0.4 Hz × ``speed``) around a
    random centre, kept 0.05 rad inside the limits. Paths with any frame closer than
    ``min_clearance_m`` are rejected and redrawn.

    Raises:
        RuntimeError: no clear path found in ``attempts`` draws.
    """
    from retarget.mapping.optimised.constraints import CollisionChecker

    checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model)
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(model.lower) + 0.05, np.asarray(model.upper) - 0.05
    t = np.arange(n_frames) / fps
    nq = len(lo)
    for _ in range(attempts):
        centre = rng.uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo))
        Q = np.tile(centre, (n_frames, 1))
        for _k in range(2):
            freq = rng.uniform(0.05, 0.4, nq) * speed
            phase = rng.uniform(0, 2 * np.pi, nq)
            amp = rng.uniform(0.1, 0.3, nq) * (hi - lo) / 2
            Q += amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
        Q = np.clip(Q, lo, hi)
        c, _ = checker.clearances(Q, exact=False)
        if np.all(c >= min_clearance_m):
            seg, _ = checker.segments_clearance(Q)
            if np.all(seg >= 0.0):
                return Q
    raise RuntimeError(f"no collision-free random path in {attempts} draws")


def demonstration_from_robot(model: Any, Q: np.ndarray, *, fps: float = 30.0, noise_m: float = 0.0,
                             seed: int = 0) -> Demonstration:
    """A torso-frame human skeleton whose segment directions are the robot's at ``Q``.

    Args:
        model: robot model (``pinocchio_model``, ``joint_names``).
        Q: ``(N, nq)`` configurations in model joint order.
        noise_m: standard deviation of Gaussian noise added to every joint position (m).
    """
    from solvers.batch_kinematics import BatchKinematics

    kin = BatchKinematics(model.pinocchio_model, model.joint_names, _FRAMES).compute(np.asarray(Q, float))
    P = kin.positions
    N = P.shape[0]

    def u(a: int, b: int) -> np.ndarray:
        v = P[:, b] - P[:, a]
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    pos = np.zeros((N, len(_JOINTS), 3))
    j = {name: i for i, name in enumerate(_JOINTS)}
    pos[:, j["neck"]] = (0.0, 0.0, 0.05)
    pos[:, j["head"]] = pos[:, j["neck"]] + NECK_TO_HEAD_M * kin.rotations[:, 6, :, 2]
    pos[:, j["torso"]] = (0.0, 0.0, -0.25)
    pos[:, j["pelvis"]] = (0.0, 0.0, -0.5)
    for side, (s, e, h), y in (("right", (0, 1, 2), -1.0), ("left", (3, 4, 5), 1.0)):
        pos[:, j[f"{side}_shoulder"]] = (0.0, y * SHOULDER_HALF_WIDTH_M, 0.0)
        pos[:, j[f"{side}_elbow"]] = pos[:, j[f"{side}_shoulder"]] + UPPER_ARM_M * u(s, e)
        pos[:, j[f"{side}_wrist"]] = pos[:, j[f"{side}_elbow"]] + FOREARM_M * u(e, h)
    if noise_m > 0:
        pos = pos + np.random.default_rng(seed).normal(0.0, noise_m, pos.shape)
    ones = np.ones((N, len(_JOINTS)))
    return Demonstration(positions=pos, joint_names=_JOINTS, times=np.arange(N) / fps, valid=ones.astype(bool),
                         confidence=ones, source="", format="synthetic", frame="performer",
                         metadata={"generated_from": "robot", "noise_m": noise_m})


def _unit(v: Any) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def demonstration_through_body(kind: str = "torso", n_frames: int = 40, fps: float = 30.0) -> Demonstration:
    """The right hand sweeping from beside the hip into the body (torso-frame skeleton).

    ``kind="torso"``: the forearm swings across the belly toward the left side — under a
    direction-matching mapping QTrobot's forearm passes through its torso. ``kind="head"``:
    the upper arm rises and the forearm crosses over the top of the head — the robot's
    forearm passes through its head. The left arm hangs still.
    """
    from retarget.errors import UnknownNameError

    targets = {"torso": ((0.25, -0.1, -1.0), (0.35, 1.0, 0.15)), "head": ((0.0, -0.15, 1.0), (0.1, 1.0, 0.1))}
    if kind not in targets:
        raise UnknownNameError("body part", kind, targets)
    names = ("head", "neck", "collar", "pelvis", "right_shoulder", "right_elbow", "right_wrist",
             "left_shoulder", "left_elbow", "left_wrist")
    s = np.linspace(0.0, 1.0, n_frames)[:, None]
    up_t, fore_t = targets[kind]
    upper = _unit((1 - s) * _unit([0.05, -0.3, -1.0]) + s * _unit(up_t))
    fore = _unit((1 - s) * _unit([0.2, -0.1, -1.0]) + s * _unit(fore_t))
    pos = np.zeros((n_frames, len(names), 3))
    pos[:, 1] = (0.0, 0.0, 0.05)
    pos[:, 0] = (0.02, 0.0, 0.2)
    pos[:, 3] = (0.0, 0.0, -0.5)
    pos[:, 4] = (0.0, -SHOULDER_HALF_WIDTH_M, 0.0)
    pos[:, 5] = pos[:, 4] + UPPER_ARM_M * upper
    pos[:, 6] = pos[:, 5] + FOREARM_M * fore
    pos[:, 7] = (0.0, SHOULDER_HALF_WIDTH_M, 0.0)
    pos[:, 8] = pos[:, 7] + UPPER_ARM_M * _unit([0.05, 0.3, -1.0])
    pos[:, 9] = pos[:, 8] + FOREARM_M * _unit([0.2, 0.1, -1.0])
    ones = np.ones((n_frames, len(names)))
    return Demonstration(positions=pos, joint_names=names, times=np.arange(n_frames) / fps,
                         valid=ones.astype(bool), confidence=ones, format="synthetic",
                         metadata={"generated": f"hand through {kind}"})
