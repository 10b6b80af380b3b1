"""MeshCat scenes: QTrobot animated along a motion, the performer beside it, collisions lit.

A scene is built once as a list of MeshCat commands (plain dicts, exactly what
meshcat-python sends over its socket). The same list is either sent to a live
MeshCat server (:meth:`Scene.send`) or embedded in one offline HTML file
(:meth:`Scene.write_html`), so both views show the same thing.

Layout (``layout="side"``), seen from the robot's front (+x), left to right on
screen: the performer's skeleton (scaled to the robot's arm length), the robot
playing ``motion``, and the robot playing ``compare`` (tinted blue). With
``layout="ghost"`` the second robot is drawn translucent on top of the first.
Collision shapes whose pair is closer than its margin light up red.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from retarget.errors import UnknownNameError
from retarget.robot import Robot, collision_model_for, description_dir
from retarget.viz.animation import AnimationTracks, playback_times, resample_rows, rotation_y_to
from retarget.viz.shapes import Shape, load_shapes
from retarget.motion.path import write_atomic
from retarget.skeleton.body_frame import mirror, to_torso_frame
from retarget.viz.html import scene_html

if TYPE_CHECKING:
    from retarget.motion.path import JointPath
    from retarget.skeleton.demonstration import Demonstration

#: Root of everything this module draws (MeshCat's own root is ``/meshcat``).
ROOT = "/meshcat/qt"
#: The table top (robot base, z = 0) is drawn this far below the scene origin,
#: so that MeshCat's orbit camera, which looks at the origin, centres the robot.
SCENE_DROP_M = 0.35

#: Bones drawn for the performer, as pairs of canonical joint names.
SKELETON_BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"), ("neck", "collar"), ("collar", "torso"), ("torso", "pelvis"),
    ("collar", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("right_wrist", "right_hand"),
    ("collar", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("left_wrist", "left_hand"),
    ("pelvis", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"), ("right_ankle", "right_foot"),
    ("pelvis", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("left_ankle", "left_foot"),
)



def skeleton_bones(joints: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """The bones to draw between ``joints``: :data:`SKELETON_BONES` whose ends are both there,
    and head to collar when there is no neck joint (Kinect v1: MSR Action3D, MSRC-12), so the
    head is not a dot beside the body."""
    have = set(joints)
    bones = [(a, b) for a, b in SKELETON_BONES if a in have and b in have]
    if "neck" not in have and {"head", "collar"} <= have:
        bones.insert(0, ("head", "collar"))
    return tuple(bones)


LAYOUTS = ("side", "ghost")
COMPARE_TINT = (0.55, 0.75, 0.98)
HIT_RGB = (1.0, 0.12, 0.12)
SKELETON_RGB = (1.0, 0.55, 0.1)
#: QTrobot's upper arm + forearm (ShoulderRoll->ElbowRoll->Hand), metres.
ROBOT_ARM_LENGTH_M = 0.07708 + 0.184


@dataclass(frozen=True)
class Scene:
    """A built scene: the command stream plus what it shows.

    Attributes:
        commands: MeshCat commands (dicts with ``type`` and ``path``), in send order.
        duration_s: length of the animation, seconds.
        fps: playback sample rate, Hz.
        n_frames: samples per animated node.
        legend: one line per thing drawn, e.g. ``"centre: linear (white)"``.
        colliding_frames: per robot label, the number of samples with at least
            one collision pair below its margin (empty if no collision model).
        skeleton_scale: factor applied to the performer (robot arm / human arm), or None.
    """

    commands: tuple[dict[str, Any], ...]
    duration_s: float
    fps: float
    n_frames: int
    legend: tuple[str, ...]
    colliding_frames: dict[str, int] = field(default_factory=dict)
    skeleton_scale: float | None = None

    def html(self, title: str = "QTrobot motion") -> str:
        """One self-contained HTML document (no network needed) playing the scene."""
        return scene_html(self.commands, title=title, legend=self.legend)

    def write_html(self, path: str | Path, title: str = "QTrobot motion") -> Path:
        """Write :meth:`html` atomically to ``path`` and return it."""
        path = Path(path)
        write_atomic(path, self.html(title))
        return path

    def send(self, vis: Any) -> None:
        """Send every command to a live ``meshcat.Visualizer``."""
        for cmd in self.commands:
            vis.window.send(_Lowered(cmd))


class _Lowered:
    """Adapter: meshcat's window sends objects with a ``lower()`` method."""

    __slots__ = ("data",)

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = data

    def lower(self) -> dict[str, Any]:
        return self.data


