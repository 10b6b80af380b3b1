"""Forward kinematics and Jacobians of many configurations at once.

Optimisers and metrics need, for every frame of a motion, the positions, rotations
and world-aligned Jacobians of a dozen frames. Calling Pinocchio once per frame costs
Python overhead per call, so for whole trajectories the same quantities are
computed here from the joint placements and axes of the Pinocchio model (revolute
joints only): where a C compiler is present, as generated C of the symbolic FK
(:mod:`solvers.codegen`; one call per configuration, or one C loop over a batch);
otherwise with NumPy over all configurations at once, and Pinocchio itself for one or
two. Every path returns the same :class:`KinematicState`, and the tests check them
against each other and against finite differences.

All quantities are in the model's root frame (QTrobot: ``base_link``, metres).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import UnknownNameError

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class KinematicState:
    """Kinematics of ``N`` configurations at ``F`` frames.

    Attributes:
        q: ``(N, nq)`` configurations, radians, in ``joint_names`` order.
        frame_names: the ``F`` frames, axis 1 of the arrays below.
        positions: ``(N, F, 3)`` frame origins, metres.
        rotations: ``(N, F, 3, 3)`` frame orientations (columns = frame axes).
        jac_linear: ``(N, F, 3, nq)`` d(origin)/dq, metres/radian.
        jac_angular: ``(N, F, 3, nq)`` angular velocity per joint velocity (world axes).
    """

    q: np.ndarray
    frame_names: tuple[str, ...]
    positions: np.ndarray
    rotations: np.ndarray
    jac_linear: np.ndarray
    jac_angular: np.ndarray

    def index(self, frame: str) -> int:
        try:
            return self.frame_names.index(frame)
        except ValueError:
            raise UnknownNameError("frame", frame, self.frame_names) from None

    def point_jacobian(self, frame: str, points: np.ndarray) -> np.ndarray:
        """``(N, 3, nq)`` Jacobians of world points ``(N, 3)`` rigidly attached to ``frame``."""
        f = self.index(frame)
        r = points - self.positions[:, f]
        # v_point = v_origin + ω × r  ->  J = J_lin - [r]× J_ang
        return self.jac_linear[:, f] - cross_matrix_apply(r, self.jac_angular[:, f])


def cross_matrix_apply(r: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``[r]× @ J`` for ``r (N, 3)`` and ``J (N, 3, k)``."""
    out = np.empty_like(J)
    out[:, 0] = r[:, 1, None] * J[:, 2] - r[:, 2, None] * J[:, 1]
    out[:, 1] = r[:, 2, None] * J[:, 0] - r[:, 0, None] * J[:, 2]
    out[:, 2] = r[:, 0, None] * J[:, 1] - r[:, 1, None] * J[:, 0]
    return out


class SymbolicKinematics:
    """Forward kinematics as CasADi expressions of a symbolic configuration ``q``.

    Built by :meth:`BatchKinematics.symbolic` from the same joint placements, axes and
    Rodrigues tables as its NumPy path, so the numeric and symbolic FK are one definition.

    Attributes:
        q: the ``(nq,)`` CasADi SX symbol (``joint_names`` order), radians.
        frame_names: frames available through :meth:`rotation` / :meth:`position`.
    """

    def __init__(self, q: Any, frame_names: tuple[str, ...], rotations: dict[str, Any],
                 positions: dict[str, Any]) -> None:
        self.q = q
        self.frame_names = frame_names
        self._rotations = rotations
        self._positions = positions

    def rotation(self, frame: str) -> Any:
        """``3×3`` orientation of ``frame`` in the root frame (columns = frame axes)."""
        try:
            return self._rotations[frame]
        except KeyError:
            raise UnknownNameError("frame", frame, self.frame_names) from None

    def position(self, frame: str) -> Any:
        """``(3,)`` origin of ``frame`` in the root frame, metres."""
        try:
            return self._positions[frame]
        except KeyError:
            raise UnknownNameError("frame", frame, self.frame_names) from None


def _compiled_kinematics(kin: "BatchKinematics") -> Any:
    """A :class:`solvers.codegen.Lazy` of ``q (nq,) -> [positions (F·3), rotations (F·9),
    jac_linear (F·3·nq), jac_angular (F·3·nq)]`` (row-major, :class:`KinematicState`'s
    layouts) of :meth:`BatchKinematics.symbolic`, as C; None when code generation is off.

    Cached under the numbers it is generated from (joint placements and axes, frame
    placements, names), so a cached library loads without building the expressions."""
    from solvers import codegen

    if not codegen.enabled():
        return None
    return codegen.Lazy(name="batch_kinematics", key=kin.fingerprint(), build=lambda: _kinematics_function(kin),
                        flags=codegen.HOT_CFLAGS)


