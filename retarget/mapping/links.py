"""The human-to-robot link correspondence, shared by the mappings and the metrics.

Which human segment each robot link follows (:data:`ARM_LINKS`, :data:`HEAD_LINK`),
the robot frames of the arm chains, and the one way a demonstration is brought into
the frame every mapping and metric compares in (:func:`prepare`: its torso frame, x
forward, y the performer's left, z up, metres; mirrored if asked). The robot side is
named by URDF frame (``base_link`` axes, the same as the torso frame's), the human side
by canonical joint name, by preference (the first joint present is used).

Below both :mod:`retarget.mapping` and :mod:`retarget.metrics`: it imports neither.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from retarget.skeleton.demonstration import Demonstration


class LinkCorrespondence(NamedTuple):
    """One human segment and the robot link that should point the same way.

    ``human_from``/``human_to`` list canonical joints by preference (first present
    one is used). The robot direction is ``robot_to − robot_from`` (frame origins),
    or, when ``robot_axis`` is set, that axis (0 = x, 1 = y, 2 = z) of ``robot_from``.
    """

    name: str
    human_from: tuple[str, ...]
    human_to: tuple[str, ...]
    robot_from: str
    robot_to: str | None = None
    robot_axis: int | None = None
    sagittal: bool = False  # compare only the x-z (forward-up) components of both directions


ARM_LINKS: tuple[LinkCorrespondence, ...] = (
    LinkCorrespondence("right_upper_arm", ("right_shoulder",), ("right_elbow",),
                       "RightShoulderRoll_link", "RightElbowRoll_link"),
    LinkCorrespondence("right_forearm", ("right_elbow",), ("right_wrist", "right_hand"),
                       "RightElbowRoll_link", "RightHand_link"),
    LinkCorrespondence("left_upper_arm", ("left_shoulder",), ("left_elbow",),
                       "LeftShoulderRoll_link", "LeftElbowRoll_link"),
    LinkCorrespondence("left_forearm", ("left_elbow",), ("left_wrist", "left_hand"),
                       "LeftElbowRoll_link", "LeftHand_link"),
)
# The head is compared in the sagittal plane: QTrobot's head can pitch (nod) and yaw but not
# roll, and a skeleton's neck->head vector carries no yaw, so its sideways tilt must not be
# chased with yaw (which the optimiser would otherwise do, swinging the head on tracker noise).
HEAD_LINK = LinkCorrespondence("head", ("neck", "collar"), ("head",), "HeadPitch_link", robot_axis=2,
                               sagittal=True)
ALL_LINKS: tuple[LinkCorrespondence, ...] = ARM_LINKS + (HEAD_LINK,)

#: Robot frames of the arm chains (shoulder, elbow, hand) per side.
ROBOT_ARM_FRAMES = {
    "right": ("RightShoulderRoll_link", "RightElbowRoll_link", "RightHand_link"),
    "left": ("LeftShoulderRoll_link", "LeftElbowRoll_link", "LeftHand_link"),
}
#: Human joints of the arm chains (shoulder, elbow, hand end of the forearm) per side.
HUMAN_ARM_JOINTS = {
    "right": (("right_shoulder",), ("right_elbow",), ("right_wrist", "right_hand")),
    "left": (("left_shoulder",), ("left_elbow",), ("left_wrist", "left_hand")),
}

#: Projection onto the sagittal (x-z) plane.
SAGITTAL = np.array([1.0, 0.0, 1.0])
#: Human segments shorter than this (m) have no direction.
MIN_SEGMENT_M = 1e-6


def robot_frames(links: Sequence[LinkCorrespondence] = ALL_LINKS) -> tuple[str, ...]:
    """Every robot frame the link directions and arm chains need, each once."""
    out: list[str] = []
    for link in links:
        for f in (link.robot_from, link.robot_to):
            if f is not None and f not in out:
                out.append(f)
    for frames in ROBOT_ARM_FRAMES.values():
        for f in frames:
            if f not in out:
                out.append(f)
    return tuple(out)


def prepare(demo: Demonstration, *, mirror: bool = False) -> Demonstration:
    """The demonstration in its torso frame, mirrored if asked (what every mapping sees).

    Already torso-frame demonstrations are not converted again; this is the one place that
    decides it (mappings, metrics and the angles call it instead of testing ``demo.frame``).
    """
    from retarget.skeleton.body_frame import mirror as mirror_demo
    from retarget.skeleton.body_frame import to_torso_frame

    demo = to_torso_frame(demo)  # unchanged when already in the torso frame
    return mirror_demo(demo) if mirror else demo


def require_torso_frame(demo: Demonstration, what: str) -> None:
    """Raise ``ValueError`` naming ``what`` unless ``demo`` is in its torso frame."""
    if demo.frame != "torso":
        raise ValueError(f"{what} needs a torso-frame demonstration (use retarget.mapping.links.prepare())")


def pick_joint(demo: Demonstration, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """Positions ``(N, 3)`` and validity ``(N,)`` of the first of ``names`` the demonstration has."""
    for name in names:
        if demo.has(name):
            i = demo.index(name)
            return demo.positions[:, i], demo.valid[:, i]
    return None


def human_directions(
    demo: Demonstration, links: Sequence[LinkCorrespondence] = ALL_LINKS
) -> tuple[np.ndarray, np.ndarray]:
    """Unit human segment directions ``(N, L, 3)`` and validity ``(N, L)``.

    ``demo`` must already be in the torso frame (see :func:`prepare`). A link is
    invalid in a frame where either joint is untracked, absent or the segment has
    zero length; its direction is then NaN.
    """
    require_torso_frame(demo, "human_directions")
    N = demo.n_frames
    dirs = np.full((N, len(links), 3), np.nan)
    valid = np.zeros((N, len(links)), dtype=bool)
    ends = [(_first_joint(demo, link.human_from), _first_joint(demo, link.human_to)) for link in links]
    present = [k for k, (a, b) in enumerate(ends) if a is not None and b is not None]
    if not present:
        return dirs, valid
    # every present link at once (the same operations per frame and link as one at a time)
    start, end = [ends[k][0] for k in present], [ends[k][1] for k in present]
    v = np.take(demo.positions, end, axis=1) - np.take(demo.positions, start, axis=1)  # (N, L', 3)
    sagittal = [links[k].sagittal for k in present]
    if any(sagittal):  # (the others times 1: unchanged)
        v = v * np.where(np.array(sagittal)[:, None], SAGITTAL, 1.0)
    n = row_norms(v)
    ok = (np.take(demo.valid, start, axis=1) & np.take(demo.valid, end, axis=1) & (n > MIN_SEGMENT_M)
          & np.isfinite(v[..., 0]) & np.isfinite(v[..., 1]) & np.isfinite(v[..., 2]))
    # the kept segments divided by their lengths (the others by 1, then NaN: no warnings)
    found = np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], np.nan)
    if len(present) == len(links):
        dirs = found
    else:
        dirs[:, present] = found
    valid[:, present] = ok
    return dirs, valid


def row_norms(v: np.ndarray) -> np.ndarray:
    """Euclidean length along the last axis: ``np.linalg.norm(v, axis=-1)``'s own operations
    (``sqrt`` of the sum of squares) without its argument handling (~5 us a call)."""
    return np.sqrt(np.add.reduce(v * v, axis=-1))


def _first_joint(demo: Demonstration, names: Sequence[str]) -> int | None:
    """Index of the first of ``names`` the demonstration has (as :func:`pick_joint` picks), or None."""
    for name in names:
        if demo.has(name):
            return demo.index(name)
    return None


def robot_directions(kin: Any, links: Sequence[LinkCorrespondence] = ALL_LINKS) -> np.ndarray:
    """Unit robot link directions ``(N, L, 3)`` in base_link from a KinematicState."""
    out = np.empty((kin.positions.shape[0], len(links), 3))
    for k, link in enumerate(links):
        a = kin.index(link.robot_from)
        if link.robot_axis is not None:
            v = kin.rotations[:, a, :, link.robot_axis]
        else:
            v = kin.positions[:, kin.index(link.robot_to)] - kin.positions[:, a]
        if link.sagittal:
            v = v * SAGITTAL
        out[:, k] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


def arm_length(demo: Demonstration, side: str) -> float:
    """Median upper-arm + forearm length (m) of a torso-frame demonstration."""
    s, e, h = (pick_joint(demo, names) for names in HUMAN_ARM_JOINTS[side])
    if s is None or e is None or h is None:
        return float("nan")
    ok = s[1] & e[1] & h[1]
    if not ok.any():
        return float("nan")
    lengths = (np.linalg.norm(e[0] - s[0], axis=1) + np.linalg.norm(h[0] - e[0], axis=1))[ok]
    return float(np.median(lengths))


def robot_arm_length(model: Any, side: str) -> float:
    """Upper arm + forearm length of the robot (m), from the model at q = 0."""
    from solvers.batch_kinematics import BatchKinematics

    kin = BatchKinematics(model.pinocchio_model, model.joint_names, robot_frames()).compute(
        np.zeros((1, len(model.joint_names))))
    s, e, h = (kin.positions[0, kin.index(f)] for f in ROBOT_ARM_FRAMES[side])
    return float(np.linalg.norm(e - s) + np.linalg.norm(h - e))
