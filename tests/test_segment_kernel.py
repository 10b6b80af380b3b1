"""The compiled segment certificate (solvers.segment_kernel) against the NumPy bisection.

``CollisionChecker.segments_clearance`` runs the whole bisection in one C call when every pair
is exact and a compiled distance function is there; the NumPy bisection is its reference. The
reference here is a checker without any compiled function (NumPy closed form everywhere), so
the two agree to the compiled function's ~1e-12, with the same verdict (sign) except within
1e-9 of zero.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import SAMPLE

#: the NumPy closed form and the generated C agree to ~1e-12; verdicts may differ only this close to 0
NEAR_ZERO_M = 1e-9


def _distance_function(checker):
    """``q -> d (P,)`` as CasADi, the expression the streaming solver's CompiledFrame compiles."""
    import casadi as ca

    q = ca.SX.sym("q", checker.kin.nq)
    d, _crossing = checker.symbolic_distances(checker.kin.symbolic(q))
    return ca.Function("frame_distances", [q], [d])


@pytest.fixture(scope="module")
def compiled_checker(model, collision):
    """A checker wired as the streaming solver wires it (bounds_function, compiled_distances),
    with the C library built (so the compiled path is really the one taken)."""
    from retarget.mapping.optimised.constraints import CollisionChecker
    from solvers import codegen, segment_kernel

    checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model)
    lazy = codegen.Lazy(_distance_function(checker), flags=codegen.HOT_CFLAGS)  # as CompiledFrame
    function = lazy.get(wait=True)
    if function is None or not segment_kernel.wait_built():
        pytest.skip("no C compiler on this machine (the NumPy path is the only one)")
    checker.bounds_function = lambda Q: function.many(Q) - checker.margins
    checker.compiled_distances = lazy
    assert checker.all_exact and checker._segment_kernel() is not None
    return checker


@pytest.fixture(scope="module")
def reference(model, collision):
    """A checker with no compiled function: today's NumPy segments_clearance."""
    from retarget.mapping.optimised.constraints import CollisionChecker

    return CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model)


def _assert_same(got, want) -> None:
    (wg, tg), (ww, tw) = got, want
    assert wg.shape == ww.shape == tg.shape == tw.shape
    near = np.minimum(np.abs(wg), np.abs(ww)) < NEAR_ZERO_M
    np.testing.assert_array_equal((wg < 0)[~near], (ww < 0)[~near])
    both = np.isfinite(wg) & np.isfinite(ww)
    np.testing.assert_allclose(wg[both], ww[both], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tg[both], tw[both], rtol=0, atol=1e-9)
    assert np.all(np.isnan(tg[np.isinf(wg)]))


def _certify(checker, Q):
    """``segments_clearance(Q)`` through the kernel, asserting the kernel ran."""
    kernel = checker._segment_kernel()
    assert kernel is not None
    kernel.evaluations = -1
    out = checker.segments_clearance(Q)
    assert kernel.evaluations >= 0, "the compiled certificate did not run"
    return out


def _home(model):
    from retarget.robot import stock_robot

    return np.clip(np.asarray(stock_robot("v1").home.copy(), dtype=float), model.lower, model.upper)


def _contact_segment(checker, model, rng, attempts: int = 200):
    """A clear ``qa`` and a colliding ``qb`` (uniform within the limits), and the fraction where
    the straight segment first reaches zero clearance (bisection of the exact clearance)."""
    for _ in range(attempts):
        qa, qb = rng.uniform(model.lower, model.upper, size=(2, model.nq))
        if checker.clearance(qa) > 0.005 and checker.clearance(qb) < -0.005:
            lo, hi = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if checker.clearance(qa + mid * (qb - qa)) >= 0 else (lo, mid)
            return qa, qb, lo
    raise AssertionError("no clear/colliding pair of configurations found")


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(2, 9), spread=st.sampled_from([0.1, 0.4, 1.0]))
def test_compiled_certificate_equals_numpy_on_random_paths(compiled_checker, reference, model, seed, K, spread):
    rng = np.random.default_rng(seed)
    Q = np.clip(_home(model) + rng.normal(0.0, spread, (K, model.nq)), model.lower, model.upper)
    _assert_same(_certify(compiled_checker, Q), reference.segments_clearance(Q))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), offset=st.floats(-3e-3, 3e-3), K=st.sampled_from([2, 3]))
