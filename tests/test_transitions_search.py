"""The transition route search checks candidates lazily (cost order, coarse samples first):
it must propose exactly the routes an exhaustive check of every candidate proposes, and a
leg it calls clear must be clear at every one of its samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from retarget.motion import transitions as tr
from retarget.robot import QT_JOINT_NAMES, stock_robot

ROBOT = stock_robot("v1")
#: moves whose straight line loses a margin (tests/test_timing_pipeline.py, tests/test_batch_clearance_cache.py)
BLOCKED_FROM = np.radians([-27.9, 13.5, -15.5, -46.9, -86.5, -67.2, -33.8, -7.8])
BLOCKED_TO = np.radians([41.2, 10.7, 134.7, -58.7, -64.9, 28.4, -6.0, -84.9])
BEFORE_HEAD = np.radians([-4.1, 0.0, 50.6, -46.6, -73.1, 90.0, -55.0, -35.0])
BEHIND_HEAD = BEFORE_HEAD.copy()
BEHIND_HEAD[QT_JOINT_NAMES.index("RightShoulderPitch")] = math.radians(130.6)


@pytest.fixture(scope="module")
def batch():
    return ROBOT.batch_clearance(QT_JOINT_NAMES)


def _exhaustive_routes(q_from, q_to, lim, batch):
    """The search as it was before it was lazy: every candidate's legs checked at every sample."""
    def clear(A, B, ex_start, ex_end):
        return tr._judge_legs(batch, A, B, tr._leg_samples(A, B), 1, ex_start, ex_end)

    C = tr._candidates(q_from, q_to, QT_JOINT_NAMES, lim)
    C = C[(batch.pair_distances(C) - batch.margins).min(axis=1) > 0.0]

    def cost(*pts):
        return sum(tr.leg_time(a, b, lim.velocity, lim.acceleration) for a, b in zip(pts[:-1], pts[1:]))

    start_ok = clear(np.broadcast_to(q_from, C.shape).copy(), C, True, False)
    end_ok = clear(C, np.broadcast_to(q_to, C.shape).copy(), False, True)
    routes = []
    both = np.flatnonzero(start_ok & end_ok)
    routes += [[C[i]] for i in both[np.argsort(cost(q_from, C[both], q_to), kind="stable")][:6]]
    first, last = np.flatnonzero(start_ok), np.flatnonzero(end_ok)
    first = first[np.argsort(cost(q_from, C[first]), kind="stable")][:tr.TWO_VIA_BEAM]
    last = last[np.argsort(cost(C[last], q_to), kind="stable")][:tr.TWO_VIA_BEAM]
    ii, jj = (g.ravel() for g in np.meshgrid(first, last, indexing="ij"))
    ii, jj = ii[ii != jj], jj[ii != jj]
    ok = clear(C[ii], C[jj], False, False)
    ii, jj = ii[ok], jj[ok]
    for k in np.argsort(cost(q_from, C[ii], C[jj], q_to), kind="stable")[:6]:
        routes.append([C[ii[k]], C[jj[k]]])
    return routes


@pytest.mark.parametrize("ends", [(BLOCKED_FROM, BLOCKED_TO), (BEFORE_HEAD, BEHIND_HEAD), (BEHIND_HEAD, BEFORE_HEAD)])
def test_lazy_search_proposes_the_exhaustive_routes_in_order(ends, batch) -> None:
    q_from, q_to = ends
    lazy = list(tr._routes(q_from, q_to, QT_JOINT_NAMES, ROBOT.limits, ROBOT.collision_model))
    full = _exhaustive_routes(q_from, q_to, ROBOT.limits, batch)
    assert len(full) > 0  # the case has routes to find
    assert len(lazy) == len(full)
    for a, b in zip(lazy, full):
        assert len(a) == len(b)
        np.testing.assert_array_equal(np.array(a), np.array(b))


@pytest.mark.parametrize("exempt", [(False, False), (True, False), (False, True), (True, True)])
def test_coarse_first_leg_check_equals_the_check_of_every_sample(exempt, batch) -> None:
    rng = np.random.default_rng(3)
    lim = ROBOT.limits
    A = rng.uniform(lim.lower, lim.upper, size=(60, 8))
    B = rng.uniform(lim.lower, lim.upper, size=(60, 8))
    B[:20] = A[:20] + 0.02 * (B[:20] - A[:20])  # short legs too (2 steps, both ends only)
    fast = tr._legs_clear(batch, A, B, *exempt)
    every = tr._judge_legs(batch, A, B, tr._leg_samples(A, B), 1, *exempt)
    np.testing.assert_array_equal(fast, every)
    assert 0 < every.sum() < every.size  # both answers occur, so the comparison means something
