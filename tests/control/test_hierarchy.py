"""The strict (cascade) and weighted solvers of hierarchy.py on plain matrices: no robot,
answers derived independently (pseudoinverses, null-space projection, normal equations,
and another QP backend for the constrained cases)."""

import numpy as np
import pytest
import qpsolvers
import scipy.linalg

import chester_qp as cq
from chester_qp.control import hierarchy
from chester_qp.control.active_set import WorkingSet
from chester_qp.control.hierarchy import Level, solve_cascade, solve_weighted_rows
from chester_qp.kernels import box_columns as box_columns_of
from chester_qp.solvers import DaqpBackend, QPBackend, make_backend

# Third-party noise: qpsolvers converting dense matrices for sparse backends, OSQP's
# notice of a future default, clarabel handing unconstrained problems to SciPy.
pytestmark = [
    pytest.mark.filterwarnings("ignore::qpsolvers.warnings.SparseConversionWarning"),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
    pytest.mark.filterwarnings("ignore:QP is unconstrained:UserWarning"),
]


DAMPING = 1e-6  # the controller's default ε
# Against the damped null-space projection (the cascade's own math, computed by hand):
# round-off of QPs whose Hessians have condition ~1/ε, and the 1e-12 the cascade adds
# to every Hessian (amplified along weak directions); measured <= 6.5e-9.
DAMPED_TOL = 1e-8
# Against the undamped lexicographic solution at ε = 1e-10: the bias ε/σ² (< 1e-8 for
# σ >= 0.2) plus the round-off of a QP of condition 1e10 (~1e-16 · 1e10); measured 7e-7.
SMALL_DAMPING = 1e-10
UNDAMPED_TOL = 5e-6
CONSTRAINT_TOL = 1e-9  # the brief's bound on limits; OSQP (eps 1e-10, polished) meets it


def daqp():
    return [DaqpBackend()]


def null_space(matrix):
    return scipy.linalg.null_space(matrix, rcond=1e-10)


def well_conditioned(rng, rows, cols, smallest=0.3):
    """A random matrix whose singular values lie in [smallest, 1]."""
    u, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
    v, _ = np.linalg.qr(rng.normal(size=(cols, cols)))
    k = min(rows, cols)
    s = np.zeros((rows, cols))
    s[np.arange(k), np.arange(k)] = np.linspace(1.0, smallest, k)
    return u @ s @ v.T


def damped_lexicographic(levels, damping):
    """The cascade's math without its QPs: y ← y + N (AᵀA + εI)⁻¹Aᵀ(b − M y) with A = M N,
    then N ← N · null(A)."""
    n = levels[0][0].shape[1]
    y, N = np.zeros(n), np.eye(n)
    for M, b in levels:
        A = M @ N
        y = y + N @ np.linalg.solve(A.T @ A + damping * np.eye(A.shape[1]), A.T @ (b - M @ y))
        N = N @ null_space(A)
    return y


def lexicographic(levels):
    """The undamped lexicographic least-squares solution of minimum norm, by
    null-space projection: y ← y + N (M N)⁺ (b − M y), N ← N · null(M N)."""
    n = levels[0][0].shape[1]
    y, N = np.zeros(n), np.eye(n)
    for M, b in levels:
        MN = M @ N
        y = y + N @ np.linalg.pinv(MN, rcond=1e-10) @ (b - M @ y)
        N = N @ null_space(MN) if MN.size else N
    return y


def cascade(levels, damping, C=None, lower=None, upper=None, backends=None):
    return solve_cascade(
        [Level(M, b) for M, b in levels],
        C,
        lower,
        upper,
        backends or daqp(),
        [damping] * len(levels),
    )


@pytest.mark.parametrize("seed", range(5))
def test_two_levels_equal_the_null_space_projection(seed):
    rng = np.random.default_rng(seed)
    levels = [
        (well_conditioned(rng, 2, 5), rng.normal(size=2)),
        (well_conditioned(rng, 4, 5), rng.normal(size=4)),
    ]
    result = cascade(levels, DAMPING)
    np.testing.assert_allclose(
        result.y, damped_lexicographic(levels, DAMPING), atol=DAMPED_TOL, rtol=0
    )
    assert result.freedom == [5, 3]
    # Level 1 did the best it could in what level 0 left: the gradient of its damped
    # objective along level 0's null space N vanishes, Nᵀ(M1ᵀ(M1 y − b1) + ε y) = 0
    # (level 0's own damped answer lies in the row space of M0, so Nᵀy is level 1's u).
    (M0, _), (M1, b1) = levels
    N = null_space(M0)
    gradient = N.T @ (M1.T @ (M1 @ result.y - b1) + DAMPING * result.y)
    assert np.linalg.norm(gradient) <= DAMPED_TOL


