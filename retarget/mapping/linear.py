"""The paper's linear joint mapping (Eq. human_to_robot_joint_angle_conversion).

Per robot joint ``j`` driven by the Table I human angle ``theta_H``::

    theta_R = min_R + (max_R - min_R) / (max_H - min_H) * (theta_H - min_H)

with human ranges ``[min_H, max_H]`` and robot ranges ``[min_R, max_R]`` taken from
a named preset (``retarget/mapping/presets.yaml``) or a user YAML/JSON file of the
same layout. A reversed range (``min_R > max_R``) flips the direction. The result
is clipped to the robot model's joint limits and clipped values are counted.

Presets: ``calibrated`` (default; robot ranges oriented to QTrobot's real joint
signs, shoulder pitch from the arm's plane and followed over time, neutral head; it
reproduces the upper arm wherever the robot can, the forearm only where the elbow bends
toward the pitch direction: see ``presets.yaml`` and ``docs/mapping.md``), ``paper``
(Tables II/III literally, on Table I's angles with the literal pitch and the head as recorded) and
``code`` (the authors' released code, natalialqp/SBDL: ``calculate_all_angles`` in the camera
frame - :func:`retarget.mapping.angles.sbdl_angles` - then ``transform_ranges``' ranges and clamp).
HeadYaw is not observed by this method and is held at ``head_yaw`` (radians).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from retarget.mapping.angles import (ANGLE_SETS, HUMAN_ANGLE_NAMES, PITCH_RULES, HumanAngles, head_pitch_angle,
                                     human_angles, sbdl_angles)
from retarget.errors import InputError, UnknownNameError
from retarget.execution.limits import joint_limits
from retarget.mapping.links import prepare
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.skeleton.demonstration import Demonstration

DEFAULT_PRESET = "calibrated"

#: The robot joints the linear method drives (all but HeadYaw).
MAPPED_JOINTS: tuple[str, ...] = tuple(n for n in QT_JOINT_NAMES if n != "HeadYaw")


@dataclass(frozen=True)
class JointRange:
    """One joint's mapping: human angle name, human and robot ranges (degrees)."""

    angle: str
    human: tuple[float, float]
    robot: tuple[float, float]

    def map(self, theta_h_deg: np.ndarray, *, clamp_human: bool = False) -> np.ndarray:
        """Robot angle (deg) for human angles (deg) by the paper's linear equation."""
        h0, h1 = self.human
        r0, r1 = self.robot
        th = np.asarray(theta_h_deg, dtype=float)
        if clamp_human:
            th = np.clip(th, min(h0, h1), max(h0, h1))
        return r0 + (r1 - r0) / (h1 - h0) * (th - h0)


@dataclass(frozen=True)
class MappingPreset:
    """A complete set of joint ranges, by robot joint name."""

    name: str
    joints: dict[str, JointRange]
    clamp_human: bool = False
    description: str = ""
    pitch_rule: str = "table1"
    neutral_head: str = "off"
    angles: str = "table1"
    summary: str = ""


def _parse_presets(data: Any, source: str) -> dict[str, MappingPreset]:
    if not isinstance(data, dict) or not data:
        raise InputError("a ranges file must map preset names to presets", file=source)
    out = {}
    for name, body in data.items():
        if not isinstance(body, dict) or "joints" not in body:
            raise InputError(f"preset {name!r} lacks 'joints'", file=source)
        joints: dict[str, JointRange] = {}
        for joint, spec in body["joints"].items():
            if joint not in MAPPED_JOINTS:
                raise InputError(f"preset {name!r}: unknown mapped joint {joint!r}; valid: "
                                 f"{', '.join(MAPPED_JOINTS)}", file=source, joint=str(joint))
            try:
                angle = str(spec["angle"])
                human = (float(spec["human"][0]), float(spec["human"][1]))
                robot = (float(spec["robot"][0]), float(spec["robot"][1]))
            except (KeyError, TypeError, ValueError, IndexError):
                raise InputError(f"preset {name!r}: joint {joint} needs angle, human [lo, hi], "
                                 f"robot [lo, hi]", file=source, joint=str(joint)) from None
            if angle not in HUMAN_ANGLE_NAMES:
                raise InputError(f"preset {name!r}: unknown human angle {angle!r}; valid: "
                                 f"{', '.join(HUMAN_ANGLE_NAMES)}", file=source, joint=str(joint))
            if human[0] == human[1] or not all(np.isfinite(human + robot)):
                raise InputError(f"preset {name!r}: empty or non-finite human range",
                                 file=source, joint=str(joint))
            joints[str(joint)] = JointRange(angle, human, robot)
        missing = [j for j in MAPPED_JOINTS if j not in joints]
        if missing:
            raise InputError(f"preset {name!r} lacks joints {', '.join(missing)}", file=source)
        rule = str(body.get("pitch_rule", "table1"))
        if rule not in PITCH_RULES:
            raise InputError(f"preset {name!r}: pitch_rule must be one of {', '.join(PITCH_RULES)}, got {rule!r}",
                             file=source)
        angle_set = str(body.get("angles", "table1"))
        if angle_set not in ANGLE_SETS:
            raise InputError(f"preset {name!r}: angles must be one of {', '.join(ANGLE_SETS)}, got {angle_set!r}",
                             file=source)
        out[str(name)] = MappingPreset(str(name), joints, bool(body.get("clamp_human", False)),
                                       str(body.get("description", "")).strip(), rule,
                                       str(body.get("neutral_head", "off")), angle_set,
                                       " ".join(str(body.get("summary", "")).split()))
    return out


