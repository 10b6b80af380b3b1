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
    if rng.random() < 0.3:  # forbidden transitions inside the bands too
        tables[rng.random(tables.shape) < 0.15] = np.inf
    which = rng.integers(0, len(tables), (S, N))
    if rng.random() < 0.5:
        which[:] = which[:1]
    a = kernels.bounded_viterbi(cost, total0, tables, which, compiled=True)
    b = kernels.bounded_viterbi(cost, total0, tables, which, compiled=False)
    np.testing.assert_array_equal(a, b)
    # the C pass along the tables' diagonals (above: no NaN in the input) and row by row
    np.testing.assert_array_equal(a, kernels.bounded_viterbi(cost, total0, tables, which, compiled=True,
                                                             by_rows=True))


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


def _score_targets(rng, n: int, untracked: float = 0.1):
    """Unit link targets of ``n`` frames, weighted as the seed weights them (untracked: 0)."""
    tu, tf = (v / np.linalg.norm(v, axis=1, keepdims=True) for v in rng.normal(size=(2, n, 3)))
    wu, wf = ((rng.random(n) > untracked).astype(float) for _ in range(2))
    return tu * wu[:, None], tf * wf[:, None], wu + wf


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), side=st.sampled_from(["right", "left"]),
       untracked=st.sampled_from([0.0, 0.1, 0.9]))
def test_reduced_scores_equal_numpy_reductions_of_the_scores(kernels, robot, seed, n, side, untracked):
    """The pitch-row minima and the best cell, computed per frame without storing the scores
    (roll-major cells), and one row's scores again: equal to NumPy's reductions and indexing of
    _score_chunk's full scores (untracked arms score 0 in every cell: ties everywhere)."""
    from retarget.mapping import arm_seed

    g = arm_seed.arm_grid(robot.model, side)
    nP, nR = g.shape[:2]
    rng = np.random.default_rng(seed)
    tu, tf, w = _score_targets(rng, n, untracked)
    full = arm_seed._score_chunk(g, tu, tf, w).reshape(n, nP, nR)
    row_min, best = kernels.sinusoid_reduced(tu, tf, w, g.cell_u_rolls, g.cell_f_rolls, g.elbow_range, (nP, nR))
    np.testing.assert_array_equal(row_min, full.min(axis=2))
    np.testing.assert_array_equal(best, np.argmin(full.reshape(n, -1), axis=1))
    rows = rng.integers(0, nP, n)
    np.testing.assert_array_equal(
        kernels.sinusoid_row_scores(tu, tf, w, g.cell_u, g.cell_f, g.elbow_range, (nP, nR), rows),
        full[np.arange(n), rows])


def test_reduced_scores_follow_numpy_on_nan_and_ties(kernels):
    """A NaN score wins NumPy's min and argmin (the first NaN), equal scores go to the first
    cell: the C reductions do the same (a 2 x 3 grid built so: cell scores ``w − U·tu``)."""
    P, R = 2, 3
    U = np.zeros((3, P * R), dtype=np.float32)
    F = np.zeros((3, 3 * P * R), dtype=np.float32)
    U[0] = [0.5, 0.25, 0.5, 0.5, 0.75, 0.75]  # scores 1 − U: row minima 0.5, 0.25; best cell 4
    Ur, Fr = kernels.roll_major(U, F, (P, R))
    tu, tf, w = np.array([[1.0, 0, 0]] * 3), np.zeros((3, 3)), np.ones(3)
    tu[1, 0] = np.nan  # every cell NaN: minima NaN, best cell 0
    row_min, best = kernels.sinusoid_reduced(tu, tf, w, Ur, Fr, (-1.5, -0.1), (P, R))
    scores = (w[:, None] - tu[:, :1] * U[0][None]).astype(np.float32)  # the reference's numbers
    np.testing.assert_array_equal(row_min, scores.reshape(3, P, R).min(axis=2))
    np.testing.assert_array_equal(best, np.argmin(scores, axis=1))
    assert best.tolist() == [4, 0, 4]