@pytest.mark.parametrize("seed", range(5))
def test_two_levels_tend_to_the_undamped_lexicographic_solution(seed):
    rng = np.random.default_rng(seed)
    levels = [
        (well_conditioned(rng, 2, 5), rng.normal(size=2)),
        (well_conditioned(rng, 4, 5), rng.normal(size=4)),
    ]
    result = cascade(levels, SMALL_DAMPING)
    np.testing.assert_allclose(result.y, lexicographic(levels), atol=UNDAMPED_TOL, rtol=0)
    # Level 0 (2 rows, 5 unknowns) is met: to the damping's bias and round-off.
    assert result.residuals[0] <= UNDAMPED_TOL


@pytest.mark.parametrize("seed", range(5))
def test_three_levels_equal_the_null_space_projection(seed):
    rng = np.random.default_rng(100 + seed)
    levels = [(well_conditioned(rng, r, 7), rng.normal(size=r)) for r in (2, 3, 4)]
    result = cascade(levels, DAMPING)
    np.testing.assert_allclose(
        result.y, damped_lexicographic(levels, DAMPING), atol=DAMPED_TOL, rtol=0
    )
    assert result.freedom == [7, 5, 2]


def test_rank_deficient_level_leaves_its_null_space_to_the_next():
    rng = np.random.default_rng(7)
    base = well_conditioned(rng, 2, 5)
    # Three rows of rank 2, with a wanted value that no y meets (inconsistent rows).
    M0 = np.vstack([base, base[0] + 2.0 * base[1]])
    b0 = np.array([0.3, -0.2, 1.0])
    M1, b1 = well_conditioned(rng, 3, 5), rng.normal(size=3)
    levels = [(M0, b0), (M1, b1)]
    result = cascade(levels, SMALL_DAMPING)
    assert result.freedom == [5, 3]  # 5 − rank 2, not 5 − 3 rows
    np.testing.assert_allclose(result.y, lexicographic(levels), atol=UNDAMPED_TOL, rtol=0)
    # Level 0 keeps its least-squares residual; level 1 (3 rows in 3 dims) is met.
    ls = np.linalg.lstsq(M0, b0, rcond=None)[0]
    assert result.residuals[0] == pytest.approx(np.linalg.norm(M0 @ ls - b0), abs=UNDAMPED_TOL)
    assert np.linalg.norm(M1 @ result.y - b1) <= UNDAMPED_TOL
    # With the controller's damping: the cascade's own math, to round-off.
    np.testing.assert_allclose(
        cascade(levels, DAMPING).y, damped_lexicographic(levels, DAMPING), atol=DAMPED_TOL, rtol=0
    )


def test_a_level_with_no_freedom_left_changes_nothing():
    rng = np.random.default_rng(8)
    M0, b0 = well_conditioned(rng, 4, 4), rng.normal(size=4)
    M1, b1 = well_conditioned(rng, 2, 4), rng.normal(size=2)
    result = cascade([(M0, b0), (M1, b1)], SMALL_DAMPING)
    assert result.freedom == [4, 0]
    # A square level of condition 3.3: the damping's bias is ε · 11 ≈ 1e-9.
    np.testing.assert_allclose(result.y, np.linalg.solve(M0, b0), atol=1e-8, rtol=0)
    assert result.residuals[1] == pytest.approx(np.linalg.norm(M1 @ result.y - b1), abs=1e-12)


def test_directions_the_damping_suppresses_are_left_to_lower_levels():
    """σ below √ε (the default threshold) counts as no rank: that direction stays free."""
    rng = np.random.default_rng(9)
    u, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    v, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    M0 = u @ np.diag([1.0, 1e-4]) @ v[:, :2].T
    result = cascade([(M0, np.ones(2)), (np.eye(4), rng.normal(size=4))], 1e-6)
    assert result.freedom == [4, 3]


# -- inequalities ------------------------------------------------------------------------


