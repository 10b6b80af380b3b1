"""The second peer of issue 26's speed table: pink's differential IK with a self-collision barrier.

Per frame, a few differential-IK steps with pink (QP solver daqp) from the previous frame's
result: the cost tracks the four arm link vectors (:data:`retarget.mapping.links.ARM_LINKS`,
human directions scaled to the robot's link lengths, the same targets as the
dex-retargeting peer in :mod:`benchmarks.retarget_speed`), pink's ``SelfCollisionBarrier``
keeps every checked pair's distance above its margin (its own margin: pink has one
``d_min``), pink's ``ConfigurationLimit`` keeps the joints in the profile's limits, and a
bound on each step's joint travel (:data:`STEP_BOUND`) keeps the barrier's linearisation
honest. No head target and no servo velocity limit (as the dex peer); a small posture cost
holds the head at home (:data:`HEAD_COST`).

Measured on MSRC-12 P1_1_1 (600 frames, 2 shared cores, load ~1): 6.3-7.2 ms/frame, mean
arm direction error 7.25-7.29 deg (dex: 7.25), 12 frames whose clearance is below a margin
by at most 0.026 mm (the linearised barrier grazes it; 0 frames in penetration). On the
Kinect v2 wave, Head-RightForearm (head pitch and shoulder roll at their limits) is
undercut by up to 4.9 mm in 29 of 154 frames: the barrier swings the head yaw, along which
that distance is nearly flat, rather than give up the arm target.

The collision body is ours, rebuilt for Pinocchio: :func:`geometry_model` turns the
robot's :class:`solvers.collision.CollisionModel` (spheres and capsules on links, the
checked pairs of ``robots/qtrobot_urdf/collision.yaml``) into a ``pinocchio.GeometryModel``
of coal shapes with exactly those pairs, in the same order; tests/test_pink_peer.py checks
that Pinocchio's distances equal ours.

Optional: needs ``pin-pink`` (extra ``bench``) with Pinocchio's coal backend and daqp;
:func:`pink_peer` prints one line and returns ``None`` without them.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

#: differential-IK steps per frame (each: kinematics + 32 pair distances + one QP)
DEFAULT_ITERATIONS = 2  # 1: 7.39 deg mean pose error on P1_1_1, 2 and more: 7.24-7.25 (dex: 7.25)
#: discrete barrier rate: each step may close at most this share of a pair's clearance
BARRIER_RATE = 0.5
#: posture cost (per rad) holding the head at home
HEAD_COST = 0.05
#: largest joint move per IK step, rad (a trust region for the barrier's linearisation)
STEP_BOUND = 0.2


class PinkCollisionBody(NamedTuple):
    """Pinocchio model (the profile's joint limits) and our collision body as a GeometryModel.

    ``q_index[i]`` is where joint ``joint_names[i]`` sits in Pinocchio's configuration vector;
    ``margins[k]`` (m) belongs to ``geometry_model.collisionPairs[k]`` = ``pairs[k]``.
    """

    model: Any  # pinocchio.Model
    geometry_model: Any  # pinocchio.GeometryModel
    joint_names: tuple[str, ...]
    q_index: np.ndarray
    pairs: tuple[Any, ...]
    margins: np.ndarray

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """Our ``joint_names``-ordered q (rad) -> Pinocchio's order."""
        out = np.zeros(self.model.nq)
        out[self.q_index] = q
        return out

    def from_pinocchio(self, q_pin: np.ndarray) -> np.ndarray:
        return np.asarray(q_pin, dtype=float)[self.q_index]


def _coal_shape(geometry: Any) -> Any:
    import coal

    size = geometry.size
    if geometry.shape == "sphere":
        return coal.Sphere(size[0])
    if geometry.shape == "capsule":  # ours and coal's: radius, segment length along local z
        return coal.Capsule(size[0], size[1])
    if geometry.shape == "cylinder":
        return coal.Cylinder(size[0], size[1])
    if geometry.shape == "box":
        return coal.Box(*size)
    raise ValueError(f"collision geometry {geometry.name}: no coal shape for {geometry.shape!r}")


def geometry_model(robot: Any) -> PinkCollisionBody:
    """``robot``'s collision geometry and checked pairs as Pinocchio/coal objects.

    Each geometry is attached to the joint that carries its link's frame, placed at
    (link frame in that joint) x (geometry in the link); pairs and their margins are
    ``robot.collision_model.pairs``, nothing added or left out.
    """
    import pinocchio as pin

    ours, collision = robot.model, robot.collision_model
    model = pin.Model(ours.pinocchio_model)  # a copy: the limits below are the profile's
    names = tuple(ours.joint_names)
    q_index = np.array([model.joints[model.getJointId(n)].idx_q for n in names])
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lower[q_index], upper[q_index] = ours.lower, ours.upper
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper

    geom = pin.GeometryModel()
    index = {}
    for g in collision.geometries:
        fid = model.getFrameId(g.link)
        frame = model.frames[fid]
        placement = frame.placement * pin.SE3(np.asarray(g.placement, dtype=float))
        obj = pin.GeometryObject(g.name, frame.parentJoint, fid, placement, _coal_shape(g))
        index[g.name] = geom.addGeometryObject(obj)
    for p in collision.pairs:
        geom.addCollisionPair(pin.CollisionPair(index[p.a], index[p.b]))
    return PinkCollisionBody(model, geom, names, q_index, tuple(collision.pairs),
                             np.array([p.margin for p in collision.pairs]))


def pinocchio_distances(body: PinkCollisionBody, q: np.ndarray, data: Any = None, gdata: Any = None) -> np.ndarray:
    """Signed distance (m) of every pair of ``body`` at our ``q`` (rad), by Pinocchio/coal."""
    import pinocchio as pin

    data = data if data is not None else body.model.createData()
    gdata = gdata if gdata is not None else pin.GeometryData(body.geometry_model)
    pin.computeDistances(body.model, data, body.geometry_model, gdata, body.to_pinocchio(q))
    return np.array([r.min_distance for r in gdata.distanceResults])


def _link_vector_task_class():
    """A pink task on link vectors: error = (p_to - p_from) - target per link (base_link, m)."""
    import pinocchio as pin
    from pink.tasks import Task

    class LinkVectorTask(Task):
        """Arm link vectors toward their targets; a link's cost is 0 in frames it is untracked."""

        def __init__(self, model: Any, links: list[tuple[str, str]]) -> None:
            super().__init__(cost=np.ones(3 * len(links)))
            self._ids = [(model.getFrameId(a), model.getFrameId(b)) for a, b in links]
            self.target = np.zeros((len(links), 3))

        def set_target(self, vectors: np.ndarray, valid: np.ndarray) -> None:
            self.target = np.where(valid[:, None], vectors, 0.0)
            self.cost = np.repeat(valid.astype(float), 3)

        def compute_error(self, configuration: Any) -> np.ndarray:
            oMf = configuration.data.oMf
            return np.concatenate([oMf[b].translation - oMf[a].translation - t
                                   for (a, b), t in zip(self._ids, self.target)])

        def compute_jacobian(self, configuration: Any) -> np.ndarray:
            m, d, frame = configuration.model, configuration.data, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            return np.vstack([pin.getFrameJacobian(m, d, b, frame)[:3] - pin.getFrameJacobian(m, d, a, frame)[:3]
                              for a, b in self._ids])

        def __repr__(self) -> str:
            return f"LinkVectorTask({len(self._ids)} links)"

    return LinkVectorTask


def _margin_barrier(body: PinkCollisionBody, gain: float, n_pairs: int | None = None) -> Any:
    """pink's SelfCollisionBarrier on every pair, each with its own margin (pink has one d_min)."""
    from pink.barriers import SelfCollisionBarrier

    class MarginBarrier(SelfCollisionBarrier):
        def compute_barrier(self, configuration: Any) -> np.ndarray:
            d = np.array([r.min_distance for r in configuration.collision_data.distanceResults])
            # the same selection (hence row order) as SelfCollisionBarrier.compute_jacobian
            pick = np.argpartition(-d, -self.dim)[-self.dim:]
            return d[pick] - body.margins[pick]

    return MarginBarrier(n_collision_pairs=n_pairs or len(body.pairs), gain=gain, safe_displacement_gain=0.0,
                         d_min=0.0)


class PinkRetargeter:
    """pink's differential IK on the arm link vectors, one frame at a time from the last result.

    Args:
        robot: the robot (its model, profile limits, collision body and home pose).
        iterations: IK steps per frame.
        barrier: False drops the self-collision barrier (for tests: it must matter).
        head_cost: posture cost holding the head at home (0: none).
        step_bound: largest joint move per IK step, rad (0: none).
        barrier_pairs: constrain only this many closest pairs per step (pink's option; default
            all). Closest 8 of 32: 2.4 ms/frame instead of 6.3-8.9 on P1_1_1 with the same
            result, but on the Kinect v2 chicken-wing 57 infeasible QPs and 25 mm penetration.
    """

    def __init__(self, robot: Any, iterations: int = DEFAULT_ITERATIONS, barrier: bool = True,
                 head_cost: float = HEAD_COST, step_bound: float = STEP_BOUND,
                 barrier_pairs: int | None = None) -> None:
        import pinocchio as pin
        from pink import Configuration
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import PostureTask
        from retarget.mapping.links import ARM_LINKS

        self.robot, self.iterations = robot, iterations
        #: IK steps whose QP had no solution (the frame then keeps the configuration it had)
        self.failures = 0
        self.body = geometry_model(robot)
        ours = robot.model
        q0 = np.zeros(ours.nq)
        #: robot link lengths (m) at q = 0, ARM_LINKS order: the human directions are scaled by them
        self.lengths = np.array([np.linalg.norm(ours.frame_position(q0, lk.robot_to)
                                                - ours.frame_position(q0, lk.robot_from)) for lk in ARM_LINKS])
        self.task = _link_vector_task_class()(self.body.model, [(lk.robot_from, lk.robot_to) for lk in ARM_LINKS])
        self.dt = 1.0  # one IK step = one displacement; the barrier's rate is then BARRIER_RATE per step
        self.barriers = [_margin_barrier(self.body, BARRIER_RATE / self.dt, barrier_pairs)] if barrier else []
        self.limits = [ConfigurationLimit(self.body.model)]
        if step_bound > 0:  # a trust region, in pink's form of a velocity limit (dt = 1 step)
            self.limits.append(VelocityLimit(self.body.model, velocity_limit=np.full(self.body.model.nv, step_bound)))
        # The head: no target (as the dex peer); held near home by a posture cost, else the barrier
        # swings it 0.7 rad in one step to dodge a passing hand and lands in the Head-Forearm pair
        # (then every QP of the wave clip is infeasible: 99 of 154 frames stuck)
        home = self.body.to_pinocchio(robot.home)
        self.tasks = [self.task]
        if head_cost > 0:
            posture = PostureTask(cost=head_cost)
            posture.set_target(home)
            cost = np.zeros(self.body.model.nv)
            for name in ours.joint_names:
                if name.startswith("Head"):
                    cost[self.body.q_index[ours.joint_names.index(name)]] = head_cost
            posture.cost = cost
            self.tasks.append(posture)
        self.configuration = Configuration(
            self.body.model, self.body.model.createData(), self.body.to_pinocchio(robot.home),
            collision_model=self.body.geometry_model, collision_data=pin.GeometryData(self.body.geometry_model))

    def step(self, directions: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Unit human directions ``(4, 3)`` (base_link axes; ARM_LINKS order) and their validity
        ``(4,)`` -> the robot's q (rad, ``robot.model.joint_names`` order)."""
        from pink import solve_ik
        from pink.exceptions import NoSolutionFound

        self.task.set_target(np.nan_to_num(directions) * self.lengths[:, None], np.asarray(valid, dtype=bool))
        config = self.configuration
        for _ in range(self.iterations):
            try:
                v = solve_ik(config, self.tasks, self.dt, solver="daqp", damping=1e-6, limits=self.limits,
                             barriers=self.barriers, safety_break=False)
            except NoSolutionFound:  # the linearised barrier rows contradict each other or the limits:
                self.failures += 1  # hold the last configuration, as a pink user would
                break
            config.integrate_inplace(v, self.dt)
        return self.body.from_pinocchio(config.q)


def missing() -> str | None:
    """Why the pink peer cannot run here, or None."""
    try:
        import pinocchio  # noqa: F401
        import qpsolvers
        from pink import Configuration, solve_ik  # noqa: F401

        import coal  # noqa: F401 - Pinocchio's collision backend
    except ImportError as exc:
        return f"not importable ({exc}); pip install pin-pink daqp"
    if "daqp" not in qpsolvers.available_solvers:
        return "qpsolvers has no daqp; pip install daqp"
    return None


def pink_peer(robot: Any, demo: Any, repeats: int = 1, iterations: int = DEFAULT_ITERATIONS, **options: Any):
    """Seconds of each of ``repeats`` runs over ``demo`` and the last result (a JointPath), or
    ``None`` (with a printed line) when pink, Pinocchio's coal backend or daqp is missing."""
    why = missing()
    if why is not None:
        print(f"pink peer skipped: {why}")
        return None
    from retarget.mapping.links import ARM_LINKS, human_directions, prepare
    from retarget.motion.path import JointPath

    dirs, valid = human_directions(prepare(demo), ARM_LINKS)
    ours = robot.model
    times, out = [], np.empty((demo.n_frames, ours.nq))
    for _ in range(repeats):
        solver = PinkRetargeter(robot, iterations, **options)  # from home each run (set-up not timed)
        t0 = time.perf_counter()
        for k in range(demo.n_frames):
            out[k] = solver.step(dirs[k], valid[k])
        times.append(time.perf_counter() - t0)
    path = JointPath(tuple(ours.joint_names), demo.times, np.clip(out, ours.lower, ours.upper), method="pink",
                     diagnostics={"qp_failures": solver.failures})
    return times, path
