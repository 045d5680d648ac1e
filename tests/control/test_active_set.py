"""The compiled dual active-set QP: against DAQP and quadprog on random problems, its
own KKT conditions checked in NumPy, degenerate and infeasible problems, every failure
it reports, and the cascade asking its backend exactly when it fails."""

import numpy as np
import pytest
import quadprog

from chester_qp.control import active_set
from chester_qp.control.active_set import dense_qp, kkt_holds, solve_dense_qp
from chester_qp.control.hierarchy import Level, solve_cascade
from chester_qp.solvers import DaqpBackend, QPBackend

# Against DAQP and quadprog on well-conditioned problems (H's eigenvalues in
# [1e-3, ~30], values of order 1): DAQP stops at its primal tolerance 1e-10, quadprog
# at round-off; measured <= 3.2e-12 against DAQP on 2000 such problems.
QP_TOL = 1e-9
# The KKT conditions in NumPy, at the scale of the problem's values (order 1).
KKT_TOL = 1e-9


def random_problem(rng, n=None, m=None):
    """A strictly convex QP with a feasible point, two-sided rows, some sides
    infinite and some rows equalities."""
    n = int(rng.integers(1, 13)) if n is None else n
    m = int(rng.integers(0, 2 * n + 4)) if m is None else m
    A = rng.normal(size=(n + 2, n))
    H = A.T @ A + 1e-3 * np.eye(n)
    g = 3.0 * rng.normal(size=n)
    C = rng.normal(size=(m, n))
    Cx = C @ (0.3 * rng.normal(size=n))
    lower, upper = Cx - rng.uniform(0, 1, m), Cx + rng.uniform(0, 1, m)
    lower[rng.random(m) < 0.2] = -np.inf
    upper[rng.random(m) < 0.2] = np.inf
    equal = rng.random(m) < 0.1
    lower[equal] = upper[equal] = Cx[equal]
    return H, g, C, lower, upper


def quadprog_solve(H, g, C, lower, upper):
    """quadprog's minimiser: equalities first, then every finite side as ``≥``."""
    equal = lower == upper
    up, lo = np.isfinite(upper) & ~equal, np.isfinite(lower) & ~equal
    rows = np.vstack([C[equal], -C[up], C[lo]]).reshape(-1, g.size)
    bounds = np.concatenate([lower[equal], -upper[up], lower[lo]])
    if not bounds.size:  # quadprog needs a row
        return -np.linalg.solve(H, g)
    return quadprog.solve_qp(H, -g, rows.T, bounds, int(equal.sum()))[0]


def assert_kkt(H, g, C, lower, upper, u, multipliers):
    """The KKT conditions, in NumPy, independently of kkt_holds."""
    Cu = C @ u
    assert np.all(Cu >= lower - KKT_TOL) and np.all(Cu <= upper + KKT_TOL)
    np.testing.assert_allclose(H @ u + g + C.T @ multipliers, 0.0, rtol=0, atol=KKT_TOL)
    at_upper = multipliers > KKT_TOL
    at_lower = multipliers < -KKT_TOL
    np.testing.assert_allclose(Cu[at_upper], upper[at_upper], rtol=0, atol=KKT_TOL)
    np.testing.assert_allclose(Cu[at_lower], lower[at_lower], rtol=0, atol=KKT_TOL)


def status(H, g, C, lower, upper, max_iterations=0):
    return dense_qp(H, g, C, lower, upper, max_iterations, np.empty(g.size), np.empty(len(C)))


@pytest.mark.parametrize("seed", range(4))
def test_random_problems_against_daqp_and_quadprog(seed):
    rng = np.random.default_rng(900 + seed)
    daqp = DaqpBackend()
    steps = []
    for _ in range(150):
        H, g, C, lower, upper = random_problem(rng)
        solved = solve_dense_qp(H, g, C, lower, upper)
        assert solved is not None  # every one of these is feasible and well conditioned
        u, multipliers = solved
        assert_kkt(H, g, C, lower, upper, u, multipliers)
        np.testing.assert_allclose(u, daqp.solve(H, g, C, lower, upper), rtol=0, atol=QP_TOL)
        np.testing.assert_allclose(u, quadprog_solve(H, g, C, lower, upper), rtol=0, atol=QP_TOL)
        steps.append(status(H, g, C, lower, upper))
    assert max(steps) >= 3  # rows were added, and some dropped or several held