# --------------------------------------------------------------------------- commands
def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def set_object_cmd(path: str, geometry: Any, rgb: Sequence[float], opacity: float = 1.0) -> dict[str, Any]:
    import meshcat.geometry as mg
    from meshcat.commands import SetObject
    from meshcat.path import Path as McPath

    material = mg.MeshLambertMaterial(color=_hex(rgb), opacity=float(opacity))
    return SetObject(geometry, material, McPath(tuple(p for p in path.split("/") if p))).lower()


def set_transform_cmd(path: str, T: np.ndarray) -> dict[str, Any]:
    # three.js matrices are column-major.
    return {"type": "set_transform", "path": path, "matrix": np.asarray(T, dtype=float).T.flatten().tolist()}


def set_property_cmd(path: str, key: str, value: Any) -> dict[str, Any]:
    return {"type": "set_property", "path": path, "property": key, "value": value}


def _translation(xyz: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


#: Rx(+90 deg): takes three.js's cylinder axis (y) onto URDF's (z).
_Y_ONTO_Z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


def shape_geometry(shape: Shape, inflate: float = 1.0) -> tuple[Any, np.ndarray]:
    """MeshCat geometry of a shape and its pose in the link frame (three.js cylinders run along y)."""
    import meshcat.geometry as mg

    T = shape.origin.copy()
    if shape.kind == "box":
        return mg.Box([s * inflate for s in shape.size]), T
    if shape.kind == "sphere":
        return mg.Sphere(shape.size[0] * inflate), T
    if shape.kind == "cylinder":
        radius, length = shape.size
        # URDF cylinders run along z; three.js's along y: rotate +90 deg about x.
        return mg.Cylinder(length * inflate, radius * inflate), T @ _Y_ONTO_Z
    if shape.kind == "mesh":
        path = str(shape.mesh_path)
        ext = path.rsplit(".", 1)[-1].lower()
        loaders = {"stl": mg.StlMeshGeometry, "obj": mg.ObjMeshGeometry, "dae": mg.DaeMeshGeometry}
        if ext not in loaders:
            raise UnknownNameError("mesh format", ext, loaders)
        T = T @ np.diag([*(s * inflate for s in shape.size), 1.0])
        return loaders[ext].from_file(path), T
    raise UnknownNameError("shape kind", shape.kind, ("box", "sphere", "cylinder", "mesh"))


# --------------------------------------------------------------------------- robot
def default_shapes() -> tuple[Shape, ...]:
    """Visual and collision shapes of the bundled QTrobot description."""
    return load_shapes(description_dir() / "qtrobot.urdf")


def link_poses(model: Any, q: np.ndarray, links: Sequence[str]) -> np.ndarray:
    """``(frames, links, 4, 4)`` poses of ``links`` in base_link for joint rows ``q`` (frames, nq)."""
    valid = set(model.frame_names)
    for link in links:
        if link not in valid:
            raise UnknownNameError("robot frame", link, model.frame_names)
    out = np.tile(np.eye(4), (len(q), len(links), 1, 1))
    for f, qf in enumerate(q):
        for k, link in enumerate(links):
            R, p = model.frame_pose(qf, link)
            out[f, k, :3, :3] = R
            out[f, k, :3, 3] = p
    return out


def colliding_shapes(
    collision_model: Any, q: np.ndarray, shapes: Sequence[Shape]
) -> tuple[np.ndarray, list[str]]:
    """Per sample and collision shape, whether it is in a pair below its margin.

    Pair member names are matched to collision shape names first, then to link
    names (every collision shape of that link).

    Returns:
        ``(frames, shapes)`` booleans, and the unmatched pair names (for diagnostics).
    """
    by_name: dict[str, list[int]] = {}
    for i, s in enumerate(shapes):
        by_name.setdefault(s.name, []).append(i)
    by_link: dict[str, list[int]] = {}
    for i, s in enumerate(shapes):
        by_link.setdefault(s.link, []).append(i)
    hit = np.zeros((len(q), len(shapes)), dtype=bool)
    unmatched: set[str] = set()
    for f, qf in enumerate(q):
        for pd in collision_model.distances(qf):
            pair = pd.pair
            if pd.distance - getattr(pair, "margin", 0.0) >= 0.0:
                continue
            for name in (pair.a, pair.b):
                idx = by_name.get(name) or by_link.get(name)
                if idx:
                    hit[f, idx] = True
                else:
                    unmatched.add(name)
    return hit, sorted(unmatched)


def _robot_commands(
    prefix: str,
    shapes: Sequence[Shape],
    poses: np.ndarray,
    links: Sequence[str],
    times: np.ndarray,
    tracks: AnimationTracks,
    *,
    tint: Sequence[float] | None,
    opacity: float,
    hits: np.ndarray | None,
    show_collision: bool,
) -> list[dict[str, Any]]:
    cmds: list[dict[str, Any]] = []
    visual = [s for s in shapes if s.role == "visual"]
    collision = [s for s in shapes if s.role == "collision"]
    drawn = visual if visual else collision
    for s in drawn:
        geom, T = shape_geometry(s)
        rgb = tint if tint is not None else s.rgba[:3]
        path = f"{prefix}/{s.link}/{s.role}_{s.name}"
        cmds += [set_object_cmd(path, geom, rgb, opacity * s.rgba[3]), set_transform_cmd(path, T)]
    if show_collision and visual:
        for s in collision:
            geom, T = shape_geometry(s)
            path = f"{prefix}/{s.link}/collision_{s.name}"
            cmds += [set_object_cmd(path, geom, (0.2, 0.8, 0.3), 0.3), set_transform_cmd(path, T)]
    if hits is not None:
        for i, s in enumerate(collision):
            if not hits[:, i].any():
                continue  # never lit: not drawn at all
            geom, T = shape_geometry(s, inflate=1.06)
            path = f"{prefix}/{s.link}/hit_{s.name}"
            cmds += [set_object_cmd(path, geom, HIT_RGB, 0.75), set_transform_cmd(path, T)]
            cmds.append(set_property_cmd(path, "visible", bool(hits[0, i])))
            tracks.add_visibility(path, times, hits[:, i])
    for k, link in enumerate(links):
        cmds.append(set_transform_cmd(f"{prefix}/{link}", poses[0, k]))
        tracks.add_pose(f"{prefix}/{link}", times, poses[:, k, :3, 3], poses[:, k, :3, :3])
    return cmds


# --------------------------------------------------------------------------- skeleton
def human_arm_length(demo: Demonstration) -> float:
    """Median over frames and sides of shoulder-elbow + elbow-wrist (hand if no wrist), metres."""
    lengths = []
    for side in ("right", "left"):
        end = f"{side}_wrist" if demo.has(f"{side}_wrist") else f"{side}_hand"
        names = (f"{side}_shoulder", f"{side}_elbow", end)
        if not all(demo.has(n) for n in names):
            continue
        s, e, w = (demo.joint(n) for n in names)
        lengths.append(np.linalg.norm(e - s, axis=1) + np.linalg.norm(w - e, axis=1))
    if not lengths:
        return float("nan")
    values = np.concatenate(lengths)
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.median(values)) if values.size else float("nan")