def random_constrained_problem(rng, n=6):
    levels = [
        (well_conditioned(rng, 2, n), rng.normal(size=2) * 3),
        (well_conditioned(rng, 3, n), rng.normal(size=3) * 3),
        (np.eye(n), rng.normal(size=n)),
    ]
    # Box bounds on every variable plus two general rows, all containing y = 0 so that
    # the problem is feasible; wanted values far enough that bounds become active.
    C = np.vstack([np.eye(n), rng.normal(size=(2, n))])
    lower = -rng.uniform(0.05, 0.5, n + 2)
    upper = rng.uniform(0.05, 0.5, n + 2)
    return levels, C, lower, upper


def osqp():
    # These problems end levels on vertices of the bounds (degenerate QPs below); the
    # ADMM backend solves them all, where DAQP as configured often reports them
    # infeasible (test_daqp_solves_a_level_left_a_single_feasible_point below).
    return [make_backend("osqp")]


def quadprog_solve(H, g, C, lower, upper, A=None, b=None):
    """An independent backend: min ½yᵀHy + gᵀy s.t. lower ≤ Cy ≤ upper, Ay = b."""
    finite_up, finite_lo = np.isfinite(upper), np.isfinite(lower)
    G = np.vstack([C[finite_up], -C[finite_lo]])
    h = np.concatenate([upper[finite_up], -lower[finite_lo]])
    x = qpsolvers.solve_qp(H, g, G, h, A, b, solver="quadprog")
    assert x is not None
    return x


@pytest.mark.parametrize("seed", range(10))
def test_inequalities_hold_at_every_level(seed):
    rng = np.random.default_rng(200 + seed)
    levels, C, lower, upper = random_constrained_problem(rng)
    active = 0
    for depth in (1, 2, 3):
        result = cascade(levels[:depth], DAMPING, C, lower, upper, osqp())
        Cy = C @ result.y
        assert np.all(Cy >= lower - CONSTRAINT_TOL)
        assert np.all(Cy <= upper + CONSTRAINT_TOL)
        active = max(active, int(np.sum((Cy < lower + 1e-7) | (Cy > upper - 1e-7))))
    assert active > 0  # the bounds did bind


@pytest.mark.parametrize("seed", range(10))
def test_level0_under_inequalities_reaches_its_constrained_optimum(seed):
    rng = np.random.default_rng(300 + seed)
    levels, C, lower, upper = random_constrained_problem(rng)
    (M0, b0), _, _ = levels
    result = cascade(levels, DAMPING, C, lower, upper, osqp())
    n = M0.shape[1]
    y0 = quadprog_solve(M0.T @ M0 + DAMPING * np.eye(n), -M0.T @ b0, C, lower, upper)
    # The optimal value, to OSQP's accuracy (eps 1e-10, polished): lower levels kept it.
    assert np.linalg.norm(M0 @ result.y - b0) == pytest.approx(
        np.linalg.norm(M0 @ y0 - b0), abs=1e-7
    )


@pytest.mark.parametrize("seed", range(10))
def test_level1_under_inequalities_is_best_among_what_level0_allows(seed):
    """Level 1's residual is the least of all feasible points that keep level 0's task
    value (that problem solved by clarabel, an interior-point method)."""
    rng = np.random.default_rng(300 + seed)
    levels, C, lower, upper = random_constrained_problem(rng)
    (M0, _), (M1, b1), _ = levels
    result = cascade(levels[:2], DAMPING, C, lower, upper, osqp())
    n = M0.shape[1]
    G = np.vstack([C, -C])
    h = np.concatenate([upper, -lower]) + 1e-9  # the cascade's point is feasible to 1e-9
    other = qpsolvers.solve_qp(
        M1.T @ M1 + 1e-9 * np.eye(n), -M1.T @ b1, G, h, M0, M0 @ result.y, solver="clarabel"
    )
    assert other is not None
    # Both answers carry their solvers' tolerance (~1e-9) and damping (ε‖u‖ ~ 1e-6).
    assert np.linalg.norm(M1 @ result.y - b1) <= np.linalg.norm(M1 @ other - b1) + 1e-5


@pytest.mark.parametrize("seed", range(5))
def test_lower_levels_never_change_what_a_higher_level_achieved(seed):
    rng = np.random.default_rng(400 + seed)
    levels, C, lower, upper = random_constrained_problem(rng)
    alone = cascade(levels[:1], DAMPING, C, lower, upper, osqp())
    full = cascade(levels, DAMPING, C, lower, upper, osqp())
    M0 = levels[0][0]
    # The task value M0 y is kept (not y itself): up to OSQP's accuracy.
    np.testing.assert_allclose(M0 @ full.y, M0 @ alone.y, atol=1e-8, rtol=0)


