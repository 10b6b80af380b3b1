"""Cost terms of the optimised mapping, each a small class with one protocol.

Every term is a weighted least-squares residual, linearised at the current
configurations (Gauss-Newton): ``cost = weight · ‖r + J Δq‖²``. Two kinds:

* :class:`FrameTerm` terms act on each frame separately and return, for the
  frames being solved, ``r (n, m)`` and ``J (n, m, nq)`` from a
  :class:`~solvers.batch_kinematics.KinematicState`, and the same residual of one frame
  as a CasADi expression (from which :mod:`.compiled` builds streaming's fast path).
  A new cost is one subclass (see docs/optimiser.md).
* :class:`PathCost` terms couple neighbouring frames and are linear in ``q``; they
  return a constant sparse operator ``D`` with ``r = D q`` over the stacked path.

The solvers only stack what the terms return. Residual units are given per term;
:class:`Weights` documents the default weights. The smoothing defaults were chosen on
round trips (robot motion → skeleton with 1 cm tracker noise → robot): they halve the
noise-induced direction error of trajectory mode while biasing noise-free motions by
< 0.01°; streaming's previous-frame weight trades lag for smoothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

from retarget.mapping.links import (
    ALL_LINKS,
    HUMAN_ARM_JOINTS,
    ROBOT_ARM_FRAMES,
    SAGITTAL,
    LinkCorrespondence,
    arm_length,
    pick_joint,
)
from retarget.skeleton.demonstration import Demonstration

#: Frame interval (s) in which velocity/acceleration residuals are expressed, so
#: that the weights do not depend on the recording rate.
REFERENCE_DT_S = 1.0 / 30.0


@dataclass(frozen=True)
class Weights:
    """Weights of the cost terms (dimensionless unless stated).

    Attributes:
        upper_arm: direction of each upper arm (residual: unit-vector difference ≈ angle, rad).
        forearm: direction of each forearm.
        head: direction of the head's up axis against neck→head (pitch only: yaw is not observed).
        keypoints: scaled elbow and hand positions relative to the shoulder (residual: metres,
            human offsets scaled by robot/human arm length). 0 = off.
        linear_pull: pull toward the paper's linear mapping (residual: rad).
        head_yaw_hold: HeadYaw toward the linear mapping's (constant) value, rad. No skeleton
            direction observes head yaw (the head is matched in the sagittal plane), and left
            free it trades off against pitch along a whole curve of equal cost.
        head_pitch_hold: HeadPitch toward the linear mapping's value, rad (on top of the head
            direction term): makes tilting the head away from an arm dearer than moving the arm.
            Measured (hand driven through the head, 40 frames, trajectory mode): the head's
            deviation from the linear mapping fell from mean 2.7° / max 11.2° (0) to 1.3° / 6.3°
            (0.3), direction error unchanged; on an MSRC-12 clip 0.34° → 0.29° mean. Larger
            weights were not better there (another local solution), so 0.3 - with the linear
            start. With the best-pose seed (issue 12) 1.0: at 0.3 collision avoidance tilted the
            head to a limit in 10 % of a Kinect v2 wave clip's frames (0 % at 1.0; mean direction
            error 10.33° → 10.41°). Then 30: on all 388 MSR Action3D recordings (subjects and
            actions the weights were not chosen on), two-hand waves with the hands over the head
            still tilted the head to its limit in up to 33 % of the frames at 1.0 (11 of 18
            overhead clips above 10 %); at 10 in none but one high arm wave whose tracked head
            swings ±30° (10.7 % trajectory, 14.3 % streaming), at 30 0 % / 3.6 % there. Mean arm
            error on the 18 overhead clips +0.26° at 10; at 30 +0.5° on that wave, +0.06° on the
            Kinect v2 wave, 0 on an MSRC-12 clip: the arms give way, the face does not.
        previous_frame: streaming only: distance to the previous output frame (rad).
        velocity: trajectory only: joint velocity in rad per reference frame (1/30 s).
        acceleration: trajectory only: joint acceleration in rad per reference frame².
        damping: Levenberg-Marquardt damping on each step Δq (rad), keeps every QP strictly convex.
    """

    upper_arm: float = 1.0
    forearm: float = 1.0
    head: float = 0.3
    keypoints: float = 0.0
    linear_pull: float = 0.002
    head_yaw_hold: float = 1.0
    head_pitch_hold: float = 30.0
    previous_frame: float = 0.1
    velocity: float = 0.03
    acceleration: float = 1.0
    damping: float = 1e-4

    @classmethod
    def from_mapping(cls, values: dict[str, float] | None) -> "Weights":
        """Defaults overridden by ``values``; unknown names raise listing the valid ones."""
        from retarget.errors import UnknownNameError

        if not values:
            return cls()
        if isinstance(values, Weights):
            return values
        names = [f.name for f in fields(cls)]
        for key, value in values.items():
            if key not in names:
                raise UnknownNameError("cost weight", key, names)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"weight {key!r} must be a finite number >= 0, got {value!r}")
        return cls(**{**{n: getattr(cls(), n) for n in names}, **values})


class FrameTerm:
    """A per-frame least-squares cost ``½ · weight · ‖r(q)‖²`` (the protocol every frame term has).

    A term defines its residual twice from one class: numerically, batched over frames, at a
    :class:`~solvers.batch_kinematics.KinematicState` (:meth:`residuals`: ``r (n, m)`` and its
    Jacobian ``J (n, m, nq)``), and symbolically (:meth:`expression`: the CasADi residual of
    one frame from a :class:`~solvers.batch_kinematics.SymbolicKinematics`, with the frame's
    numbers as a parameter vector from :meth:`parameters`). The NumPy solvers stack
    :meth:`blocks`; the compiled fast path (:mod:`.compiled`) stacks :meth:`expression` and
    lets CasADi differentiate. A term without :meth:`expression` simply turns the compiled
    path off (the NumPy path gives the same numbers).

    Attributes:
        name: shown in diagnostics.
        weight: ``w`` of the cost (≥ 0; 0 = the term is off this frame).
        frames: robot frames the term reads from the kinematic state.
    """

    name: str = "term"
    weight: float = 1.0
    frames: tuple[str, ...] = ()

    # ---------------------------------------------------------------- NumPy
    def residuals(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``r (n, m)`` and ``J (n, m, nq)`` at ``kin`` for demonstration frames ``frames (n,)``."""
        raise NotImplementedError

    def values(self, kin: Any, frames: np.ndarray) -> np.ndarray:
        """``r (n, m)`` alone (merit evaluations; override when cheaper than :meth:`residuals`)."""
        return self.residuals(kin, frames)[0]

    def blocks(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weighted Gauss-Newton blocks ``w JᵀJ (n, nq, nq)``, ``w Jᵀr (n, nq)``, cost ``½ w ‖r‖² (n,)``."""
        r, J = self.residuals(kin, frames)
        w = self.weight
        Jt = J.transpose(0, 2, 1)
        return w * (Jt @ J), w * (Jt @ r[..., None])[..., 0], 0.5 * w * np.einsum("nm,nm->n", r, r)

    # ---------------------------------------------------------------- CasADi
    #: length of the per-frame parameter vector of :meth:`expression`
    parameter_size: int = 0

    def parameters(self, k: int) -> np.ndarray:
        """``(parameter_size,)`` numbers of demonstration frame ``k`` for :meth:`expression`."""
        return np.zeros(self.parameter_size)

    def parameter_rows(self, frames: np.ndarray) -> np.ndarray:
        """``(n, parameter_size)``: :meth:`parameters` of each of ``frames`` (terms with
        per-frame arrays override it with one indexing operation)."""
        frames = np.asarray(frames, dtype=int)
        if frames.size == 0:
            return np.zeros((0, self.parameter_size))
        return np.stack([self.parameters(int(k)) for k in frames])

    def expression(self, fk: Any, params: Any) -> Any:
        """The residual of one frame as a CasADi SX column (same order and units as
        :meth:`residuals`); ``params`` is the SX parameter vector. ``NotImplemented``: no
        symbolic form (the compiled path is then off)."""
        return NotImplemented

    def structure(self) -> tuple[Any, ...]:
        """What the symbolic expression depends on besides its parameters (a cache key)."""
        return (type(self).__qualname__, self.name)


#: the protocol's former name
FrameCost = FrameTerm


@runtime_checkable
class PathCost(Protocol):
    """A residual ``r = D q`` over a stacked path (frames × nq, row-major).

    A term whose ``D`` treats every joint alike (``D = D₁ ⊗ I`` for the one-joint operator
    ``D₁ = operator(times, 1)``) may say so with a class attribute ``same_for_every_joint =
    True``; the trajectory solver then builds its Hessian for one joint.
    """

    name: str
    weight: float

    def operator(self, times: np.ndarray, nq: int) -> Any:
        """Sparse ``D (rows, len(times)·nq)``."""
        ...


# --------------------------------------------------------------------------- direction


class DirectionCost(FrameTerm):
    """Robot link directions (base_link) match human segment directions (torso frame).

    Residual (n, 3·L): ``u_robot(q) − u_human`` per link, scaled by √(link weight) and
    zero where the human link is untracked. Unit-vector differences are dimensionless
    (≈ the angle in radians for small errors).
    """

    name = "direction"

    def __init__(self, targets: np.ndarray, valid: np.ndarray, link_weights: np.ndarray,
                 links: tuple[LinkCorrespondence, ...] = ALL_LINKS, weight: float = 1.0) -> None:
        self.targets = np.nan_to_num(np.asarray(targets, dtype=float))  # (N, L, 3)
        self.scale = np.sqrt(np.asarray(link_weights, dtype=float))[None, :] * np.asarray(valid, dtype=float)
        self.links = links
        self.weight = weight
        self.frames = tuple(dict.fromkeys(f for lk in links for f in (lk.robot_from, lk.robot_to) if f))
        self.parameter_size = 4 * len(links)

    def parameters(self, k: int) -> np.ndarray:
        """Frame ``k``'s targets ``(3·L)`` then per-link scales ``(L)``."""
        return np.concatenate([self.targets[k].ravel(), self.scale[k]])

    def parameter_rows(self, frames: np.ndarray) -> np.ndarray:
        frames = np.asarray(frames, dtype=int)
        return np.concatenate([self.targets[frames].reshape(frames.size, -1), self.scale[frames]], axis=1)

    def expression(self, fk: Any, params: Any) -> Any:
        import casadi as ca

        L = len(self.links)
        out = []
        for k, link in enumerate(self.links):
            if link.robot_axis is not None:
                v = fk.rotation(link.robot_from)[:, link.robot_axis]
            else:
                v = fk.position(link.robot_to) - fk.position(link.robot_from)
            if link.sagittal:
                v = v * ca.SX(SAGITTAL)
            out.append((v / ca.norm_2(v) - params[3 * k: 3 * k + 3]) * params[3 * L + k])
        return ca.vertcat(*out)

    def structure(self) -> tuple[Any, ...]:
        return (*super().structure(), self.links)

    def _index(self, kin: Any) -> tuple[Any, ...]:
        """Frame indices in ``kin`` (cached per frame list): vector links (from, to), axis links
        (frame, axis), where each goes in link order, and the per-link component scale."""
        key = kin.frame_names
        if getattr(self, "_index_key", None) != key:
            vec = [k for k, lk in enumerate(self.links) if lk.robot_axis is None]
            ax = [k for k, lk in enumerate(self.links) if lk.robot_axis is not None]
            self._cached_index = (
                np.array(vec, dtype=int), np.array([kin.index(self.links[k].robot_from) for k in vec], dtype=int),
                np.array([kin.index(self.links[k].robot_to) for k in vec], dtype=int),
                np.array(ax, dtype=int), np.array([kin.index(self.links[k].robot_from) for k in ax], dtype=int),
                np.array([self.links[k].robot_axis for k in ax], dtype=int),
                np.array([SAGITTAL if lk.sagittal else np.ones(3) for lk in self.links]),
            )
            self._index_key = key
        return self._cached_index

    def _vectors(self, kin: Any, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Robot link vectors ``(n, L, 3)`` (sagittal links projected) and their Jacobians."""
        vec, va, vb, ax, aa, axis, scale = self._index(kin)
        n, nq = kin.q.shape
        L = len(self.links)
        v = np.empty((n, L, 3))
        v[:, vec] = kin.positions[:, vb] - kin.positions[:, va]
        # column `axis` of each axis link's rotation (advanced indices kept adjacent)
        a = kin.rotations[:, aa].swapaxes(-1, -2)[:, np.arange(aa.size), axis]  # (n, La, 3)
        v[:, ax] = a
        v *= scale
        if not jacobian:
            return v, None
        Jv = np.empty((n, L, 3, nq))
        Jv[:, vec] = kin.jac_linear[:, vb] - kin.jac_linear[:, va]
        # d(axis)/dt = ω × axis = −[axis]× ω
        w = kin.jac_angular[:, aa]  # (n, La, 3, nq)
        Jv[:, ax] = -np.stack([a[..., 1, None] * w[..., 2, :] - a[..., 2, None] * w[..., 1, :],
                               a[..., 2, None] * w[..., 0, :] - a[..., 0, None] * w[..., 2, :],
                               a[..., 0, None] * w[..., 1, :] - a[..., 1, None] * w[..., 0, :]], axis=-2)
        Jv *= scale[:, :, None]
        return v, Jv

    def residuals(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, nq = kin.q.shape
        L = len(self.links)
        v, Jv = self._vectors(kin, jacobian=True)
        norm = np.linalg.norm(v, axis=-1)
        u = v / norm[..., None]
        # du/dq = (I − u uᵀ) Jv / |v|
        Ju = (Jv - u[..., :, None] * np.einsum("nli,nlij->nlj", u, Jv)[..., None, :]) / norm[..., None, None]
        r = u - self.targets[frames]
        s = self.scale[frames][:, :, None]
        return (r * s).reshape(n, 3 * L), (Ju * s[..., None]).reshape(n, 3 * L, nq)

    def values(self, kin: Any, frames: np.ndarray) -> np.ndarray:
        """The residuals alone (no Jacobian), ``(n, 3·L)``."""
        v, _ = self._vectors(kin, jacobian=False)
        u = v / np.linalg.norm(v, axis=-1)[..., None]
        return ((u - self.targets[frames]) * self.scale[frames][:, :, None]).reshape(len(frames), -1)


# --------------------------------------------------------------------------- keypoints


class KeypointCost(FrameTerm):
    """Elbow and hand positions relative to the shoulder, human offsets scaled to the robot.

    Residual (n, 12), metres: ``(p_robot − p_robot_shoulder) − s·(p_human − p_human_shoulder)``
    for (right elbow, right hand, left elbow, left hand), with ``s`` = robot arm length /
    the performer's median arm length (per side). Zero where untracked.
    """

    name = "keypoints"
    parameter_size = 16

    def __init__(self, demo_torso: Demonstration, robot_arm_lengths: dict[str, float], weight: float) -> None:
        N = demo_torso.n_frames
        self.weight = weight
        self.targets = np.zeros((N, 4, 3))
        self.mask = np.zeros((N, 4))
        self._pairs: list[tuple[str, str]] = []
        for c, side in enumerate(("right", "left")):
            s, e, h = (pick_joint(demo_torso, names) for names in HUMAN_ARM_JOINTS[side])
            fs, fe, fh = ROBOT_ARM_FRAMES[side]
            self._pairs += [(fs, fe), (fs, fh)]
            length = arm_length(demo_torso, side)
            if s is None or e is None or h is None or not np.isfinite(length) or length <= 0:
                continue
            scale = robot_arm_lengths[side] / length
            for j, point in enumerate((e, h)):
                ok = s[1] & point[1]
                self.targets[ok, 2 * c + j] = scale * (point[0] - s[0])[ok]
                self.mask[:, 2 * c + j] = ok
        self.frames = tuple(dict.fromkeys(f for pair in self._pairs for f in pair))

    def parameters(self, k: int) -> np.ndarray:
        """Frame ``k``'s four target offsets ``(12)`` then their masks ``(4)``."""
        return np.concatenate([self.targets[k].ravel(), self.mask[k]])

    def parameter_rows(self, frames: np.ndarray) -> np.ndarray:
        frames = np.asarray(frames, dtype=int)
        return np.concatenate([self.targets[frames].reshape(frames.size, -1), self.mask[frames]], axis=1)

    def expression(self, fk: Any, params: Any) -> Any:
        import casadi as ca

        return ca.vertcat(*[(fk.position(fp) - fk.position(fs) - params[3 * k: 3 * k + 3]) * params[12 + k]
                            for k, (fs, fp) in enumerate(self._pairs)])

    def residuals(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, nq = kin.q.shape
        r = np.empty((n, 4, 3))
        J = np.empty((n, 4, 3, nq))
        for k, (fs, fp) in enumerate(self._pairs):
            a, b = kin.index(fs), kin.index(fp)
            r[:, k] = kin.positions[:, b] - kin.positions[:, a] - self.targets[frames, k]
            J[:, k] = kin.jac_linear[:, b] - kin.jac_linear[:, a]
        m = self.mask[frames][:, :, None]
        return (r * m).reshape(n, 12), (J * m[..., None]).reshape(n, 12, nq)


# --------------------------------------------------------------------------- postures


class PostureCost(FrameTerm):
    """Distance to a reference configuration per frame (rad): ``q − q_ref``.

    Used for the pull toward the linear mapping (reference = its output) and, in
    streaming mode, for smoothness (reference = the previous output, set each step
    with :meth:`set_reference`).
    """

    def __init__(self, name: str, reference: np.ndarray, weight: float, joints: np.ndarray | None = None) -> None:
        self.name = name
        self.reference = np.atleast_2d(np.asarray(reference, dtype=float))
        self.weight = weight
        #: optional (nq,) 0/1 mask of the joints this term acts on (default: all)
        self.joints = None if joints is None else np.asarray(joints, dtype=float)

    def set_reference(self, reference: np.ndarray) -> None:
        self.reference = np.atleast_2d(np.asarray(reference, dtype=float))

    @property
    def parameter_size(self) -> int:  # type: ignore[override]
        return int(self.reference.shape[1])

    def parameters(self, k: int) -> np.ndarray:
        """Frame ``k``'s reference configuration (rad)."""
        return self.reference[0] if self.reference.shape[0] == 1 else self.reference[k]

    def parameter_rows(self, frames: np.ndarray) -> np.ndarray:
        frames = np.asarray(frames, dtype=int)
        if self.reference.shape[0] == 1:
            return np.repeat(self.reference, frames.size, axis=0)
        return self.reference[frames]

    def expression(self, fk: Any, params: Any) -> Any:
        import casadi as ca

        r = fk.q - params
        return r if self.joints is None else r * ca.SX(self.joints)

    def structure(self) -> tuple[Any, ...]:
        return (*super().structure(), None if self.joints is None else tuple(self.joints.tolist()))

    def blocks(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The Jacobian is the (masked) identity: the blocks need no products."""
        n, nq = kin.q.shape
        r = self.offsets(kin, frames)
        diag = self.weight * (np.ones(nq) if self.joints is None else self.joints)
        H = np.zeros((n, nq, nq))
        H[:, range(nq), range(nq)] = diag
        return H, diag * r, 0.5 * self.weight * np.einsum("nm,nm->n", r, r)

    def offsets(self, kin: Any, frames: np.ndarray) -> np.ndarray:
        """The residuals alone, ``(n, nq)`` rad (the Jacobian is the masked identity)."""
        ref = self.reference if self.reference.shape[0] == 1 else self.reference[frames]
        return kin.q - ref if self.joints is None else (kin.q - ref) * self.joints

    def values(self, kin: Any, frames: np.ndarray) -> np.ndarray:
        return self.offsets(kin, frames)

    def residuals(self, kin: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, nq = kin.q.shape
        ref = self.reference if self.reference.shape[0] == 1 else self.reference[frames]
        if self.joints is None:
            return kin.q - ref, np.broadcast_to(np.eye(nq), (n, nq, nq))
        return (kin.q - ref) * self.joints, np.broadcast_to(np.diag(self.joints), (n, nq, nq))


# --------------------------------------------------------------------------- path terms


def _difference_operator(times: np.ndarray, nq: int, order: int):
    import scipy.sparse as sps

    N = len(times)
    if N <= order:
        return sps.csr_matrix((0, N * nq))
    dt = np.diff(np.asarray(times, dtype=float))
    dt = np.where(dt > 0, dt, np.median(dt[dt > 0]) if np.any(dt > 0) else REFERENCE_DT_S)
    # rows k use the interval(s) starting at frame k; residual in rad per reference frame^order
    step = np.convolve(dt, np.full(order, 1.0 / order), mode="valid")  # mean of dt[k:k+order]
    scale = (REFERENCE_DT_S / step) ** order  # (N - order,)
    # the order-th forward difference: frame k + i weighted (-1)^(order - i) C(order, i), the
    # same for every joint (written out: the sparse kron/product form costs ~2 ms per call)
    coeffs = np.array([(-1.0) ** (order - i) * math.comb(order, i) for i in range(order + 1)])
    k = np.arange(N - order)
    rows = (k[:, None, None] * nq + np.arange(nq)[None, None, :]).repeat(order + 1, axis=1)
    cols = (k[:, None, None] + np.arange(order + 1)[None, :, None]) * nq + np.arange(nq)[None, None, :]
    vals = np.broadcast_to(scale[:, None, None] * coeffs[None, :, None], rows.shape)
    return sps.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=((N - order) * nq, N * nq))


class VelocityCost:
    """Finite-difference joint velocity, rad per reference frame (1/30 s)."""

    name = "velocity"

    #: the operator is the same for every joint (built for one, spread over all)
    same_for_every_joint = True

    def __init__(self, weight: float) -> None:
        self.weight = weight

    def operator(self, times: np.ndarray, nq: int):
        return _difference_operator(times, nq, 1)


class AccelerationCost:
    """Finite-difference joint acceleration, rad per reference frame²."""

    name = "acceleration"

    #: the operator is the same for every joint (built for one, spread over all)
    same_for_every_joint = True

    def __init__(self, weight: float) -> None:
        self.weight = weight

    def operator(self, times: np.ndarray, nq: int):
        return _difference_operator(times, nq, 2)


def link_weights(weights: Weights, links: tuple[LinkCorrespondence, ...] = ALL_LINKS) -> np.ndarray:
    """Per-link direction weights from :class:`Weights`."""
    table = {"upper_arm": weights.upper_arm, "forearm": weights.forearm, "head": weights.head}
    out = []
    for link in links:
        key = "head" if link.name == "head" else ("upper_arm" if "upper_arm" in link.name else "forearm")
        out.append(table[key])
    return np.asarray(out)