def test_seed_stages_without_the_c_library_give_the_same_cells(robot, monkeypatch):
    """_CellScores with the C library and without it (NumPy's reductions of the full scores)."""
    from retarget.mapping import arm_seed
    from solvers import chain_kernels

    if not chain_kernels.wait_built():
        pytest.skip("no C compiler on this machine")
    rng = np.random.default_rng(3)
    g = arm_seed.arm_grid(robot.model, "left")
    tu, tf, w = _score_targets(rng, 80)
    fast = arm_seed._CellScores(g, tu, tf, w)
    rows = rng.integers(0, g.shape[0], 80)
    fast_row = fast.row(rows)
    monkeypatch.setattr(chain_kernels, "_library", lambda: None)
    monkeypatch.setattr(chain_kernels, "sinusoid_scores", lambda *a: None)
    slow = arm_seed._CellScores(g, tu, tf, w)
    assert slow._scores is not None and fast._scores is None  # the two paths did run
    np.testing.assert_array_equal(fast.row_min, slow.row_min)
    np.testing.assert_array_equal(fast.best_cell, slow.best_cell)
    np.testing.assert_array_equal(fast_row, slow.row(rows))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_head_yaw_rate_limit_in_c_equals_the_loop(seed, n):
    """HeadYaw's velocity limit through the C step clamp and through its Python loop (the
    fallback): the same numbers bit for bit, repeated and backward timestamps included."""
    from retarget.mapping import head
    from solvers import chain_kernels

    if not chain_kernels.wait_built():
        pytest.skip("no C compiler on this machine")
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-1.5, 1.5, n)
    times = np.cumsum(rng.choice([0.0, -0.01, 1 / 30, 0.2], n))
    got = head._rate_limited(yaw, times, 0.8)
    want = yaw.copy()
    for k in range(1, n):
        step = 0.8 * max(float(times[k] - times[k - 1]), 0.0)
        want[k] = min(max(want[k], want[k - 1] - step), want[k - 1] + step)
    np.testing.assert_array_equal(got, want)


def _link_turn_reference(upper, fore, previous=None):
    """link_turn_rad as first written (one link at a time, shifted copies)."""
    out = np.zeros(upper.shape[0])
    for k, cur in enumerate((np.asarray(upper, dtype=float), np.asarray(fore, dtype=float))):
        before = np.empty_like(cur)
        before[1:] = cur[:-1]
        if before.shape[0]:
            before[0] = np.nan if previous is None else np.asarray(previous[k], dtype=float).reshape(3)
        with np.errstate(invalid="ignore"):
            turn = np.arccos(np.clip(np.einsum("ij,ij->i", before, cur), -1.0, 1.0))
        turn[np.isnan(turn)] = 0.0
        out = np.maximum(out, turn)
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 30), with_previous=st.booleans())
def test_link_turn_equals_the_link_by_link_reference(seed, n, with_previous):
    from retarget.mapping.arm_seed import link_turn_rad

    rng = np.random.default_rng(seed)
    u, f = (v / np.linalg.norm(v, axis=-1, keepdims=True) for v in rng.normal(size=(2, n, 3)))
    u[rng.random(n) < 0.2] = np.nan  # untracked links: turn 0 into and out of them
    f[:: 3] = f[:: 3] * 0.0 + np.array([0.0, 0.0, 1.0])  # held links: turn 0 (cosine rounds to 1 or above)
    previous = None
    if with_previous:
        previous = rng.normal(size=(2, 3))
        previous /= np.linalg.norm(previous, axis=1, keepdims=True)
        if rng.random() < 0.3:
            previous[0] = np.nan
    np.testing.assert_array_equal(link_turn_rad(u, f, previous), _link_turn_reference(u, f, previous))


def _human_directions_reference(demo, links):
    """human_directions as first written (one link at a time)."""
    from retarget.mapping.links import MIN_SEGMENT_M, SAGITTAL, pick_joint

    N = demo.n_frames
    dirs = np.full((N, len(links), 3), np.nan)
    valid = np.zeros((N, len(links)), dtype=bool)
    for k, link in enumerate(links):
        a, b = pick_joint(demo, link.human_from), pick_joint(demo, link.human_to)
        if a is None or b is None:
            continue
        v = b[0] - a[0]
        if link.sagittal:
            v = v * SAGITTAL
        n = np.linalg.norm(v, axis=1)
        ok = a[1] & b[1] & (n > MIN_SEGMENT_M) & np.all(np.isfinite(v), axis=1)
        dirs[ok, k] = v[ok] / n[ok, None]
        valid[:, k] = ok
    return dirs, valid


