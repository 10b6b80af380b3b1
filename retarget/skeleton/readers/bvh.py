"""Biovision hierarchy (BVH) motion capture, with full forward kinematics.

The parser is generic: any hierarchy, any number and order of channels per
joint, ``End Site`` leaves. Per joint and frame the local transform is

* translation = the joint's position channels where it has them (they replace
  the OFFSET, which is how files that give every joint 6 channels write it),
  otherwise its OFFSET;
* rotation = product of the elementary rotations in the order the channels are
  listed (``Zrotation Xrotation Yrotation`` -> ``Rz @ Rx @ Ry``, degrees,
  column vectors, parent-to-child);

and ``R_world = R_parent @ R_local``, ``p_world = p_parent + R_parent @ t_local``.
End sites with a non-zero offset become extra points named ``<joint>_end``.

Axes default to the Bandai Namco convention (+Y up, the character faces +Z,
its left is +X) and centimetres; both can be overridden (``read(path,
to_performer=..., scale=...)``). Joint names are matched case-insensitively,
ignoring namespace prefixes such as ``mixamorig:``, against
:data:`BVH_NAME_CANDIDATES` (Bandai Namco, CMU and Mixamo names).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retarget.errors import InputError
from retarget.skeleton.demonstration import Demonstration
from retarget.skeleton.readers._common import build_demonstration, read_text, rows_to_array
from retarget.skeleton.body_frame import torso_rotation

FORMAT = "bvh"

#: +Y up, faces +Z, left = +X  ->  performer x = +Z, y = +X, z = +Y (det +1).
BVH_TO_PERFORMER = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
CM_TO_M = 0.01

#: canonical -> candidate source names, first present wins (lower case, no prefix).
BVH_NAME_CANDIDATES: dict[str, tuple[str, ...]] = {
    "pelvis": ("hips", "hip", "pelvis"),
    "torso": ("chest", "spine1", "spine2", "spine"),
    # a BVH "Neck" joint sits at the base of the neck and "Head" at the top of the
    # neck (skull base); the canonical head point (centre of the head, as depth
    # trackers give it) is the Head end site, or if that has zero length, a point
    # synthesised from the Head joint's rotation (see HEAD_CENTRE_CM)
    "collar": ("neck",),
    "neck": ("head",),
    "head": ("head_end", "head_centre"),
    "left_collar": ("shoulder_l", "leftshoulder", "lcollar", "l_collar", "leftcollar"),
    "left_shoulder": ("upperarm_l", "leftarm", "leftupperarm", "lshoulder", "l_shoulder"),
    "left_elbow": ("lowerarm_l", "leftforearm", "leftlowerarm", "lelbow", "l_elbow"),
    "left_wrist": ("hand_l", "lefthand", "lwrist", "l_wrist"),
    "left_hand": ("hand_l_end", "lefthand_end", "lefthandend", "lhand", "l_hand"),
    "right_collar": ("shoulder_r", "rightshoulder", "rcollar", "r_collar", "rightcollar"),
    "right_shoulder": ("upperarm_r", "rightarm", "rightupperarm", "rshoulder", "r_shoulder"),
    "right_elbow": ("lowerarm_r", "rightforearm", "rightlowerarm", "relbow", "r_elbow"),
    "right_wrist": ("hand_r", "righthand", "rwrist", "r_wrist"),
    "right_hand": ("hand_r_end", "righthand_end", "righthandend", "rhand", "r_hand"),
    "left_hip": ("upperleg_l", "leftupleg", "leftupperleg", "lhip", "l_hip"),
    "left_knee": ("lowerleg_l", "leftleg", "leftlowerleg", "lknee", "l_knee"),
    "left_ankle": ("foot_l", "leftfoot", "lankle", "l_ankle"),
    "left_foot": ("toes_l", "lefttoebase", "lefttoe", "ltoe", "l_toe"),
    "right_hip": ("upperleg_r", "rightupleg", "rightupperleg", "rhip", "r_hip"),
    "right_knee": ("lowerleg_r", "rightleg", "rightlowerleg", "rknee", "r_knee"),
    "right_ankle": ("foot_r", "rightfoot", "rankle", "r_ankle"),
    "right_foot": ("toes_r", "righttoebase", "righttoe", "rtoe", "r_toe"),
}

#: Distance (cm) from the skull base (BVH ``Head`` joint) to the synthesised head
#: centre, along the neck direction turned by the Head joint's own rotation, so
#: that nodding the head moves the canonical ``head`` point. Approximate anatomy.
HEAD_CENTRE_CM = 8.0

#: collar (neck base) = midpoint of the clavicle roots when the file has no Neck joint.
DERIVED = {"collar": ("left_collar", "right_collar")}

_AXES = {"x": 0, "y": 1, "z": 2}
_CHANNELS = {f"{a}{kind}" for a in "xyz" for kind in ("position", "rotation")}


@dataclass
class BvhJoint:
    name: str
    parent: int  # -1 for a root
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0  # column of its first channel in a MOTION line
    line: int = 0
    end_site: bool = False


def looks_like(head: str) -> bool:
    return head.lstrip().upper().startswith("HIERARCHY")


def _key(name: str) -> str:
    return name.split(":")[-1].split("|")[-1].strip().lower()


def parse_hierarchy(lines: list[str], file: str) -> tuple[list[BvhJoint], int]:
    """Joints (parents before children) and the index of the MOTION line."""
    joints: list[BvhJoint] = []
    stack: list[int] = []
    n_channels = 0
    pending: BvhJoint | None = None
    i = 0
    while i < len(lines):
        lineno = i + 1
        tok = lines[i].split()
        i += 1
        if not tok:
            continue
        word = tok[0].upper()
        if lineno == 1 or (not joints and word == "HIERARCHY"):
            if word != "HIERARCHY":
                raise InputError("BVH must start with HIERARCHY", file=file, line=lineno)
            continue
        if word in ("ROOT", "JOINT"):
            if word == "JOINT" and not stack:
                raise InputError("JOINT outside any ROOT", file=file, line=lineno)
            if len(tok) < 2:
                raise InputError(f"{word} without a name", file=file, line=lineno)
            pending = BvhJoint(" ".join(tok[1:]), stack[-1] if stack else -1, np.zeros(3), line=lineno)
        elif word == "END":
            if not stack:
                raise InputError("End Site outside any joint", file=file, line=lineno)
            parent = joints[stack[-1]]
            pending = BvhJoint(f"{parent.name}_end", stack[-1], np.zeros(3), line=lineno, end_site=True)
        elif word == "{":
            if pending is None:
                raise InputError("'{' without ROOT/JOINT/End Site", file=file, line=lineno)
            joints.append(pending)
            stack.append(len(joints) - 1)
            pending = None
        elif word == "}":
            if not stack:
                raise InputError("unbalanced '}'", file=file, line=lineno)
            stack.pop()
        elif word == "OFFSET":
            if not stack or len(tok) != 4:
                raise InputError("OFFSET needs 3 numbers inside a joint", file=file, line=lineno)
            j = joints[stack[-1]]
            try:
                j.offset = np.array([float(v) for v in tok[1:]])
            except ValueError:
                raise InputError(f"OFFSET {' '.join(tok[1:])!r} is not numeric", file=file,
                                 line=lineno, joint=j.name) from None
            if not np.isfinite(j.offset).all():
                raise InputError("OFFSET is not finite", file=file, line=lineno, joint=j.name)
        elif word == "CHANNELS":
            if not stack or joints[stack[-1]].end_site:
                raise InputError("CHANNELS outside a joint", file=file, line=lineno)
            j = joints[stack[-1]]
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise InputError("CHANNELS needs a count", file=file, line=lineno, joint=j.name) from None
            names = [c.lower() for c in tok[2:]]
            if len(names) != n or any(c not in _CHANNELS for c in names):
                raise InputError(f"CHANNELS {n} but got {' '.join(tok[2:])!r} (valid channels: "
                                 f"{', '.join(sorted(_CHANNELS))})", file=file, line=lineno,
                                 joint=j.name)
            j.channels, j.first_channel = names, n_channels
            n_channels += n
        elif word == "MOTION":
            if stack:
                raise InputError("MOTION before the hierarchy is closed", file=file, line=lineno)
            if not joints:
                raise InputError("no joints in HIERARCHY", file=file, line=lineno)
            return joints, i - 1
        else:
            raise InputError(f"unexpected {tok[0]!r} in HIERARCHY", file=file, line=lineno)
    raise InputError("no MOTION section (file truncated?)", file=file, line=len(lines))


def _elementary(axis: int, deg: np.ndarray) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3  # cyclic, so that Ry has +sin at [0, 2]
    r[..., axis, axis] = 1.0
    r[..., i, i], r[..., i, j], r[..., j, i], r[..., j, j] = c, -s, s, c
    return r


def forward_kinematics(joints: list[BvhJoint], motion: np.ndarray) -> np.ndarray:
    """``(frames, joints, 3)`` world positions (source units and axes)."""
    return forward_kinematics_with_rotations(joints, motion)[0]


def forward_kinematics_with_rotations(joints: list[BvhJoint],
                                      motion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``(frames, joints, 3)`` and rotations ``(frames, joints, 3, 3)``."""
    t = motion.shape[0]
    rot_w = np.empty((len(joints), t, 3, 3))
    pos_w = np.empty((len(joints), t, 3))
    for k, j in enumerate(joints):
        trans = np.broadcast_to(j.offset, (t, 3)).copy()
        rot = np.broadcast_to(np.eye(3), (t, 3, 3))
        for c, ch in enumerate(j.channels):
            values = motion[:, j.first_channel + c]
            axis = _AXES[ch[0]]
            if ch.endswith("position"):
                trans[:, axis] = values
            else:
                rot = rot @ _elementary(axis, values)
        if j.parent < 0:
            rot_w[k], pos_w[k] = rot, trans
        else:
            rp = rot_w[j.parent]
            rot_w[k] = rp @ rot
            pos_w[k] = pos_w[j.parent] + np.einsum("tij,tj->ti", rp, trans)
    return pos_w.transpose(1, 0, 2), rot_w.transpose(1, 0, 2, 3)


