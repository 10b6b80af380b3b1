"""Joint limits every command to the robot is checked against (radians, ``QT_JOINT_NAMES`` order).

They come from the robot model (:func:`retarget.robot.load_limits`). Until that
loader is installed, the V1 URDF limits of QTROBOT_FACTS.md §1 are used, with
conservative velocity/acceleration bounds (the URDF's 100 rad/s are placeholders).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.robot import QT_JOINT_NAMES

# QTROBOT_FACTS.md §1 (URDF, radians), QT_JOINT_NAMES order.
_URDF_LOWER = (-1.0472, -0.261799, -2.44346, -1.309, -1.5708, -2.44346, -1.309, -1.5708)
_URDF_UPPER = (1.0472, 0.436332, 2.44346, 0.122173, -0.122173, 2.44346, 0.122173, -0.122173)
#: Fallback speed bounds: about 57 deg/s and 229 deg/s^2, well below any servo's rating.
_FALLBACK_VELOCITY = 1.0
_FALLBACK_ACCELERATION = 4.0


@dataclass(frozen=True)
class CommandLimits:
    """Position (rad), velocity (rad/s) and acceleration (rad/s^2) bounds per joint."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    source: str

    def violations(self, q: np.ndarray, tol: float = 1e-9) -> list[str]:
        """Names of the joints of ``q`` outside [lower, upper] (or non-finite)."""
        q = np.asarray(q, dtype=float)
        bad = ~np.isfinite(q) | (q < self.lower - tol) | (q > self.upper + tol)
        return [n for n, b in zip(self.names, bad) if b]

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)


def command_limits(variant: str = "v1") -> CommandLimits:
    """The limits of robot ``variant`` in ``QT_JOINT_NAMES`` order."""
    try:
        from retarget.robot import load_limits  # type: ignore[attr-defined]
    except ImportError:
        load_limits = None
    if load_limits is not None:
        lim = load_limits(variant)
        order = [list(lim.names).index(n) for n in QT_JOINT_NAMES]
        pick = lambda v: np.asarray(v, dtype=float)[order]  # noqa: E731
        return CommandLimits(
            QT_JOINT_NAMES, pick(lim.lower), pick(lim.upper), pick(lim.velocity), pick(lim.acceleration),
            source=f"retarget.robot.load_limits({variant!r})",
        )
    n = len(QT_JOINT_NAMES)
    return CommandLimits(
        QT_JOINT_NAMES,
        np.array(_URDF_LOWER),
        np.array(_URDF_UPPER),
        np.full(n, _FALLBACK_VELOCITY),
        np.full(n, _FALLBACK_ACCELERATION),
        source="QTROBOT_FACTS.md §1 URDF (fallback)",
    )
