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
