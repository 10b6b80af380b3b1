"""The paper's self-collision fix (§II, after Corrales et al. 2011) as a baseline.

The linear mapping runs first; then, per frame and arm, the hand's forward-kinematics
position is tested against the authors' body volumes (QTROBOT_FACTS.md §3, base_link,
metres). A hand inside a volume is pushed radially out of it — to 1.15 × the surface
distance from the volume's centre (axis, for the cylinders and the cone), as the
authors' code does — and the arm's three joints are re-solved by position-only
Gauss-Newton IK from the current angles. If the IK cannot place the hand outside every
volume, the arm keeps its last safe angles. Only the hand point is checked (not the
forearm or elbow), as in the paper; comparisons with the optimised mapping show what
that misses.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot
from retarget.skeleton.demonstration import Demonstration

PUSH_FACTOR = 1.15


class Volume(NamedTuple):
    """One of the authors' body volumes (base_link, metres)."""

    kind: str  # ellipsoid | sphere | cone | cylinder
    centre: tuple[float, float, float]  # cone/cylinder: centre of the base disc
    size: tuple[float, ...]  # ellipsoid semi-axes; sphere (r,); cone (r, height); cylinder (r, height)


#: QTROBOT_FACTS.md §3 (SBDL ``collition_avoidance.py``).
AUTHOR_VOLUMES: tuple[Volume, ...] = (
    Volume("ellipsoid", (0.0, 0.0, 0.52), (0.10, 0.12, 0.09)),  # head
    Volume("cone", (0.0, 0.0, 0.27), (0.08, 0.30)),  # neck/chest cone, apex up
    Volume("sphere", (0.0, 0.0, 0.27), (0.12,)),  # torso
    Volume("cylinder", (0.0, -0.08, 0.0), (0.08, 0.27)),  # lower body, right
    Volume("cylinder", (0.0, 0.08, 0.0), (0.08, 0.27)),  # lower body, left
)


def inside(volume: Volume, p: np.ndarray) -> bool:
    """True if point ``p`` (m, base_link) is strictly inside ``volume``."""
    c = np.asarray(volume.centre, dtype=float)
    d = np.asarray(p, dtype=float) - c
    if volume.kind == "ellipsoid":
        return float(np.sum((d / np.asarray(volume.size)) ** 2)) < 1.0
    if volume.kind == "sphere":
        return float(np.linalg.norm(d)) < volume.size[0]
    r, height = volume.size
    if not 0.0 < d[2] < height:
        return False
    radius = r * (1.0 - d[2] / height) if volume.kind == "cone" else r
    return float(np.hypot(d[0], d[1])) < radius


def push_out(volume: Volume, p: np.ndarray) -> np.ndarray:
    """``p`` moved radially to PUSH_FACTOR × the volume's surface (from its centre or axis)."""
    c = np.asarray(volume.centre, dtype=float)
    p = np.asarray(p, dtype=float)
    d = p - c
    if volume.kind in ("ellipsoid", "sphere"):
        axes = np.asarray(volume.size if volume.kind == "ellipsoid" else volume.size * 3, dtype=float)
        scale = np.sqrt(np.sum((d / axes) ** 2))
        if scale < 1e-9:
            d, scale = np.array([1.0, 0.0, 0.0]) * axes[0], 1.0
        return c + PUSH_FACTOR * d / scale
    r, height = volume.size
    radius = r * (1.0 - d[2] / height) if volume.kind == "cone" else r
    rho = float(np.hypot(d[0], d[1]))
    direction = d[:2] / rho if rho > 1e-9 else np.array([1.0, 0.0])
    out = p.copy()
    out[:2] = c[:2] + PUSH_FACTOR * radius * direction
    return out


def _arm_indices(model: Any, side: str) -> list[int]:
    prefix = "Right" if side == "right" else "Left"
    return [model.joint_names.index(f"{prefix}{j}") for j in ("ShoulderPitch", "ShoulderRoll", "ElbowRoll")]


def _solve_hand(kin: Any, q: np.ndarray, frame_index: int, cols: list[int], target: np.ndarray,
                lower: np.ndarray, upper: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Position-only damped Gauss-Newton IK of one arm's three joints (others fixed)."""
    q = q.copy()
    for _ in range(iterations):
        st = kin.compute(q[None])
        err = target - st.positions[0, frame_index]
        if np.linalg.norm(err) < 1e-4:
            break
        J = st.jac_linear[0, frame_index][:, cols]
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err)
        q[cols] = np.clip(q[cols] + np.clip(step, -0.3, 0.3), lower[cols], upper[cols])
    return q


def retarget_linear_volumetric(robot: Robot, demo: Demonstration, *, mirror: bool = False, model: Any = None,
                               volumes: tuple[Volume, ...] = AUTHOR_VOLUMES, **linear_options: Any) -> JointPath:
    """The paper's linear mapping followed by its volumetric hand-collision fix.

    Args:
        robot: the robot to map onto.
        demo: a cleaned demonstration.
        mirror: as for the linear mapping.
        model: a robot model overriding ``robot.model`` (tests' variants).
        volumes: body volumes (default: the authors').
        **linear_options: passed to :func:`retarget.mapping.linear.retarget_linear` (preset...).

    Returns:
        ``method="volumetric"``; diagnostics add ``pushed`` (frames × arm where a hand was
        moved out), ``held`` (kept the last safe angles) and the linear diagnostics.
    """
    from retarget.mapping.linear import retarget_linear
    from solvers.batch_kinematics import BatchKinematics

    if model is None:
        model = robot.model
    lin = retarget_linear(robot, demo, mirror=mirror, model=model, **linear_options)
    Q = lin.reordered(tuple(model.joint_names)).positions.copy()
    hands = {"right": "RightHand_link", "left": "LeftHand_link"}
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, tuple(hands.values()))
    lower, upper = np.asarray(model.lower), np.asarray(model.upper)
    pushed: list[list[Any]] = []
    held: list[list[Any]] = []
    last_safe: dict[str, np.ndarray | None] = {"right": None, "left": None}
    positions = kin.compute(Q).positions if Q.shape[0] else np.zeros((0, 2, 3))
    for k in range(Q.shape[0]):
        for f, side in enumerate(hands):
            cols = _arm_indices(model, side)
            p = positions[k, f]
            hit = [v for v in volumes if inside(v, p)]
            if not hit:
                last_safe[side] = Q[k, cols].copy()
                continue
            target = push_out(hit[0], p)
            q_new = _solve_hand(kin, Q[k], f, cols, target, lower, upper)
            p_new = kin.compute(q_new[None]).positions[0, f]
            if not any(inside(v, p_new) for v in volumes):
                Q[k, cols] = q_new[cols]
                last_safe[side] = Q[k, cols].copy()
                pushed.append([k, side])
            elif last_safe[side] is not None:
                Q[k, cols] = last_safe[side]
                held.append([k, side])
            else:
                held.append([k, side])  # nothing safe seen yet: keep the linear angles
    diagnostics = {**lin.diagnostics, "pushed": pushed, "held": held,
                   "volumes": [v._asdict() for v in volumes], "push_factor": PUSH_FACTOR}
    out = JointPath(joint_names=tuple(model.joint_names), times=lin.times, positions=Q, method="volumetric",
                    diagnostics=diagnostics, source=lin.source, labels=lin.labels)
    return out.reordered(QT_JOINT_NAMES)
