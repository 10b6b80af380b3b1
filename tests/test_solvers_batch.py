"""solvers.batch_kinematics and solvers.clearance on their own (no mapping involved)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

SOLVERS = Path(__file__).resolve().parents[1] / "solvers"


def _random_q(model, seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(model.lower, model.upper, size=(n, model.nq))


def test_solvers_never_import_retarget():
    offenders = []
    for path in sorted(SOLVERS.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.name}:{node.lineno} {n}" for n in names if n.split(".")[0] == "retarget"]
    assert offenders == []


def test_unknown_frame_is_a_solver_error_listing_valid_frames(model):
    from solvers.batch_kinematics import BatchKinematics
    from solvers.errors import SolverError, UnknownNameError

    with pytest.raises(UnknownNameError, match="RightHand_link") as info:
        BatchKinematics(model.pinocchio_model, model.joint_names, ["RightHand_lnk"])
    assert isinstance(info.value, SolverError) and info.value.name == "RightHand_lnk"
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, ["RightHand_link"]).compute(np.zeros(model.nq))
    with pytest.raises(UnknownNameError, match="RightHand_link"):
        kin.index("LeftHand_link")


def test_batch_kinematics_matches_the_robot_model(model):
    from solvers.batch_kinematics import BatchKinematics

    frames = ("RightHand_link", "LeftElbowRoll_link", "HeadPitch_link")
    Q = _random_q(model, 3, 5)  # > 2 rows: the NumPy path
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, frames).compute(Q)
    for n, q in enumerate(Q):
        for k, f in enumerate(frames):
            R, p = model.frame_pose(q, f)
            np.testing.assert_allclose(kin.positions[n, k], p, atol=1e-12)
            np.testing.assert_allclose(kin.rotations[n, k], R, atol=1e-12)
            J = model.frame_jacobian(q, f)
            np.testing.assert_allclose(kin.jac_linear[n, k], J[:3], atol=1e-12)
            np.testing.assert_allclose(kin.jac_angular[n, k], J[3:], atol=1e-12)


def test_batch_clearance_is_the_collision_models_minimum(model, collision):
    from solvers.clearance import BatchClearance

    batch = BatchClearance(collision)  # joint order and Pinocchio model from collision.model
    Q = _random_q(model, 11, 60)
    c, idx = batch.clearances(Q)
    ref = [collision.min_clearance(q) for q in Q]
    ref_c = np.array([r.clearance for r in ref])
    sep = ref_c > 0  # separated: exact; penetrating: FCL's EPA depth is ~1e-3 m accurate
    assert sep.any() and (~sep).any()
    np.testing.assert_allclose(c[sep], ref_c[sep], atol=1e-9)
    np.testing.assert_allclose(c[~sep], ref_c[~sep], atol=2e-3)
    for n in np.flatnonzero(sep):  # the reported pair attains the minimum
        a, b = batch.pair_name(int(idx[n])).split("|")
        assert collision.distance(Q[n], a, b).clearance == pytest.approx(c[n], abs=1e-9)
    assert batch.clearance(Q[0]) == pytest.approx(c[0], abs=1e-12)
    assert batch.clearance_with_pair(Q[0]) == (pytest.approx(c[0], abs=1e-12), batch.pair_name(int(idx[0])))


def test_fcl_reference_agrees_on_separated_configurations(model, collision):
    from solvers.clearance import BatchClearance

    fast, ref = BatchClearance(collision), BatchClearance(collision, fcl_everywhere=True)
    assert fast.all_exact and not ref.all_exact
    Q = _random_q(model, 12, 30)
    c_fast, _ = fast.clearances(Q)
    c_ref, _ = ref.clearances(Q)
    sep = c_fast > 1e-3
    assert sep.any() and ref.distance_queries > 0
    np.testing.assert_allclose(c_ref[sep], c_fast[sep], atol=1e-6)


def test_single_configurations_are_remembered_and_bounds_function_used(model, collision):
    from solvers.clearance import BatchClearance

    batch = BatchClearance(collision)
    q = _random_q(model, 13, 1)
    first = batch.clearances(q)[0]
    poses_before = batch._batch
    assert batch.clearances(q)[0] == pytest.approx(first, abs=0)  # from the cache: no new poses
    assert batch._batch == poses_before
    calls = []

    def bounds(Q):
        calls.append(Q.shape)
        return np.full((Q.shape[0], len(batch.pairs)), 0.5)

    batch.bounds_function = bounds
    other = _random_q(model, 14, 2)
    assert np.all(batch.clearances(other)[0] == 0.5) and calls == [(2, model.nq)]


def test_symbolic_kinematics_is_the_numeric_kinematics(model):
    """The CasADi FK (BatchKinematics.symbolic) gives the NumPy/Pinocchio FK's frames to 1e-12."""
    import casadi as ca

    from solvers.batch_kinematics import BatchKinematics

    frames = ("RightHand_link", "LeftElbowRoll_link", "HeadPitch_link")
    kin = BatchKinematics(model.pinocchio_model, model.joint_names, frames)
    q = ca.SX.sym("q", model.nq)
    fk = kin.symbolic(q)
    f = ca.Function("fk", [q], [ca.vertcat(*[ca.vertcat(ca.vec(fk.rotation(n)), fk.position(n)) for n in frames])])
    Q = _random_q(model, 3, 4)
    state = kin.compute(Q)
    for n, qn in enumerate(Q):
        out = np.asarray(f(qn)).ravel().reshape(len(frames), 12)
        for k in range(len(frames)):
            np.testing.assert_allclose(out[k, :9].reshape(3, 3, order="F"), state.rotations[n, k], atol=1e-12)
            np.testing.assert_allclose(out[k, 9:], state.positions[n, k], atol=1e-12)


