"""Robot geometry read from a URDF: one :class:`Shape` per ``<visual>``/``<collision>`` element.

Pinocchio is not needed for this: the URDF's geometry elements are parsed with the
standard library, and link poses come from the kinematic model at draw time.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from retarget.errors import InputError

ShapeKind = Literal["box", "cylinder", "sphere", "mesh"]
ShapeRole = Literal["visual", "collision"]

#: RGBA of shapes whose URDF element names no material colour.
DEFAULT_RGBA: tuple[float, float, float, float] = (0.85, 0.85, 0.82, 1.0)


@dataclass(frozen=True)
class Shape:
    """One geometric primitive rigidly attached to a link.

    Attributes:
        link: URDF link name (a frame of the kinematic model).
        name: the element's ``name`` attribute, or ``"<link>_<role>_<i>"``.
        role: ``"visual"`` or ``"collision"``.
        kind: ``"box"`` (``size`` = x, y, z edge lengths), ``"cylinder"``
            (``size`` = radius, length; axis = local z as in URDF), ``"sphere"``
            (``size`` = radius,) or ``"mesh"`` (``size`` = scale x, y, z).
        size: metres (see ``kind``).
        origin: ``(4, 4)`` pose of the shape in the link frame.
        rgba: colour in [0, 1].
        mesh_path: absolute mesh file for ``kind == "mesh"``, else None.
    """

    link: str
    name: str
    role: ShapeRole
    kind: ShapeKind
    size: tuple[float, ...]
    origin: np.ndarray
    rgba: tuple[float, float, float, float] = DEFAULT_RGBA
    mesh_path: str | None = None


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _floats(text: str | None, n: int, default: float, where: str) -> tuple[float, ...]:
    if text is None:
        return (default,) * n
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise InputError(f"non-numeric values {text!r} in {where}") from None
    if len(values) != n:
        raise InputError(f"expected {n} numbers in {where}, got {text!r}")
    return values


def _origin(elem: ET.Element | None, where: str) -> np.ndarray:
    T = np.eye(4)
    if elem is None:
        return T
    T[:3, 3] = _floats(elem.get("xyz"), 3, 0.0, where)
    T[:3, :3] = rpy_matrix(*_floats(elem.get("rpy"), 3, 0.0, where))
    return T


def load_shapes(urdf_path: str | Path, roles: tuple[ShapeRole, ...] = ("visual", "collision")) -> tuple[Shape, ...]:
    """Every geometry element of a URDF, in document order.

    Raises:
        InputError: unreadable XML or a geometry element without a known shape.
    """
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"cannot read URDF ({exc})", file=str(path)) from None
    colours: dict[str, tuple[float, float, float, float]] = {}
    for mat in root.findall("material"):
        c = mat.find("color")
        if mat.get("name") and c is not None:
            colours[mat.get("name", "")] = _floats(c.get("rgba"), 4, 1.0, f"material {mat.get('name')}")  # type: ignore[assignment]
    shapes: list[Shape] = []
    for link in root.findall("link"):
        link_name = link.get("name", "")
        for role in roles:
            for i, elem in enumerate(link.findall(role)):
                name = elem.get("name") or f"{link_name}_{role}_{i}"
                where = f"{path.name}: link {link_name} {role} {name}"
                geom = elem.find("geometry")
                child = geom[0] if geom is not None and len(geom) else None
                if child is None:
                    raise InputError(f"{where} has no geometry", file=str(path))
                mesh_path = None
                if child.tag == "box":
                    size = _floats(child.get("size"), 3, 0.0, where)
                elif child.tag == "cylinder":
                    size = (float(child.get("radius", 0)), float(child.get("length", 0)))
                elif child.tag == "sphere":
                    size = (float(child.get("radius", 0)),)
                elif child.tag == "mesh":
                    size = _floats(child.get("scale"), 3, 1.0, where)
                    mesh_path = _resolve_mesh(child.get("filename", ""), path)
                else:
                    raise InputError(f"{where}: unknown geometry <{child.tag}>; valid: box, cylinder, sphere, mesh",
                                     file=str(path))
                rgba = DEFAULT_RGBA
                mat = elem.find("material")
                if mat is not None:
                    c = mat.find("color")
                    if c is not None:
                        rgba = _floats(c.get("rgba"), 4, 1.0, where)  # type: ignore[assignment]
                    else:
                        rgba = colours.get(mat.get("name", ""), DEFAULT_RGBA)
                shapes.append(Shape(link_name, name, role, child.tag, size,  # type: ignore[arg-type]
                                    _origin(elem.find("origin"), where), rgba, mesh_path))
    return tuple(shapes)


def _resolve_mesh(filename: str, urdf: Path) -> str:
    """``package://pkg/rel`` and relative names resolve next to the URDF."""
    if filename.startswith("package://"):
        rel = filename[len("package://"):].split("/", 1)[-1]
        return str((urdf.parent / rel).resolve())
    if filename.startswith("file://"):
        return filename[len("file://"):]
    return str((urdf.parent / filename).resolve())