def test_compiled_certificate_equals_numpy_near_contact(compiled_checker, reference, model, seed, offset, K):
    """Segments that end within ±0.3 % of their length of a contact (just clear or just
    penetrating), and (K = 3) run on from there toward another configuration: many levels of
    bisection, verdicts decided near zero."""
    rng = np.random.default_rng(seed)
    qa, qb, t_contact = _contact_segment(reference, model, rng)
    near = qa + float(np.clip(t_contact + offset, 0.0, 1.0)) * (qb - qa)
    Q = np.stack([qa, near] if K == 2 else [qa, near, rng.uniform(model.lower, model.upper)])
    got, want = _certify(compiled_checker, Q), reference.segments_clearance(Q)
    _assert_same(got, want)
    if reference.clearance(near) < 0:  # a colliding end is a violation of both its segments
        assert np.all(got[0] < 0)


def test_segment_through_a_collision_has_negative_worst_inside(compiled_checker, reference, model):
    """Known answer: both ends clear, the middle penetrating: worst < 0 at a fraction in (0, 1),
    and it is the clearance of the configuration at that fraction."""
    rng = np.random.default_rng(11)
    for _ in range(500):
        qa, qb = rng.uniform(model.lower, model.upper, size=(2, model.nq))
        if min(reference.clearance(qa), reference.clearance(qb)) < 0.002:
            continue
        dense = reference.clearances(qa + np.linspace(0, 1, 65)[:, None] * (qb - qa))[0]
        if dense.min() < -0.01:
            break
    else:
        raise AssertionError("no segment through a collision found")
    Q = np.stack([qa, qb])
    (worst,), (where,) = _certify(compiled_checker, Q)
    assert worst < 0 and 0.0 < where < 1.0
    assert worst == pytest.approx(reference.clearance(qa + where * (qb - qa)), abs=1e-9)
    assert compiled_checker.segment_clearance(qa, qb) == pytest.approx((worst, where), abs=0)
    _assert_same((np.array([worst]), np.array([where])), reference.segments_clearance(Q))


def test_compiled_certificate_of_a_long_path(compiled_checker, reference, model, collision):
    """K > 2: a smooth clear path with stretches moved into the body (violations at frames and
    between them), as the trajectory mode's batch check sees it; certified segments are clear
    on dense samples."""
    from retarget.mapping.optimised.synthetic import random_joint_path

    rng = np.random.default_rng(5)
    Q = random_joint_path(model, collision, 80, seed=4, speed=2.0, min_clearance_m=0.0)
    for start in (10, 40, 65):
        Q[start:start + 4] = np.clip(Q[start:start + 4] + rng.normal(0.0, 0.6, (4, model.nq)),
                                     model.lower, model.upper)
    got = _certify(compiled_checker, Q)
    _assert_same(got, reference.segments_clearance(Q))
    worst, where = got
    assert np.any(worst < 0) and np.all((where[worst < 0] >= 0) & (where[worst < 0] <= 1))
    t = np.linspace(0.0, 1.0, 40)[:, None]
    for k in np.flatnonzero(np.isinf(worst)):
        dense = reference.clearances(Q[k] + t * (Q[k + 1] - Q[k]))[0]
        assert dense.min() >= -reference.segment_tolerance_m - 1e-9


def test_single_segment_uses_and_fills_the_remembered_ends(compiled_checker, reference, model):
    """The ends' remembered clearances are used (not evaluated again); ends not remembered are
    computed in the same call, remembered, and equal the NumPy closed form."""
    rng = np.random.default_rng(2)
    Q = np.clip(_home(model) + rng.normal(0.0, 0.3, (2, model.nq)), model.lower, model.upper)
    kernel = compiled_checker._segment_kernel()
    fresh = Q + 1e-7  # configurations this checker has not seen
    assert all(r is None for r in compiled_checker._cached_rows(fresh))
    first = _certify(compiled_checker, fresh)
    filled = kernel.evaluations
    rows = compiled_checker._cached_rows(fresh)
    assert all(r is not None for r in rows)
    np.testing.assert_allclose(np.array(rows), reference._pair_bounds(fresh, 0.0), rtol=0, atol=1e-12)
    again = _certify(compiled_checker, fresh)
    assert kernel.evaluations == filled - 2  # the same midpoints, no ends
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    _assert_same(first, reference.segments_clearance(fresh))


