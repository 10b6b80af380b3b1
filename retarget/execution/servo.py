"""A simulated QTrobot position servo: rate limit, first-order lag, deadband, noise.

QTrobot's smart motors run their own position loop; public sources give no motor
model, speed or acceleration figures (QTROBOT_FACTS.md §2), so the defaults below
are assumptions chosen to look like a small hobby-class servo, not measurements.

Per joint, with commanded position ``c`` and true position ``x`` (radians)::

    v = (c - x) / time_constant_s            # first-order lag toward the command
    v = clip(v, -max_velocity, +max_velocity)  # rate limit
    |v| grows by at most max_acceleration * dt  # optional: speeding up is acceleration-limited
    v = 0 where |c - x| <= deadband_rad        # no motion inside the deadband
    x <- x + v * dt                            # integrated in sub-steps <= max_substep_s

Commands are clipped to the joint limits first (the embedded controllers enforce
them). A measurement is ``x`` plus seeded Gaussian noise of ``noise_std_rad``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ServoConfig:
    """Parameters of :class:`ServoModel` (radians, seconds).

    Attributes:
        time_constant_s: first-order lag of the position loop (> 0).
        max_velocity: rate limit in rad/s (scalar, or one per joint).
        deadband_rad: no motion while ``|command - position|`` is at most this.
        noise_std_rad: standard deviation of the measurement noise.
        lower / upper: joint limits (rad) per joint, or None for unlimited.
        max_substep_s: longest integration step inside :meth:`ServoModel.step`.
        max_acceleration: rad/s^2 (scalar, or one per joint) bounding how fast a joint speeds
            up (braking is the lag's); None: no bound (the speed follows the lag at once).
    """

    time_constant_s: float = 0.08
    max_velocity: float | tuple[float, ...] = 2.0
    deadband_rad: float = 0.0
    noise_std_rad: float = 0.0
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None
    max_substep_s: float = 0.005
    max_acceleration: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not self.time_constant_s > 0:
            raise ValueError(f"time_constant_s must be > 0, got {self.time_constant_s}")
        if np.any(np.asarray(self.max_velocity) <= 0):
            raise ValueError("max_velocity must be > 0")
        if self.deadband_rad < 0 or self.noise_std_rad < 0:
            raise ValueError("deadband_rad and noise_std_rad must be >= 0")
        if not self.max_substep_s > 0:
            raise ValueError("max_substep_s must be > 0")
        if self.max_acceleration is not None and np.any(np.asarray(self.max_acceleration) <= 0):
            raise ValueError("max_acceleration must be > 0")


class ServoModel:
    """Stateful simulation of ``n`` joint servos under :class:`ServoConfig`.

    Args:
        config: servo parameters.
        start: ``(n,)`` initial true positions (rad).
        seed: seed of the measurement-noise generator.
    """

    def __init__(self, config: ServoConfig, start: np.ndarray, *, seed: int | None = 0) -> None:
        self.config = config
        self._x = np.array(start, dtype=float).reshape(-1)
        n = self._x.size
        self._lower = np.full(n, -np.inf) if config.lower is None else np.asarray(config.lower, float)
        self._upper = np.full(n, np.inf) if config.upper is None else np.asarray(config.upper, float)
        self._vmax = np.broadcast_to(np.asarray(config.max_velocity, float), (n,)).copy()
        self._amax = None if config.max_acceleration is None else \
            np.broadcast_to(np.asarray(config.max_acceleration, float), (n,)).copy()
        self._v = np.zeros(n)
        self._x = np.clip(self._x, self._lower, self._upper)
        self._command = self._x.copy()
        self._rng = np.random.default_rng(seed)
        self.time_s = 0.0

    @property
    def position(self) -> np.ndarray:
        """True joint positions (rad), a copy."""
        return self._x.copy()

    @property
    def commanded(self) -> np.ndarray:
        """The last command after limit clipping (rad), a copy."""
        return self._command.copy()

    def command(self, q: np.ndarray) -> None:
        """Set the position set-point (clipped to the joint limits)."""
        q = np.asarray(q, dtype=float).reshape(self._x.shape)
        if not np.all(np.isfinite(q)):
            raise ValueError("non-finite servo command")
        self._command = np.clip(q, self._lower, self._upper)

    def step(self, dt: float) -> np.ndarray:
        """Advance the simulation by ``dt`` seconds and return the true positions."""
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt}")
        if dt == 0:  # no time passes: nothing moves (and no velocity from 0 / 0)
            return self._x.copy()
        n_sub = max(1, int(np.ceil(dt / self.config.max_substep_s)))
        h = dt / n_sub
        tau = self.config.time_constant_s
        deadband = self.config.deadband_rad
        # per joint in Python floats: the same IEEE operations as the array form (clip, the
        # deadband, the acceleration bound, no step past the set-point) at a third of the cost
        # for QTrobot's 8 joints, where NumPy's per-call overhead is all the work (Alg. 1 steps
        # the servos once per PID iteration)
        x, v_prev, target = self._x.tolist(), self._v.tolist(), self._command.tolist()
        vmax = self._vmax.tolist()
        amax = None if self._amax is None else self._amax.tolist()
        for _ in range(n_sub):
            for j in range(len(x)):
                err = target[j] - x[j]
                v = err / tau
                if v < -vmax[j]:
                    v = -vmax[j]
                if v > vmax[j]:
                    v = vmax[j]
                if abs(err) <= deadband:
                    v = 0.0
                if amax is not None:  # speeding up is bounded; a reversal brakes at once, then speeds up
                    base = abs(v_prev[j]) if v * v_prev[j] > 0 else 0.0
                    v = ((v > 0) - (v < 0)) * min(abs(v), base + amax[j] * h)
                # never step past the set-point (exact for the lag when h << tau)
                dx = err if abs(v * h) > abs(err) else v * h
                x[j] = x[j] + dx
                v_prev[j] = dx / h
        self._x = np.array(x)
        self._v = np.array(v_prev)
        self.time_s += dt
        return self._x.copy()

    def measure(self) -> np.ndarray:
        """Measured positions: true positions plus seeded Gaussian noise."""
        if self.config.noise_std_rad == 0:
            return self._x.copy()
        return self._x + self._rng.normal(0.0, self.config.noise_std_rad, self._x.shape)
