"""QP backends: small problems with known answers, the bound clamping they share, and
every installed backend giving the same strict-priority step as DAQP on the skate's
stack."""

import numpy as np
import pytest
from conftest import SKATE_DAMPING, bent_configuration, set_joints, skate_stack

import chester_qp as cq
from chester_qp.control.controller import Controller
from chester_qp.solvers import DaqpBackend, installed_solvers, make_backend
from chester_qp.solvers.backend import BOUND_LIMIT, finite_bounds

# Third-party noise: qpsolvers converting dense matrices for sparse backends, OSQP's
# notice of a future default, clarabel handing unconstrained problems to SciPy.
pytestmark = [
    pytest.mark.filterwarnings("ignore::qpsolvers.warnings.SparseConversionWarning"),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
    pytest.mark.filterwarnings("ignore:QP is unconstrained:UserWarning"),
]


SOLVERS = installed_solvers()
OTHERS = [s for s in SOLVERS if s != "daqp"]
DT = 0.01

# Agreement with DAQP on the controller step (rad). The brief's bound is 1e-5 for every
# backend; every installed one meets it with its default settings
# (measured: quadprog ~1e-16, clarabel and osqp <= 5e-9, proxqp <= 3e-8).
STEP_TOL = dict.fromkeys(SOLVERS, 1e-5)
# On a small QP with a known answer: the backends' own tolerances (1e-10) and round-off.
SMALL_QP_TOL = 1e-7


@pytest.mark.parametrize("name", ["osqp", "proxqp"])
def test_a_kept_workspace_answers_a_changed_problem(name):
    """The second call updates the first call's workspace: it must solve the new
    problem, not return the old answer (and a new size makes a new workspace)."""
    if name not in SOLVERS:
        pytest.skip(f"{name} is not installed here")
    backend = make_backend(name)
    H, g, C, lower, upper, expected = box_problem()
    np.testing.assert_allclose(backend.solve(H, g, C, lower, upper), expected, atol=SMALL_QP_TOL)
    shifted = backend.solve(2.0 * H, g + 1.0, C, lower - 0.5, upper)
    reference = make_backend("daqp").solve(2.0 * H, g + 1.0, C, lower - 0.5, upper)
    np.testing.assert_allclose(shifted, reference, atol=SMALL_QP_TOL)
    small = backend.solve(np.eye(2), np.array([-3.0, 0.0]), np.eye(2), -np.ones(2), np.ones(2))
    np.testing.assert_allclose(small, [1.0, 0.0], atol=SMALL_QP_TOL)


def box_problem():
    r"""min ½‖y − c‖² s.t. l ≤ y ≤ u, plus y₀ + y₁ ≤ 1: the answer is known by hand."""
    H = np.eye(3)
    c = np.array([2.0, 0.5, -3.0])
    C = np.vstack([np.eye(3), [1.0, 1.0, 0.0]])
    lower = np.array([-1.0, -1.0, -1.0, -np.inf])
    upper = np.array([1.0, 1.0, 1.0, 1.0])
    # y₂ = −1 (its bound); y₀ + y₁ = 1 with y₀ = 1 clipped: the projection of (2, 0.5)
    # onto {y₀ ≤ 1, y₀ + y₁ ≤ 1} is (1, 0).
    expected = np.array([1.0, 0.0, -1.0])
    return H, -c, C, lower, upper, expected


@pytest.mark.parametrize("name", SOLVERS)
def test_every_backend_solves_a_small_constrained_qp(name):
    H, g, C, lower, upper, expected = box_problem()
    y = make_backend(name).solve(H, g, C, lower, upper)
    np.testing.assert_allclose(y, expected, atol=SMALL_QP_TOL, rtol=0)


@pytest.mark.parametrize("name", SOLVERS)
def test_every_backend_solves_an_unconstrained_qp(name):
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5))
    H = A @ A.T + np.eye(5)
    g = rng.normal(size=5)
    y = make_backend(name).solve(H, g, None, None, None)
    np.testing.assert_allclose(y, np.linalg.solve(H, -g), atol=SMALL_QP_TOL, rtol=0)


