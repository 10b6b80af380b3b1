"""The paper's seven human joint angles (Table I), from a skeleton in torso frame.

Frame
-----
All angles are computed from a :class:`~retarget.skeleton.demonstration.Demonstration`
in the **torso frame** (origin at the collar, x = the performer's forward,
y = the performer's LEFT, z = up along the spine; the axes of QTrobot's
``base_link``). Demonstrations in the performer frame are converted first.

Links (Table I)
---------------
Link indices: 1 right wrist, 2 right elbow, 3 right shoulder, 4 collar (neck
base), 5 neck, 6 head, 7 left shoulder, 8 left elbow, 9 left wrist, and
``l_ij = p_j - p_i``. Where the wrist is absent the hand is used instead.

Angles (degrees, in :data:`HUMAN_ANGLE_NAMES` order)
----------------------------------------------------
``RE``, ``LE`` (elbows)
    ``acos`` of the normalised dot product of ``l_12, l_23`` (``l_78, l_89``):
    0 = straight arm, 90 = forearm perpendicular to the upper arm (Table II
    range 4.3..142.6).
``RSR``, ``LSR`` (shoulder rolls)
    ``acos`` of ``l_23, l_34`` (``l_47, l_78``): the angle between the upper arm
    and the shoulder line continued outward. 0 = arm straight out sideways,
    90 = arm in the sagittal plane (down, forward or up), 180 = arm across the
    chest (Table II range 0..179.7).
``RSP``, ``LSP`` (shoulder pitches)
    The paper measures the upper arm's projection on its figure's "xy-plane",
    which is the body's sagittal plane; here that is the torso x-z plane. The
    angle is a signed **flexion**: with ``u = elbow - shoulder`` projected to
    ``(u_x, u_z)``, ``pitch = atan2(u_x, -u_z)``: 0 = arm hanging down,
    +90 = arm forward, 180 = arm straight up, negative = arm behind the body.
    Only this signed angle fits Table II's -66.5..176.4. The branch cut lies in
    the middle of the anatomically unreachable arc (between 176.4 and
    -66.5 + 360), so the angle is in ``(-125.05, 234.95]``: an arm up and slightly
    behind reads 185, not -175. The same formula is used on both sides (both
    arms flex forward the same way).
    When the upper arm points (almost) along the shoulder line its sagittal
    projection vanishes and the pitch is undefined: the previous frame's value
    is held (the first defined value for leading frames, 0 if none) and the
    frame is reported in :attr:`HumanAngles.pitch_held`. This is not an error.
    In a key-pose set the value is held from the previous pose *of the same
    participant* only (``metadata["participant"]``).

    ``pitch_rule="robot"`` (used by the ``calibrated`` preset; ``paper`` keeps the
    literal rule above, ``code`` uses the authors' own angles, :func:`sbdl_angles`) changes two things, both toward what QTrobot's arm
    does. (1) QTrobot's upper arm and forearm always lie in one plane through the
    shoulder line, which its shoulder pitch turns, and the elbow bends toward the pitch
    direction; the pitch is the plane that best holds both links
    (:func:`robot_shoulder_pitch`; the upper arm dominates where it is out of the
    shoulder line, the forearm decides near it), so "upper arm sideways, forearm up"
    reads 180 (forearm up), not an undefined projection. (2) It is followed over time
    (:func:`follow_pitch`): the 360° branch nearest the previous frame (within
    :data:`PITCH_HYSTERESIS_DEG` of the branch above), moving only as far as the plane
    is defined, so an arm passing through the shoulder line or jittering near the cut
    does not flip the robot from +140° to -140°. This makes the angle causal-stateful.
``HP`` (head pitch)
    Signed angle in the sagittal plane from ``l_45`` (collar -> neck) to
    ``l_56`` (neck -> head); bowing the head forward is positive, tilting it
    back negative (Table II range -70..85). Depth sensors such as Kinect v1 and
    MSR Action3D have no separate neck (only the shoulder centre = collar and the
    head): then the angle is measured from the torso up axis ``z`` to
    ``collar -> head``, and :attr:`HumanAngles.head_pitch_source` says so.

Degenerate links (zero length or non-finite points) raise
:class:`~retarget.errors.DegenerateSkeletonError` naming the file, frame and joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.errors import DegenerateSkeletonError, InputError
from retarget.skeleton.demonstration import Demonstration

#: The paper's angle names in Table I order.
HUMAN_ANGLE_NAMES: tuple[str, ...] = ("RE", "RSR", "RSP", "HP", "LSR", "LSP", "LE")

#: Links shorter than this (metres) are degenerate.
MIN_LINK_M = 1e-6

#: Sagittal part of the upper-arm direction (fraction of its length) below which
#: shoulder pitch is undefined (sin 3 deg: the arm is within 3 deg of the shoulder line).
PITCH_UNDEFINED_FRACTION = float(np.sin(np.radians(3.0)))

#: Lower end of the shoulder-pitch branch (deg): the middle of the unreachable arc
#: between Table II's 176.4 and -66.5 + 360.
PITCH_BRANCH_LOW_DEG = (176.4 + (-66.5 + 360.0)) / 2.0 - 360.0

#: ``pitch_rule="robot"``: weight of the forearm against the upper arm when fitting the arm's
#: plane (the upper arm dominates wherever it is out of the shoulder line, as in Table I).
FOREARM_PLANE_WEIGHT = 0.5
#: ``pitch_rule="robot"``: eigenvalue gap of the plane fit at which the pitch is fully defined
#: (an upper arm 30° out of the shoulder line alone gives 0.25).
PLANE_DEFINED_GAP = 0.25
#: ``pitch_rule="robot"``: below this one-sidedness of the links in their plane, ``pitch`` and
#: ``pitch + 180`` count as equally good and continuity decides.
SIDED_CLEAR = 0.5
#: ``pitch_rule="robot"``: fastest pitch change followed, deg/s, and per frame (as the optimiser's
#: seed, :mod:`retarget.mapping.arm_seed`; a branch flip is > 45° in one frame).
MAX_PITCH_RATE_DEG_S = 690.0
MAX_PITCH_STEP_DEG = 34.0
#: ``pitch_rule="robot"``: how far (deg) the unwrapped pitch may leave the branch
#: ``(PITCH_BRANCH_LOW_DEG, PITCH_BRANCH_LOW_DEG + 360]`` before it is wrapped back.
PITCH_HYSTERESIS_DEG = 60.0

PITCH_RULES: tuple[str, ...] = ("table1", "robot")


@dataclass(frozen=True)
class HumanAngles:
    """The seven Table I angles per frame.

    Attributes:
        values: ``(frames, 7)`` degrees, columns in :data:`HUMAN_ANGLE_NAMES` order.
        names: :data:`HUMAN_ANGLE_NAMES`.
        times: ``(frames,)`` seconds.
        pitch_held: per pitch angle (``"RSP"``, ``"LSP"``), the frames where the
            pitch was undefined and the previous value was held.
        head_pitch_source: ``"collar-neck-head"`` or ``"torso-up-collar-head"``
            (no neck joint).
    """

    values: np.ndarray
    names: tuple[str, ...]
    times: np.ndarray
    pitch_held: dict[str, tuple[int, ...]]
    head_pitch_source: str

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]


def _unit_links(v: np.ndarray, demo: Demonstration, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """Row-normalised links and their lengths; raise on the first degenerate one."""
    n = _link_lengths(v, demo, joint)
    return v / n[:, None], n


def _link_lengths(v: np.ndarray, demo: Demonstration, joint: str) -> np.ndarray:
    """Row lengths of links ``v``; raise on the first degenerate one (non-finite or shorter than
    :data:`MIN_LINK_M`), naming its frame and ``joint``."""
    from retarget.mapping.links import row_norms

    n = row_norms(v)
    bad = ~np.isfinite(n) | (n < MIN_LINK_M)
    if bad.any():
        f = int(np.argmax(bad))
        why = "non-finite coordinates" if not np.isfinite(n[f]) else "zero length"
        raise DegenerateSkeletonError(
            f"degenerate link at {joint} ({why}); clean the demonstration first",
            file=demo.source or None, frame=f, joint=joint)
    return n


def _angle_between(a: np.ndarray, b: np.ndarray, demo: Demonstration, joints: tuple[str, str]) -> np.ndarray:
    """Angle (deg) between row vectors a and b by the dot-product formula."""
    ua, _ = _unit_links(a, demo, joints[0])
    ub, _ = _unit_links(b, demo, joints[1])
    c = np.clip(np.einsum("ij,ij->i", ua, ub), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def _point(demo: Demonstration, name: str, fallback: str | None = None) -> np.ndarray:
    if demo.has(name):
        return demo.joint(name)
    if fallback is not None and demo.has(fallback):
        return demo.joint(fallback)
    if name == "collar" and demo.frame == "torso":
        return np.zeros((demo.n_frames, 3))  # the torso frame's origin is the collar
    raise InputError(
        f"joint {name!r} is needed for the Table I angles; present: {', '.join(demo.joint_names)}",
        file=demo.source or None, joint=name)


def shoulder_pitch(upper_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed flexion (deg) of upper-arm vectors ``elbow - shoulder`` in torso frame.

    Returns ``(pitch, defined)``; ``pitch`` is NaN where ``defined`` is False
    (arm along the shoulder line). See the module docstring for signs.
    """
    u = np.asarray(upper_arm, dtype=float)
    length = np.linalg.norm(u, axis=-1)
    sagittal = np.hypot(u[:, 0], u[:, 2])
    defined = sagittal > PITCH_UNDEFINED_FRACTION * length
    pitch = np.degrees(np.arctan2(u[:, 0], -u[:, 2]))
    pitch = np.where(pitch <= PITCH_BRANCH_LOW_DEG, pitch + 360.0, pitch)
    return np.where(defined, pitch, np.nan), defined