def _skeleton_commands(
    prefix: str,
    demo: Demonstration,
    times: np.ndarray,
    tracks: AnimationTracks,
    scale: float,
) -> list[dict[str, Any]]:
    import meshcat.geometry as mg

    names = [n for n in demo.joint_names]
    pos = np.where(demo.valid[..., None], demo.positions, np.nan)
    pos = resample_rows(demo.times - demo.times[0], pos, np.minimum(times, demo.duration_s)) * scale
    cmds: list[dict[str, Any]] = []
    index = {n: i for i, n in enumerate(names) if np.isfinite(pos[:, i]).all()}
    joint_radius = 0.012
    for n, i in index.items():
        path = f"{prefix}/joint_{n}"
        cmds += [set_object_cmd(path, mg.Sphere(joint_radius), SKELETON_RGB), set_transform_cmd(path, _translation(pos[0, i]))]
        tracks.add(path, "position", "vector3", times, pos[:, i])
    for a, b in skeleton_bones(list(index)):
        pa, pb = pos[:, index[a]], pos[:, index[b]]
        vec = pb - pa
        length = np.linalg.norm(vec, axis=1)
        direction = np.where(length[:, None] > 1e-9, vec / np.maximum(length, 1e-9)[:, None], [0.0, 0.0, 1.0])
        R = rotation_y_to(direction)
        path = f"{prefix}/bone_{a}__{b}"
        T0 = np.eye(4)
        T0[:3, :3], T0[:3, 3] = R[0], (pa[0] + pb[0]) / 2
        cmds += [set_object_cmd(path, mg.Cylinder(1.0, 0.007), SKELETON_RGB), set_transform_cmd(path, T0)]
        tracks.add_pose(path, times, (pa + pb) / 2, R)
        tracks.add(path, "scale", "vector3", times, np.column_stack([np.ones_like(length), length, np.ones_like(length)]))
    return cmds