def test_a_duplicated_active_row():
    rng = np.random.default_rng(3)
    H, g, C, lower, upper = random_problem(rng, n=5, m=4)
    u_free = -np.linalg.solve(H, g)
    row = rng.normal(size=5)
    bound = row @ u_free - 1.0  # the free minimiser violates it: it is active
    C = np.vstack([C, row, row])
    lower, upper = np.append(lower, [-np.inf, -np.inf]), np.append(upper, [bound, bound])
    lower[:4], upper[:4] = -np.inf, np.inf
    u, multipliers = solve_dense_qp(H, g, C, lower, upper)
    assert_kkt(H, g, C, lower, upper, u, multipliers)
    assert row @ u == pytest.approx(bound, abs=KKT_TOL)
    np.testing.assert_allclose(u, quadprog_solve(H, g, C, lower, upper), rtol=0, atol=QP_TOL)


def test_a_vertex_with_more_active_rows_than_unknowns():
    # min ½‖u − (2, 2)‖² s.t. u₁ ≤ 1, u₂ ≤ 1, u₁ + u₂ ≤ 2: every row active at (1, 1).
    H, g = np.eye(2), -np.array([2.0, 2.0])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    lower, upper = np.full(3, -np.inf), np.array([1.0, 1.0, 2.0])
    u, multipliers = solve_dense_qp(H, g, C, lower, upper)
    np.testing.assert_allclose(u, [1.0, 1.0], rtol=0, atol=1e-14)
    assert_kkt(H, g, C, lower, upper, u, multipliers)


def test_a_vertex_of_a_box():
    rng = np.random.default_rng(5)
    n = 6
    H = np.diag(rng.uniform(0.5, 2.0, n))
    g = -10.0 * np.sign(rng.normal(size=n))  # pulls every unknown far past its box
    lower, upper = -np.ones(n), np.ones(n)
    u, multipliers = solve_dense_qp(H, g, np.eye(n), lower, upper)
    np.testing.assert_allclose(u, -np.sign(g), rtol=0, atol=1e-14)
    assert_kkt(H, g, np.eye(n), lower, upper, u, multipliers)


def test_equality_rows_hold_with_multipliers_of_either_sign():
    rng = np.random.default_rng(6)
    H, g, C, lower, upper = random_problem(rng, n=6, m=3)
    lower[:] = upper[:] = C @ rng.normal(size=6)
    u, multipliers = solve_dense_qp(H, g, C, lower, upper)
    np.testing.assert_allclose(C @ u, upper, rtol=0, atol=1e-12)
    assert_kkt(H, g, C, lower, upper, u, multipliers)
    np.testing.assert_allclose(u, quadprog_solve(H, g, C, lower, upper), rtol=0, atol=QP_TOL)


def test_an_ill_conditioned_vertex_is_met_to_round_off():
    # A rank-one level with the controller's damping 1e-6 (H of condition ~1e6) whose
    # optimum in a box is a vertex: the refinement puts u on it (without it: 5e-11 off).
    M, b = np.array([[-0.892, -0.001, 0.452]]), np.array([3.108])
    H, g = M.T @ M + 1e-6 * np.eye(3), -M.T @ b
    lower, upper = np.array([-0.364, -0.077, -0.487]), np.array([0.275, 0.136, 0.258])
    u, _ = solve_dense_qp(H, g, np.eye(3), lower, upper)
    np.testing.assert_allclose(u, [-0.364, -0.077, 0.258], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "rows, lower, upper",
    [
        ([[1.0, 0.0], [1.0, 0.0]], [1.0, -np.inf], [np.inf, 0.0]),  # u₁ ≥ 1 and u₁ ≤ 0
        ([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]], [2.0, -np.inf, -np.inf], [np.inf, 0.5, 0.5]),
        ([[1.0, 0.0]], [1.0], [0.0]),  # a row with l > h
        ([[0.0, 0.0]], [1.0], [2.0]),  # a zero row asked to be at least 1
    ],
)
def test_infeasible_problems_are_failures(rows, lower, upper):
    C = np.array(rows)
    lower, upper = np.array(lower), np.array(upper)
    assert status(np.eye(2), np.zeros(2), C, lower, upper) == active_set.INFEASIBLE
    assert solve_dense_qp(np.eye(2), np.zeros(2), C, lower, upper) is None