def test_inequalities_with_daqp_on_a_non_degenerate_problem():
    """One row on three unknowns, the box binding one of them: DAQP solves every level."""
    M0, b0 = np.array([[1.0, 2.0, 0.5]]), np.array([2.0])
    M1, b1 = np.eye(3), np.array([-1.0, 0.0, 1.0])
    lower, upper = -np.full(3, 0.5), np.full(3, 0.5)
    result = cascade([(M0, b0), (M1, b1)], DAMPING, np.eye(3), lower, upper)
    assert np.all(result.y >= lower - CONSTRAINT_TOL) and np.all(result.y <= upper + CONSTRAINT_TOL)
    reference = cascade([(M0, b0), (M1, b1)], DAMPING, np.eye(3), lower, upper, osqp())
    np.testing.assert_allclose(result.y, reference.y, atol=1e-7, rtol=0)


def test_daqp_solves_a_level_left_a_single_feasible_point():
    # One row that no y in the box meets: level 0 takes the box's best vertex (three
    # bounds active), which leaves level 1 a 2-dimensional null space whose only
    # feasible point is u = 0. clarabel and osqp return that vertex; daqp, quadprog and
    # proxqp may call it infeasible (1 in ~700 of such random problems, depending on
    # the basis of the null space it is given). The cascade then keeps u = 0 for that
    # level, which is the vertex, and reports the level unsolved: either way the
    # answer is the vertex.
    M0, b0 = np.array([[-0.892, -0.001, 0.452]]), np.array([3.108])
    M1, b1 = np.array([[-0.065, -0.714, 0.697]]), np.array([-1.043])
    lower = np.array([-0.364, -0.077, -0.487])
    upper = np.array([0.275, 0.136, 0.258])
    vertex = np.array([-0.364, -0.077, 0.258])
    np.testing.assert_allclose(
        cascade([(M0, b0)], DAMPING, np.eye(3), lower, upper).y, vertex, atol=1e-12, rtol=0
    )
    result = cascade([(M0, b0), (M1, b1)], DAMPING, np.eye(3), lower, upper)
    np.testing.assert_allclose(result.y, vertex, atol=CONSTRAINT_TOL, rtol=0)
    assert result.unsolved in ([], [1])


def test_a_failing_level_zero_is_still_an_error():
    class Nothing(QPBackend):
        name = "nothing"

        def solve(self, H, g, C, lower, upper):
            return None

    with pytest.raises(cq.SolverError, match="level 0"):
        solve_cascade([Level(np.eye(2), np.ones(2))], None, None, None, [Nothing()], [1e-6])


def test_reported_residuals_are_those_of_the_returned_solution():
    """HierarchyResult: "the residual ‖M_k y − b_k‖ of every level" for the returned y."""
    rng = np.random.default_rng(11)
    levels = [(well_conditioned(rng, r, 6), rng.normal(size=r)) for r in (2, 3, 4)]
    result = cascade(levels, DAMPING)
    for k, (M, b) in enumerate(levels):
        assert result.residuals[k] == pytest.approx(np.linalg.norm(M @ result.y - b), abs=1e-12)


def test_reported_residuals_are_final_when_a_level_is_nearly_singular():
    rng = np.random.default_rng(0)
    u, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    v, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    # σ = 1e-4 < √ε = 1e-3: the direction is released to level 1, which uses it.
    M0 = u @ np.diag([1.0, 0.5, 1e-4]) @ v[:3]
    b0 = rng.normal(size=3)
    M1, b1 = rng.normal(size=(5, 5)), rng.normal(size=5)
    result = cascade([(M0, b0), (M1, b1)], 1e-6)
    # Reported 0.11949 but ‖M0 y − b0‖ = 0.12077 at the returned y.
    assert result.residuals[0] == pytest.approx(np.linalg.norm(M0 @ result.y - b0), abs=1e-9)


# -- weighted ----------------------------------------------------------------------------


