"""Robot geometry read from a URDF: one :class:`Shape` per ``<visual>``/``<collision>`` element.

Pinocchio is not needed for this: the URDF's geometry elements are parsed by
:mod:`solvers.urdf_geometry` (standard library), and link poses come from the
kinematic model at draw time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from retarget.errors import InputError
from solvers.errors import DescriptionError
from solvers.urdf_geometry import read_urdf_geometry, rpy_matrix

__all__ = ["DEFAULT_RGBA", "Shape", "ShapeKind", "ShapeRole", "load_shapes", "rpy_matrix"]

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
        origin: ``(4, 4)`` pose of the shape in the link frame (read-only).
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


def load_shapes(urdf_path: str | Path, roles: tuple[ShapeRole, ...] = ("visual", "collision")) -> tuple[Shape, ...]:
    """Every geometry element of a URDF, in document order (parsed by
    :func:`solvers.urdf_geometry.read_urdf_geometry`).

    Raises:
        InputError: unreadable XML or a geometry element without a known shape.
    """
    path = Path(urdf_path)
    try:
        elements = read_urdf_geometry(path, roles)
    except DescriptionError as exc:
        message = str(exc).removeprefix(f"{path}: ")  # InputError names the file itself
        raise InputError(message, file=str(path)) from None
    return tuple(
        Shape(g.link, g.name or f"{g.link}_{g.role}_{g.index}", g.role, g.kind, g.size, g.origin,
              g.rgba if g.rgba is not None else DEFAULT_RGBA,
              _resolve_mesh(g.mesh_filename, path) if g.mesh_filename is not None else None)
        for g in elements)


def _resolve_mesh(filename: str, urdf: Path) -> str:
    """``package://pkg/rel`` and relative names resolve next to the URDF."""
    if filename.startswith("package://"):
        rel = filename[len("package://"):].split("/", 1)[-1]
        return str((urdf.parent / rel).resolve())
    if filename.startswith("file://"):
        return filename[len("file://"):]
    return str((urdf.parent / filename).resolve())
