"""The fast paths of the streaming step give the motions of the slow ones.

Streaming's per-frame linearisation runs as generated C (:mod:`solvers.codegen`) and its QP
goes to the daqp library directly; without a compiler (``RETARGET_CODEGEN=0``) and without
daqp the same numbers come from CasADi's interpreter and CasADi's daqp plugin. Here both
paths retarget the bundled clip and a shared recording, and every frame must agree to the
solvers' tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import DATA, SAMPLE, requires_shared


@pytest.fixture(scope="module")
def robot():
    from retarget.robot import stock_robot

    return stock_robot("v1")


def test_compiled_function_equals_casadi(tmp_path, monkeypatch):
    import casadi as ca

    from solvers.codegen import compiled

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    x = ca.SX.sym("x", 5)
    # a sparse output (a structural zero in the middle) and a non-trivial expression
    y = ca.vertcat(ca.sin(x[0]) * x[1], ca.SX(1, 1), ca.sqrt(x[2] ** 2 + x[3] ** 2), ca.exp(-x[4]))
    f = ca.Function("speed_test_fn", [x], [y])
    c = compiled(f, wait=True)
    if c is None:
        pytest.skip("no C compiler on this machine")
    assert list((tmp_path / "qt-retarget" / "codegen").glob("speed_test_fn_*.so"))
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = rng.normal(size=5)
        np.testing.assert_allclose(c(v), np.asarray(f(v)).ravel(), rtol=1e-15, atol=1e-15)
    assert compiled(f) is c  # generated and loaded once


def test_codegen_can_be_switched_off(monkeypatch):
    import casadi as ca

    from solvers.codegen import compiled

    monkeypatch.setenv("RETARGET_CODEGEN", "0")
    x = ca.SX.sym("x", 2)
    assert compiled(ca.Function("speed_off_fn", [x], [x * 2])) is None


def _streaming(demo, robot, fast: bool, monkeypatch):
    from retarget.mapping.optimised import retarget_optimised, sqp

    with monkeypatch.context() as m:
        if not fast:
            m.setenv("RETARGET_CODEGEN", "0")
            m.setattr(sqp, "_daqp_module", lambda: None)
        path = retarget_optimised(robot, demo, mode="streaming", model=robot.model, collision=robot.collision_model)
    return path


def _compare(demo, robot, monkeypatch):
    from solvers import codegen

    robot.model.forget_derived()  # the compiled frame is rebuilt under each setting
    slow = _streaming(demo, robot, False, monkeypatch)
    robot.model.forget_derived()
    _streaming(demo.select_frames(slice(0, 3)), robot, True, monkeypatch)  # starts the builds
    codegen.wait_all()  # (a fresh cache compiles in the background: the fast path must be on)
    fast = _streaming(demo, robot, True, monkeypatch)
    assert fast.positions.shape == slow.positions.shape
    err = np.abs(fast.positions - slow.positions).max(axis=1)
    assert err.max() < 1e-6, f"frame {int(np.argmax(err))} differs by {err.max():.2e} rad"
    assert len(fast.diagnostics["fallbacks"]) == len(slow.diagnostics["fallbacks"])


def test_fast_streaming_equals_fallback_on_bundled_clip(robot, monkeypatch):
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    demo = clean(load(SAMPLE))
    _compare(demo, robot, monkeypatch)


@requires_shared
def test_fast_streaming_equals_fallback_on_shared_recording(robot, monkeypatch):
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    file = DATA / "msrc12" / "P1_1_1_p19.csv"
    if not file.exists():
        pytest.skip(f"{file} not found")
    demo = clean(load(file))
    _compare(demo.select_frames(slice(0, 300)), robot, monkeypatch)


def test_compiled_kinematics_equal_pinocchio(robot):
    """The generated-C FK and Jacobians against Pinocchio's (one or two configurations) and
    the NumPy batch path's (many, through the C loop)."""
    from solvers.batch_kinematics import BatchKinematics

    model = robot.model
    frames = [f.name for f in model.pinocchio_model.frames][1:]
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, frames)
    kin._compiled_function()
    lazy = kin._compiled
    if lazy is None or lazy.get(wait=True) is None:
        pytest.skip("no C compiler on this machine")
    rng = np.random.default_rng(11)
    for n in (1, 2):
        Q = rng.uniform(model.lower, model.upper, size=(n, model.nq))
        fast, slow = kin.compute(Q), kin._compute_pinocchio(Q)
        for name in ("positions", "rotations", "jac_linear", "jac_angular"):
            np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), atol=1e-12, err_msg=name)
    Q = rng.uniform(model.lower, model.upper, size=(50, model.nq))
    fast, slow = kin.compute(Q), kin._compute_numpy(Q)
    for name in ("positions", "rotations", "jac_linear", "jac_angular"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), atol=1e-12, err_msg=name)