def weighted(levels, weights, C, lower, upper, damping):
    """solve_weighted_rows on the levels stacked, each row with its level's weight."""
    sizes = [level.b.size for level in levels]
    ends = np.cumsum(sizes)
    return solve_weighted_rows(
        np.concatenate([level.M for level in levels]),
        np.concatenate([level.b for level in levels]),
        np.repeat(np.asarray(weights, dtype=float), sizes),
        [slice(int(e - n), int(e)) for e, n in zip(ends, sizes)],
        C,
        lower,
        upper,
        daqp(),
        damping,
    )


@pytest.mark.parametrize("seed", range(5))
def test_weighted_equals_the_normal_equations(seed):
    rng = np.random.default_rng(500 + seed)
    n = 6
    levels = [Level(rng.normal(size=(r, n)), rng.normal(size=r)) for r in (2, 3, 4)]
    weights = [1.0, 0.3, 1e-2]
    damping = 1e-3
    result = weighted(levels, weights, None, None, None, damping)
    H = sum(w**2 * lv.M.T @ lv.M for lv, w in zip(levels, weights)) + damping * np.eye(n)
    g = sum(w**2 * lv.M.T @ lv.b for lv, w in zip(levels, weights))
    # A 6 × 6 system of condition <= 1e4 (ε = 1e-3 where the weights are small): round-off.
    np.testing.assert_allclose(result.y, np.linalg.solve(H, g), atol=1e-9, rtol=0)
    for k, level in enumerate(levels):
        assert result.residuals[k] == pytest.approx(
            np.linalg.norm(level.M @ result.y - level.b), abs=1e-12
        )


@pytest.mark.parametrize("seed", range(5))
def test_weighted_respects_inequalities_and_matches_quadprog(seed):
    rng = np.random.default_rng(600 + seed)
    levels, C, lower, upper = random_constrained_problem(rng)
    levels = [Level(M, b) for M, b in levels]
    weights = [1.0, 0.1, 0.01]
    result = weighted(levels, weights, C, lower, upper, DAMPING)
    Cy = C @ result.y
    assert np.all(Cy >= lower - CONSTRAINT_TOL) and np.all(Cy <= upper + CONSTRAINT_TOL)
    n = C.shape[1]
    H = sum(w**2 * lv.M.T @ lv.M for lv, w in zip(levels, weights)) + DAMPING * np.eye(n)
    g = -sum(w**2 * lv.M.T @ lv.b for lv, w in zip(levels, weights))
    # One strictly convex QP, two exact active-set solvers: the same point.
    np.testing.assert_allclose(result.y, quadprog_solve(H, g, C, lower, upper), atol=1e-8, rtol=0)


# -- backends failing --------------------------------------------------------------------


class Refusing(QPBackend):
    name = "refusing"

    def solve(self, H, g, C, lower, upper):
        return None


class Raising(QPBackend):
    name = "raising"

    def solve(self, H, g, C, lower, upper):
        raise RuntimeError("out of cheese")


def test_a_failing_backend_falls_back_to_the_next():
    rng = np.random.default_rng(12)
    levels = [(well_conditioned(rng, 2, 4), rng.normal(size=2))]
    result = cascade(levels, DAMPING, backends=[Refusing(), DaqpBackend()])
    assert result.fallback_used == "daqp"
    # daqp's solve against the cascade's own Cholesky solve of the same unconstrained
    # level (daqp is exact: the cascade skips it there): equal to the round-off of a
    # level whose H has the damping's 1e-6 along its null directions (condition ~1e6).
    np.testing.assert_allclose(result.y, cascade(levels, DAMPING).y, rtol=0, atol=1e-9)


def test_every_backend_failing_raises_solver_error_naming_them():
    rng = np.random.default_rng(14)
    levels = [(well_conditioned(rng, 2, 4), rng.normal(size=2))]
    with pytest.raises(cq.SolverError) as info:
        cascade(levels, DAMPING, backends=[Raising(), Refusing()])
    message = str(info.value)
    assert "level 0" in message
    assert "raising raised RuntimeError: out of cheese" in message
    assert "refusing returned nothing" in message
    assert info.value.level == 0 and info.value.solver == "raising"