def read(path: str | Path, *, to_performer: np.ndarray = BVH_TO_PERFORMER,
         scale: float = CM_TO_M) -> Demonstration:
    """Read a BVH file into a performer-frame :class:`Demonstration` (metres)."""
    file = str(path)
    lines = read_text(path).splitlines()
    joints, m = parse_hierarchy(lines, file)
    n_channels = sum(len(j.channels) for j in joints)
    header: dict[str, str] = {}
    i = m + 1
    while i < len(lines) and len(header) < 2:
        text = lines[i].strip()
        i += 1
        if not text:
            continue
        key, sep, value = text.partition(":")
        if not sep or key.strip().lower() not in ("frames", "frame time"):
            raise InputError("expected 'Frames: N' and 'Frame Time: s' after MOTION",
                             file=file, line=i)
        header[key.strip().lower()] = value.strip()
    try:
        n_frames = int(header["frames"])
        dt = float(header["frame time"])
    except (KeyError, ValueError):
        raise InputError("bad or missing 'Frames:' / 'Frame Time:'", file=file, line=i) from None
    if n_frames <= 0 or not np.isfinite(dt) or dt <= 0:
        raise InputError(f"Frames: {n_frames}, Frame Time: {dt} (need > 0)", file=file, line=i)
    rows, numbers = [], []
    for k in range(i, len(lines)):
        if lines[k].strip():
            rows.append(lines[k].split())
            numbers.append(k + 1)
    if len(rows) != n_frames:
        raise InputError(f"header says {n_frames} frames but {len(rows)} motion lines follow "
                         f"(truncated?)", file=file, line=numbers[-1] if numbers else len(lines),
                         frame=min(len(rows), n_frames))
    owner = [j for j in joints for _ in j.channels]
    for r, cells in enumerate(rows):
        if len(cells) != n_channels:
            raise InputError(f"expected {n_channels} channel values, got {len(cells)}",
                             file=file, line=numbers[r], frame=r)
    motion = rows_to_array(rows, file=file, first_line=numbers,
                           describe=lambda r, c: (owner[c].channels[c - owner[c].first_channel],
                                                  owner[c].name, r))
    positions, rotations = forward_kinematics_with_rotations(joints, motion)
    # end sites at their joint (zero offset) would duplicate it: drop them
    keep = [k for k, j in enumerate(joints) if not (j.end_site and not np.any(j.offset))]
    source_names = [joints[k].name for k in keep]
    pos = positions[:, keep]
    head = next((k for k, j in enumerate(joints) if _key(j.name) == "head" and not j.end_site), None)
    has_end = any(j.end_site and j.parent == head and np.any(j.offset) for j in joints)
    if head is not None and not has_end and np.linalg.norm(joints[head].offset) > 0:
        u = joints[head].offset / np.linalg.norm(joints[head].offset)
        centre = positions[:, head] + rotations[:, head] @ (u * HEAD_CENTRE_CM * CM_TO_M / scale)
        pos = np.concatenate([pos, centre[:, None]], axis=1)
        source_names.append("Head_centre")
    by_key = {_key(n): n for n in source_names}
    name_map = {}
    for canon, candidates in BVH_NAME_CANDIDATES.items():
        hit = next((by_key[c] for c in candidates if c in by_key), None)
        if hit is not None and hit not in name_map:
            name_map[hit] = canon
    ones = np.ones(pos.shape[:2])
    demo = build_demonstration(
        path=file, fmt=FORMAT, source_names=source_names, name_map=name_map, positions=pos,
        valid=ones.astype(bool), confidence=ones, times=np.arange(n_frames) * dt,
        to_performer=to_performer, scale=scale, derived=DERIVED,
        metadata={"sensor": "optical motion capture (BVH)", "source_units": "cm" if scale == CM_TO_M else f"x{scale} m",
                  "frame_time_s": dt, "label": _label(Path(file).stem),
                  "bvh_joints": [j.name for j in joints if not j.end_site]})
    if head is not None:
        demo = demo.replace(head_rotation=_head_rotation(joints, motion, rotations[:, head], demo, to_performer))
    return demo