def _load_file(path: str | os.PathLike[str]) -> dict[str, MappingPreset]:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InputError(f"cannot read ranges file ({exc.strerror})", file=str(p)) from None
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"invalid JSON ({exc.msg})", file=str(p), line=exc.lineno) from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"invalid YAML ({exc})", file=str(p)) from None
    return _parse_presets(data, str(p))


@lru_cache(maxsize=1)
def builtin_presets() -> dict[str, MappingPreset]:
    """The presets bundled in ``presets.yaml``."""
    return _load_file(Path(str(resources.files("retarget.mapping").joinpath("presets.yaml"))))


def get_preset(name: str | None = None, ranges_file: str | os.PathLike[str] | None = None) -> MappingPreset:
    """A preset by name; with ``ranges_file`` the file's presets are searched first, then the built-ins.

    ``name=None`` means the ranges file's only preset if it holds exactly one, else
    ``DEFAULT_PRESET``. A named built-in preset is never replaced by a file's preset of
    another name.
    """
    presets = builtin_presets()
    if ranges_file is not None:
        user = _load_file(ranges_file)
        if name is None and len(user) == 1:
            return next(iter(user.values()))
        name = DEFAULT_PRESET if name is None else name
        if name in user:
            return user[name]
        if name in presets:
            return presets[name]
        raise UnknownNameError("preset", name, (*user, *presets))
    name = DEFAULT_PRESET if name is None else name
    if name not in presets:
        raise UnknownNameError("preset", name, presets)
    return presets[name]


def map_angles(angles: HumanAngles, preset: MappingPreset, *, head_yaw: float = 0.0,
               lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, dict[str, int]]:
    """``(frames, 8)`` robot angles (rad, QT_JOINT_NAMES order) and clipped counts per joint."""
    q = np.empty((angles.values.shape[0], len(QT_JOINT_NAMES)))
    for k, joint in enumerate(QT_JOINT_NAMES):
        if joint == "HeadYaw":
            q[:, k] = head_yaw
        else:
            r = preset.joints[joint]
            q[:, k] = np.radians(r.map(angles.column(r.angle), clamp_human=preset.clamp_human))
    clipped_mask = (q < lower) | (q > upper)
    clipped = {n: int(c) for n, c in zip(QT_JOINT_NAMES, clipped_mask.sum(axis=0))}
    return np.clip(q, lower, upper), clipped


def linear_head(demo: Demonstration, *, model: Any, preset: str | None = None) -> np.ndarray:
    """``(N, 2)`` HeadYaw (0) and HeadPitch (rad) of :func:`retarget_linear` alone.

    ``demo`` is used as given (torso frame or performer frame; no mirroring and no neutral
    head applied here: the caller has done both). Clipped to the limits of ``model`` (a RobotModel
    or JointLimits) like the full mapping.
    """
    chosen = get_preset(preset)
    lower, upper = joint_limits(model)
    r = chosen.joints["HeadPitch"]
    hp = sbdl_angles(demo).column("HP") if chosen.angles == "sbdl" else head_pitch_angle(demo)[0]
    k = QT_JOINT_NAMES.index("HeadPitch")
    out = np.zeros((hp.shape[0], 2))
    out[:, 1] = np.clip(np.radians(r.map(hp, clamp_human=chosen.clamp_human)), lower[k], upper[k])
    return out


