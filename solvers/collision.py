"""Self-collision distances with python-fcl, witness points and distance Jacobians.

The collision body is read from a URDF's ``<collision>`` elements (sphere, box,
cylinder; cylinders named in the collision file's ``capsules`` list become
capsules, since URDF has no capsule element). Each geometry is an fcl object
whose pose is updated from the :class:`~solvers.robot_model.RobotModel`'s
forward kinematics.

Conventions: metres, root frame of the model (``base_link``). A pair's distance
is signed: > 0 separated, <= 0 in contact/penetrating (then minus the
penetration depth). Clearance = distance - margin.

python-fcl 0.7 behaviour this module relies on (checked in tests/test_collision.py):
- witness points (``nearest_points``) are in the world frame;
- an unsigned query of penetrating shapes returns ``-1`` and zero witness points;
- its signed query (``enable_signed_distance``, EPA) is approximate (~1e-3 m) and was
  seen to never return for two capsules sharing an end point; its GJK distances between
  a capsule and a cylinder/box were measured wrong by up to 0.04 m.
So: sphere/capsule pairs get their distance in closed form from their core segments
(:func:`capsule_contacts`, vectorised, exact whether separated or penetrating; the
optimiser uses the same function for whole trajectories at once); fcl serves every
other shape (unsigned distance, and its signed query only when those penetrate).
Keep collision bodies to spheres and capsules.

Collision file format (YAML, metres)::

    default_margin: 0.01
    capsules: [RightUpperArm, ...]            # cylinder collision names read as capsules
    allowed:                                   # never checked; link or geometry names
      - {a: base_link, b: HeadYaw_link, reason: adjacent}
    margins:                                   # per-pair margins (link or geometry names)
      - {a: RightHand_link, b: base_link, margin: 0.01, reason: ...}
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from solvers.derived import Derived
from solvers.errors import DescriptionError, UnknownNameError
from solvers.fcl_distance import fcl_witness
from solvers.segments import (  # noqa: F401  (re-exported: the closed forms this model uses)
    DEGENERATE_M2,
    CapsuleContacts,
    CasadiOps,
    capsule_contacts,
    closest_points_batch,
    segment_closest_points,
    segment_parameters,
)
from solvers.urdf_geometry import read_urdf_geometry

if TYPE_CHECKING:
    from solvers.robot_model import RobotModel

#: URDF shapes a collision body may use (a capsule is a cylinder named in ``capsules``).
_SHAPES = ("sphere", "box", "cylinder")


class CollisionPair(NamedTuple):
    """Two geometries (by name) that are checked against each other, margin in metres."""

    a: str
    b: str
    margin: float


@dataclass(frozen=True, eq=False)
class PairDistance:
    """Result of one pair's distance query at one configuration.

    Attributes:
        pair: the pair queried.
        distance: signed distance, metres (negative = penetration depth).
        point_a, point_b: witness points on geometry a and b, root frame, metres.
        normal: unit vector along which moving b away from a increases the distance (root frame).
        link_a, link_b: the links carrying geometry a and b.
    """

    pair: CollisionPair
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    link_a: str
    link_b: str

    @property
    def clearance(self) -> float:
        """distance - margin, metres."""
        return self.distance - self.pair.margin


class Clearance(NamedTuple):
    """Smallest clearance over all pairs and the distance result that attains it."""

    clearance: float
    pair_distance: PairDistance


@dataclass(frozen=True)
class Geometry:
    """One collision primitive attached to a link.

    Attributes:
        name: unique geometry name (URDF ``<collision name>`` or ``<link>_<index>``).
        link: carrying link.
        shape: sphere | box | cylinder | capsule.
        size: sphere (r,), box (x, y, z), cylinder/capsule (r, length); metres. Cylinder and
            capsule axes are the local z axis; a capsule's length is its segment (without caps).
        placement: (4, 4) pose in the link frame.
    """

    name: str
    link: str
    shape: str
    size: tuple[float, ...]
    placement: np.ndarray

    @property
    def bounding_radius(self) -> float:
        """Radius of a sphere about the geometry origin that encloses it, metres."""
        if self.shape == "sphere":
            return self.size[0]
        if self.shape == "box":
            return 0.5 * math.sqrt(sum(s * s for s in self.size))
        r, length = self.size
        if self.shape == "capsule":
            return r + 0.5 * length
        return math.hypot(r, 0.5 * length)

    def fcl_geometry(self):  # noqa: ANN201 - fcl type
        import fcl

        if self.shape == "sphere":
            return fcl.Sphere(self.size[0])
        if self.shape == "box":
            return fcl.Box(*self.size)
        if self.shape == "capsule":
            return fcl.Capsule(*self.size)
        return fcl.Cylinder(*self.size)


def _is_round(g: Geometry) -> bool:
    return g.shape in ("sphere", "capsule")


# --------------------------------------------------------------------------- parsing


def read_urdf_collisions(
    urdf_path: str | Path, capsules: Iterable[str] = (), capsules_source: str | Path | None = None
) -> tuple[Geometry, ...]:
    """Collision primitives of a URDF, in document order.

    Args:
        urdf_path: URDF file.
        capsules: names of ``<cylinder>`` collisions to read as capsules.
        capsules_source: file the capsule names come from (for error messages).

    Raises:
        DescriptionError: unreadable file, unsupported shape, bad numbers, duplicate names.
    """
    path = Path(urdf_path)
    capsules = set(capsules)
    geometries: list[Geometry] = []
    seen: set[str] = set()
    for g in read_urdf_geometry(path, roles=("collision",)):
        name = g.name or f"{g.link}_{g.index}"
        where = f"{path}: link {g.link} collision {name}"
        if name in seen:
            raise DescriptionError(f"{where}: duplicate collision name")
        seen.add(name)
        if g.kind not in _SHAPES:
            raise DescriptionError(f"{where}: geometry must be one of {', '.join(_SHAPES)}, got {[g.kind]}")
        if not all(s > 0 for s in g.size):
            raise DescriptionError(f"{where}: sizes must be > 0, got {g.size}")
        kind = "capsule" if (g.kind == "cylinder" and name in capsules) else g.kind
        geometries.append(Geometry(name, g.link, kind, g.size, g.origin))
    unknown = capsules - {g.name for g in geometries if g.shape == "capsule"}
    if unknown:
        cylinders = sorted(g.name for g in geometries if g.shape in ("cylinder", "capsule"))
        raise DescriptionError(
            f"{capsules_source or path}: 'capsules' names no cylinder collision of {path.name}: "
            f"{', '.join(sorted(unknown))}; valid: {', '.join(cylinders)}"
        )
    return tuple(geometries)


def _read_collision_file(path: Path) -> dict[str, Any]:
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise DescriptionError(f"{path}: cannot read ({exc})") from exc
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: top level must be a mapping")
    valid = {"default_margin", "capsules", "allowed", "margins", "notes"}
    unknown = set(data) - valid
    if unknown:
        raise DescriptionError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; valid: {', '.join(sorted(valid))}")
    return data


# --------------------------------------------------------------------------- model


class CollisionModel(Derived):
    """Self-collision model of a robot.

    Args:
        model: kinematics (joint order of every ``q`` is ``model.joint_names``).
        urdf_path: URDF with the ``<collision>`` elements.
        collision_file: YAML with capsules, allowed pairs and margins (see module doc);
            ``None`` = every pair on different links, default margin 0.01 m.

    Raises:
        DescriptionError: bad files, or names in the collision file that match no link/geometry.
    """

    def __init__(self, model: RobotModel, urdf_path: str | Path, collision_file: str | Path | None = None) -> None:
        import fcl

        self._fcl = fcl
        self.model = model
        config: dict[str, Any] = {} if collision_file is None else _read_collision_file(Path(collision_file))
        where = str(collision_file)
        capsules = config.get("capsules", []) or []
        if not isinstance(capsules, list) or not all(isinstance(c, str) for c in capsules):
            raise DescriptionError(f"{where}: 'capsules' must be a list of collision names")
        self.geometries: tuple[Geometry, ...] = read_urdf_collisions(urdf_path, capsules, collision_file)
        self._by_name = {g.name: g for g in self.geometries}
        for g in self.geometries:
            if g.link not in model.frame_names:
                raise DescriptionError(f"{urdf_path}: collision {g.name} on unknown link {g.link}")

        default_margin = config.get("default_margin", 0.01)
        if isinstance(default_margin, bool) or not isinstance(default_margin, (int, float)) or default_margin < 0:
            raise DescriptionError(f"{where}: default_margin must be a number >= 0, got {default_margin!r}")
        self.default_margin = float(default_margin)
        allowed = self._pair_entries(config.get("allowed", []) or [], where, "allowed")
        margins = self._pair_entries(config.get("margins", []) or [], where, "margins", need_margin=True)

        pairs: list[CollisionPair] = []
        for ga, gb in itertools.combinations(self.geometries, 2):
            if ga.link == gb.link or any(self._matches(e, ga, gb) for e in allowed):
                continue
            margin = self.default_margin
            for entry in margins:  # the last matching entry wins
                if self._matches(entry, ga, gb):
                    margin = entry["margin"]
            pairs.append(CollisionPair(ga.name, gb.name, margin))
        self.pairs: tuple[CollisionPair, ...] = tuple(pairs)
        self._pair_index = {frozenset((p.a, p.b)): p for p in self.pairs}

        self._objects = {g.name: fcl.CollisionObject(g.fcl_geometry(), fcl.Transform()) for g in self.geometries}
        self._request = fcl.DistanceRequest(enable_nearest_points=True)
        self._signed_request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        self._links = tuple(dict.fromkeys(g.link for g in self.geometries))
        self._link_index = [self._links.index(g.link) for g in self.geometries]
        self._posed_q: np.ndarray | None = None
        self._world: dict[str, np.ndarray] = {}

    def batch_clearance(self, joint_names: Sequence[str] | None = None):  # noqa: ANN201
        """This model's one :class:`solvers.clearance.BatchClearance` for configurations in
        ``joint_names`` order (default: ``model.joint_names``), built on first use and then shared:
        its set-up (posed capsules, FCL objects) costs far more than one batch of queries, and
        every check of the robot (playback, transitions, send checks) asks the same model."""
        from solvers.clearance import BatchClearance

        names = tuple(joint_names or self.model.joint_names)
        return self.derived(("batch_clearance", names), lambda: BatchClearance(self, names, self.model.pinocchio_model))

    # ---- configuration
    def _pair_entries(self, entries: Any, where: str, key: str, need_margin: bool = False) -> list[dict[str, Any]]:
        if not isinstance(entries, list):
            raise DescriptionError(f"{where}: '{key}' must be a list of {{a, b, ...}} entries")
        names = set(self._by_name) | {g.link for g in self.geometries} | set(self.model.frame_names)
        out = []
        for i, entry in enumerate(entries):
            if not isinstance(entry, dict) or "a" not in entry or "b" not in entry:
                raise DescriptionError(f"{where}: {key}[{i}] must be a mapping with keys a and b")
            for side in ("a", "b"):
                if entry[side] not in names:
                    raise DescriptionError(
                        f"{where}: {key}[{i}].{side} = {entry[side]!r} is no link or geometry; "
                        f"valid: {', '.join(sorted(names))}"
                    )
            if need_margin:
                m = entry.get("margin")
                if isinstance(m, bool) or not isinstance(m, (int, float)) or not math.isfinite(m) or m < 0:
                    raise DescriptionError(f"{where}: {key}[{i}].margin must be a number >= 0, got {m!r}")
                entry = {**entry, "margin": float(m)}
            out.append(entry)
        return out

    @staticmethod
    def _matches(entry: dict[str, Any], ga: Geometry, gb: Geometry) -> bool:
        a, b = entry["a"], entry["b"]
        return (a in (ga.name, ga.link) and b in (gb.name, gb.link)) or (
            a in (gb.name, gb.link) and b in (ga.name, ga.link)
        )

    @property
    def geometry_names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def geometry(self, name: str) -> Geometry:
        try:
            return self._by_name[name]
        except KeyError:
            raise UnknownNameError("collision geometry", name, self._by_name) from None

    def pair(self, a: str, b: str) -> CollisionPair:
        """The checked pair of geometries a and b (either order)."""
        self.geometry(a), self.geometry(b)
        try:
            return self._pair_index[frozenset((a, b))]
        except KeyError:
            valid = [f"{p.a}/{p.b}" for p in self.pairs]
            raise UnknownNameError("collision pair", f"{a}/{b}", valid) from None

    def _resolve(self, pairs: Iterable[CollisionPair | tuple[str, str]] | None) -> Sequence[CollisionPair]:
        if pairs is None:
            return self.pairs
        out = []
        for p in pairs:
            out.append(p if isinstance(p, CollisionPair) else self.pair(p[0], p[1]))
        return out

    # ---- poses
    def _pose(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        if self._posed_q is not None and q.shape == self._posed_q.shape and np.array_equal(q, self._posed_q):
            return
        fcl = self._fcl
        links = self.model.frame_placements(q, self._links)
        for g, index in zip(self.geometries, self._link_index):
            T = links[index] @ g.placement
            self._world[g.name] = T
            self._objects[g.name].setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        self._posed_q = q.copy()

    def geometry_placement(self, q: np.ndarray, name: str) -> np.ndarray:
        """(4, 4) pose of geometry ``name`` in the root frame."""
        self.geometry(name)
        self._pose(q)
        return self._world[name].copy()

    # ---- queries
    def _distance(self, pair: CollisionPair) -> PairDistance:
        """One pair by FCL (general shapes; round pairs go through :meth:`_round_distances`)."""
        fcl = self._fcl
        oa, ob = self._objects[pair.a], self._objects[pair.b]
        result = fcl.DistanceResult()
        d = fcl.distance(oa, ob, self._request, result)
        ga, gb = self._by_name[pair.a], self._by_name[pair.b]
        if d <= 0.0 and _is_round(ga) and _is_round(gb):
            return self._round_distances([pair])[0]
        centre = self._world[pair.b][:3, 3] - self._world[pair.a][:3, 3]
        d, pa, pb, normal = fcl_witness(fcl, oa, ob, d, result, self._signed_request, centre)
        return PairDistance(pair, d, pa, pb, normal, ga.link, gb.link)

    def _core_segment(self, g: Geometry) -> tuple[np.ndarray, np.ndarray]:
        T = self._world[g.name]
        half = 0.5 * g.size[1] if g.shape == "capsule" else 0.0
        return T[:3, 3] - half * T[:3, 2], T[:3, 3] + half * T[:3, 2]

    def _round_distances(self, pairs: Sequence[CollisionPair]) -> list[PairDistance]:
        """Sphere/capsule pairs at the current pose, all at once, by :func:`capsule_contacts`."""
        if not pairs:
            return []
        ga = [self._by_name[p.a] for p in pairs]
        gb = [self._by_name[p.b] for p in pairs]
        sa = np.array([self._core_segment(g) for g in ga])  # (P, 2, 3)
        sb = np.array([self._core_segment(g) for g in gb])
        c = capsule_contacts(sa[:, 0], sa[:, 1], np.array([g.size[0] for g in ga]),
                             sb[:, 0], sb[:, 1], np.array([g.size[0] for g in gb]))
        return [PairDistance(p, float(c.distance[k]), c.point_a[k], c.point_b[k], c.normal[k], x.link, y.link)
                for k, (p, x, y) in enumerate(zip(pairs, ga, gb))]

    def distances(
        self, q: np.ndarray, pairs: Iterable[CollisionPair | tuple[str, str]] | None = None
    ) -> list[PairDistance]:
        """Signed distances of ``pairs`` (default: every checked pair) at q, in that order."""
        selected = self._resolve(pairs)
        self._pose(q)
        round_ = [p for p in selected if _is_round(self._by_name[p.a]) and _is_round(self._by_name[p.b])]
        found = dict(zip(map(id, round_), self._round_distances(round_)))
        return [found[id(p)] if id(p) in found else self._distance(p) for p in selected]

    def distance(self, q: np.ndarray, a: str, b: str) -> PairDistance:
        """Signed distance of the pair (a, b) at q."""
        return self.distances(q, [self.pair(a, b)])[0]

    def clearances(self, q: np.ndarray) -> np.ndarray:
        """distance - margin of every pair in :attr:`pairs` order, metres."""
        return np.array([pd.clearance for pd in self.distances(q)])

    def min_clearance(self, q: np.ndarray) -> Clearance:
        """Smallest distance - margin over every checked pair, with that pair's result."""
        results = self.distances(q)
        worst = min(results, key=lambda pd: pd.clearance)
        return Clearance(worst.clearance, worst)

    def in_collision(self, q: np.ndarray) -> bool:
        """True if any checked pair has distance <= 0 (margins ignored)."""
        return any(pd.distance <= 0.0 for pd in self.distances(q))

    def distance_jacobian(self, q: np.ndarray, pd: PairDistance) -> np.ndarray:
        """(nq,) derivative of ``pd.distance`` with respect to q (rad), at the q of ``pd``.

        Uses the witness points as points fixed to their links: d' = n . (J_b(p_b) - J_a(p_a)),
        with n the separation direction, so the sign is right for penetration too.
        """
        ja = self.model.point_jacobian(q, pd.link_a, pd.point_a)
        jb = self.model.point_jacobian(q, pd.link_b, pd.point_b)
        return pd.normal @ (jb - ja)

    def candidate_pairs(self, q: np.ndarray, trigger_distance: float) -> tuple[CollisionPair, ...]:
        """Broad phase: pairs whose bounding spheres are less than ``trigger_distance`` apart (m).

        Conservative: every pair with distance < trigger_distance is returned.
        """
        self._pose(q)
        out = []
        for p in self.pairs:
            ga, gb = self._by_name[p.a], self._by_name[p.b]
            gap = np.linalg.norm(self._world[p.a][:3, 3] - self._world[p.b][:3, 3])
            if gap - ga.bounding_radius - gb.bounding_radius < trigger_distance:
                out.append(p)
        return tuple(out)

    def __repr__(self) -> str:
        return f"CollisionModel({len(self.geometries)} geometries, {len(self.pairs)} pairs)"
