"""Our reachability TOPP (solvers.topp) against toppra's seidel solver, and its own invariants."""

from __future__ import annotations

import numpy as np
import pytest

from solvers.timing import SplinePath, _spline_gridpoints
from solvers.topp import reachability_sd


def _path(seed: int, n: int = 120):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(0, 0.05, (n, 8)), axis=0)
    path = SplinePath(np.linspace(0, 4, n), q)
    grid = _spline_gridpoints(path.s, 10**6)
    return rng, path, grid, rng.uniform(0.5, 2, 8), rng.uniform(1, 4, 8)


def _speed_bound(sd_max: np.ndarray):
    """ds/dt <= sd_max per gridpoint as a toppra constraint (x = sd^2 bounded)."""
    import toppra.constraint as constraint

    class PathSpeed(constraint.LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.dof = 1
            self.discretization_type = constraint.DiscretizationType.Collocation
            self.identical = False

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            xb = np.zeros((len(gridpoints), 2))
            xb[:, 1] = sd_max**2
            return None, None, None, None, None, None, xb

    return PathSpeed()


@pytest.mark.parametrize("seed,interpolate,bounded", [(0, True, False), (1, False, False), (2, True, True)])
def test_same_speeds_as_toppra(seed: int, interpolate: bool, bounded: bool) -> None:
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    rng, path, grid, v, a = _path(seed)
    sd_max = rng.uniform(0.3, 1.0, grid.size) if bounded else None
    scheme = constraint.DiscretizationType.Interpolation if interpolate else constraint.DiscretizationType.Collocation
    cons = [constraint.JointVelocityConstraint(np.vstack([-v, v]).T),
            constraint.JointAccelerationConstraint(np.vstack([-a, a]).T, discretization_scheme=scheme)]
    if bounded:
        cons.append(_speed_bound(sd_max))
    _, ref, _ = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel").compute_parameterization(0, 0)
    sd = reachability_sd(grid, path(grid, 1), path(grid, 2), v, a, sd_max, interpolate=interpolate)
    # toppra's LP tolerance shows only where the speed nearly vanishes
    assert np.median(np.abs(sd - ref)) < 1e-6
    assert np.abs(sd - ref).max() < 0.03 * ref.max()
    assert abs(np.sum(2 * np.diff(grid) / np.maximum(sd[1:] + sd[:-1], 1e-12)) -
               np.sum(2 * np.diff(grid) / np.maximum(ref[1:] + ref[:-1], 1e-12))) < 0.01 * np.sum(
        2 * np.diff(grid) / np.maximum(ref[1:] + ref[:-1], 1e-12))


def test_constraints_hold_at_gridpoints() -> None:
    rng, path, grid, v, a = _path(3)
    sd_max = rng.uniform(0.2, 0.8, grid.size)
    sd = reachability_sd(grid, path(grid, 1), path(grid, 2), v, a, sd_max)
    x = sd**2
    u = np.diff(x) / (2 * np.diff(grid))
    d1, d2 = path(grid, 1), path(grid, 2)
    assert sd[0] == 0 and sd[-1] == 0 and np.all(sd <= sd_max + 1e-12)
    assert np.all(np.abs(d1) * sd[:, None] <= v * (1 + 1e-9))
    near = np.abs(d1[:-1] * u[:, None] + d2[:-1] * x[:-1, None])  # collocation
    far = np.abs(d1[1:] * u[:, None] + d2[1:] * x[1:, None])  # interpolation: same u at the far end
    assert np.all(near <= a * (1 + 1e-9)) and np.all(far <= a * (1 + 1e-9))