def test_fallback_without_code_generation(compiled_checker, reference, model, monkeypatch):
    """RETARGET_CODEGEN=0: the C library is not used, the NumPy bisection answers the same."""
    from solvers import segment_kernel

    rng = np.random.default_rng(9)
    Q = np.clip(_home(model) + rng.normal(0.0, 0.6, (12, model.nq)), model.lower, model.upper)
    compiled = _certify(compiled_checker, Q)
    with monkeypatch.context() as m:
        m.setenv("RETARGET_CODEGEN", "0")
        m.setattr(segment_kernel, "_LIBRARY", None)  # built again under the setting: never loaded
        assert not segment_kernel.available() and compiled_checker._segment_kernel() is None
        fallback = compiled_checker.segments_clearance(Q)
    _assert_same(fallback, compiled)
    _assert_same(fallback, reference.segments_clearance(Q))
    assert np.any(np.isfinite(compiled[0])) and np.any(np.isinf(compiled[0]))  # both kinds of segment


def test_sparse_function_output_is_scattered(compiled_checker, model):
    """A distance function whose output has a structural zero row (here an extra pair that is
    always clear: distance 0, margin -1 m, no motion) certifies as the dense one."""
    import casadi as ca

    from solvers import codegen
    from solvers.segment_kernel import SegmentKernel

    checker = compiled_checker
    q = ca.SX.sym("q", model.nq)
    d, _crossing = checker.symbolic_distances(checker.kin.symbolic(q))
    function = codegen.compiled(ca.Function("frame_distances_padded", [q], [ca.vertcat(ca.SX(1, 1), d)]),
                                wait=True)
    assert function is not None and len(function.c_entry().rows) == len(checker.margins)
    padded = SegmentKernel(function, np.concatenate([[-1.0], checker.margins]),
                           np.vstack([np.zeros(model.nq), checker._pair_levers]))
    dense = checker._segment_kernel()
    rng = np.random.default_rng(4)
    Q = np.clip(_home(model) + rng.normal(0.0, 0.6, (10, model.nq)), model.lower, model.upper)
    rows = [None] * len(Q)
    got, want = padded(Q, rows, 1e-4), dense(Q, rows, 1e-4)
    np.testing.assert_array_equal(got.worst, want.worst)
    np.testing.assert_array_equal(got.where, want.where)
    np.testing.assert_array_equal(got.clearances[:, 1:], want.clearances)
    np.testing.assert_array_equal(got.clearances[:, 0], 1.0)


def test_trajectory_mode_gives_the_same_path_with_either_certificate(robot, monkeypatch):
    """End to end on the bundled contact-heavy clip: the compiled certificate ran, and the
    mapping is the one the NumPy bisection gives."""
    from retarget.mapping.optimised import retarget_optimised
    from retarget.mapping.optimised.constraints import CollisionChecker
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load
    from solvers import codegen, segment_kernel

    demo = clean(load(SAMPLE))
    retarget_optimised(robot, demo, mode="trajectory")
    codegen.wait_all()
    if not segment_kernel.wait_built():
        pytest.skip("no C compiler on this machine (the NumPy path is the only one)")
    used = []
    original = CollisionChecker._segment_kernel

    def spy(self):
        kernel = original(self)
        used.append(kernel is not None)
        return kernel

    with monkeypatch.context() as m:
        m.setattr(CollisionChecker, "_segment_kernel", spy)
        compiled = retarget_optimised(robot, demo, mode="trajectory")
    assert any(used)
    with monkeypatch.context() as m:
        m.setattr(CollisionChecker, "use_segment_kernel", False)
        numpy_path = retarget_optimised(robot, demo, mode="trajectory")
    np.testing.assert_allclose(compiled.positions, numpy_path.positions, rtol=0, atol=1e-9)
    assert compiled.diagnostics["min_clearance_m"] >= 0.0


# ----------------------------------------------------------------------------- known answers
# One joint, one pair: d(q) = 0.1 − Σ a·exp(−((x − c)/w)²) m on the segment q: 0 → 1, where x is
# q or (mirrored dips, bit-equal values at q and 1 − q) |q − ½|, and the pair's lever is the
# Lipschitz bound Σ a·√(2/e)/w, so the certificate is sound. The bisection's midpoints are
# dyadic: level 1 at 1/2, level 2 at 1/4, 3/4, level 3 (the NumPy order: the left halves, then
# the right halves) at 1/8, 5/8, 3/8, 7/8.


