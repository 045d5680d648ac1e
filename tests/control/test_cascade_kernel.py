"""The cascade's compiled call: where it stops and what it leaves for the backend."""

import numpy as np

from chester_qp.control.active_set import solve_dense_qp
from chester_qp.control.cascade_kernel import cascade_levels, cascade_stop, cascade_stop_size
from chester_qp.kernels import box_columns

EPS = 1e-6
NO_BOX = np.zeros(0, dtype=np.int64)  # the call finds C's box columns itself


def test_the_call_stops_at_a_level_left_to_its_backend_and_leaves_its_qp():
    # Level 0 (2 rows over 4 unknowns) meets its bounds; level 1 (4 rows), whose
    # backend is not exact, wants more than the bound on y₃ allows: the call stops
    # there with level 1's QP in its freedom y = y₀ + N u, N the null space of level
    # 0's rows. (With an exact backend the call solves it: see the next test.)
    rng = np.random.default_rng(0)
    M0, b0 = rng.normal(size=(2, 4)), rng.normal(size=2) * 0.01
    M1, b1 = np.eye(4), np.array([0.0, 0.0, 0.0, 5.0])
    C, lower, upper = np.eye(4), -np.ones(4), np.ones(4)
    M, b = np.vstack([M0, M1]), np.concatenate([b0, b1])
    starts = np.array([0, 2, 6])
    y, state = np.zeros(4), np.array([-1, 0])
    N_store, P_store = np.empty(16), np.empty(16)
    freedom = np.full(2, -1)
    stop = np.empty(cascade_stop_size(4, 4, 4))
    damping, sigma0 = np.array([EPS, EPS]), np.sqrt([EPS, EPS])
    k = cascade_levels(
        M, b, starts, 0, y, state, N_store, P_store, C, lower, upper, damping, sigma0, 1e-9,
        np.array([True, False]), freedom, stop, np.zeros((2, 4)), NO_BOX,
    )  # fmt: skip
    assert k == 1
    assert freedom.tolist() == [4, 2]
    # Level 0's step: the damped least-norm solution, y₀ = M0ᵀ (M0 M0ᵀ + εI)⁻¹ b0.
    y0 = M0.T @ np.linalg.solve(M0 @ M0.T + EPS * np.eye(2), b0)
    np.testing.assert_allclose(y, y0, rtol=0, atol=1e-12)
    assert state[0] == 2 and state[1] == 0  # two null directions, no price
    N = N_store[:8].reshape(4, 2)
    np.testing.assert_allclose(M0 @ N, 0.0, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(2), atol=1e-12)
    H, g, CN, lo, hi, MN, G = cascade_stop(stop, 2, 4, 4)
    np.testing.assert_allclose(MN, M1 @ N, atol=1e-12)
    np.testing.assert_allclose(G, MN.T @ MN, atol=1e-12)
    np.testing.assert_allclose(H, MN.T @ MN + EPS * np.eye(2), atol=1e-12)
    np.testing.assert_allclose(g, -MN.T @ (b1 - M1 @ y0), atol=1e-12)
    np.testing.assert_allclose(CN, C @ N, atol=1e-12)
    np.testing.assert_allclose(lo, np.minimum(lower - C @ y0, 0.0), atol=1e-12)
    np.testing.assert_allclose(hi, np.maximum(upper - C @ y0, 0.0), atol=1e-12)
    # The unconstrained minimiser breaks a bound: an exact level solves the QP by the
    # active-set method inside the call, to the QP's minimiser (a bound active).
    u = np.linalg.solve(H, -g)
    assert np.any(CN @ u > hi + 1e-9)
    y_exact = np.zeros(4)
    k = cascade_levels(
        M, b, starts, 0, y_exact, np.array([-1, 0]), N_store, P_store, C, lower, upper,
        damping, sigma0, 1e-9, np.array([True, True]), freedom, stop,
        np.zeros((2, 4)), NO_BOX,
    )  # fmt: skip
    assert k == 2
    solved = solve_dense_qp(H, g, CN, lo, hi)
    assert solved is not None
    np.testing.assert_allclose(y_exact, y0 + N @ solved[0], rtol=0, atol=1e-10)
    assert np.max(C @ y_exact - upper) > -1e-9  # on the bound of y₃


def test_a_level_marked_inexact_always_stops_the_call():
    M, b = np.eye(3), np.ones(3)
    stop = np.empty(cascade_stop_size(3, 0, 3))
    k = cascade_levels(
        M, b, np.array([0, 3]), 0, np.zeros(3), np.array([-1, 0]), np.empty(9), np.empty(9),
        np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.array([EPS]), np.array([1e-3]), 1e-9,
        np.array([False]), np.full(1, -1), stop, np.zeros((1, 0)), NO_BOX,
    )  # fmt: skip
    assert k == 0
    H, g, *_ = cascade_stop(stop, 3, 0, 3)
    np.testing.assert_allclose(H, (1 + EPS) * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(g, -np.ones(3), atol=1e-15)


def test_a_level_that_held_bounds_starts_from_them_with_the_cold_answer():
    # Level 1 (2 rows over the 6 directions level 0 leaves) pushes two joints past
    # their limits. Called again with the working sets of that first call, the call
    # tries level 1's held bounds first, in its row space: the same answer as from a
    # cold start (to 1e-12: H's condition is ~1e7 and u ~ 0.1, so both solves carry
    # a few 1e-13 of round-off), the same bounds held.
    rng = np.random.default_rng(4)
    ny = 8
    M0, b0 = rng.normal(size=(2, ny)), 0.01 * rng.normal(size=2)
    M1, b1 = rng.normal(size=(2, ny)), np.array([3.0, -2.0])
    M2, b2 = np.eye(ny), np.zeros(ny)
    M, b = np.vstack([M0, M1, M2]), np.concatenate([b0, b1, b2])
    C, lower, upper = np.eye(ny), -0.1 * np.ones(ny), 0.1 * np.ones(ny)
    starts = np.array([0, 2, 4, 4 + ny])
    damping, sigma0 = np.full(3, EPS), np.full(3, 1e-3)

    def call(working, box=NO_BOX):
        y, freedom = np.zeros(ny), np.full(3, -1)
        k = cascade_levels(
            M, b, starts, 0, y, np.array([-1, 0]), np.empty(ny * ny), np.empty(ny * ny),
            C, lower, upper, damping, sigma0, 1e-9, np.ones(3, dtype=bool), freedom,
            np.empty(cascade_stop_size(ny, ny, ny)), working, box,
        )  # fmt: skip
        assert k == 3
        assert freedom.tolist() == [8, 6, 4]
        return y

    working = np.zeros((3, ny))
    cold = call(working)
    assert np.count_nonzero(working[1]) >= 2  # level 1 holds bounds
    held = working.copy()
    warm = call(working)
    np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(working, held)
    assert np.all(C @ warm <= upper + 1e-12) and np.all(C @ warm >= lower - 1e-12)
    # C's box columns given (a caller whose C never changes finds them once): the
    # same answer to the bit as the call finding them itself.
    given = call(held.copy(), box_columns(C))
    np.testing.assert_array_equal(given, warm)
