"""Hand-built skeletons whose arm links point exactly along chosen directions.

Used by the tests and ``benchmarks/mapping_quality.py`` to check the mappings against the
robot's best reachable pose: every pose is a one-frame, torso-aligned skeleton (x = forward,
y = the performer's left, z = up; metres) with human proportions (those of
:mod:`retarget.mapping.optimised.synthetic`), head straight up above the neck.
"""

from __future__ import annotations

import numpy as np

from retarget.skeleton.demonstration import Demonstration

SHOULDER_HALF_WIDTH_M = 0.18
UPPER_ARM_M = 0.30
FOREARM_M = 0.27

_F, _B, _U, _D = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)
_OUT = (0.0, 1.0, 0.0)  # "sideways": +y for the left arm, mirrored to -y for the right


def _side(v: tuple[float, float, float], side: str) -> np.ndarray:
    """A direction given for the LEFT arm (y = outward), mirrored for the right."""
    x, y, z = v
    out = np.array([x, y if side == "left" else -y, z], dtype=float)
    return out / np.linalg.norm(out)


#: name -> (right upper arm, right forearm, left upper arm, left forearm), each given for its
#: own side with +y = outward (mirrored for the right arm).
CANONICAL_POSES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "arms_down": (_D, _D, _D, _D),
    "arms_forward": (_F, _F, _F, _F),
    "arms_sideways": (_OUT, _OUT, _OUT, _OUT),
    "arms_up": (_U, _U, _U, _U),
    "elbows_90_forearms_forward": (_D, _F, _D, _F),
    "goalpost": (_OUT, _U, _OUT, _U),
    "upper_forward_forearm_up": (_F, _U, _F, _U),
    "upper_sideways_forearm_forward": (_OUT, _F, _OUT, _F),
    "one_up_one_down": (_U, _U, _D, _D),
    # our own: a diagonal reach forward-out-up, a "W" (upper arms out and down 30°, forearms
    # up), and hands in front of the belly (forearms pointing inward).
    "diagonal_reach": ((0.6, 0.6, 0.5), (0.7, 0.4, 0.6), (0.6, 0.6, 0.5), (0.7, 0.4, 0.6)),
    "w_pose": ((0.0, 0.87, -0.5), _U, (0.0, 0.87, -0.5), _U),
    "hands_in_front": ((0.2, 0.1, -1.0), (0.6, -0.8, 0.1), (0.2, 0.1, -1.0), (0.6, -0.8, 0.1)),
}

_JOINTS = ("head", "neck", "collar", "torso", "pelvis", "right_shoulder", "right_elbow", "right_wrist",
           "left_shoulder", "left_elbow", "left_wrist")


def arm_directions(name: str) -> np.ndarray:
    """``(4, 3)`` unit directions (right upper, right fore, left upper, left fore) of a pose."""
    ru, rf, lu, lf = CANONICAL_POSES[name]
    return np.stack([_side(ru, "right"), _side(rf, "right"), _side(lu, "left"), _side(lf, "left")])


def skeleton_from_directions(directions: np.ndarray, *, head_pitch_deg: float = 0.0,
                             fps: float = 30.0) -> Demonstration:
    """Skeleton(s) whose arm links point along ``directions`` (``(4, 3)`` or ``(N, 4, 3)``).

    ``head_pitch_deg`` bows the neck -> head link forward (+) in the sagittal plane.
    """
    D = np.asarray(directions, dtype=float)
    if D.ndim == 2:
        D = D[None]
    D = D / np.linalg.norm(D, axis=-1, keepdims=True)
    N = D.shape[0]
    j = {n: i for i, n in enumerate(_JOINTS)}
    pos = np.zeros((N, len(_JOINTS), 3))
    a = np.radians(head_pitch_deg)
    pos[:, j["neck"]] = (0.0, 0.0, 0.05)
    pos[:, j["head"]] = pos[:, j["neck"]] + 0.15 * np.array([np.sin(a), 0.0, np.cos(a)])
    pos[:, j["torso"]] = (0.0, 0.0, -0.25)
    pos[:, j["pelvis"]] = (0.0, 0.0, -0.5)
    for k, (side, y) in enumerate((("right", -1.0), ("left", 1.0))):
        s = pos[:, j[f"{side}_shoulder"]] = (0.0, y * SHOULDER_HALF_WIDTH_M, 0.0)
        pos[:, j[f"{side}_elbow"]] = np.asarray(s) + UPPER_ARM_M * D[:, 2 * k]
        pos[:, j[f"{side}_wrist"]] = pos[:, j[f"{side}_elbow"]] + FOREARM_M * D[:, 2 * k + 1]
    ones = np.ones((N, len(_JOINTS)))
    return Demonstration(positions=pos, joint_names=_JOINTS, times=np.arange(N) / fps, valid=ones.astype(bool),
                         confidence=ones, format="synthetic", frame="performer",
                         metadata={"generated": "canonical pose"})


def canonical_skeleton(name: str, **kwargs: float) -> Demonstration:
    """The one-frame skeleton of a named pose (:data:`CANONICAL_POSES`)."""
    return skeleton_from_directions(arm_directions(name), **kwargs)