def retarget_linear(robot: Robot, demo: Demonstration, *, preset: str | None = None, mirror: bool = False,
                    head_yaw: float = 0.0, ranges_file: str | os.PathLike[str] | None = None,
                    model: Any = None, neutral_head: str | float | None = None) -> JointPath:
    """The paper's method: Table I angles, then the linear mapping, clipped to the limits.

    Args:
        robot: the robot to map onto (its joint limits clip the result).
        demo: a cleaned demonstration (performer or torso frame).
        preset: ``"calibrated"`` (default), ``"paper"`` or ``"code"``, or a preset
            name in ``ranges_file``; ``None``: the ranges file's only preset, else the default.
        mirror: reflect the performer first (robot's left arm follows their right).
        head_yaw: constant HeadYaw in radians (not observed by this method).
        ranges_file: YAML/JSON file with presets in the layout of ``presets.yaml``.
        model: a robot model with ``joint_names``, ``lower``, ``upper`` (rad) overriding
            ``robot``'s limits (tests' variants).
        neutral_head: ``"auto"``, ``"off"`` or a lean in degrees
            (:mod:`retarget.skeleton.neutral_head`); None: the preset's choice (``calibrated``:
            auto; ``paper``/``code``: off, literal), off for key-pose sets.
    Returns:
        A :class:`JointPath` in radians, QT_JOINT_NAMES order, ``method="linear"``;
        diagnostics: preset, ranges, clipped counts, held pitch frames, head-pitch source.
    """
    chosen = get_preset(preset, ranges_file)
    lower, upper = joint_limits(robot.limits if model is None else model)
    if not lower[0] <= head_yaw <= upper[0]:
        raise InputError(f"head_yaw {head_yaw:.3f} rad outside HeadYaw limits "
                         f"[{lower[0]:.3f}, {upper[0]:.3f}]")
    from retarget.skeleton.neutral_head import apply_neutral_head

    if chosen.angles == "sbdl":
        # the authors' code works on the skeleton as recorded (camera axes), not in a torso frame
        from retarget.skeleton.body_frame import mirror as mirror_demo

        if neutral_head not in (None, "off"):
            raise InputError(f"preset {chosen.name!r} computes the authors' code angles on the skeleton "
                             "as recorded; --neutral-head does not apply to it")
        demo = mirror_demo(demo) if mirror else demo
        from retarget.skeleton.neutral_head import HeadNeutral

        head_neutral = HeadNeutral(0.0, 0.0, "off")
        angles = sbdl_angles(demo)
    else:
        demo = prepare(demo, mirror=mirror)
        if neutral_head is None:
            neutral_head = "off" if demo.kind == "key_poses" else chosen.neutral_head
        hp = QT_JOINT_NAMES.index("HeadPitch")
        demo, head_neutral = apply_neutral_head(
            demo, neutral_head, head_range_deg=(float(np.degrees(lower[hp])), float(np.degrees(upper[hp]))))
        angles = human_angles(demo, pitch_rule=chosen.pitch_rule)
    q, clipped = map_angles(angles, chosen, head_yaw=head_yaw, lower=lower, upper=upper)
    from retarget.mapping.head import linear_head_yaw

    q[:, 0], yaw_source = linear_head_yaw(demo, chosen.name, head_yaw, lower[0], upper[0], model)
    diagnostics = {
        "preset": chosen.name,
        "preset_summary": chosen.summary,
        "ranges_deg": {j: {"angle": r.angle, "human": list(r.human), "robot": list(r.robot)}
                       for j, r in chosen.joints.items()},
        "clipped": clipped,
        "clipped_total": int(sum(clipped.values())),
        "pitch_held_frames": {k: len(v) for k, v in angles.pitch_held.items()},
        "head_pitch_source": angles.head_pitch_source,
        "pitch_rule": chosen.pitch_rule,
        "neutral_head": head_neutral.as_dict(),
        "angles": chosen.angles,
        "frame": "camera (the authors' robot-aligned axes)" if chosen.angles == "sbdl" else "torso",
        "mirrored": bool(mirror),
        "head_yaw_rad": float(head_yaw),
        "head_yaw_source": yaw_source,
        "observed_joints": list(MAPPED_JOINTS),
        "human_angle_names": list(HUMAN_ANGLE_NAMES),
    }
    return JointPath(joint_names=QT_JOINT_NAMES, times=angles.times, positions=q, method="linear",
                     diagnostics=diagnostics, source=demo.source, labels=demo.labels)