def test_finite_bounds_clamps_infinite_bounds_and_keeps_the_rest():
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    lower = np.array([-np.inf, -2.0, np.nan])
    upper = np.array([1.0, np.inf, 3.0])
    C_, lo, hi = finite_bounds(2, C, lower, upper)
    assert C_ is C
    np.testing.assert_array_equal(lo, [-BOUND_LIMIT, -2.0, np.nan])
    np.testing.assert_array_equal(hi, [1.0, BOUND_LIMIT, 3.0])
    assert np.isinf(lower[0]) and np.isinf(upper[1])  # the caller's bounds are left as they are
    for none in [(None, None, None), (np.zeros((0, 2)), np.zeros(0), np.zeros(0))]:
        C_, lo, hi = finite_bounds(2, *none)
        assert C_.shape == (0, 2) and lo.shape == hi.shape == (0,)


def test_daqp_reports_an_infeasible_problem_as_no_solution():
    H, g = np.eye(2), np.zeros(2)
    C = np.array([[1.0, 0.0]])
    assert DaqpBackend().solve(H, g, C, np.array([1.0]), np.array([0.0])) is None


# The skate's stack from four configurations: bent legs, the singular start (straight
# legs), and two with joint limits active at the end of the step.
def _cases(robot):
    bent = bent_configuration(robot)
    start = set_joints(robot, np.zeros(robot.nq), {"world_horiz": -3.0, "world_vert": 0.4})
    shoulders = set_joints(
        robot, bent, {"front_right_shoulder": 0.54, "rear_right_shoulder": -0.54}
    )
    foot = set_joints(robot, bent, {"rear_right_foot": -2.58, "front_right_leg": 1.54})
    return {
        "bent": (bent, (0.02, -0.01, -0.03), False),
        "start": (start, (0.02, -0.01, -0.03), False),
        "shoulders at limits": (shoulders, (0.1, 0.0, 0.1), True),
        "foot at limit": (foot, (0.0, 0.1, 0.0), True),
    }


CASES = ["bent", "start", "shoulders at limits", "foot at limit"]


def skate_step(robot, q, offset, solver):
    levels, constraints = skate_stack(robot, q, offset=offset)
    controller = Controller(
        robot, levels, constraints, mode="hqp", solver=solver, damping=SKATE_DAMPING
    )
    return controller.step(q, DT)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("solver", OTHERS)
def test_every_backend_gives_the_daqp_step(robot, case, solver):
    q, offset, limits_active = _cases(robot)[case]
    reference, reference_info = skate_step(robot, q, offset, "daqp")
    assert bool(reference_info.active) == limits_active
    q_next, info = skate_step(robot, q, offset, solver)
    assert info.fallback_solver is None  # the backend itself solved every level
    assert np.max(np.abs(q_next - reference)) <= STEP_TOL[solver]
    # (Active sets are not compared: an interior-point answer ends ~1e-9 inside a bound,
    # which StepInfo.active, with its 1e-9 tolerance, may not count as on it.)


# On 2 s of the skate, the trajectory of every backend against DAQP's (rad). The
# settings are the backends' defaults (tolerances 1e-10); measured over the 200
# steps: quadprog 1e-14, osqp 8e-8, proxqp 2e-7, clarabel 5e-7.
TRAJECTORY_TOL = dict.fromkeys(SOLVERS, 1e-4)


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


@pytest.fixture(scope="module")
def daqp_trajectories(skate):
    return {
        mode: skate.run(duration=2.0, mode=mode, solver="daqp", clearance=False).q
        for mode in ("hqp", "weighted")
    }


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
@pytest.mark.parametrize("solver", OTHERS)
def test_every_backend_skates_the_daqp_trajectory(skate, daqp_trajectories, mode, solver):
    q = skate.run(duration=2.0, mode=mode, solver=solver, clearance=False).q
    assert np.max(np.abs(q - daqp_trajectories[mode])) <= TRAJECTORY_TOL[solver]
