"""solvers.qp: known answers, KKT conditions on random QPs, patterns, failures."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.errors import QPError, UnknownNameError
from solvers.qp import SOLVERS, ConicQP

FAST_SOLVERS = ("osqp", "daqp", "qpoases", "proxqp", "qrqp", "highs")


@pytest.mark.parametrize("solver", FAST_SOLVERS)
def test_known_answer_with_active_constraint(solver):
    # min ½|x|² + g·x with x0+x1+x2 <= -1 active... unconstrained optimum -g = (-1,-2,-3) sums to -6,
    # so impose sum >= -1: projection of -g onto the half-space.
    qp = ConicQP(np.eye(3), np.ones((1, 3)), solver=solver)
    res = qp.solve(np.eye(3), [1.0, 2.0, 3.0], np.ones((1, 3)), -1.0, 10.0, -5.0, 5.0)
    expected = np.array([-1.0, -2.0, -3.0]) + (5.0 / 3.0)
    np.testing.assert_allclose(res.x, expected, atol=1e-4)
    assert res.cost == pytest.approx(0.5 * expected @ expected + expected @ [1, 2, 3], abs=1e-3)


def test_unknown_solver_lists_valid_names():
    with pytest.raises(UnknownNameError, match="osqp"):
        ConicQP(np.eye(2), np.zeros((0, 2)), solver="gurobi-ish")


@pytest.mark.parametrize("solver", ("osqp", "daqp", "highs"))
def test_infeasible_raises_with_status(solver):
    qp = ConicQP(np.eye(3), np.ones((1, 3)), solver=solver)
    with pytest.raises(QPError, match="status"):
        qp.solve(np.eye(3), np.zeros(3), np.ones((1, 3)), 5.0, 10.0, -1.0, 1.0)


def test_crossed_bounds_rejected_before_solving():
    qp = ConicQP(np.eye(2), np.zeros((0, 2)))
    with pytest.raises(QPError, match="infeasible bounds"):
        qp.solve(np.eye(2), np.zeros(2), lbx=[1, 0], ubx=[0, 1])


def test_values_outside_pattern_rejected():
    qp = ConicQP(np.eye(2), np.zeros((0, 2)))
    with pytest.raises(QPError, match="outside"):
        qp.solve(np.array([[1.0, 0.5], [0.5, 1.0]]), np.zeros(2))


def test_value_vector_and_scipy_inputs_match_dense():
    H = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 2.0]])
    A = np.array([[1.0, 0.0, 1.0]])
    qp = ConicQP(H != 0, sps.csc_matrix(A), solver="osqp")
    dense = qp.solve(H, [1, -1, 2], A, 0.5, 1.0).x
    rows, cols = qp.h_index()
    ar, ac = qp.a_index()
    vals = qp.solve(H[rows, cols], [1, -1, 2], A[ar, ac], 0.5, 1.0).x
    spm = qp.solve(sps.csc_matrix(H), [1, -1, 2], sps.csr_matrix(A), 0.5, 1.0).x
    np.testing.assert_allclose(dense, vals, atol=1e-5)  # OSQP tolerance 1e-6, warm-started
    np.testing.assert_allclose(dense, spm, atol=1e-5)


def test_wrong_value_count_rejected():
    qp = ConicQP(np.eye(2), np.zeros((0, 2)))
    with pytest.raises(QPError, match="structural"):
        qp.solve(np.ones(3), np.zeros(2))


def test_nan_rejected():
    qp = ConicQP(np.eye(2), np.zeros((0, 2)))
    with pytest.raises(QPError, match="NaN|non-finite"):
        qp.solve(np.eye(2), [np.nan, 0.0])


def test_asymmetric_pattern_rejected():
    with pytest.raises(QPError, match="symmetric"):
        ConicQP(np.array([[1, 1], [0, 1]]), np.zeros((0, 2)))


def _kkt_residuals(H, g, A, lba, uba, lbx, ubx, res):
    """Stationarity, primal feasibility and complementarity (CasADi multiplier signs)."""
    x, la, lx = res.x, res.lam_a, res.lam_x
    stat = H @ x + g + A.T @ la + lx
    ax = A @ x
    feas = max(np.max(lba - ax, initial=0), np.max(ax - uba, initial=0),
               np.max(lbx - x, initial=0), np.max(x - ubx, initial=0))
    # negative multiplier <-> lower bound active, positive <-> upper bound active
    comp = np.concatenate([np.where(la < 0, -la * (ax - lba), la * (uba - ax)),
                           np.where(lx < 0, -lx * (x - lbx), lx * (ubx - x))])
    return np.max(np.abs(stat)), feas, np.max(np.abs(comp), initial=0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8), m=st.integers(0, 6),
       solver=st.sampled_from(("osqp", "daqp", "qpoases")))
def test_random_convex_qps_satisfy_kkt(seed, n, m, solver):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    g = rng.normal(size=n)
    A = rng.normal(size=(m, n))
    x_feas = rng.uniform(-0.5, 0.5, size=n)  # guarantees a feasible point
    ax = A @ x_feas
    lba, uba = ax - rng.uniform(0, 1, m), ax + rng.uniform(0, 1, m)
    lbx, ubx = x_feas - rng.uniform(0, 1, n), x_feas + rng.uniform(0, 1, n)
    qp = ConicQP(np.ones((n, n)), np.ones((m, n)), solver=solver)
    res = qp.solve(H, g, A, lba, uba, lbx, ubx)
    stat, feas, comp = _kkt_residuals(H, g, A, lba, uba, lbx, ubx, res)
    tol = 2e-4 if solver == "osqp" else 1e-5  # OSQP (ADMM) runs at eps 1e-5 by default
    assert feas < tol and stat < 10 * tol and comp < 10 * tol, (stat, feas, comp)
    # warm-started re-solve gives the same answer
    np.testing.assert_allclose(qp.solve(H, g, A, lba, uba, lbx, ubx).x, res.x, atol=1e-4)


def test_every_listed_solver_builds():
    for solver in SOLVERS:
        ConicQP(np.eye(2), np.ones((1, 2)), solver=solver)

