"""The best-pose seed's compiled kernels give the NumPy references' numbers.

The seed's grid scores (:func:`solvers.chain_kernels.sinusoid_scores`), its continuity pass
(:func:`solvers.chain_kernels.bounded_viterbi`), its causal step clamp
(:func:`solvers.chain_kernels.clamp_steps`) and its Gauss-Newton refinement
(:func:`retarget.mapping.arm_seed._refine`, generated C) run as C where a compiler is present;
the NumPy paths are the references: identical (the chain kernels, bit for bit) or to 1e-12
(the refinement: the same steps, Jacobians by differentiation), on random input and on
whole seeds of recorded clips.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import DATA, SAMPLE, requires_shared


@pytest.fixture(scope="module")
def kernels():
    from solvers import chain_kernels

    if not chain_kernels.wait_built():
        pytest.skip("no C compiler on this machine (the NumPy path is the only one)")
    return chain_kernels


@pytest.fixture(scope="module")
def robot():
    from retarget.robot import stock_robot

    return stock_robot("v1")


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), S=st.integers(1, 3), N=st.integers(1, 40), P=st.integers(1, 12),
       integer_costs=st.booleans())
def test_bounded_viterbi_c_equals_numpy(kernels, seed, S, N, P, integer_costs):
    rng = np.random.default_rng(seed)
    cost = rng.random((S, N, P)).astype(np.float32)
    if integer_costs:  # many exact ties: the first minimum must win in both
        cost = np.floor(cost * 3).astype(np.float32)
    total0 = rng.random((S, P)).astype(np.float32)
    total0[rng.random((S, P)) < 0.2] = np.inf
    axis = np.sort(rng.uniform(-2, 2, P))
    d = axis[:, None] - axis[None, :]
    trans = 0.2 * d * d
    tables = np.stack([np.where(np.abs(d) > w, np.inf, trans) for w in (0.0, 0.3, 1.0, 10.0)])
    tables[0] = np.inf  # a stage where every transition is forbidden
    which = rng.integers(0, len(tables), (S, N))
    if rng.random() < 0.5:
        which[:] = which[:1]
    a = kernels.bounded_viterbi(cost, total0, tables, which, compiled=True)
    b = kernels.bounded_viterbi(cost, total0, tables, which, compiled=False)
    np.testing.assert_array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), N=st.integers(1, 50), M=st.integers(1, 4), with_previous=st.booleans())
def test_clamp_steps_c_equals_numpy(kernels, seed, N, M, with_previous):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(N, M))
    b = rng.uniform(0, 0.5, N)
    prev = rng.normal(size=M) if with_previous else None
    (a, ma), (c, mc) = (kernels.clamp_steps(x, b, prev, compiled=flag) for flag in (True, False))
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(ma, mc)
    steps = np.abs(np.diff(np.vstack([prev[None], a]) if prev is not None else a, axis=0))
    assert np.all(steps <= b[-steps.shape[0]:, None] + 1e-12)


def test_refine_kernel_equals_numpy_on_random_targets(robot):
    from retarget.mapping import arm_seed
    from solvers import codegen

    rng = np.random.default_rng(7)
    for side in ("right", "left"):
        g = arm_seed.arm_grid(robot.model, side)
        g.refine_kernel()
        codegen.wait_all()
        if g.refine_kernel() is None:
            pytest.skip("no C compiler on this machine")
        n = 500
        q = rng.uniform(g.lower, g.upper, size=(n, 3))
        tu, tf = (v / np.linalg.norm(v, axis=1, keepdims=True) for v in rng.normal(size=(2, n, 3)))
        wu, wf = ((rng.random(n) > 0.1).astype(float) for _ in range(2))
        tu, tf = tu * wu[:, None], tf * wf[:, None]
        want = arm_seed._refine_numpy(g, q, tu, tf, wu, wf, arm_seed.REFINE_ITERATIONS)
        got = arm_seed._refine(g, q.copy(), tu, tf, wu, wf)
        one = arm_seed._refine(g, q[:1].copy(), tu[:1], tf[:1], wu[:1], wf[:1])  # the live path's call
        for a, b, c in zip(got, want, one):
            np.testing.assert_allclose(a, b, atol=1e-12)
            np.testing.assert_allclose(c, b[:1], atol=1e-12)
        assert np.any(np.abs(got[0] - q) > 1e-3)  # it did move the poses


def _seed(demo, robot, monkeypatch, compiled: bool):
    from retarget.mapping import arm_seed
    from retarget.mapping.links import prepare
    from solvers import chain_kernels

    with monkeypatch.context() as m:
        if not compiled:
            m.setattr(chain_kernels, "_library", lambda: None)
            m.setattr(arm_seed._ArmGrid, "refine_kernel", lambda self: None)
            m.setattr(chain_kernels, "sinusoid_scores", lambda *a: None)
        return arm_seed.optimiser_start(prepare(demo), robot.model)


@pytest.mark.parametrize("clip", ["bundled", pytest.param("msrc12", marks=requires_shared)])
def test_seed_with_kernels_equals_numpy_seed(kernels, robot, monkeypatch, clip):
    from retarget.mapping import arm_seed
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load
    from solvers import codegen

    for side in ("right", "left"):
        arm_seed.arm_grid(robot.model, side).refine_kernel()
    codegen.wait_all()
    demo = clean(load(SAMPLE if clip == "bundled" else DATA / "msrc12" / "P1_1_1_p19.csv"))
    q_fast, seed_fast = _seed(demo, robot, monkeypatch, True)
    q_slow, seed_slow = _seed(demo, robot, monkeypatch, False)
    np.testing.assert_allclose(q_fast, q_slow, atol=1e-9)
    for side in ("right", "left"):
        np.testing.assert_allclose(seed_fast.arms[side].error_deg, seed_slow.arms[side].error_deg, atol=1e-7)
        np.testing.assert_array_equal(seed_fast.arms[side].held, seed_slow.arms[side].held)


def test_cell_scores_c_equal_numpy_bit_for_bit(kernels, robot):
    """The seed's grid scores in C repeat _score_chunk's float32 operations exactly (a
    different rounding could change which cell wins a near-tie)."""
    from retarget.mapping import arm_seed

    rng = np.random.default_rng(11)
    for side in ("right", "left"):
        g = arm_seed.arm_grid(robot.model, side)
        n = 300
        tu, tf = (v / np.linalg.norm(v, axis=1, keepdims=True) for v in rng.normal(size=(2, n, 3)))
        wu, wf = ((rng.random(n) > 0.1).astype(float) for _ in range(2))
        tu, tf = tu * wu[:, None], tf * wf[:, None]
        want = arm_seed._score_chunk(g, tu, tf, wu + wf)
        got = kernels.sinusoid_scores(tu, tf, wu + wf, g.cell_u, g.cell_f, g.elbow_range)
        np.testing.assert_array_equal(got, want)
