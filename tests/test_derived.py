"""What is computed from one model is kept with that model, never in a module.

The arm grid spans the model's joint limits: a model with other limits (``with_limits``, a
calibrated robot) must get its own, and so must a second model of the same robot.
"""

from __future__ import annotations

import threading

import numpy as np

from retarget.mapping.arm_seed import arm_grid
from retarget.robot import Robot, RobotProfile, stock_robot


def test_a_model_with_other_limits_gets_its_own_grid() -> None:
    model = stock_robot("v1").model
    grid = arm_grid(model, "right")
    assert arm_grid(model, "right") is grid  # built once, kept with the model
    lim = model.limits
    narrower = type(lim)(lim.names, lim.lower + 0.2, lim.upper - 0.2, lim.velocity, lim.acceleration)
    clone = model.with_limits(narrower)
    other = arm_grid(clone, "right")
    assert other is not grid
    np.testing.assert_allclose(other.lower, grid.lower + 0.2)
    assert arm_grid(model, "right") is grid  # the original keeps its own


def test_two_models_of_one_robot_share_nothing() -> None:
    a, b = Robot(RobotProfile("v1")).model, Robot(RobotProfile("v1")).model
    assert arm_grid(a, "left") is not arm_grid(b, "left")


def test_one_build_per_key_across_threads() -> None:
    model = Robot(RobotProfile("v2")).model
    builds: list[int] = []
    barrier = threading.Barrier(4)

    def build() -> object:
        builds.append(1)
        return object()

    results: list[object] = []

    def ask() -> None:
        barrier.wait()
        results.append(model.derived(("test", 1), build))

    threads = [threading.Thread(target=ask) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(builds) == 1 and all(r is results[0] for r in results)