def test_exactly_null_directions_are_handed_down_at_zero_damping():
    # Level 0 is one row in four unknowns with ε = 0 (so σ₀ = 0): its three null
    # directions must all stay free for level 1, which then gets the projection of its
    # goal onto level 0's solutions: y = b₁ + M₀⁺(b₀ − M₀ b₁). quadprog solves level 0's
    # Hessian (rank 1 plus the 1e-12 regularisation) to 1e-11, DAQP only to about 1e-6;
    # tolerance 1e-9.
    rng = np.random.default_rng(11)
    backend = make_backend("quadprog")
    for _ in range(200):
        M0, b0 = rng.normal(size=(1, 4)), rng.normal(size=1)
        b1 = rng.normal(size=4)
        result = solve_cascade(
            [Level(M0, b0), Level(np.eye(4), b1)], None, None, None, [backend], [0.0, 0.0]
        )
        assert result.freedom == [4, 3]
        expected = b1 + np.linalg.pinv(M0) @ (b0 - M0 @ b1)
        np.testing.assert_allclose(result.y, expected, rtol=0, atol=1e-9)


# -- the compiled cascade ----------------------------------------------------------------


def _loop_and_compiled(levels, C, lower, upper, damping, backends):
    """The same cascade by the level-by-level loop (taken whenever a curvature floor
    list is given, here an empty one per level) and by the compiled call."""
    args = ([Level(M, b) for M, b in levels], C, lower, upper, backends, damping)
    loop = solve_cascade(*args, curvature=[[] for _ in levels])
    compiled = solve_cascade(*args)
    return loop, compiled


@pytest.mark.parametrize("seed", range(12))
def test_the_compiled_cascade_takes_the_loops_steps(seed):
    # Bounds active at some levels (the call stops there for the backend and goes on),
    # weak rows handed down with a price (σ below √ε), levels with more and with fewer
    # rows than freedom, a level left no freedom: the same y to round-off.
    rng = np.random.default_rng(seed)
    n = 7
    weak = well_conditioned(rng, 3, n)
    weak[2] *= 1e-4  # a row below the threshold √1e-6: handed down, priced
    levels = [
        (weak, rng.normal(size=3)),
        (well_conditioned(rng, 2, n), rng.normal(size=2) * 3),
        (well_conditioned(rng, 5, n), rng.normal(size=5)),
        (np.eye(n), rng.normal(size=n)),
    ]
    C = np.vstack([np.eye(n), rng.normal(size=(2, n))]) if seed % 3 else None
    lower = -rng.uniform(0.05, 0.5, n + 2) if C is not None else None
    upper = rng.uniform(0.05, 0.5, n + 2) if C is not None else None
    damping = [1e-6, 1e-4, 1e-6, 1e-3]
    loop, compiled = _loop_and_compiled(levels, C, lower, upper, damping, daqp())
    # The compiled call solves a level with fewer rows than freedom in its row space
    # (the same minimiser by another factorisation): equal to round-off, relative to
    # y (whose weak-row part is large: ~1/σ).
    np.testing.assert_allclose(compiled.y, loop.y, rtol=1e-10, atol=1e-12)
    assert compiled.freedom == loop.freedom
    assert compiled.unsolved == loop.unsolved
    assert compiled.fallback_used == loop.fallback_used
    assert len(compiled.solve_times) == len(levels)
    np.testing.assert_allclose(compiled.residuals, loop.residuals, rtol=1e-10, atol=1e-12)


def test_the_compiled_cascade_calls_a_backend_that_is_not_exact_at_every_level():
    # An inexact first backend is asked every level's QP (the compiled minimiser only
    # stands in for an exact one): its answers are the result.
    calls = []

    class Counting(QPBackend):
        name = "counting"

        def __init__(self):
            self.inner = DaqpBackend()

        def solve(self, H, g, C, lower, upper):
            calls.append(g.size)
            return self.inner.solve(H, g, C, lower, upper)

    rng = np.random.default_rng(3)
    levels = [(well_conditioned(rng, 2, 5), rng.normal(size=2)), (np.eye(5), rng.normal(size=5))]
    loop, compiled = _loop_and_compiled(levels, None, None, None, [1e-6, 1e-6], [Counting()])
    assert calls == [5, 3, 5, 3]  # the loop's two levels, then the compiled call's
    np.testing.assert_allclose(compiled.y, loop.y, rtol=0, atol=1e-12)


def test_a_non_finite_level_in_the_compiled_cascade_names_its_level():
    rng = np.random.default_rng(4)
    bad = well_conditioned(rng, 2, 5)
    levels = [
        Level(np.eye(5)[:2], np.ones(2)),
        Level(bad, np.ones(2)),
        Level(np.eye(5), np.ones(5)),
    ]
    levels[1].M[0, 0] = np.nan
    with pytest.raises(cq.SolverError) as caught:
        solve_cascade(levels, None, None, None, daqp(), [1e-6] * 3)
    assert caught.value.level == 1