def _head_rotation(joints: list[BvhJoint], motion: np.ndarray, head_world: np.ndarray, demo: Demonstration,
                   to_performer: np.ndarray) -> np.ndarray | None:
    """``(frames, 3, 3)`` head orientation in performer axes (columns face forward, left, up).

    A rig's bone-local axes are not the face's: at zero rotation (every joint's rotation
    channels 0) the head's local axes are the world's, and the face looks where the rest
    pose's torso faces (its torso frame, from the same canonical joints). So the face axes in
    head-local coordinates are the rest torso axes, and at time t the head's world rotation
    turns them. None when the rest pose has no torso frame.
    """
    rest = motion[:1].copy()
    for j in joints:
        for i, ch in enumerate(j.channels):
            if ch.lower().endswith("rotation"):
                rest[0, j.first_channel + i] = 0.0
    rest_positions, _ = forward_kinematics_with_rotations(joints, rest)
    idx = {_key(j.name): k for k, j in enumerate(joints)}
    src = demo.metadata.get("source_joints", {})
    M = np.asarray(to_performer, dtype=float)
    names = [n for n in demo.joint_names if n in src and _key(src[n]) in idx]
    if not names:
        return None
    pos = np.stack([rest_positions[0, idx[_key(src[n])]] for n in names])[None] @ M.T
    ones = np.ones((1, len(names)))
    try:
        T0 = torso_rotation(Demonstration(positions=pos, joint_names=tuple(names), times=[0.0], valid=ones.astype(bool),
                                          confidence=ones))[0]
    except Exception:  # a rest pose without shoulders or spine: no orientation
        return None
    return (M @ head_world @ M.T) @ T0



def _label(stem: str) -> str:
    m = re.match(r"dataset-\d+_([^_]+)_", stem)
    return m.group(1) if m else stem