def _kinematics_function(kin: "BatchKinematics") -> Any:
    """The CasADi function of :func:`_compiled_kinematics`. The angular Jacobian's column i is
    ``vee(∂R/∂q_i Rᵀ)`` (world axes, as Pinocchio's LOCAL_WORLD_ALIGNED); the tests compare
    every array with the Pinocchio and NumPy paths."""
    import casadi as ca

    q = ca.SX.sym("q", kin.nq)
    fk = kin.symbolic(q)
    pos, rot, jl, ja = [], [], [], []
    for name in kin.frame_names:
        p, R = fk.position(name), fk.rotation(name)
        pos.append(p)
        rot.append(ca.vertcat(*(R[i, j] for i in range(3) for j in range(3))))
        J = ca.jacobian(p, q)
        jl.append(ca.vertcat(*(J[i, c] for i in range(3) for c in range(kin.nq))))
        dR = ca.jacobian(ca.vec(R), q)  # column c: vec(∂R/∂q_c), column-major
        cols = []
        for c in range(kin.nq):
            W = ca.reshape(dR[:, c], 3, 3) @ R.T
            cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
        Wa = ca.horzcat(*cols)  # (3, nq)
        ja.append(ca.vertcat(*(Wa[i, c] for i in range(3) for c in range(kin.nq))))
    out = ca.densify(ca.vertcat(*pos, *rot, *jl, *ja))
    return ca.Function("batch_kinematics", [q], [out])