def test_every_other_failure_is_reported():
    H, g, C = np.eye(2), np.array([-3.0, -3.0]), np.eye(2)
    lower, upper = -np.ones(2), np.ones(2)
    assert status(H, g, C, lower, upper) == 2  # both rows added, no other step
    assert status(H, g, C, lower, upper, max_iterations=1) == active_set.ITERATION_CAP
    assert status(np.diag([1.0, -1.0]), g, C, lower, upper) == active_set.NOT_CONVEX
    assert status(H, np.array([np.nan, 0.0]), C, lower, upper) == active_set.NOT_FINITE
    assert status(H, g, C, np.array([np.nan, -1.0]), upper) == active_set.NOT_FINITE
    assert status(H, g, np.array([[np.inf, 0.0], [0.0, 1.0]]), lower, upper) < 0


def test_the_free_minimiser_is_taken_when_it_meets_every_row():
    rng = np.random.default_rng(8)
    H, g, C, _, _ = random_problem(rng, n=5, m=6)
    u_free = -np.linalg.solve(H, g)
    u, multipliers = solve_dense_qp(H, g, C, C @ u_free - 1.0, C @ u_free + 1.0)
    assert status(H, g, C, C @ u_free - 1.0, C @ u_free + 1.0) == 0
    np.testing.assert_allclose(u, u_free, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(multipliers, 0.0)


def test_kkt_holds_refuses_what_is_not_the_minimiser():
    rng = np.random.default_rng(9)
    H, g, C, lower, upper = random_problem(rng, n=6, m=10)
    u, multipliers = solve_dense_qp(H, g, C, lower, upper)
    assert kkt_holds(H, g, C, lower, upper, u, multipliers)
    active = np.flatnonzero(multipliers)
    assert active.size  # this problem has active rows
    assert not kkt_holds(H, g, C, lower, upper, u + 1e-6, multipliers)  # stationarity
    flipped = multipliers.copy()
    flipped[active[0]] *= -1.0  # the wrong side (and no longer stationary)
    assert not kkt_holds(H, g, C, lower, upper, u, flipped)
    outside = upper.copy()
    outside[active[0]] = C[active[0]] @ u - 1e-6  # u now violates that row
    assert not kkt_holds(H, g, C, np.minimum(lower, outside), outside, u, multipliers)
    nan = multipliers.copy()
    nan[0] = np.nan
    assert not kkt_holds(H, g, C, lower, upper, u, nan)


@pytest.mark.parametrize("damping", [1e-6, 1e-3])
def test_kkt_holds_rows_is_kkt_holds_of_the_level_cost(damping):
    # A level's cost H = (MN)ᵀ MN + εI, g = -(MN)ᵀ r: the check from MN accepts the
    # answer and refuses the same wrong points as kkt_holds with H formed.
    rng = np.random.default_rng(21)
    held = 0
    for MN, r, H, g, C, lower, upper in level_sequence(rng, 3, 9, damping, steps=12):
        u, multipliers = solve_dense_qp(H, g, C, lower, upper)
        args = (C, lower, upper)
        assert active_set.kkt_holds_rows(MN, r, damping, *args, u, multipliers)
        assert kkt_holds(H, g, *args, u, multipliers)
        for wrong in (u + 1e-5, u - 1e-5 * np.sign(u)):
            expected = kkt_holds(H, g, *args, wrong, multipliers)
            assert active_set.kkt_holds_rows(MN, r, damping, *args, wrong, multipliers) == expected
        if np.any(multipliers):
            held += 1
            flipped = -multipliers
            assert not active_set.kkt_holds_rows(MN, r, damping, *args, u, flipped)
        nan = u.copy()
        nan[0] = np.nan
        assert not active_set.kkt_holds_rows(MN, r, damping, *args, nan, multipliers)
    assert held > 5  # most steps hold a bound


class Counting(QPBackend):
    """An exact backend (DAQP inside) that counts its calls."""

    name = "counting"
    exact = True

    def __init__(self) -> None:
        self.calls = 0
        self._daqp = DaqpBackend()

    def solve(self, H, g, C, lower, upper):
        self.calls += 1
        return self._daqp.solve(H, g, C, lower, upper)


def test_the_cascade_asks_its_backend_only_when_the_compiled_solver_fails():
    # One level: y = (3, 3) wanted, the box [-1, 1]²: both bounds active.
    level = Level(np.eye(2), np.array([3.0, 3.0]))
    backend = Counting()
    result = solve_cascade([level], np.eye(2), -np.ones(2), np.ones(2), [backend], [1e-6])
    np.testing.assert_allclose(result.y, [1.0, 1.0], rtol=0, atol=1e-14)
    assert backend.calls == 0
    # An ill-conditioned H (ε = 1e-12 on a rank-one level) fails the compiled solver's
    # KKT check; the backend answers.
    M, b = np.array([[-0.892, -0.001, 0.452]]), np.array([3.108])
    lower, upper = np.array([-0.364, -0.077, -0.487]), np.array([0.275, 0.136, 0.258])
    H, g = M.T @ M + 1e-12 * np.eye(3), -M.T @ b
    assert status(H, g, np.eye(3), lower, upper) < 0
    result = solve_cascade([Level(M, b)], np.eye(3), lower, upper, [backend], [1e-12])
    assert backend.calls == 1
    np.testing.assert_allclose(result.y, [-0.364, -0.077, 0.258], rtol=0, atol=1e-9)


def test_a_backend_that_is_not_exact_is_always_asked():
    class Inexact(Counting):
        exact = False

    backend = Inexact()
    level = Level(np.eye(2), np.array([3.0, 3.0]))
    solve_cascade([level], np.eye(2), -np.ones(2), np.ones(2), [backend], [1e-6])
    assert backend.calls == 1


def test_the_multipliers_may_be_left_out():
    rng = np.random.default_rng(10)
    H, g, C, lower, upper = random_problem(rng, n=6, m=10)
    u, _ = solve_dense_qp(H, g, C, lower, upper)
    alone = np.empty(6)
    assert dense_qp(H, g, C, lower, upper, 0, alone, np.zeros(0)) >= 0
    np.testing.assert_array_equal(alone, u)


def degenerate_problem(rng):
    """A QP whose optimum is likely a point where more rows meet than there are
    unknowns: rows through one point x0 (some duplicated, some equalities), pulled
    past it by g."""
    n = int(rng.integers(2, 8))
    m = int(rng.integers(n, 3 * n + 2))
    A = rng.normal(size=(n + 2, n))
    H = A.T @ A + 1e-3 * np.eye(n)
    C = rng.normal(size=(m, n))
    duplicated = rng.integers(0, m, size=m // 3)
    C[: duplicated.size] = C[duplicated]
    x0 = rng.normal(size=n)
    Cx = C @ x0
    upper = Cx.copy()  # x0 is on every row's upper side
    lower = np.where(rng.random(m) < 0.15, Cx, -np.inf)  # some rows equalities
    g = -H @ (x0 + 10.0 * C.T @ rng.uniform(0, 1, m))  # the free minimiser beyond x0
    return H, g, C, lower, upper


def test_degenerate_problems_are_solved_exactly_or_reported():
    """A success is the QP's minimiser even where rows are dependent at the optimum;
    what it cannot solve it reports (then the backend answers)."""
    rng = np.random.default_rng(11)
    daqp = DaqpBackend()
    solved = compared = crowded = 0
    for _ in range(300):
        H, g, C, lower, upper = degenerate_problem(rng)
        result = solve_dense_qp(H, g, C, lower, upper)
        if result is None:
            continue
        solved += 1
        u, multipliers = result
        crowded += np.sum(np.abs(C @ u - upper) < 1e-9) > g.size
        assert_kkt(H, g, C, lower, upper, u, multipliers)
        # Not quadprog: it refuses dependent equality rows and can cycle on such
        # vertices (a call that never returned).
        reference = daqp.solve(H, g, C, lower, upper)
        if reference is not None:  # else the KKT conditions above are the proof
            compared += 1
            np.testing.assert_allclose(u, reference, rtol=0, atol=QP_TOL)
    # Measured: all 300 solved (by DAQP too), 213 with more rows on their bound than
    # unknowns. A few failures would be allowed (the backend answers them); many would
    # mean the method no longer handles dependent rows.
    assert solved >= 280 and compared >= 280 and crowded >= 150


def box_sequence(rng, n=8, steps=40):
    """A drifting QP with box rows (joint limits, one non-zero each, scaled) and a few
    general rows: the free minimiser walks past some limits and back, step by step,
    as a control loop's QPs do."""
    A = rng.normal(size=(n + 2, n))
    H = A.T @ A + 1e-3 * np.eye(n)
    scale = rng.uniform(0.5, 2.0, n)
    C = np.vstack([np.diag(scale), rng.normal(size=(2, n))])
    lower = np.concatenate([-0.4 * scale, [-2.0, -2.0]])
    upper = np.concatenate([0.4 * scale, [2.0, 2.0]])
    g0, drift = 2.0 * rng.normal(size=n), rng.normal(size=n)
    for t in range(steps):
        yield H, -H @ (g0 * np.sin(0.2 * t) + 0.3 * drift * t / steps), C, lower, upper


@pytest.mark.parametrize("seed", range(3))
def test_a_warm_start_finds_the_cold_start_answer(seed):
    """From the last answer's working set (right, stale, or on the wrong side after a
    jump) the answer is the cold start's to round-off, its own KKT check passed, and
    the kept sides are those of the rows it holds."""
    rng = np.random.default_rng(1200 + seed)
    sides = np.zeros(0)
    held = warm_at_once = 0
    for H, g, C, lower, upper in box_sequence(rng):
        cold = solve_dense_qp(H, g, C, lower, upper)
        assert cold is not None
        if sides.size != len(C):
            sides = np.zeros(len(C))
        guess = sides.copy()
        u, multipliers = np.empty(g.size), np.empty(len(C))
        steps = active_set.warm_dense_qp(H, g, C, lower, upper, 0, u, multipliers, sides)
        assert steps >= 0
        warm_at_once += steps == 0 and np.any(guess != 0) and np.array_equal(guess, sides)
        np.testing.assert_allclose(u, cold[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(multipliers, cold[1], rtol=0, atol=1e-9)
        assert_kkt(H, g, C, lower, upper, u, multipliers)
        active = sides != 0
        held += active.sum()
        np.testing.assert_allclose(
            (C @ u)[active], np.where(sides > 0, upper, lower)[active], rtol=0, atol=1e-9
        )
    assert held > 0 and warm_at_once > 5  # limits were held, and guessed right


def test_a_wrong_guess_is_dropped_and_a_failure_clears_the_guess():
    rng = np.random.default_rng(13)
    H, g, C, lower, upper = random_problem(rng, n=6, m=10)
    cold = solve_dense_qp(H, g, C, lower, upper)
    assert cold is not None
    for guess in (np.ones(10), -np.ones(10), rng.choice([-1.0, 0.0, 1.0], size=10)):
        sides, u = guess.copy(), np.empty(6)
        assert active_set.warm_dense_qp(H, g, C, lower, upper, 0, u, np.zeros(0), sides) >= 0
        np.testing.assert_allclose(u, cold[0], rtol=0, atol=1e-10)
    sides = np.ones(2)
    lower, upper = np.array([1.0, 0.0]), np.array([0.0, 1.0])  # row 0: no point meets it
    failed = active_set.warm_dense_qp(np.eye(2), np.ones(2), np.eye(2), lower, upper, 0,
                                      np.empty(2), np.zeros(0), sides)  # fmt: skip
    assert failed == active_set.INFEASIBLE
    np.testing.assert_array_equal(sides, 0.0)


def level_sequence(rng, rows, dim, damping, steps=40):
    """A priority level's QPs over a motion: ``rows`` task rows ``MN`` over ``dim``
    directions, cost ``(MN)ᵀ MN + ε I`` without a price, and joint limits in the
    freedom (rows of an orthonormal basis, each scaled: ``C N`` for box rows ``C``),
    their bounds some near 0, so that a few hold step after step."""
    N = np.linalg.qr(rng.normal(size=(dim + 8, dim)))[0]
    C = rng.uniform(0.5, 2.0, size=(dim + 8, 1)) * N
    upper = rng.uniform(0.002, 0.5, size=dim + 8)
    lower = -rng.uniform(0.002, 0.5, size=dim + 8)
    MN0, MN1 = rng.normal(size=(rows, dim)), 0.1 * rng.normal(size=(rows, dim))
    r0, r1 = rng.normal(size=rows), rng.normal(size=rows)
    for t in range(steps):
        MN = MN0 + MN1 * np.sin(0.1 * t)
        r = r0 + 0.3 * r1 * np.cos(0.15 * t)
        H = MN.T @ MN + damping * np.eye(dim)
        yield MN, r, H, -(MN.T @ r), C, lower, upper


@pytest.mark.parametrize("damping", [1e-6, 1e-3])
@pytest.mark.parametrize(("rows", "dim"), [(2, 31), (6, 29), (3, 5)])
def test_the_row_space_guess_finds_the_cold_start_answer(rows, dim, damping):
    """row_space_qp from the last answer's working set: the cold start's answer, its
    own KKT conditions, and the guess accepted as it stands (status 0, sides
    unchanged) on most steps that held a bound. Both solves carry about cond(H) ulps
    of round-off (cond(H) reaches ~3e7 at ε = 1e-6: measured against a 40-digit
    solve of the same working set, both miss by up to 8e-10 at |u| ~ 0.3), so they
    agree to 4 cond(H) ulps of the answer's size."""
    rng = np.random.default_rng(rows * 100 + dim)
    sides = np.zeros(0)
    held = at_once = 0
    for MN, r, H, g, C, lower, upper in level_sequence(rng, rows, dim, damping):
        cold = solve_dense_qp(H, g, C, lower, upper)
        assert cold is not None
        if sides.size != len(C):
            sides = np.zeros(len(C))
        guess = sides.copy()
        u, multipliers = np.empty(dim), np.empty(len(C))
        status = active_set.row_space_qp(MN, r, damping, H, g, C, lower, upper, u, multipliers,
                                         sides)  # fmt: skip
        assert status >= 0
        tolerance = 4 * np.linalg.cond(H) * np.finfo(float).eps * max(np.abs(cold[0]).max(), 1.0)
        np.testing.assert_allclose(u, cold[0], rtol=0, atol=tolerance)
        assert_kkt(H, g, C, lower, upper, u, multipliers)
        held += np.any(guess != 0)
        at_once += status == 0 and np.any(guess != 0) and np.array_equal(guess, sides)
    assert held > 10 and at_once > held // 2


def test_a_wrong_row_space_guess_falls_back_to_the_method():
    """A guess that holds rows the answer does not (or at a side no point reaches) is
    refused by the KKT check, and the method then finds the cold start's answer."""
    rng = np.random.default_rng(7)
    MN, r, H, g, C, lower, upper = next(level_sequence(rng, 3, 9, 1e-4))
    cold = solve_dense_qp(H, g, C, lower, upper)
    assert cold is not None
    for guess in (np.ones(len(C)), -np.ones(len(C)), rng.choice([-1.0, 0.0, 1.0], len(C))):
        sides, u = guess.copy(), np.empty(9)
        assert active_set.row_space_qp(MN, r, 1e-4, H, g, C, lower, upper, u, np.zeros(0),
                                       sides) >= 0  # fmt: skip
        np.testing.assert_allclose(u, cold[0], rtol=0, atol=1e-10)
        assert not np.array_equal(sides, guess)
    infinite = np.full(len(C), np.inf)
    sides, u = np.ones(len(C)), np.empty(9)
    assert active_set.row_space_qp(MN, r, 1e-4, H, g, C, -infinite, infinite, u, np.zeros(0),
                                   sides) == 0  # fmt: skip
    np.testing.assert_allclose(u, np.linalg.solve(H, -g), rtol=0, atol=1e-10)
    np.testing.assert_array_equal(sides, 0.0)