# --------------------------------------------------------------------------- scene
def _labelled_runs(motion: JointPath, compare: JointPath | None,
                   labels: tuple[str, str] | None) -> list[tuple[str, JointPath]]:
    """``[(label, motion)]`` for the robot(s); two equal labels are told apart by " (2)"."""
    runs = [(labels[0] if labels else (motion.method or "motion"), motion)]
    if compare is not None:
        runs.append((labels[1] if labels else (compare.method or "compare"), compare))
    if len(runs) == 2 and runs[0][0] == runs[1][0]:
        runs[1] = (runs[1][0] + " (2)", runs[1][1])
    return runs


def _robot_run_commands(
    r: int, path: JointPath, model: Any, collision_model: Any, shapes: tuple[Shape, ...],
    links: Sequence[str], times: np.ndarray, tracks: AnimationTracks, layout: str, spacing_m: float,
    show_collision: bool,
) -> tuple[list[dict[str, Any]], int | None]:
    """Commands of robot ``r`` (0: centre, 1: beside or ghost) playing ``path`` at ``times`` (s);
    also its number of samples with a colliding shape (None without a collision model)."""
    collision_shapes = [s for s in shapes if s.role == "collision"]
    names = model.joint_names
    q = path.reordered(names).positions if tuple(path.joint_names) != tuple(names) else path.positions
    q = resample_rows(path.times - path.times[0], q, np.minimum(times, path.duration_s))
    poses = link_poses(model, q, links)
    hits, n_colliding = None, None
    if collision_model is not None and collision_shapes:
        hits, _ = colliding_shapes(collision_model, q, collision_shapes)
        n_colliding = int(hits.any(axis=1).sum())
    prefix = f"{ROOT}/robot_{r}"
    offset = [0.0, spacing_m if (r == 1 and layout == "side") else 0.0, 0.0]
    cmds = [set_transform_cmd(prefix, _translation(offset))]
    cmds += _robot_commands(
        prefix, shapes, poses, links, times, tracks,
        tint=COMPARE_TINT if r == 1 else None,
        opacity=0.35 if (r == 1 and layout == "ghost") else 1.0,
        hits=hits, show_collision=show_collision,
    )
    return cmds, n_colliding


def _performer_commands(skeleton: Demonstration, motion: JointPath, model: Any, times: np.ndarray,
                        tracks: AnimationTracks, spacing_m: float) -> tuple[list[dict[str, Any]], str, float]:
    """Commands of the performer beside the robot, its legend line and its scale (robot / human arm length)."""
    demo = skeleton if skeleton.frame == "torso" else to_torso_frame(skeleton)
    mirrored = bool(motion.diagnostics.get("mirrored", False))
    if mirrored:  # the robot mirrored the performer: show the mirror image it followed

        demo = mirror(demo)
    arm = human_arm_length(demo)
    scale = ROBOT_ARM_LENGTH_M / arm if np.isfinite(arm) and arm > 0 else 1.0
    # The performer's collar goes level with the robot's shoulders (at the zero pose), so arms compare.
    shoulders = [f for f in ("RightShoulderPitch_link", "LeftShoulderPitch_link") if f in model.frame_names]
    q0 = np.zeros(model.nq)
    collar = np.mean([model.frame_pose(q0, f)[1] for f in shoulders], axis=0) if shoulders else np.array([0, 0, 0.4])
    prefix = f"{ROOT}/performer"
    cmds = [set_transform_cmd(prefix, _translation(collar + [0.0, -spacing_m, 0.0]))]
    cmds += _skeleton_commands(prefix, demo, times, tracks, scale)
    legend = f"left: performer (orange, scaled x{scale:.2f}{', mirrored' if mirrored else ''})"
    return cmds, legend, scale