class _Toy:
    """``d(q)`` with ``dips`` ``[(a, c, w, mirrored), ...]`` (metres, fractions): its kernel and values."""

    def __init__(self, name: str, dips, margin_m: float = 0.0) -> None:
        import casadi as ca

        from solvers import codegen, segment_kernel

        self.dips = dips
        q = ca.SX.sym("q", 1)
        function = codegen.compiled(ca.Function(name, [q], [self.d(q, ca.fabs, ca.exp)]), wait=True)
        if function is None or not segment_kernel.wait_built():
            pytest.skip("no C compiler on this machine (the NumPy path is the only one)")
        lever = sum(a * np.sqrt(2.0 / np.e) / w for a, _c, w, _m in dips)
        self.kernel = segment_kernel.SegmentKernel(function, np.full(1, margin_m), np.array([[lever]]))

    def d(self, q, fabs=abs, exp=np.exp):
        out = 0.1
        for a, c, w, mirrored in self.dips:
            x = fabs(q - 0.5) if mirrored else q
            out = out - a * exp(-(((x - c) / w) ** 2))
        return out

    def __call__(self, Q, tolerance_m: float = 1e-4):
        Q = np.asarray(Q, dtype=float).reshape(-1, 1)
        return self.kernel(Q, [None] * len(Q), tolerance_m)


def test_known_answer_the_worst_of_a_level_wins():
    """Level 2 finds −1 cm at 1/4 first and then −5 cm at 3/4: the deeper one is the answer."""
    toy = _Toy("toy_two_levels", [(0.11, 0.25, 0.05, False), (0.15, 0.75, 0.05, False)])
    assert toy.d(0.5) > 0 and -0.02 < toy.d(0.25) < 0 and toy.d(0.75) < -0.04
    out = toy([0.0, 1.0])
    assert out.where[0] == 0.75 and out.worst[0] == pytest.approx(toy.d(0.75), abs=1e-12)
    assert toy.kernel.evaluations == 2 + 3  # the two ends, then 1/2, then 1/4 and 3/4: stop


def test_known_answer_a_tie_goes_to_the_first_of_the_level_order():
    """Equal dips at 3/8 and 5/8 (bit-equal values), clear at 1/2, 1/4, 3/4: level 3 is
    evaluated in the order 1/8, 5/8, 3/8, 7/8, so the answer is at 5/8; at level 2 (mirrored
    dips at 1/4 and 3/4) at 1/4."""
    toy = _Toy("toy_tie_level3", [(0.12, 0.125, 0.03, True)])
    assert min(toy.d(t) for t in (0.5, 0.25, 0.75)) > 0 and toy.d(0.375) == toy.d(0.625) < 0
    out = toy([0.0, 1.0])
    assert out.where[0] == 0.625 and out.worst[0] == pytest.approx(toy.d(0.625), abs=1e-12)
    toy = _Toy("toy_tie_level2", [(0.11, 0.25, 0.05, True)])
    assert toy([0.0, 1.0]).where[0] == 0.25


def test_known_answer_a_segment_stops_at_its_first_violation():
    """A shallow violation at 1/4 (level 2) and a deep narrow one at 5/8 (level 3): the
    segment stops opening at level 2, so the answer is the shallow one."""
    toy = _Toy("toy_stop", [(0.11, 0.25, 0.03, False), (0.15, 0.625, 0.02, False)])
    assert toy.d(0.5) > 0 and toy.d(0.75) > 0 and -0.02 < toy.d(0.25) < 0 and toy.d(0.625) < -0.04
    out = toy([0.0, 1.0])
    assert out.where[0] == 0.25 and out.worst[0] == pytest.approx(toy.d(0.25), abs=1e-12)


def test_known_answer_a_shallow_narrow_violation_is_found():
    """A 0.3 mm deep, ~1 mm wide violation at q = 0.3 (not a coarse dyadic point): the motion
    bound keeps opening near it until a midpoint inside it is found."""
    toy = _Toy("toy_shallow", [(0.1003, 0.3, 0.01, False)])
    out = toy([0.0, 1.0])
    assert out.worst[0] < 0 and abs(out.where[0] - 0.3) < 0.0006
    assert out.worst[0] == pytest.approx(toy.d(out.where[0]), abs=1e-12)
    shallower = _Toy("toy_clear", [(0.0999, 0.3, 0.01, False)])  # 0.1 mm clear at its closest
    assert np.isinf(shallower([0.0, 1.0]).worst[0])


