"""The pink peer of the speed table (benchmarks/pink_peer.py) works on our collision body.

Pinocchio's distances on the GeometryModel built from our CollisionModel must equal ours
(same shapes, placements, pairs and margins), and the barrier must keep the clearance that
the unconstrained IK loses. Skipped when pink, coal or daqp are not installed (extra ``bench``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pink")
pytest.importorskip("coal")
pytest.importorskip("daqp")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks folder is no package

from benchmarks.pink_peer import PinkRetargeter, geometry_model, pinocchio_distances  # noqa: E402


def test_geometry_model_has_exactly_our_pairs_and_margins(robot):
    body = geometry_model(robot)
    names = [(body.geometry_model.geometryObjects[cp.first].name, body.geometry_model.geometryObjects[cp.second].name)
             for cp in body.geometry_model.collisionPairs]
    assert names == [(p.a, p.b) for p in robot.collision_model.pairs]
    assert body.margins.tolist() == [p.margin for p in robot.collision_model.pairs]
    for g in robot.collision_model.geometries:  # each on the joint that moves its link
        obj = body.geometry_model.geometryObjects[body.geometry_model.getGeometryId(g.name)]
        assert body.model.frames[obj.parentFrame].name == g.link


def test_pinocchio_distances_equal_ours_on_random_configurations(robot):
    body = geometry_model(robot)
    model, collision = robot.model, robot.collision_model
    rng = np.random.default_rng(26)
    penetrating = 0
    for _ in range(20):
        q = rng.uniform(model.lower, model.upper)
        ours = np.array([pd.distance for pd in collision.distances(q)])
        penetrating += int(np.sum(ours < 0))
        np.testing.assert_allclose(pinocchio_distances(body, q), ours, atol=1e-6, rtol=0)
    assert penetrating > 0  # signed distances in contact agree too, not only separated ones


def test_barrier_keeps_the_margin_the_plain_ik_loses(robot):
    # right forearm pointing across the chest (toward the robot's left): straight through the torso
    directions = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
    valid = np.ones(4, dtype=bool)
    worst = {}
    for barrier in (True, False):
        solver = PinkRetargeter(robot, iterations=2, barrier=barrier)
        clearances = []
        for _ in range(30):
            q = solver.step(directions, valid)
            assert robot.model.within_limits(q, tol=1e-6)
            clearances.append(robot.collision_model.min_clearance(q).clearance)
        worst[barrier] = min(clearances)
    assert worst[False] < -0.05  # the target really is in collision
    assert worst[True] > -1e-4  # the linearised barrier may graze the margin by micrometres