@pytest.mark.parametrize("clip", ["bundled", pytest.param("chicken", marks=requires_shared)])
def test_human_directions_equal_the_link_by_link_reference(clip):
    """All links at once, bit for bit as one at a time: on a recording (the chicken wing has
    untracked joints), with NaN, zero-length and untracked segments added, and without the
    neck (the head link falls back to the collar) or without a hand end (a link absent)."""
    from retarget.mapping.links import ALL_LINKS, ARM_LINKS, human_directions, prepare
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = prepare(clean(load(SAMPLE if clip == "bundled" else DATA / "laban_kinect_v2" / "Ges06_chickenwing.csv")))
    pos, valid = demo.positions.copy(), demo.valid.copy()
    pos[3, demo.index("right_elbow")] = np.nan
    pos[5, demo.index("left_elbow")] = pos[5, demo.index("left_shoulder")]  # zero length
    valid[7, demo.index("left_shoulder")] = False
    cases = [demo, demo.replace(positions=pos, valid=valid)]
    for drop in (("neck",), ("right_wrist", "right_hand")):
        keep = [i for i, n in enumerate(demo.joint_names) if n not in drop]
        cases.append(demo.replace(joint_names=tuple(demo.joint_names[i] for i in keep), positions=pos[:, keep],
                                  valid=valid[:, keep], confidence=np.asarray(demo.confidence)[:, keep]))
    for case in cases:
        for links in (ALL_LINKS, ARM_LINKS, ALL_LINKS[-1:]):
            got, want = human_directions(case, links), _human_directions_reference(case, links)
            np.testing.assert_array_equal(got[1], want[1])
            np.testing.assert_array_equal(got[0].view(np.uint64), want[0].view(np.uint64))  # NaNs alike too


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), ties=st.booleans())
def test_head_offset_median_equals_numpys(seed, n, ties):
    from retarget.mapping.head import _median_rows

    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 0.05, (n, 2))
    if ties:
        x = np.round(x, 2)
    np.testing.assert_array_equal(_median_rows(x), np.median(x, axis=0))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), shape=st.sampled_from([(0, 3), (1, 3), (40, 3), (9, 4, 3), (12, 2)]))
def test_row_norms_equal_numpys_norm(seed, shape):
    from retarget.mapping.links import row_norms

    rng = np.random.default_rng(seed)
    v = rng.normal(size=shape) * 10.0 ** rng.integers(-9, 9, shape)
    if v.size:
        v.flat[rng.integers(0, v.size)] = rng.choice([np.nan, np.inf, 0.0])
    np.testing.assert_array_equal(row_norms(v), np.linalg.norm(v, axis=-1))


def _bounded_steps_reference(g, q, u, f, bounds, previous):
    """arm_seed._bounded_steps as first written (every round's robot link turn in full)."""
    from retarget.mapping import arm_seed as S

    N = q.shape[0]
    bounds = bounds.copy()
    q_free, u_free, f_free = q, u, f
    for _round in range(8):
        q, moved = S._clamp_steps(q_free, bounds, previous)
        u, f = u_free.copy(), f_free.copy()
        if moved.any():
            u[moved], f[moved] = g.directions(q[moved])
        step = np.zeros(N)
        step[1:] = np.max(np.abs(np.diff(q, axis=0)), axis=1)
        bad = S.robot_needless(step, _link_turn_reference(u, f))
        bad[0] = False
        if not bad.any() or np.all(bounds[bad] <= S.MIN_ARM_STEP_RAD):
            break
        bounds[bad] = np.minimum(bounds[bad], S.MIN_ARM_STEP_RAD)
    return q, u, f


@pytest.mark.parametrize("seed", range(4))
def test_bounded_steps_equal_the_first_form(robot, seed):
    """The needless-step rounds with the link turn taken only where a step passes the guard:
    the same poses and directions as computing it everywhere, on paths that spin the shoulder
    pitch with the arm near the shoulder line (needless steps, several rounds) and clamp."""
    from retarget.mapping import arm_seed as S

    rng = np.random.default_rng(seed)
    g = S.arm_grid(robot.model, "right")
    n = 40
    q = np.column_stack([np.cumsum(rng.choice([0.0, 0.0, 0.45, -0.45], n)), np.zeros(n),  # roll 0: the shoulder line
                         np.full(n, g.upper[2] - 0.02)]) + rng.normal(0.0, 0.01, (n, 3))
    q = np.clip(q, g.lower, g.upper)
    u, f = g.directions(q)
    bounds = rng.choice([0.2, 0.6], n)
    previous = None if seed % 2 else q[0] + 0.3
    flagged = []
    original = S.robot_needless

    def spy(step, turn):
        out = original(step, turn)
        flagged.append(int(out[1:].sum()))
        return out

    want = _bounded_steps_reference(g, q, u, f, bounds, previous)
    try:
        S.robot_needless = spy
        got = S._bounded_steps(g, q, u, f, bounds, previous)
    finally:
        S.robot_needless = original
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    assert sum(flagged) > 0  # needless steps were found and bounded


def test_max_pitch_steps_of_many_intervals_equal_the_scalar_rule():
    from retarget.mapping import arm_seed

    dt = np.array([np.nan, -0.1, 0.0, 1e-3, 1 / 30, 0.05, 1.0, np.inf])
    np.testing.assert_array_equal(arm_seed.max_pitch_steps_rad(dt),
                                  [arm_seed.max_pitch_step_rad(float(x)) for x in dt])
    assert arm_seed.max_pitch_steps_rad(dt.reshape(2, 4)).shape == (2, 4)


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