#: Legend colour of robot ``r`` (0: the motion, 1: the comparison) by (r, ghost layout).
_ROBOT_COLOURS = {(0, False): "white", (0, True): "white", (1, False): "blue", (1, True): "translucent blue"}


def _stage_commands() -> list[dict[str, Any]]:
    """Scene set-up: everything lowered to the floor, no axes, camera in front of the robot."""
    return [
        set_transform_cmd(ROOT, _translation([0, 0, -SCENE_DROP_M])),
        set_transform_cmd("/Grid", _translation([0, 0, -SCENE_DROP_M])),
        set_property_cmd("/Axes", "visible", False),
        set_property_cmd("/Cameras/default/rotated/<object>", "position", [1.6, 0.35, 0.0]),
    ]


def build_scene(
    robot: Robot,
    motion: JointPath,
    *,
    compare: JointPath | None = None,
    skeleton: Demonstration | None = None,
    labels: tuple[str, str] | None = None,
    model: Any = None,
    collision_model: Any = "auto",
    shapes: Sequence[Shape] | None = None,
    fps: float = 30.0,
    layout: Literal["side", "ghost"] = "side",
    spacing_m: float = 0.85,
    show_collision: bool = False,
) -> Scene:
    """Build the MeshCat command stream of one or two robot motions and a performer.

    Args:
        robot: the chosen robot (its model and collision model draw the motion).
        motion: the robot motion (radians; any joint order naming the model's joints).
        compare: a second motion (e.g. the other method), drawn beside or as a ghost.
        skeleton: the performer's demonstration (any frame; expressed in the torso
            frame, scaled by robot arm / human arm length and set beside the robot;
            mirrored when ``motion.diagnostics["mirrored"]``).
        labels: names of ``motion`` and ``compare`` (default: their ``method``).
        model: kinematic model with ``frame_names``, ``joint_names`` and
            ``frame_pose(q, frame) -> (R, p)`` overriding ``robot.model``.
        collision_model: object with ``distances(q)`` (see
            ``solvers.collision.CollisionModel``); ``"auto"``: the robot's (on its own
            model; for another ``model`` one built for it), None disables collision highlighting.
        shapes: robot geometry (default: the bundled URDF's).
        fps: playback sample rate, Hz.
        layout: ``"side"`` (compare robot beside) or ``"ghost"`` (translucent, on top).
        spacing_m: sideways distance between the robot(s) and the skeleton, metres.
        show_collision: also draw the collision geometry (translucent green).

    Raises:
        UnknownNameError: unknown layout, a motion joint or shape link the model lacks.
    """
    if layout not in LAYOUTS:
        raise UnknownNameError("layout", layout, LAYOUTS)
    if model is None:
        model = robot.model  # the chosen robot, never the one the motion records
    if isinstance(collision_model, str) and collision_model == "auto":
        collision_model = robot.collision_model if model is robot.model else collision_model_for(model)
    shapes = tuple(default_shapes() if shapes is None else shapes)
    links = sorted({s.link for s in shapes}, key=[s.link for s in shapes].index)

    runs = _labelled_runs(motion, compare, labels)
    duration = max(m.duration_s for _, m in runs)
    if skeleton is not None:
        duration = max(duration, skeleton.duration_s)
    times = playback_times(duration, fps)
    tracks = AnimationTracks(fps=fps)

    cmds = _stage_commands()
    legend: list[str] = []
    colliding: dict[str, int] = {}
    placements = ["centre", "right" if layout == "side" else "ghost"]
    for r, (label, path) in enumerate(runs):
        run_cmds, n_colliding = _robot_run_commands(r, path, model, collision_model, shapes, links, times,
                                                    tracks, layout, spacing_m, show_collision)
        cmds += run_cmds
        if n_colliding is not None:
            colliding[label] = n_colliding
        legend.append(f"{placements[r]}: {label} ({_ROBOT_COLOURS[r, layout == 'ghost']})")
    scale = None
    if skeleton is not None:
        perf_cmds, line, scale = _performer_commands(skeleton, motion, model, times, tracks, spacing_m)
        cmds += perf_cmds
        legend.append(line)
    if collision_model is not None:
        legend.append("red: collision pair closer than its margin")
    cmds.append(tracks.lower())
    return Scene(tuple(cmds), float(duration), float(fps), len(times), tuple(legend), colliding, scale)
