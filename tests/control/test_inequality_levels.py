"""Inequality rows inside the strict cascade and the weighted QP, on plain matrices:
against a lexicographic reference written plainly (each level one QP with explicit
slack variables, solved by another backend through qpsolvers, the levels above fixed
by their achieved values), and the strict-priority guarantees."""

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chester_qp.control.hierarchy import (
    Level,
    bound_violation,
    solve_cascade,
    solve_weighted_rows,
)
from chester_qp.solvers import DaqpBackend, make_backend

pytestmark = [
    pytest.mark.filterwarnings("ignore::qpsolvers.warnings.SparseConversionWarning"),
    pytest.mark.filterwarnings("ignore:QP is unconstrained:UserWarning"),
    # Clarabel's first attempt at an ill-conditioned level may end "almost solved"; the
    # backend then asks it once more (see test_every_backend_...).
    pytest.mark.filterwarnings("ignore:Clarabel.rs terminated with status:UserWarning"),
]

VALUE_TOL = 1e-6  # the levels' optimal values, cascade against reference
# ε of the cascade: a Hessian of condition 1/ε that DAQP solves (at ε = 0 only the
# 1e-12 regularisation is left, and DAQP may fail); its bias on a level's value is
# ~ε‖y‖², far below VALUE_TOL.
DAMPING = 1e-9
KEEP_TOL = 1e-9  # a kept bound, at DAQP's primal tolerance (1e-10) and round-off


def level_value(level, y):
    """½‖M y − b‖² + ½‖violation‖²: what a level minimises."""
    misfit = level.M @ y - level.b
    value = 0.5 * misfit @ misfit
    if level.G is not None and level.G.shape[0]:
        v = bound_violation(level.G @ y, level.lo, level.hi)
        value += 0.5 * v @ v
    return value


def reference(levels, C, lower, upper):
    """Each level a QP over (y, w) with clarabel: min ½‖M y − b‖² + ½‖w‖² subject to
    the hard rows, lo − w ≤ G y ≤ hi + w, and every level above fixed: its rows'
    values M_j y = M_j y_j and its bounds widened by the violation v_j it accepted."""
    n = C.shape[1]
    fixed_A, fixed_b = [], []
    kept_G, kept_lo, kept_hi = [C], [lower], [upper]
    values = []
    for level in levels:
        m = 0 if level.G is None else level.G.shape[0]
        P = np.zeros((n + m, n + m))
        P[:n, :n] = level.M.T @ level.M
        P[n:, n:] = np.eye(m)
        q = np.concatenate([-level.M.T @ level.b, np.zeros(m)])
        rows, bounds = [], []
        for G, lo, hi in zip(kept_G, kept_lo, kept_hi):  # G y ≤ hi, −G y ≤ −lo
            rows += [np.hstack([G, np.zeros((G.shape[0], m))])] * 2
            rows[-1] = -rows[-1]
            bounds += [hi, -lo]
        if m:
            slack = np.eye(m)
            rows += [np.hstack([level.G, -slack]), np.hstack([-level.G, -slack])]
            bounds += [level.hi, -level.lo]
        Gq, hq = np.vstack(rows), np.concatenate(bounds)
        finite = np.isfinite(hq)
        A = (
            np.hstack([np.vstack(fixed_A), np.zeros((len(fixed_b) and sum(map(len, fixed_b)), m))])
            if fixed_A
            else None
        )
        b = np.concatenate(fixed_b) if fixed_b else None
        z = qpsolvers.solve_qp(
            P,
            q,
            Gq[finite],
            hq[finite],
            A,
            b,
            solver="clarabel",
            tol_gap_abs=1e-10,
            tol_gap_rel=1e-10,
            tol_feas=1e-10,
        )
        assert z is not None
        y = z[:n]
        values.append(level_value(level, y))
        fixed_A.append(level.M)
        fixed_b.append(level.M @ y)
        if m:
            v = bound_violation(level.G @ y, level.lo, level.hi)
            kept_G.append(level.G)
            kept_lo.append(level.lo - v)
            kept_hi.append(level.hi + v)
    return np.array(values)