def test_segment_parameters_are_the_same_formulas_symbolically():
    """segment_parameters over CasADi expressions gives the NumPy closest points (parallel,
    crossing, point-like and general segments)."""
    import casadi as ca

    from solvers.segments import CasadiOps, closest_points_batch, segment_parameters

    x = ca.SX.sym("x", 12)
    a0, a1, b0, b1 = x[0:3], x[3:6], x[6:9], x[9:12]
    s, t = segment_parameters(a1 - a0, b1 - b0, a0 - b0, CasadiOps())
    f = ca.Function("closest", [x], [ca.vertcat(a0 + s * (a1 - a0), b0 + t * (b1 - b0))])
    rng = np.random.default_rng(8)
    cases = [rng.normal(size=12) for _ in range(20)]
    cases += [np.r_[0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0.0], np.r_[0, 0, 0, 1, 0, 0, 0.5, -1, 0, 0.5, 1, 0.0],
              np.r_[0.2, 0.3, 0, 0.2, 0.3, 0, 0, 0, 0, 1, 0, 0.0]]
    for c in cases:
        want = np.concatenate(closest_points_batch(c[0:3], c[3:6], c[6:9], c[9:12]))
        np.testing.assert_allclose(np.asarray(f(c)).ravel(), want, atol=1e-12)


def test_one_kinematics_object_serves_several_threads(model):
    """Problems of one model share one BatchKinematics (kept with the model): its Pinocchio
    path (code generation off, or still compiling) must give every thread its own answers."""
    from concurrent.futures import ThreadPoolExecutor

    from solvers.batch_kinematics import BatchKinematics

    kin = BatchKinematics(model.pinocchio_model, model.joint_names, model.frame_names)
    rng = np.random.default_rng(17)
    Q = rng.uniform(model.lower, model.upper, size=(64, model.nq))
    want = [kin._compute_pinocchio(q[None]) for q in Q]
    fresh = BatchKinematics(model.pinocchio_model, model.joint_names, model.frame_names)  # lazy set-up raced too
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda q: fresh._compute_pinocchio(q[None]), np.repeat(Q, 4, axis=0)))
    for k, state in enumerate(got):
        ref = want[k // 4]
        for name in ("positions", "rotations", "jac_linear", "jac_angular"):
            np.testing.assert_array_equal(getattr(state, name), getattr(ref, name), err_msg=f"{name} of call {k}")


def test_compiled_pair_distances_are_the_closed_form(model, collision, monkeypatch):
    """The playback check's generated-C distances (every pair, one C loop over the samples)
    equal the NumPy closed form, penetrations included; with code generation off the NumPy
    path answers."""
    from solvers.clearance import BatchClearance

    batch = BatchClearance(collision)
    lazy = batch._compiled_distances() or batch._distances_lazy
    if lazy is None or batch._distances_lazy.get(wait=True) is None:
        pytest.skip("no C compiler on this machine")
    Q = _random_q(model, 23, 400)
    _kin, R, p = batch._poses(Q)
    want = batch._pair_contacts(R, p).distance
    assert (want < 0).any() and (want > 0).any()
    got = batch.pair_distances(Q)
    assert batch._compiled_distances() is not None  # the C path answered
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.argmin(got - batch.margins, axis=1), np.argmin(want - batch.margins, axis=1))
    monkeypatch.setenv("RETARGET_CODEGEN", "0")
    off = BatchClearance(collision)
    np.testing.assert_allclose(off.pair_distances(Q[:5]), want[:5], rtol=0, atol=1e-12)
    assert off._compiled_distances() is None
