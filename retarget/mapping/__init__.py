"""Skeleton-to-robot mappings, selectable by name.

Every method is a function ``(demo: Demonstration, **options) -> JointPath``
taking a cleaned demonstration (any frame; methods express it in the torso
frame themselves) and returning radians in ``QT_JOINT_NAMES`` order. Methods
are imported only when used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from retarget.errors import UnknownNameError

#: method name -> "module:function"
METHODS: dict[str, str] = {
    "linear": "retarget.mapping.linear:retarget_linear",
    "volumetric": "retarget.mapping.volumetric:retarget_linear_volumetric",
    "optimised": "retarget.mapping.optimised:retarget_optimised",
}


def get_method(name: str) -> Callable[..., Any]:
    """The retargeting function registered under ``name``."""
    try:
        target = METHODS[name]
    except KeyError:
        raise UnknownNameError("method", name, METHODS) from None
    module_name, func_name = target.split(":")
    return getattr(importlib.import_module(module_name), func_name)
