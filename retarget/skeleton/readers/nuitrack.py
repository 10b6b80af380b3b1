"""Nuitrack joint tables and axis conventions (shared by the Nuitrack readers and ROS).

Raw Nuitrack ``real`` coordinates have the origin at the sensor, +x toward the
sensor's right (image right, i.e. the right of the camera looking out, which
is the *left* of a subject facing it), +y up, +z away from the sensor. That
triad is left-handed; a subject facing the sensor has forward = -z, left = +x,
up = +y, so the conversion to the performer frame is a reflection (det -1):
``p_performer = (-z, x, y)``. The C++/ROS API gives millimetres, the CSV
Recorder metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from retarget.errors import InputError

#: ``JointType`` enum (Nuitrack ``Skeleton.h``), index -> name.
NUITRACK_JOINT_TYPES: tuple[str, ...] = (
    "JOINT_NONE", "JOINT_HEAD", "JOINT_NECK", "JOINT_TORSO", "JOINT_WAIST",
    "JOINT_LEFT_COLLAR", "JOINT_LEFT_SHOULDER", "JOINT_LEFT_ELBOW", "JOINT_LEFT_WRIST",
    "JOINT_LEFT_HAND", "JOINT_LEFT_FINGERTIP",
    "JOINT_RIGHT_COLLAR", "JOINT_RIGHT_SHOULDER", "JOINT_RIGHT_ELBOW", "JOINT_RIGHT_WRIST",
    "JOINT_RIGHT_HAND", "JOINT_RIGHT_FINGERTIP",
    "JOINT_LEFT_HIP", "JOINT_LEFT_KNEE", "JOINT_LEFT_ANKLE", "JOINT_LEFT_FOOT",
    "JOINT_RIGHT_HIP", "JOINT_RIGHT_KNEE", "JOINT_RIGHT_ANKLE", "JOINT_RIGHT_FOOT",
)  # fmt: skip

#: Nuitrack name -> canonical (JOINT_NONE and fingertips are dropped). Nuitrack
#: reports one collar point under both collar names; ``collar`` is derived as the
#: midpoint of the two (see :data:`NUITRACK_DERIVED`).
NUITRACK_TO_CANONICAL: dict[str, str] = {
    "JOINT_HEAD": "head", "JOINT_NECK": "neck", "JOINT_TORSO": "torso", "JOINT_WAIST": "pelvis",
    "JOINT_LEFT_COLLAR": "left_collar", "JOINT_LEFT_SHOULDER": "left_shoulder",
    "JOINT_LEFT_ELBOW": "left_elbow", "JOINT_LEFT_WRIST": "left_wrist", "JOINT_LEFT_HAND": "left_hand",
    "JOINT_RIGHT_COLLAR": "right_collar", "JOINT_RIGHT_SHOULDER": "right_shoulder",
    "JOINT_RIGHT_ELBOW": "right_elbow", "JOINT_RIGHT_WRIST": "right_wrist",
    "JOINT_RIGHT_HAND": "right_hand",
    "JOINT_LEFT_HIP": "left_hip", "JOINT_LEFT_KNEE": "left_knee", "JOINT_LEFT_ANKLE": "left_ankle",
    "JOINT_LEFT_FOOT": "left_foot",
    "JOINT_RIGHT_HIP": "right_hip", "JOINT_RIGHT_KNEE": "right_knee",
    "JOINT_RIGHT_ANKLE": "right_ankle", "JOINT_RIGHT_FOOT": "right_foot",
}  # fmt: skip

NUITRACK_DERIVED: dict[str, tuple[str, str]] = {"collar": ("left_collar", "right_collar")}

#: Raw Nuitrack axes -> performer axes: (x, y, z) -> (-z, x, y); det = -1.
NUITRACK_RAW_TO_PERFORMER = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

#: The paper authors' robot-aligned axes (x = away from the camera, y = robot's
#: left, z = up), i.e. raw (z, -x, y): performer = (-x, -y, z), det = +1.
NUITRACK_ROBOT_AXES_TO_PERFORMER = np.diag([-1.0, -1.0, 1.0])


def nuitrack_joint_name(joint_type: int) -> str:
    """``JointType`` number -> Nuitrack name (``1 -> "JOINT_HEAD"``)."""
    if not 0 <= int(joint_type) < len(NUITRACK_JOINT_TYPES):
        raise InputError(f"unknown Nuitrack joint type {joint_type}; valid: 0..{len(NUITRACK_JOINT_TYPES) - 1}")
    return NUITRACK_JOINT_TYPES[int(joint_type)]


def nuitrack_canonical_names(types: Sequence[int]) -> tuple[str | None, ...]:
    """Canonical name of each ``JointType`` number (None for dropped joints)."""
    return tuple(NUITRACK_TO_CANONICAL.get(nuitrack_joint_name(t)) for t in types)


def nuitrack_joint_array_to_performer(types: Sequence[int], real_mm: np.ndarray) -> np.ndarray:
    """Raw Nuitrack joint positions (mm, sensor axes) -> ``(J, 3)`` performer frame, metres.

    Args:
        types: the ``JointType`` of each row (``JointInfo.type`` in the ROS message);
            checked, so that a bad message fails here rather than later.
        real_mm: ``(J, 3)`` ``JointInfo.real`` values in millimetres.

    Returns:
        ``(J, 3)`` rows in the same order: x = performer forward, y = performer
        left, z = up. Use :func:`nuitrack_canonical_names` for the row names.
    """
    p = np.asarray(real_mm, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != len(types):
        raise InputError(f"real_mm must be ({len(types)}, 3), got {p.shape}")
    for t in types:
        nuitrack_joint_name(t)
    if not np.isfinite(p).all():
        row = int(np.argwhere(~np.isfinite(p))[0][0])
        raise InputError("non-finite joint position", joint=nuitrack_joint_name(types[row]))
    return (p @ NUITRACK_RAW_TO_PERFORMER.T) * 1e-3
