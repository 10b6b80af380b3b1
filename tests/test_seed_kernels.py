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


@pytest.mark.parametrize("clip", ["bundled", pytest.param("msrc12", marks=requires_shared)])
def test_one_frame_seed_equals_batch_path(robot, monkeypatch, clip):
    """The live step's scalar one-frame seed (arm_seed_frame) against the batch code on the
    same single frames, each continuing from the previous frame's seed (untracked arms,
    unobserved elbows and clamped steps occur in these clips)."""
    from retarget.mapping import arm_seed
    from retarget.mapping.links import ARM_LINKS, human_directions, prepare
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = prepare(clean(load(SAMPLE if clip == "bundled" else DATA / "msrc12" / "P1_1_1_p19.csv")))
    demo = demo.select_frames(slice(0, min(demo.n_frames, 200)))
    dirs = human_directions(demo, ARM_LINKS)[0]
    previous, prev_dirs, prev_t = None, None, None
    clamped = 0
    for k in range(demo.n_frames):
        frame = demo.select_frames(slice(k, k + 1))
        dt = float("nan") if prev_t is None else float(demo.times[k]) - prev_t
        out = {}
        for fast in (True, False):
            monkeypatch.setattr(arm_seed, "ONE_FRAME_PATH", fast)
            out[fast] = arm_seed.optimiser_start(frame, robot.model, previous=previous, previous_dt_s=dt,
                                                 previous_directions=prev_dirs)
        (qa, sa), (qb, sb) = out[True], out[False]
        np.testing.assert_allclose(qa, qb, atol=1e-9, err_msg=f"frame {k}")
        for side in ("right", "left"):
            np.testing.assert_allclose(sa.arms[side].error_deg, sb.arms[side].error_deg, atol=1e-6)
            np.testing.assert_allclose(sa.arms[side].global_error_deg, sb.arms[side].global_error_deg, atol=1e-6)
            np.testing.assert_array_equal(sa.arms[side].held, sb.arms[side].held)
        if previous is not None:
            clamped += int(np.any(np.abs(qa[0] - previous) >= np.radians(10.0) - 1e-9))
        # the next frame continues from a perturbed pose now and then, so that the step clamp binds
        previous = qa[0] + (np.radians(25.0) if k % 7 == 3 else 0.0)
        prev_dirs, prev_t = dirs[k], float(demo.times[k])
    assert clamped > 0


@pytest.mark.parametrize("frame_cells_in_c", [True, False])
def test_one_frame_seed_equals_batch_path_on_random_frames(robot, monkeypatch, frame_cells_in_c):
    """Random link directions (some untracked), previous poses and previous directions; the
    one-frame cell choice in C (chain_kernels.FrameCells) and its NumPy fallback."""
    from retarget.mapping import arm_seed
    from solvers import chain_kernels

    if not frame_cells_in_c:
        monkeypatch.setattr(chain_kernels.FrameCells, "__call__", lambda self, *a: None)
    rng = np.random.default_rng(5)
    grids = [arm_seed.arm_grid(robot.model, side) for side in ("right", "left")]
    for trial in range(150):
        targets, previous, prev_t = [], [], []
        for g in grids:
            t = rng.normal(size=(2, 1, 3))
            t /= np.linalg.norm(t, axis=2, keepdims=True)
            valid = rng.random(2) > 0.15
            t[~valid] = np.nan
            targets.append((t[0], t[1], valid[:1], valid[1:]))
            previous.append(None if trial % 10 == 0 else rng.uniform(g.lower, g.upper))
            pt = rng.normal(size=(2, 3))
            pt /= np.linalg.norm(pt, axis=1, keepdims=True)
            pt[rng.random(2) < 0.1] = np.nan
            prev_t.append(None if trial % 5 == 0 else (pt[0], pt[1]))
        dt = float(rng.choice([np.nan, 1 / 30, 0.2]))
        out = {}
        for fast in (True, False):
            monkeypatch.setattr(arm_seed, "ONE_FRAME_PATH", fast)
            out[fast] = arm_seed._best_arms(grids, targets, np.zeros(1), True, previous, dt, prev_t)
        for a, b in zip(out[True], out[False]):
            np.testing.assert_allclose(a.q, b.q, atol=1e-9, err_msg=f"trial {trial}")
            np.testing.assert_allclose(a.error_deg, b.error_deg, atol=1e-6)
            np.testing.assert_allclose(a.global_error_deg, b.global_error_deg, atol=1e-6)
            np.testing.assert_array_equal(a.held, b.held)


def test_source_library_builds_once_and_falls_back_without_compiler(tmp_path, monkeypatch, capsys):
    from solvers import codegen

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    source = "int seed_kernels_twice(int x) { return 2 * x; }\n"
    lib = codegen.SourceLibrary("seed_kernels_test", source).get(wait=True)
    if lib is None:
        pytest.skip("no C compiler on this machine")
    assert lib.seed_kernels_twice(21) == 42
    assert len(list((tmp_path / "qt-retarget" / "codegen").glob("seed_kernels_test_*.so"))) == 1
    monkeypatch.setattr(codegen, "_compiler", lambda: None)  # a cached library needs no compiler
    assert codegen.SourceLibrary("seed_kernels_test", source).get() is not None
    monkeypatch.setattr(codegen, "_WARNED", set())
    assert codegen.SourceLibrary("seed_kernels_other", source + "\n").get() is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0]