@st.composite
def problems(draw):
    """A few levels of equality and inequality rows over a box, some bounds
    unreachable; equality rows fewer than unknowns (their values then fix a subspace)."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(3, 7))
    count = draw(st.integers(1, 3))
    budget = n - 1
    levels = []
    for _ in range(count):
        eq = draw(st.integers(0, min(2, budget)))
        budget -= eq
        ineq = draw(st.integers(0 if eq else 1, 3))
        M = rng.normal(size=(eq, n))
        b = rng.normal(size=eq) * 2.0
        G = rng.normal(size=(ineq, n))
        centre = rng.normal(size=ineq) * 3.0  # often beyond the box: violations
        width = rng.uniform(0.0, 1.0, size=ineq)
        lo, hi = centre - width, centre + width
        one_sided = rng.uniform(size=ineq) < 0.5
        hi[one_sided] = np.inf
        levels.append(Level(M, b, G, lo, hi))
    C = np.vstack([np.eye(n), rng.normal(size=(2, n))])
    lower = np.concatenate([-np.ones(n), -np.full(2, 1.5)])
    upper = np.concatenate([np.ones(n), np.full(2, 1.5)])
    return levels, C, lower, upper


# The profile's budget when it is larger than CI's (HYPOTHESIS_PROFILE=thorough: 3000
# examples for each backend, a few minutes each), else these.
_PROFILE_EXAMPLES = settings.default.max_examples
DAQP_EXAMPLES = max(60, _PROFILE_EXAMPLES) if _PROFILE_EXAMPLES > 100 else 60
OTHER_EXAMPLES = _PROFILE_EXAMPLES if _PROFILE_EXAMPLES > 100 else 15
# The iterative backends hold the hard rows to their tolerance (1e-10 on scaled
# residuals): measured up to 7.2e-9 (OSQP) over 1000 of these problems.
ITERATIVE_KEEP_TOL = 1e-8


@settings(max_examples=DAQP_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_cascade_matches_plain_lexicographic_reference(problem):
    levels, C, lower, upper = problem
    result = solve_cascade(levels, C, lower, upper, [DaqpBackend()], np.full(len(levels), DAMPING))
    # A level left no freedom by the vertex the level above ended on may be called
    # infeasible by DAQP (it then keeps u = 0, which is then the only choice): the
    # values below say whether the cascade's answer is the lexicographic optimum.
    got = np.array([level_value(level, result.y) for level in levels])
    want = reference(levels, C, lower, upper)
    np.testing.assert_allclose(got, want, atol=VALUE_TOL, rtol=VALUE_TOL)
    assert np.all(C @ result.y >= lower - KEEP_TOL) and np.all(C @ result.y <= upper + KEEP_TOL)


@pytest.mark.parametrize("solver", ["osqp", "proxqp", "quadprog", "clarabel"])
@settings(max_examples=OTHER_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=problems())
def test_every_backend_matches_plain_lexicographic_reference(solver, problem):
    # Their levels' QPs are as ill-conditioned as DAQP's (curvature ε = 1e-9 along the
    # directions a level's rows miss): a backend that fails one asks it once more,
    # 100 times looser, and the values still agree to VALUE_TOL.
    levels, C, lower, upper = problem
    per_level = [[make_backend(solver)] for _ in levels]
    eps = np.full(len(levels), DAMPING)
    result = solve_cascade(levels, C, lower, upper, per_level[0], eps, level_backends=per_level)
    got = np.array([level_value(level, result.y) for level in levels])
    want = reference(levels, C, lower, upper)
    np.testing.assert_allclose(got, want, atol=VALUE_TOL, rtol=VALUE_TOL)
    tol = KEEP_TOL if solver == "quadprog" else ITERATIVE_KEEP_TOL
    assert np.all(C @ result.y >= lower - tol) and np.all(C @ result.y <= upper + tol)


def _two_levels(lo0, weight_low=10.0):
    """Level 0 bounds g·y ≥ lo0 in a box |y| ≤ 1; level 1 wants y far the other way."""
    g = np.array([[1.0, 1.0, 0.0]])
    top = Level(np.zeros((0, 3)), np.zeros(0), g, np.array([lo0]), np.array([np.inf]))
    low = Level(weight_low * np.eye(3), -weight_low * np.array([5.0, 5.0, 5.0]))
    return [top, low], np.eye(3), -np.ones(3), np.ones(3)


def test_a_met_bound_stays_met_whatever_the_level_below_wants():
    # g·y ≥ −0.5 holds at level 0's answer (y = 0); level 1 pulls y to −5 (g·y = −10).
    levels, C, lower, upper = _two_levels(-0.5)
    for damping in (1e-9, 1e-6):
        result = solve_cascade(levels, C, lower, upper, [DaqpBackend()], np.full(2, damping))
        g = levels[0].G
        assert (g @ result.y)[0] >= -0.5 - KEEP_TOL
        # The level below got what was left: the bound holds with equality, z at −1.
        assert (g @ result.y)[0] == pytest.approx(-0.5, abs=1e-8)
        assert result.y[2] == pytest.approx(-1.0, abs=1e-8)
        assert result.violations()[0][0] <= KEEP_TOL


def test_an_accepted_violation_does_not_grow():
    # g·y ≤ 2 in the box: the bound 3 is missed by 1 at best (by 1 + ~ε with the
    # damping's bias), and the level below, pulling the other way, cannot add to it.
    levels, C, lower, upper = _two_levels(3.0)
    for damping in (1e-9, 1e-6):
        eps = np.full(2, damping)
        alone = solve_cascade(levels[:1], C, lower, upper, [DaqpBackend()], eps[:1])
        both = solve_cascade(levels, C, lower, upper, [DaqpBackend()], eps)
        v_alone = alone.violations()[0][0]
        assert v_alone == pytest.approx(1.0, abs=1e-5)
        assert both.violations()[0][0] <= v_alone + KEEP_TOL
        assert both.violations()[0][0] == pytest.approx(v_alone, abs=KEEP_TOL)


def test_a_lower_bound_below_a_higher_equality_does_not_move_it():
    # Level 0 fixes y0 = 0.8; level 1 bounds y0 ≤ 0 and y1 ≥ 0.5: the first cannot be
    # had (violation 0.8 accepted), the second is.
    top = Level(np.array([[1.0, 0.0, 0.0]]), np.array([0.8]))
    G = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    low = Level(np.zeros((0, 3)), np.zeros(0), G, np.array([-np.inf, 0.5]), np.array([0.0, np.inf]))
    result = solve_cascade([top, low], None, None, None, [DaqpBackend()], np.zeros(2))
    assert result.y[0] == pytest.approx(0.8, abs=1e-9)
    assert result.violations()[1] == pytest.approx([0.8, 0.0], abs=1e-8)


def test_weighted_penalises_violation_at_the_level_weight():
    # One unknown: level 0 wants y = 1 (weight 1), level 1 bounds y ≤ 0 (weight w):
    # min ½(y − 1)² + ½ w² s², y ≤ s → y = 1/(1 + w²).
    M, b = np.array([[1.0]]), np.array([1.0])
    for w in (0.1, 1.0, 3.0):
        result = solve_weighted_rows(
            M,
            b,
            np.array([1.0]),
            [slice(0, 1), slice(1, 1)],
            None,
            None,
            None,
            [DaqpBackend()],
            0.0,
            (
                np.array([[1.0]]),
                np.array([-np.inf]),
                np.array([0.0]),
                np.array([w]),
                [slice(0, 0), slice(0, 1)],
            ),
        )
        assert result.y[0] == pytest.approx(1.0 / (1.0 + w * w), abs=1e-9)
        assert result.violations()[1][0] == pytest.approx(result.y[0], abs=1e-12)


BACKENDS = ["daqp", "osqp", "proxqp", "quadprog", "clarabel"]


@pytest.mark.parametrize("solver", BACKENDS)
def test_cascade_matches_the_reference_on_a_problem_daqp_failed(solver):
    # Found by the randomized test above. Level 1's optimum is a vertex of the hard and
    # kept rows, and its Hessian has curvature ε = 1e-9 along the direction level 1's
    # rows miss: DAQP's dual active set called this feasible QP infeasible (at every
    # primal tolerance) and the level kept u = 0 (11.88 against the optimum 10.50);
    # its proximal mode, asked when it fails, solves it.
    inf = np.inf
    levels = [
        Level(
            M=np.zeros((0, 3)),
            b=np.zeros(0),
            G=np.array(
                [[-1.19099706, -2.22272383, -0.63823926], [-0.01020284, 0.33525852, -1.21041907]]
            ),
            lo=np.array([-1.36407255, 0.68998258]),
            hi=np.array([0.43627511, inf]),
        ),
        Level(
            M=np.array(
                [[0.02380965, -0.59810743, -0.26287181], [-2.22679538, -1.07093455, -0.05420584]]
            ),
            b=np.array([3.68384939, 3.1311849]),
            G=np.array(
                [[-0.05432881, 0.99464183, -0.42194421], [-1.6295212, 0.34982489, 0.24516677]]
            ),
            lo=np.array([-1.28285751, -1.3235141]),
            hi=np.array([inf, inf]),
        ),
    ]
    C = np.vstack(
        [np.eye(3), [[0.57918539, -0.74471881, 2.53274775], [0.46238946, -0.23186693, 1.87271174]]]
    )
    lower = np.array([-1.0, -1.0, -1.0, -1.5, -1.5])
    per_level = [[make_backend(solver)] for _ in levels]
    result = solve_cascade(
        levels, C, lower, -lower, per_level[0], np.full(2, DAMPING), level_backends=per_level
    )
    assert result.unsolved == []
    got = np.array([level_value(level, result.y) for level in levels])
    np.testing.assert_allclose(
        got, reference(levels, C, lower, -lower), atol=VALUE_TOL, rtol=VALUE_TOL
    )
