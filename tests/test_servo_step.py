"""The servo model steps each joint in Python floats (speed: Alg. 1 steps it once per PID
iteration); it must move exactly as the array form of its docstring's equations does."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.execution.servo import ServoConfig, ServoModel


def array_step(x, v_prev, command, cfg: ServoConfig, vmax, amax, dt):
    """The servo equations on whole arrays (the form the model was first written in)."""
    n_sub = max(1, int(np.ceil(dt / cfg.max_substep_s)))
    h = dt / n_sub
    for _ in range(n_sub):
        err = command - x
        v = np.clip(err / cfg.time_constant_s, -vmax, vmax)
        v[np.abs(err) <= cfg.deadband_rad] = 0.0
        if amax is not None:
            base = np.where(v * v_prev > 0, np.abs(v_prev), 0.0)
            v = np.sign(v) * np.minimum(np.abs(v), base + amax * h)
        dx = np.where(np.abs(v * h) > np.abs(err), err, v * h)
        x = x + dx
        v_prev = dx / h
    return x, v_prev


@pytest.mark.parametrize("cfg", [
    ServoConfig(),
    ServoConfig(deadband_rad=0.01, max_acceleration=4.0),
    ServoConfig(time_constant_s=0.03, max_velocity=tuple(np.linspace(0.5, 3, 8)),
                max_acceleration=tuple(np.linspace(1, 8, 8)), max_substep_s=0.002),
])
def test_joint_by_joint_step_equals_the_array_equations(cfg) -> None:
    rng = np.random.default_rng(5)
    servo = ServoModel(cfg, rng.uniform(-1, 1, 8), seed=0)
    x, v = servo.position, np.zeros(8)
    vmax = np.broadcast_to(np.asarray(cfg.max_velocity, float), (8,))
    amax = None if cfg.max_acceleration is None else np.broadcast_to(np.asarray(cfg.max_acceleration, float), (8,))
    moved = 0.0
    for k in range(300):
        if k % 7 == 0:  # a new set-point now and then, sometimes reversing
            command = rng.uniform(-1.5, 1.5, 8)
            servo.command(command)
        dt = (1 / 30, 0.01, 0.0)[k % 3]
        got = servo.step(dt)
        if dt > 0:  # (no time: nothing moves)
            x, v = array_step(x, v, command, cfg, vmax, amax, dt)
        np.testing.assert_array_equal(got, x)
        moved = max(moved, float(np.abs(x - command).max()))
    assert moved > 0.1  # the servos were really moving (lagging their set-points)
