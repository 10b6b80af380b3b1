"""Geometry elements of a URDF (``<visual>`` and ``<collision>``), parsed once for every user.

Only the standard library reads the XML (no Pinocchio): each element becomes a
:class:`UrdfGeometry` with its link, role, shape, sizes, origin and colour.
What a user accepts (collision checking: no meshes, sizes > 0, unique names;
drawing: any shape, a default colour) is the user's concern, not this module's.

URDF conventions followed: links are children of ``<robot>``; an ``<origin>``
is ``xyz`` (metres) and fixed-axis ``rpy`` (rad, R = Rz(yaw) Ry(pitch) Rx(roll)),
both zero when absent; ``<geometry>`` holds exactly one of box (``size`` x y z),
cylinder (``radius``, ``length``; axis = local z), sphere (``radius``), mesh
(``filename``, optional ``scale``); a ``<material>`` gives an inline ``<color
rgba>`` or names a top-level ``<material>`` of the document.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from solvers.errors import DescriptionError

GeometryRole = Literal["visual", "collision"]
GeometryKind = Literal["box", "cylinder", "sphere", "mesh"]

#: Shapes a ``<geometry>`` element may hold.
GEOMETRY_KINDS: tuple[str, ...] = ("box", "cylinder", "sphere", "mesh")


@dataclass(frozen=True, eq=False)
class UrdfGeometry:
    """One ``<visual>`` or ``<collision>`` element of a link.

    Attributes:
        link: the link's name.
        role: ``"visual"`` or ``"collision"``.
        index: position among the link's elements of this role (0-based), for default names.
        name: the element's ``name`` attribute, or None.
        kind: ``"box"`` (``size`` = x, y, z edge lengths), ``"cylinder"`` (radius,
            length), ``"sphere"`` (radius,) or ``"mesh"`` (scale x, y, z).
        size: metres (mesh: scale factors).
        origin: ``(4, 4)`` read-only pose of the shape in the link frame (metres).
        material: name of the element's ``<material>``, or None.
        rgba: colour in [0, 1] (inline, or the named document material's), or None.
        mesh_filename: the mesh's ``filename`` as written, for ``kind == "mesh"``.
    """

    link: str
    role: GeometryRole
    index: int
    name: str | None
    kind: GeometryKind
    size: tuple[float, ...]
    origin: np.ndarray
    material: str | None = None
    rgba: tuple[float, float, float, float] | None = None
    mesh_filename: str | None = None


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def parse_floats(text: str | None, count: int, where: str) -> tuple[float, ...]:
    """``count`` finite numbers separated by spaces.

    Raises:
        DescriptionError: ``where``: expected ``count`` finite numbers (missing, non-numeric, wrong count).
    """
    try:
        values = tuple(float(v) for v in (text or "").split())
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise DescriptionError(f"{where}: expected {count} finite numbers, got {text!r}")
    return values


def origin_matrix(element: ET.Element | None, where: str) -> np.ndarray:
    """The ``(4, 4)`` read-only pose of an ``<origin>`` element (identity when absent)."""
    T = np.eye(4)
    if element is not None:
        T[:3, 3] = parse_floats(element.get("xyz", "0 0 0"), 3, f"{where} origin xyz")
        T[:3, :3] = rpy_matrix(*parse_floats(element.get("rpy", "0 0 0"), 3, f"{where} origin rpy"))
    T.setflags(write=False)
    return T


def _shape(element: ET.Element, where: str) -> tuple[str, tuple[float, ...], str | None]:
    geometry = element.find("geometry")
    shapes = list(geometry) if geometry is not None else []
    if len(shapes) != 1 or shapes[0].tag not in GEOMETRY_KINDS:
        found = [s.tag for s in shapes]
        raise DescriptionError(f"{where}: geometry must be one of {', '.join(GEOMETRY_KINDS)}, got {found}")
    shape = shapes[0]
    if shape.tag == "box":
        return "box", parse_floats(shape.get("size"), 3, f"{where} box size"), None
    if shape.tag == "cylinder":
        return "cylinder", (parse_floats(shape.get("radius"), 1, f"{where} radius")[0],
                            parse_floats(shape.get("length"), 1, f"{where} length")[0]), None
    if shape.tag == "sphere":
        return "sphere", parse_floats(shape.get("radius"), 1, f"{where} sphere radius"), None
    filename = shape.get("filename")
    if not filename:
        raise DescriptionError(f"{where}: mesh without a filename")
    return "mesh", parse_floats(shape.get("scale", "1 1 1"), 3, f"{where} mesh scale"), filename


def _colour(material: ET.Element | None, where: str) -> tuple[float, float, float, float] | None:
    colour = material.find("color") if material is not None else None
    if colour is None:
        return None
    return parse_floats(colour.get("rgba"), 4, f"{where} color rgba")  # type: ignore[return-value]


def read_urdf_geometry(
    urdf_path: str | Path, roles: tuple[GeometryRole, ...] = ("visual", "collision")
) -> tuple[UrdfGeometry, ...]:
    """Every geometry element of ``roles`` in a URDF: per link in document order, roles in ``roles`` order.

    Raises:
        DescriptionError: unreadable XML, a geometry that is not exactly one known
            shape, bad or missing numbers (the message names the file, link, role and element).
    """
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise DescriptionError(f"{path}: not a readable URDF ({exc})") from exc
    named_colours: dict[str, tuple[float, float, float, float]] = {}
    for material in root.findall("material"):
        rgba = _colour(material, f"{path}: material {material.get('name')}")
        if material.get("name") and rgba is not None:
            named_colours[material.get("name", "")] = rgba
    out: list[UrdfGeometry] = []
    for link in root.findall("link"):
        link_name = link.get("name", "")
        for role in roles:
            for index, element in enumerate(link.findall(role)):
                name = element.get("name")
                where = f"{path}: link {link_name} {role} {name or index}"
                kind, size, mesh = _shape(element, where)
                material = element.find("material")
                rgba = _colour(material, where)
                if rgba is None and material is not None:
                    rgba = named_colours.get(material.get("name", ""))
                out.append(UrdfGeometry(
                    link=link_name, role=role, index=index, name=name, kind=kind,  # type: ignore[arg-type]
                    size=size, origin=origin_matrix(element.find("origin"), where),
                    material=material.get("name") if material is not None else None, rgba=rgba,
                    mesh_filename=mesh))
    return tuple(out)