def robot_shoulder_pitch(upper_arm: np.ndarray, forearm: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flexion (deg) of the arm plane QTrobot would use (``pitch_rule="robot"``), and its weight.

    QTrobot's upper arm and forearm always lie in one plane through the shoulder line, which
    the shoulder pitch turns, with both links on the side the pitch points to. The plane that
    best holds the performer's two links: the principal direction ``e`` of
    ``M = ŝ_u ŝ_uᵀ + FOREARM_PLANE_WEIGHT · ŝ_f ŝ_fᵀ`` (``ŝ`` = x-z parts of the unit links),
    signed so that the links lie on its positive side; ``pitch = atan2(e_x, −e_z)`` on the
    branch of :func:`shoulder_pitch`. An upper arm well out of the shoulder line dominates
    (Table I's projection); near the shoulder line the forearm decides.

    Returns ``(pitch, weight, sided)``: ``weight`` in [0, 1] says how well the plane is
    defined (the eigenvalue gap of ``M`` over :data:`PLANE_DEFINED_GAP`; 0 = the whole arm
    along the shoulder line, where any pitch gives the same arm); ``sided`` in [0, 1] how
    clearly the links lie on one side of the shoulder line within it (0: on both sides, where
    ``pitch`` and ``pitch + 180`` are equally good).
    """
    u = np.asarray(upper_arm, dtype=float)
    f = np.asarray(forearm, dtype=float)
    un = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), MIN_LINK_M)
    fn = f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), MIN_LINK_M)
    su, sf = un[:, [0, 2]], fn[:, [0, 2]]
    M = su[:, :, None] * su[:, None, :] + FOREARM_PLANE_WEIGHT * sf[:, :, None] * sf[:, None, :]
    evals, evecs = np.linalg.eigh(M)  # ascending
    e = evecs[:, :, 1]
    side = np.einsum("ij,ij->i", su + FOREARM_PLANE_WEIGHT * sf, e)
    e = np.where((side < 0)[:, None], -e, e)
    weight = np.clip((evals[:, 1] - evals[:, 0]) / PLANE_DEFINED_GAP, 0.0, 1.0)
    total = np.linalg.norm(su, axis=1) + FOREARM_PLANE_WEIGHT * np.linalg.norm(sf, axis=1)
    sided = np.clip(np.abs(side) / np.maximum(total, MIN_LINK_M), 0.0, 1.0)
    pitch = np.degrees(np.arctan2(e[:, 0], -e[:, 1]))
    pitch = np.where(pitch <= PITCH_BRANCH_LOW_DEG, pitch + 360.0, pitch)
    return pitch, weight, sided


def follow_pitch(pitch_deg: np.ndarray, weight: np.ndarray, sided: np.ndarray | None = None,
                 times: np.ndarray | None = None, hysteresis_deg: float = PITCH_HYSTERESIS_DEG) -> np.ndarray:
    """Continuous pitch over time (``pitch_rule="robot"``), causal.

    Each frame's pitch is put on the 360° branch nearest the previous output (unless that
    leaves ``(PITCH_BRANCH_LOW_DEG − h, PITCH_BRANCH_LOW_DEG + 360 + h]``: then the canonical
    branch), and the output moves toward it by ``weight`` (1 = all the way): where the plane
    is ill-defined the pitch follows slowly instead of jumping. Where the links lie on both
    sides of the shoulder line (``sided`` below :data:`SIDED_CLEAR`) the plane's other
    direction (``pitch + 180``) is as good, and the one nearer the previous output is taken.
    Each step is at most :data:`MAX_PITCH_RATE_DEG_S` × the frame interval (``times``, s; at
    most :data:`MAX_PITCH_STEP_DEG`): where the best plane swaps sides the pitch goes round
    over a few frames instead of jumping the long way in one.
    """
    raw = np.asarray(pitch_deg, dtype=float)
    w = np.asarray(weight, dtype=float)
    sd = np.ones_like(raw) if sided is None else np.asarray(sided, dtype=float)
    if times is None:
        dt = np.full(raw.size, 1.0 / 30.0)
    else:
        dt = np.diff(np.asarray(times, dtype=float), prepend=-np.inf)
        dt = np.where(dt > 0, dt, 1.0 / 30.0)
    max_step = np.minimum(MAX_PITCH_RATE_DEG_S * dt, MAX_PITCH_STEP_DEG)
    out = raw.copy()
    lo, hi = PITCH_BRANCH_LOW_DEG - hysteresis_deg, PITCH_BRANCH_LOW_DEG + 360.0 + hysteresis_deg
    first = int(np.argmax(w > 0)) if np.any(w > 0) else 0
    out[: first + 1] = raw[first]
    def nearest(p: float, prev: float) -> float:
        cand = p + 360.0 * np.round((prev - p) / 360.0)
        return cand if lo < cand <= hi else p

    for i in range(first + 1, out.size):
        cand = nearest(raw[i], out[i - 1])
        if sd[i] < SIDED_CLEAR:
            other = nearest(raw[i] + 180.0, out[i - 1])
            if abs(other - out[i - 1]) < abs(cand - out[i - 1]):
                cand = other
        out[i] = out[i - 1] + float(np.clip(w[i] * (cand - out[i - 1]), -max_step[i], max_step[i]))
    return out


def _hold(values: np.ndarray, defined: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """Fill undefined entries with the previous defined value (first defined, or 0, at the start).

    ``groups``: one id per frame (key poses: the participant); a value is only ever held from a
    frame of the same group - another participant's pose says nothing about this one's.
    """
    if groups is not None:
        out = values.copy()
        g = np.asarray(groups)
        for key in dict.fromkeys(g.tolist()):
            rows = np.flatnonzero(g == key)
            out[rows] = _hold(values[rows], defined[rows])
        return out
    out = values.copy()
    if not defined.any():
        out[:] = 0.0
        return out
    last = values[int(np.argmax(defined))]
    for i in range(out.size):
        if defined[i]:
            last = out[i]
        else:
            out[i] = last
    return out


def _hold_groups(demo: Demonstration) -> np.ndarray | None:
    """Per-frame participant of a key-pose set (holding stays within one participant), else None."""
    participants = demo.metadata.get("participant") if demo.kind == "key_poses" else None
    if participants is None or len(participants) != demo.n_frames:
        return None
    return np.asarray([str(p) for p in participants])


def _signed_sagittal(a: np.ndarray, b: np.ndarray, demo: Demonstration, joint: str) -> np.ndarray:
    """Signed angle (deg) from a to b projected on the x-z plane, positive = b ahead of a."""
    ax, az, bx, bz = a[:, 0], a[:, 2], b[:, 0], b[:, 2]
    for v, name in ((np.stack([ax, az], 1), joint), (np.stack([bx, bz], 1), joint)):
        _link_lengths(v, demo, name)
    return np.degrees(np.arctan2(az * bx - ax * bz, ax * bx + az * bz))


def _head_pitch(demo: Demonstration, collar: np.ndarray, head: np.ndarray) -> tuple[np.ndarray, str]:
    """Table I's HP (deg) of a torso-frame demonstration, and which links it came from."""
    if demo.has("neck"):
        neck = demo.joint("neck")
        lower, upper = neck - collar, head - neck
        _link_lengths(lower, demo, "neck")
        _link_lengths(upper, demo, "head")
        return _signed_sagittal(lower, upper, demo, "neck"), "collar-neck-head"
    up = np.tile([0.0, 0.0, 1.0], (demo.n_frames, 1))
    _link_lengths(head - collar, demo, "head")
    return _signed_sagittal(up, head - collar, demo, "head"), "torso-up-collar-head"


def head_pitch_angle(demo: Demonstration) -> tuple[np.ndarray, str]:
    """Table I's head pitch HP alone (deg per frame) and its source (see :class:`HumanAngles`).

    The same numbers as ``human_angles(demo).column("HP")`` without the arm angles (the
    optimiser's start takes its arms from the best reachable pose and only its head from here).
    """
    from retarget.mapping.links import prepare

    demo = prepare(demo)
    if demo.n_frames == 0:
        raise InputError("demonstration has zero frames", file=demo.source or None)
    return _head_pitch(demo, _point(demo, "collar"), _point(demo, "head"))


def human_angles(demo: Demonstration, *, pitch_rule: str = "table1") -> HumanAngles:
    """The seven Table I angles of every frame (degrees; see the module docstring).

    Args:
        demo: a cleaned demonstration; converted to the torso frame if it is in
            the performer frame.
        pitch_rule: ``"table1"`` (the paper's projection, held where undefined) or
            ``"robot"`` (forearm plane near the shoulder line, unwrapped over time).
    Raises:
        DegenerateSkeletonError: a link of zero length or with NaN coordinates.
        InputError: a joint the angles need is missing.
    """
    if pitch_rule not in PITCH_RULES:
        from retarget.errors import UnknownNameError

        raise UnknownNameError("pitch rule", pitch_rule, PITCH_RULES)
    from retarget.mapping.links import prepare

    demo = prepare(demo)
    if demo.n_frames == 0:
        raise InputError("demonstration has zero frames", file=demo.source or None)

    p1 = _point(demo, "right_wrist", "right_hand")
    p2 = _point(demo, "right_elbow")
    p3 = _point(demo, "right_shoulder")
    p4 = _point(demo, "collar")
    p7 = _point(demo, "left_shoulder")
    p8 = _point(demo, "left_elbow")
    p9 = _point(demo, "left_wrist", "left_hand")
    head = _point(demo, "head")

    re = _angle_between(p2 - p1, p3 - p2, demo, ("right_wrist", "right_elbow"))
    rsr = _angle_between(p3 - p2, p4 - p3, demo, ("right_elbow", "right_shoulder"))
    lsr = _angle_between(p7 - p4, p8 - p7, demo, ("left_shoulder", "left_elbow"))
    le = _angle_between(p8 - p7, p9 - p8, demo, ("left_elbow", "left_wrist"))

    held: dict[str, tuple[int, ...]] = {}
    pitches = {}
    for name, shoulder, elbow, wrist in (("RSP", p3, p2, p1), ("LSP", p7, p8, p9)):
        if pitch_rule == "robot":
            raw, weight, sided = robot_shoulder_pitch(elbow - shoulder, wrist - elbow)
            held[name] = tuple(int(i) for i in np.flatnonzero(weight == 0))
            # key-pose sets are independent poses, not a time series: nothing to follow
            pitches[name] = raw if demo.kind == "key_poses" else follow_pitch(raw, weight, sided, demo.times)
            continue
        raw, defined = shoulder_pitch(elbow - shoulder)
        held[name] = tuple(int(i) for i in np.flatnonzero(~defined))
        pitches[name] = _hold(raw, defined, _hold_groups(demo))

    hp, source = _head_pitch(demo, p4, head)
    values = np.stack([re, rsr, pitches["RSP"], hp, lsr, pitches["LSP"], le], axis=1)
    return HumanAngles(values=values, names=HUMAN_ANGLE_NAMES, times=demo.times.copy(),
                       pitch_held=held, head_pitch_source=source)


#: Angle sets a preset can be driven by: Table I (torso frame) or the authors' released code.
ANGLE_SETS: tuple[str, ...] = ("table1", "sbdl")

#: Performer frame -> the authors' robot-aligned camera axes (x away from the camera, y the
#: robot's left, z up) for a performer facing the camera: a half turn about z.
PERFORMER_TO_SBDL_CAMERA = np.diag([-1.0, -1.0, 1.0])


def sbdl_angles(demo: Demonstration) -> HumanAngles:
    """The seven skeleton angles as the authors' released code computes them (degrees).

    natalialqp/SBDL ``data_processing.py`` ``calculate_all_angles`` (QTROBOT_FACTS.md section 3),
    in the columns of :data:`HUMAN_ANGLE_NAMES` but in *their* conventions, not Table I's:

    * frame: the robot-aligned camera axes (``PERFORMER_TO_SBDL_CAMERA`` applied to the
      demonstration as recorded: no torso frame, so a performer who turns turns the angles);
    * ``HP`` = their ``neck_pitch``: the unsigned angle at the neck between neck->head and
      neck->left collar (~180 = head upright over the collar); a skeleton without a neck joint
      gets the same angle at the collar between collar->head and collar->torso;
    * ``RE``/``LE`` = ``elbow_*``: the angle at the elbow between elbow->shoulder and
      elbow->hand (180 = straight arm; the hand, not the wrist);
    * with ``v = elbow - shoulder``: ``RSR``/``LSR`` = ``|atan(v_y / v_z)|`` and ``RSP``/``LSP``
      = ``atan2(v_x, v_z) - 270`` when ``v_z < 0``, ``v_x > 0`` and ``v_y != 0``, else
      ``90 + atan2(v_x, v_z)``; the pitch is negated when the *hand* is above the shoulder.

    The performer's left joints give the left angles (their code does not mirror). Nothing is
    unwrapped. Where ``v_z = v_y = 0`` their roll is NaN: the previous frame's roll is held and
    the frame reported in ``pitch_held["RSR"/"LSR"]`` (the pitches are always defined).
    """
    if demo.n_frames == 0:
        raise InputError("demonstration has zero frames", file=demo.source or None)
    R = PERFORMER_TO_SBDL_CAMERA

    def point(name: str, fallback: str | None = None) -> np.ndarray:
        for n in (name, fallback):
            if n is not None and demo.has(n):
                return demo.joint(n) @ R.T
        raise InputError(f"joint {name!r} is needed for the authors' code angles; present: "
                         f"{', '.join(demo.joint_names)}", file=demo.source or None, joint=name)

    def at(center: np.ndarray, a: np.ndarray, b: np.ndarray, joints: tuple[str, str]) -> np.ndarray:
        return _angle_between(a - center, b - center, demo, joints)

    held: dict[str, tuple[int, ...]] = {"RSP": (), "LSP": ()}
    head = point("head")
    if demo.has("neck") and (demo.has("left_collar") or demo.has("collar")):
        hp_source = "sbdl-neck-head-left-collar"
        out: dict[str, np.ndarray] = {"HP": at(point("neck"), head, point("left_collar", "collar"),
                                               ("head", "left_collar"))}
    else:  # no neck joint (Kinect v1, MSR Action3D): the same angle at the collar, toward the spine
        hp_source = "sbdl-collar-head-torso"
        out = {"HP": at(point("collar"), head, point("torso", "pelvis"), ("head", "torso"))}
    for side, s in (("right", "R"), ("left", "L")):
        shoulder, elbow = point(f"{side}_shoulder"), point(f"{side}_elbow")
        hand = point(f"{side}_hand", f"{side}_wrist")
        out[f"{s}E"] = at(elbow, shoulder, hand, (f"{side}_shoulder", f"{side}_hand"))
        v = elbow - shoulder
        _unit_links(v, demo, f"{side}_elbow")
        with np.errstate(divide="ignore", invalid="ignore"):
            roll = np.abs(np.degrees(np.arctan(v[:, 1] / v[:, 2])))
        # v_y = v_z = 0 (upper arm exactly along the camera's x): their formula gives NaN; held
        # like Table I's undefined pitch, and reported
        undefined = ~np.isfinite(roll)
        held[f"{s}SR"] = tuple(int(i) for i in np.flatnonzero(undefined))
        out[f"{s}SR"] = _hold(roll, ~undefined, _hold_groups(demo))
        folded = (v[:, 2] < 0) & (v[:, 0] > 0) & (v[:, 1] != 0)
        a = np.degrees(np.arctan2(v[:, 0], v[:, 2]))
        pitch = np.where(folded, a - 270.0, 90.0 + a)
        out[f"{s}SP"] = np.where(hand[:, 2] > shoulder[:, 2], -pitch, pitch)
    values = np.stack([out[n] for n in HUMAN_ANGLE_NAMES], axis=1)
    return HumanAngles(values=values, names=HUMAN_ANGLE_NAMES, times=demo.times.copy(),
                       pitch_held=held, head_pitch_source=hp_source)