def test_known_answer_tolerance_and_ends():
    """A motion bound below the tolerance is not opened (certified by its ends); a colliding
    end is the answer at fraction 0 or 1, the worse end winning, without opening."""
    toy = _Toy("toy_tie_level3", [(0.12, 0.125, 0.03, True)])
    lever = toy.kernel.pair_levers[0, 0]
    wide = toy([0.0, 1.0], tolerance_m=lever + 1e-9)
    assert np.isinf(wide.worst[0]) and np.isnan(wide.where[0]) and toy.kernel.evaluations == 2
    ends = toy([0.375, 0.0, 0.625, 0.375])
    np.testing.assert_array_equal(ends.where, [0.0, 1.0, 0.0])
    assert toy.kernel.evaluations == 4  # the rows only: every segment has a colliding end
    np.testing.assert_allclose(ends.worst, toy.d(0.375), rtol=0, atol=1e-12)


def test_known_answer_a_violation_under_a_small_motion_bound():
    """A shallow dip (0.5 mm clear far from it, −0.3 mm at q = 3/16) with a small lever: at
    level 3 the sub-segment [1/8, 1/4] has a bound of only −0.5 mm, which must still open it;
    level 4's midpoint 3/16 is the answer."""
    margin = 0.1 - 0.0005  # d = 0.1 − bump: clearance = 0.0005 − bump
    toy = _Toy("toy_hidden", [(0.0008, 0.1875, 0.05, False)], margin)
    clearance = lambda t: toy.d(t) - margin  # noqa: E731
    assert all(clearance(t) > 0 for t in np.arange(1, 8) / 8) and clearance(0.1875) < -0.0002
    out = toy([0.0, 1.0])
    assert out.where[0] == 0.1875 and out.worst[0] == pytest.approx(clearance(0.1875), abs=1e-12)


def test_known_answer_levels_open_down_to_the_tolerance_and_the_depth():
    """Always clear (d = 0.1 m) but with a lever of 1000 m: every sub-segment's bound is negative
    until 2e-4 long, so the levels open as far as the tolerance (a bound >= it opens) or the
    depth allow: with tolerance 1000·2^-5, the levels of 1, 1/2, ..., 1/32: 63 midpoints."""
    import casadi as ca

    from solvers import codegen, segment_kernel

    q = ca.SX.sym("q", 1)
    function = codegen.compiled(ca.Function("toy_constant", [q], [0.1 + 0 * q[0] ** 2]), wait=True)
    if function is None or not segment_kernel.wait_built():
        pytest.skip("no C compiler on this machine (the NumPy path is the only one)")
    kernel = segment_kernel.SegmentKernel(function, np.zeros(1), np.array([[1000.0]]))
    Q, rows = np.array([[0.0], [1.0]]), [None, None]
    for tolerance, depth, midpoints in ((1000 * 2**-5, 40, 63), (1000 * 2**-5 * (1 + 1e-12), 40, 31),
                                        (1e-4, 3, 7), (1e-4, 40, 2**13 - 1)):
        out = kernel(Q, rows, tolerance, depth)
        assert np.isinf(out.worst[0]) and kernel.evaluations == 2 + midpoints, (tolerance, depth)


def test_small_function_flags_are_their_own_library_with_the_same_numbers(compiled_checker, model):
    """The distances compiled with HOT_CFLAGS (as CompiledFrame compiles them) are a library
    of their own (the flags are part of the cache key) and give the default build's numbers."""
    from solvers import codegen

    function = _distance_function(compiled_checker)
    default = codegen.compiled(function, wait=True)
    small = codegen.compiled(function, wait=True, flags=codegen.HOT_CFLAGS)
    assert default is not None and small is not None and default.library != small.library
    X = np.random.default_rng(6).uniform(model.lower, model.upper, (200, model.nq))
    np.testing.assert_allclose(small.many(X), default.many(X), rtol=0, atol=1e-12)


def test_threads_share_a_kernel(compiled_checker, reference, model):
    """Threads certifying through one checker (the studio's) get the answers of one thread."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(12)
    paths = [np.clip(_home(model) + rng.normal(0.0, 0.6, (int(rng.integers(2, 7)), model.nq)),
                     model.lower, model.upper) for _ in range(48)]
    alone = [reference.segments_clearance(Q) for Q in paths]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(compiled_checker.segments_clearance, paths))
    for got, want in zip(together, alone):
        _assert_same(got, want)