def test_no_compiler_falls_back_with_one_line(tmp_path, monkeypatch, capsys):
    import casadi as ca

    from solvers import codegen

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(codegen, "_compiler", lambda: None)
    monkeypatch.setattr(codegen, "_WARNED", set())
    x = ca.SX.sym("x", 2)
    assert codegen.compiled(ca.Function("speed_nocc_fn", [x], [x * 3])) is None
    assert codegen.compiled(ca.Function("speed_nocc_fn2", [x], [x * 4])) is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0]


def test_compiled_function_is_safe_across_threads(tmp_path, monkeypatch):
    """Callers in several threads (the studio's server) each get their own input's output."""
    from concurrent.futures import ThreadPoolExecutor

    import casadi as ca

    from solvers.codegen import compiled

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    x = ca.SX.sym("x", 3)
    f = ca.Function("speed_thread_fn", [x], [ca.vertcat(ca.sin(x[0]) + x[1] * x[2], x[0] - x[2])])
    c = compiled(f, wait=True)
    if c is None:
        pytest.skip("no C compiler on this machine")
    inputs = np.random.default_rng(5).normal(size=(400, 3))
    with ThreadPoolExecutor(4) as pool:
        singles = list(pool.map(c, inputs))
        stacks = list(pool.map(c.many, np.array_split(inputs, 8)))
    want = np.stack([np.asarray(f(v)).ravel() for v in inputs])
    np.testing.assert_allclose(np.stack(singles), want, atol=1e-14)
    np.testing.assert_allclose(np.concatenate(stacks), want, atol=1e-14)


# ----------------------------------------------------------------------------- the trajectory's warm start


def _seeded_problem(robot, demo):
    from retarget.mapping.arm_seed import optimiser_start
    from retarget.mapping.links import prepare
    from retarget.mapping.optimised.costs import Weights
    from retarget.mapping.optimised.problem import Options, Problem, robot_parts

    model, collision, q_home, limits = robot_parts(robot)
    torso = prepare(demo)
    q_start, _seed = optimiser_start(torso, model)
    return Problem(torso, model=model, collision=collision, weights=Weights(), options=Options.from_mapping(None),
                   q_linear=q_start, q_home=q_home, limits=limits)


def test_every_frame_compiled_at_once_equals_the_numpy_blocks_and_contacts(robot):
    """The warm start's one C loop over the frames (``CompiledFrame.evaluate_many`` with the
    parameters built by whole columns) gives what the NumPy path gives frame by frame: the
    Gauss-Newton blocks of the frame terms and every pair's distance and gradient."""
    from retarget.mapping.optimised.compiled import CompiledFrame
    from retarget.mapping.optimised.trajectory import TrajectorySolver
    from retarget.mapping.optimised.synthetic import demonstration_from_robot, random_joint_path
    from solvers import codegen

    demo = demonstration_from_robot(robot.model, random_joint_path(robot.model, robot.collision_model, 12, seed=4))
    p = _seeded_problem(robot, demo)
    frame, params = TrajectorySolver(p)._compiled_frames()
    terms = [*p.frame_costs, type(p.frame_costs[-1])("previous_frame", p.q_home, 0.0)]
    for k in range(p.N):  # the columns are the per-frame parameter vectors
        np.testing.assert_array_equal(params[k], CompiledFrame.parameters(terms, k))
    frame._full_c.get(wait=True)
    if frame._full_c.get() is None:
        pytest.skip("no C compiler on this machine")
    rng = np.random.default_rng(8)
    Q = rng.uniform(p.lower, p.upper, size=(p.N, p.nq))
    H, g, cost, d, J = frame.evaluate_many(Q, params)
    kin = p.kin.compute(Q)
    H0, g0, cost0 = p.frame_blocks(kin, np.arange(p.N))
    np.testing.assert_allclose(H, H0, atol=1e-9)
    np.testing.assert_allclose(g, g0, atol=1e-9)
    np.testing.assert_allclose(cost, cost0, atol=1e-12)
    n, i, d0, grad0 = p.checker.contact_arrays(Q, 10.0, kin)  # every pair of every frame
    assert n.size == p.N * len(p.checker.margins)
    np.testing.assert_allclose(d[n, i], d0, atol=1e-12)
    np.testing.assert_allclose(J[n, i], grad0, atol=1e-9)
    assert codegen.enabled()