# -- starts from the last step's working set ---------------------------------------------


def _drifting(rng, steps=25):
    """A drifting two-level stack under box bounds, its wanted values walking past the
    bounds and back as a controller's do step after step."""
    n = 7
    M0, M1 = well_conditioned(rng, 3, n), np.eye(n)
    b0, b1, drift = rng.normal(size=3) * 0.1, rng.normal(size=n), rng.normal(size=n)
    C, lower, upper = np.eye(n), -0.3 * np.ones(n), 0.3 * np.ones(n)
    for t in range(steps):
        wave = np.sin(0.3 * t)
        yield [(M0, b0 * wave), (M1, b1 * wave + 0.5 * drift * t / steps)], C, lower, upper


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_cascade_kept_from_step_to_step_takes_cold_steps(seed):
    # One CompiledCascade over a sequence of steps (each level starting from its last
    # answer's working set) against the level-by-level loop started cold every step.
    rng = np.random.default_rng(1300 + seed)
    compiled = hierarchy.CompiledCascade([3, 7], 7, [daqp()] * 2, [1e-6] * 2, [1e-3] * 2, 1e-9)
    active = 0
    for levels, C, lower, upper in _drifting(rng):
        warm = compiled.solve_levels([Level(M, b) for M, b in levels], C, lower, upper)
        cold, _ = _loop_and_compiled(levels, C, lower, upper, [1e-6] * 2, daqp())
        np.testing.assert_allclose(warm.y, cold.y, rtol=0, atol=1e-11)
        active += np.sum(np.abs(np.abs(warm.y) - 0.3) < 1e-12)
    assert active > 10  # bounds were held, step after step


def test_a_cascade_of_fixed_rows_finds_their_box_columns_once(rng, monkeypatch):
    # fixed_rows: C is one array whose rows never change, so its box columns are found
    # at its first solve and kept: every step the same to the bit as a cascade that
    # finds them at every call; a new C (another array) gets its own.
    args = ([3, 7], 7, [daqp()] * 2, [1e-6] * 2, [1e-3] * 2, 1e-9)
    kept = hierarchy.CompiledCascade(*args, fixed_rows=True)
    found = hierarchy.CompiledCascade(*args)
    calls = []
    monkeypatch.setattr(hierarchy, "box_columns", lambda C: calls.append(1) or box_columns_of(C))
    for levels, C, lower, upper in _drifting(rng):
        a = kept.solve_levels([Level(M, b) for M, b in levels], C, lower, upper)
        b = found.solve_levels([Level(M, b) for M, b in levels], C, lower, upper)
        np.testing.assert_array_equal(a.y, b.y)
    *_, (levels, C, lower, upper) = _drifting(rng)  # its last step: bounds held
    # Another array, its rows in another order (other box columns) with bounds that
    # differ by row: a kept box read for it would gather the wrong rows.
    order = np.arange(C.shape[0])[::-1]
    lower, upper = -np.linspace(0.01, 0.3, lower.size), np.linspace(0.3, 0.01, upper.size)
    assert len(calls) == 1  # once over the whole drift
    a = kept.solve_levels([Level(M, b) for M, b in levels], C[order], lower, upper)
    b = found.solve_levels([Level(M, b) for M, b in levels], C[order], lower, upper)
    np.testing.assert_array_equal(a.y, b.y)
    assert len(calls) == 2  # and again for the new C


@pytest.mark.parametrize("seed", range(3))
def test_the_weighted_qp_kept_from_step_to_step_takes_cold_steps(seed):
    rng = np.random.default_rng(1400 + seed)
    working = WorkingSet()
    active = 0
    for levels, C, lower, upper in _drifting(rng):
        M = np.vstack([M for M, _ in levels])
        b = np.concatenate([b for _, b in levels])
        weights = np.repeat([1.0, 0.1], [3, 7])
        slices = [slice(0, 3), slice(3, 10)]
        args = (M, b, weights, slices, C, lower, upper, daqp(), 1e-6)
        warm = solve_weighted_rows(*args, working=working)
        cold = solve_weighted_rows(*args)
        np.testing.assert_allclose(warm.y, cold.y, rtol=0, atol=1e-11)
        active += np.sum(working.sides(7) != 0)
    assert active > 10