class BatchKinematics:
    """FK and Jacobians of selected frames, for one or many configurations.

    Args:
        pin_model: a ``pinocchio.Model`` whose movable joints are all revolute.
        joint_names: the order of the configuration vectors passed in (every
            movable joint of ``pin_model`` exactly once).
        frame_names: frames to compute (Pinocchio frame names).
    """

    def __init__(self, pin_model: Any, joint_names: Sequence[str], frame_names: Sequence[str]) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = pin_model
        self.joint_names = tuple(joint_names)
        self.frame_names = tuple(frame_names)
        self.nq = len(self.joint_names)
        names = list(pin_model.names)
        self._joints: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
        # our column of each pinocchio joint, and pinocchio's q index of each of our columns
        self._col_of_joint: dict[int, int] = {}
        self._pin_q_of_col = np.zeros(self.nq, dtype=int)
        for name in self.joint_names:
            if name not in names:
                raise UnknownNameError("joint", name, names[1:])
        for jid in range(1, pin_model.njoints):
            jm = pin_model.joints[jid]
            short = jm.shortname()
            if short in _AXES:
                axis = np.array(_AXES[short])
            elif short == "JointModelRevoluteUnaligned":
                axis = np.asarray(jm.extract().axis, dtype=float)
            else:
                raise ValueError(f"joint {names[jid]!r} is {short}; only revolute joints are supported")
            col = self.joint_names.index(names[jid]) if names[jid] in self.joint_names else None
            if col is None:
                raise ValueError(f"joint {names[jid]!r} of the model is not in joint_names")
            self._col_of_joint[jid] = col
            self._pin_q_of_col[col] = jm.idx_q
            M = pin_model.jointPlacements[jid]
            self._joints.append((jid, int(pin_model.parents[jid]), M.rotation.copy(), M.translation.copy(), axis))
        self._frames: list[tuple[int, int, np.ndarray, np.ndarray, list[int]]] = []
        for fname in self.frame_names:
            if not pin_model.existFrame(fname):
                raise UnknownNameError("frame", fname, [f.name for f in pin_model.frames])
            fid = pin_model.getFrameId(fname)
            fr = pin_model.frames[fid]
            parent = int(fr.parentJoint)
            ancestors, j = [], parent
            while j > 0:
                ancestors.append(j)
                j = int(pin_model.parents[j])
            self._frames.append((fid, parent, fr.placement.rotation.copy(), fr.placement.translation.copy(),
                                 ancestors))

    # ------------------------------------------------------------------ public
    def fingerprint(self) -> str:
        """A text that determines this kinematics exactly (joint placements and axes, frame
        placements, names): the cache key of functions generated from :meth:`symbolic`."""
        parts = [repr((self.joint_names, self.frame_names, sorted(self._col_of_joint.items())))]
        for jid, parent, Rp, tp, axis in self._joints:
            parts.append(repr((jid, parent)) + np.concatenate([Rp.ravel(), tp, axis]).tobytes().hex())
        for fid, parent, Rf, tf, ancestors in self._frames:
            parts.append(repr((fid, parent, ancestors)) + np.concatenate([Rf.ravel(), tf]).tobytes().hex())
        return "\n".join(parts)

    def compute(self, q: np.ndarray) -> KinematicState:
        """Kinematics of ``q`` (``(nq,)`` or ``(N, nq)``, radians, in ``joint_names`` order)."""
        Q = np.atleast_2d(np.asarray(q, dtype=float))
        if Q.shape[1] != self.nq:
            raise ValueError(f"configurations must have {self.nq} columns, got {Q.shape}")
        fn = self._compiled_function()
        if fn is not None:
            return self._compute_compiled(fn, Q)
        if Q.shape[0] <= 2:
            return self._compute_pinocchio(Q)
        return self._compute_numpy(Q)

    def _compiled_function(self) -> Any:
        """The FK and Jacobians of one configuration as generated C (:mod:`solvers.codegen`),
        one per robot model, joint order and frame set in a process; None without a compiler
        (or while it builds the library)."""
        fn = getattr(self, "_compiled", False)
        if fn is not False:
            return None if fn is None else fn.get()
        # code generation keys the library on the numbers it is generated from, so two
        # kinematics of one robot share it
        self._compiled = _compiled_kinematics(self)
        return None if self._compiled is None else self._compiled.get()

    def _compute_compiled(self, fn: Any, Q: np.ndarray) -> KinematicState:
        """Generated C: one call per configuration (~10 µs against ~60 µs through Pinocchio),
        or one C loop over a batch (600 configurations, 7 frames: ~4x the NumPy path)."""
        N, F, nq = Q.shape[0], len(self._frames), self.nq
        out = fn(Q[0])[None] if N == 1 else fn.many(Q)
        a, b, c = 3 * F, 12 * F, 12 * F + 3 * F * nq
        if N == 1:
            return KinematicState(Q, self.frame_names, out[:, :a].reshape(N, F, 3),
                                  out[:, a:b].reshape(N, F, 3, 3), out[:, b:c].reshape(N, F, 3, nq),
                                  out[:, c:].reshape(N, F, 3, nq))
        part = np.ascontiguousarray
        return KinematicState(Q, self.frame_names, part(out[:, :a]).reshape(N, F, 3),
                              part(out[:, a:b]).reshape(N, F, 3, 3), part(out[:, b:c]).reshape(N, F, 3, nq),
                              part(out[:, c:]).reshape(N, F, 3, nq))

    def symbolic(self, q: Any) -> SymbolicKinematics:
        """FK of the CasADi SX vector ``q`` (``joint_names`` order) at :attr:`frame_names`."""
        import casadi as ca

        if not hasattr(self, "_jac_index"):
            self._numpy_tables()
        R: dict[int, Any] = {0: ca.SX.eye(3)}
        o: dict[int, Any] = {0: ca.SX.zeros(3)}
        for (jid, parent, Rp, tp, _axis), (RpK, RpK2, _ax) in zip(self._joints, self._rodrigues_tables):
            angle = q[self._col_of_joint[jid]]
            local = ca.SX(Rp) + ca.sin(angle) * ca.SX(RpK) + (1.0 - ca.cos(angle)) * ca.SX(RpK2)
            o[jid] = o[parent] + R[parent] @ ca.SX(tp)
            R[jid] = R[parent] @ local
        rotations, positions = {}, {}
        for name, (_fid, parent, Rf, tf, _anc) in zip(self.frame_names, self._frames):
            rotations[name] = R[parent] @ ca.SX(Rf)
            positions[name] = o[parent] + R[parent] @ ca.SX(tf)
        return SymbolicKinematics(q, self.frame_names, rotations, positions)

    # ----------------------------------------------------------------- helpers
    def _numpy_tables(self) -> None:
        """Constant arrays of :meth:`_compute_numpy`, built on its first call: per joint the
        cross-product matrix of its axis and its square (Rodrigues), per frame its parent
        joint and placement, and one (frame, ancestor joint, column) triple per Jacobian
        column, so that all frames' Jacobians are a few whole-array operations."""
        slot = {0: 0}
        self._rodrigues_tables = []
        for jid, _parent, Rp, _tp, axis in self._joints:
            slot[jid] = len(slot)
            K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
            # the joint's placement folded in: Rp · (I + sin K + (1 − cos) K²) = Rp + sin RpK + ...
            self._rodrigues_tables.append((Rp @ K, Rp @ (K @ K), Rp @ axis))
        self._slot = slot
        self._frame_parent = np.array([slot[parent] for _f, parent, _R, _t, _a in self._frames], dtype=int)
        self._frame_R = np.array([Rf for _f, _p, Rf, _t, _a in self._frames]).reshape(-1, 3, 3)
        self._frame_t = np.array([tf for _f, _p, _R, tf, _a in self._frames]).reshape(-1, 3)
        fi, ji, ci = [], [], []
        for k, (_fid, _parent, _Rf, _tf, ancestors) in enumerate(self._frames):
            for j in ancestors:
                fi.append(k)
                ji.append(slot[j])
                ci.append(self._col_of_joint[j])
        self._jac_index = (np.array(fi, dtype=int), np.array(ji, dtype=int), np.array(ci, dtype=int))

    def _compute_numpy(self, Q: np.ndarray) -> KinematicState:
        """Whole-batch FK and Jacobians. Internally slot-major (``(slot or frame, N, ...)``):
        the Jacobian's gathers over (frame, joint) pairs then move contiguous ``(N, 3)``
        blocks (600 rows, 7 frames: 3.3 ms configuration-major, 1.7 ms so)."""
        if not hasattr(self, "_jac_index"):
            self._numpy_tables()
        N = Q.shape[0]
        n_slots = len(self._slot)
        Rj = np.empty((n_slots, N, 3, 3))  # joint frames (slot 0: the root)
        oj = np.empty((n_slots, N, 3))
        aj = np.empty((n_slots, N, 3))  # joint axes in the root frame
        Rj[0] = np.eye(3)
        oj[0] = 0.0
        aj[0] = 0.0
        slot = self._slot

        def times(M: np.ndarray, C: np.ndarray) -> np.ndarray:
            """``M (N, 3, 3) @ C`` for a constant ``C`` ((3, 3) or (3,)), as one 2-D product
            (NumPy's stacked matmul of 3×3 matrices is several times slower)."""
            return (M.reshape(-1, 3) @ C).reshape(M.shape[:-1] + C.shape[1:])

        for (jid, parent, Rp, tp, _axis), (RpK, RpK2, Rp_axis) in zip(self._joints, self._rodrigues_tables):
            s, ps = slot[jid], slot[parent]
            angle = Q[:, self._col_of_joint[jid]]
            # joint frame in its parent's: Rp · (I + sin K + (1 − cos) K²) (Rodrigues)
            local = Rp + np.sin(angle)[:, None, None] * RpK + (1.0 - np.cos(angle))[:, None, None] * RpK2
            if ps == 0:  # child of the root (identity): no products
                Rj[s] = local
                oj[s] = tp
                aj[s] = Rp_axis
                continue
            Rpar = Rj[ps]
            np.matmul(Rpar, local, out=Rj[s])
            oj[s] = oj[ps] + times(Rpar, tp)
            aj[s] = times(Rpar, Rp_axis)
        F = len(self._frames)
        rot = np.empty((F, N, 3, 3))
        pos = np.empty((F, N, 3))
        for k, ps in enumerate(self._frame_parent):
            rot[k] = times(Rj[ps], self._frame_R[k])
            pos[k] = oj[ps] + times(Rj[ps], self._frame_t[k])
        jl = np.zeros((N, F, 3, self.nq))
        ja = np.zeros((N, F, 3, self.nq))
        fi, ji, ci = self._jac_index
        if fi.size:
            a = aj[ji]  # (M, N, 3)
            r = pos[fi] - oj[ji]
            lin = np.empty_like(a)
            lin[..., 0] = a[..., 1] * r[..., 2] - a[..., 2] * r[..., 1]
            lin[..., 1] = a[..., 2] * r[..., 0] - a[..., 0] * r[..., 2]
            lin[..., 2] = a[..., 0] * r[..., 1] - a[..., 1] * r[..., 0]
            # scattered straight into the public layout (N, F, 3, nq) through a (F, nq, N, 3)
            # view: a slot-major array and one transposing copy measured twice as slow
            jl.transpose(1, 3, 0, 2)[fi, ci] = lin
            ja.transpose(1, 3, 0, 2)[fi, ci] = a
        return KinematicState(Q, self.frame_names, np.ascontiguousarray(pos.transpose(1, 0, 2)),
                              np.ascontiguousarray(rot.transpose(1, 0, 2, 3)), jl, ja)

    def _compute_pinocchio(self, Q: np.ndarray) -> KinematicState:
        """Pinocchio FK per configuration; every frame's Jacobian from the one world-frame
        joint Jacobian (``data.J``: twists at the world origin), vectorised over frames:
        ``J_lin(f) = support_f ⊙ (J_w,lin − [p_f]× J_w,ang)``, ``J_ang(f) = support_f ⊙ J_w,ang``
        (LOCAL_WORLD_ALIGNED, as ``getFrameJacobian`` gives; checked in the tests)."""
        # a Data of this call's own: one kinematics object serves every problem of a model,
        # from several threads too (the studio), and Pinocchio writes its results into the Data
        pin, model = self._pin, self.model
        data = model.createData()
        N, F = Q.shape[0], len(self._frames)
        pos = np.empty((N, F, 3))
        rot = np.empty((N, F, 3, 3))
        jl = np.empty((N, F, 3, self.nq))
        ja = np.empty((N, F, 3, self.nq))
        qp = np.zeros(model.nq)
        cols = self._pin_q_of_col
        if getattr(self, "_support_fids", None) is None:  # (one assignment: safe across threads)
            support = np.zeros((F, self.nq))
            for k, (_fid, _parent, _R, _t, ancestors) in enumerate(self._frames):
                support[k, [self._col_of_joint[j] for j in ancestors]] = 1.0
            self._support_fids = (support[:, None, :], [fid for fid, *_rest in self._frames])  # (F, 1, nq)
        support_of, fids = self._support_fids
        oMf = data.oMf
        for n in range(N):
            qp[cols] = Q[n]
            pin.computeJointJacobians(model, data, qp)
            pin.updateFramePlacements(model, data)
            M = np.array([oMf[fid].homogeneous for fid in fids])  # (F, 4, 4)
            rot[n] = M[:, :3, :3]
            p = M[:, :3, 3]
            pos[n] = p
            Jw = np.asarray(data.J)[:, cols]
            Jl, Ja = Jw[:3], Jw[3:]  # (3, nq)
            cross = np.stack([p[:, 1, None] * Ja[2] - p[:, 2, None] * Ja[1],
                              p[:, 2, None] * Ja[0] - p[:, 0, None] * Ja[2],
                              p[:, 0, None] * Ja[1] - p[:, 1, None] * Ja[0]], axis=1)  # [p]× J_ang
            jl[n] = support_of * (Jl[None] - cross)
            ja[n] = support_of * Ja[None]
        return KinematicState(Q, self.frame_names, pos, rot, jl, ja)

    def lever_bounds(self, frame: str, local_point: np.ndarray, radius: float) -> np.ndarray:
        """``(nq,)`` upper bounds, over every configuration, of the distance between each
        joint's origin and a ball (``local_point`` in ``frame``, ``radius``) it moves, metres.

        Zero for joints that do not move the ball. By the triangle inequality along the
        chain: joint offsets between the joint and the ball's link, plus the ball's offset
        in its link, plus its radius. A joint step ``Δq`` then moves no point of the ball
        by more than ``Σ_j |Δq_j| · bound_j``.
        """
        k = self.frame_names.index(frame)
        _fid, parent, Rf, tf, ancestors = self._frames[k]
        offsets = self.__dict__.get("_joint_offsets")
        if offsets is None:  # each joint's offset from its parent (m), once per kinematics
            offsets = self._joint_offsets = {jid: float(np.linalg.norm(tp)) for jid, _par, _R, tp, _ax in self._joints}
        tail = float(np.linalg.norm(tf + Rf @ np.asarray(local_point, dtype=float))) + radius
        out = np.zeros(self.nq)
        between = 0.0
        for j in ancestors:  # from the link's own joint upward
            out[self._col_of_joint[j]] = between + tail
            between += offsets[j]
        return out