@requires_shared
def test_trajectory_same_motion_with_and_without_the_compiled_warm_start(robot):
    """The whole trajectory mode on a contact-heavy recording (many active rows, several
    warm-start rounds): the compiled evaluation of every frame changes no frame."""
    from retarget.mapping.optimised import retarget_optimised
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load
    from solvers import codegen

    file = DATA / "laban_kinect_v2" / "Ges01_wavehand.csv"
    if not file.exists():
        pytest.skip(f"{file} not found")
    demo = clean(load(file))
    fast_first = retarget_optimised(robot, demo.select_frames(slice(0, 3)), mode="trajectory")  # starts the builds
    assert fast_first.positions.shape[0] == 3
    codegen.wait_all()
    fast = retarget_optimised(robot, demo, mode="trajectory")
    slow = retarget_optimised(robot, demo, mode="trajectory", options={"compiled_streaming": False})
    assert fast.diagnostics["warm_start_steps"] == slow.diagnostics["warm_start_steps"] > 3
    err = np.abs(fast.positions - slow.positions).max(axis=1)
    assert err.max() < 1e-6, f"frame {int(np.argmax(err))} differs by {err.max():.2e} rad"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 6), min_size=0, max_size=40), st.booleans())
def test_sums_by_frame_equal_add_at(frames, in_time_order):
    """The warm start's per-frame accumulation of contact terms equals ``np.add.at`` for
    sorted frame lists (its reduceat path) and for any other order (its fallback)."""
    from retarget.mapping.optimised.trajectory import _add_by_frame

    idx = np.array(sorted(frames) if in_time_order else frames, dtype=int)
    values = np.random.default_rng(len(frames)).normal(size=(idx.size, 3, 2))
    want = np.ones((7, 3, 2))
    np.add.at(want, idx, values)
    got = np.ones((7, 3, 2))
    _add_by_frame(got, idx, values)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.just(0.0) | st.floats(1e-3, 0.2), min_size=1, max_size=30), st.integers(1, 8))
def test_path_hessian_for_one_joint_spread_equals_the_whole_operator(steps, nq):
    """The path terms' Hessian built for one joint and spread over the joints (A ⊗ I, and its
    band) equals the one built from the whole-path operators, on irregular and repeated stamps."""
    from retarget.mapping.optimised.costs import AccelerationCost, VelocityCost
    from retarget.mapping.optimised.trajectory import _path_hessian

    class Whole:  # the same terms without the promise: the generic construction
        def __init__(self, term):
            self.term, self.weight, self.name = term, term.weight, term.name

        def operator(self, times, width):
            return self.term.operator(times, width)

    times = np.concatenate([[0.0], np.cumsum(steps)])
    terms = [VelocityCost(0.7), AccelerationCost(2.5)]
    bandwidth = 3 * nq - 1
    H, ab = _path_hessian(terms, times, nq, bandwidth)
    H0, ab0 = _path_hessian([Whole(t) for t in terms], times, nq, bandwidth)
    np.testing.assert_allclose(H.toarray(), H0.toarray(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ab, ab0, rtol=1e-12, atol=1e-12)
