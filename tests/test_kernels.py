"""Every compiled kernel against the NumPy statement in its docstring, on random
inputs. Tolerances are a few ulps of the values' scale (1e-12 on values of order 1):
the kernels sum in a different order than NumPy's BLAS."""

import numpy as np
import pytest

from chester_qp import kernels

TOL = 1e-12


@pytest.fixture
def gen() -> np.random.Generator:
    return np.random.default_rng(7)


def test_reduce_rows(gen):
    A, r = gen.normal(size=(7, 9)), gen.normal(size=7)
    known, Z = gen.normal(size=9), gen.normal(size=(9, 4))
    M, b = np.empty((7, 4)), np.empty(7)
    kernels.reduce_rows(A, r, known, Z, M, b)
    np.testing.assert_allclose(M, A @ Z, rtol=0, atol=TOL)
    np.testing.assert_allclose(b, r - A @ known, rtol=0, atol=TOL)


def test_normal_equations(gen):
    M, b, w = gen.normal(size=(7, 4)), gen.normal(size=7), gen.uniform(0.01, 1, 7)
    H, g = np.empty((4, 4)), np.empty(4)
    kernels.normal_equations(M, b, w, 1e-3, H, g)
    W2 = np.diag(w**2)
    np.testing.assert_allclose(H, M.T @ W2 @ M + 1e-3 * np.eye(4), rtol=0, atol=TOL)
    np.testing.assert_allclose(g, -M.T @ W2 @ b, rtol=0, atol=TOL)


def test_normal_equations_of_sparse_rows(gen):
    # Rows with a few non-zeros (a posture's one, a foot's few) take the gathered
    # path, rows more than half full the whole-row sweep; a NaN reaches H.
    M = gen.normal(size=(9, 8)) * (gen.random((9, 8)) < 0.3)
    M[0] = gen.normal(size=8)  # one full row
    b, w = gen.normal(size=9), gen.uniform(0.01, 1, 9)
    H, g = np.full((8, 8), np.nan), np.full(8, np.nan)
    kernels.normal_equations(M, b, w, 1e-3, H, g)
    W2 = np.diag(w**2)
    np.testing.assert_allclose(H, M.T @ W2 @ M + 1e-3 * np.eye(8), rtol=0, atol=TOL)
    np.testing.assert_allclose(g, -M.T @ W2 @ b, rtol=0, atol=TOL)
    M[3, 2] = np.nan
    kernels.normal_equations(M, b, w, 1e-3, H, g)
    assert np.isnan(H[2, 2]) and np.isnan(g[2])


@pytest.mark.parametrize("shape", [(6, 4), (40, 20)])
def test_level_cost_by_loops_and_by_blas(gen, shape):
    # (6, 4): loops over the non-zeros; (40, 20), full: BLAS (kernels._gram_upper).
    MN, r = gen.normal(size=shape), gen.normal(size=shape[0])
    dim = shape[1]
    G, H, g = np.empty((dim, dim)), np.empty((dim, dim)), np.empty(dim)
    kernels.level_cost(MN, r, 0.5, np.zeros((0, 0)), G, H, g)
    np.testing.assert_allclose(G, MN.T @ MN, rtol=0, atol=TOL * shape[0])
    np.testing.assert_allclose(H, MN.T @ MN + 0.5 * np.eye(dim), rtol=0, atol=TOL * shape[0])
    np.testing.assert_allclose(g, -MN.T @ r, rtol=0, atol=TOL * shape[0])
    np.testing.assert_array_equal(G, G.T)


@pytest.mark.parametrize("with_penalty", [False, True])
def test_level_cost(gen, with_penalty):
    MN, r = gen.normal(size=(6, 4)), gen.normal(size=6)
    P = gen.normal(size=(4, 4))
    P = P @ P.T if with_penalty else np.zeros((0, 0))
    G, H, g = np.empty((4, 4)), np.empty((4, 4)), np.empty(4)
    kernels.level_cost(MN, r, 0.5, P, G, H, g)
    np.testing.assert_allclose(G, MN.T @ MN, rtol=0, atol=TOL)
    expected = MN.T @ MN + 0.5 * np.eye(4) + (P if with_penalty else 0.0)
    np.testing.assert_allclose(H, expected, rtol=0, atol=TOL)
    np.testing.assert_allclose(g, -MN.T @ r, rtol=0, atol=TOL)


@pytest.mark.parametrize("with_penalty", [False, True])
@pytest.mark.parametrize("shape", [(6, 4), (2, 30), (40, 20)])
def test_level_cost_without_g_is_the_same_to_the_bit(gen, shape, with_penalty):
    # G of shape (0, 0): H and g only, formed from the same sums (the loops' path, the
    # non-zeros' path and BLAS's), so equal to the bit to those formed with G.
    rows, dim = shape
    MN, r = gen.normal(size=shape), gen.normal(size=rows)
    MN[:, ::3] = 0.0  # zero entries, skipped by the sums
    P = gen.normal(size=(dim, dim))
    P = P @ P.T if with_penalty else np.zeros((0, 0))
    G, H, g = np.empty((dim, dim)), np.empty((dim, dim)), np.empty(dim)
    kernels.level_cost(MN, r, 0.5, P, G, H, g)
    H_alone, g_alone = np.empty((dim, dim)), np.empty(dim)
    kernels.level_cost(MN, r, 0.5, P, np.zeros((0, 0)), H_alone, g_alone)
    np.testing.assert_array_equal(H_alone, H)
    np.testing.assert_array_equal(g_alone, g)


def _cholesky_entry_by_entry(G, shift):
    """The factor one entry at a time, each sum in the order of k: what
    kernels._cholesky's four-at-a-time rows must reproduce to the bit."""
    n = G.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = G[i, j] - (shift if i == j else 0.0)
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    return L


@pytest.mark.parametrize("n", [1, 3, 4, 5, 8, 9, 13, 31])
def test_cholesky_rows_four_at_a_time_are_the_plain_factor(gen, n):
    # Sizes below, at and past the blocks of four, with a remainder of 0 to 3.
    A = gen.normal(size=(n + 2, n))
    G = A.T @ A
    L = np.empty((n, n))
    assert kernels._cholesky(G, 0.01, L)
    plain = _cholesky_entry_by_entry(G, 0.01)
    np.testing.assert_array_equal(np.tril(L), plain)
    np.testing.assert_array_equal(np.triu(L), plain.T)
    expected = np.linalg.cholesky(G - 0.01 * np.eye(n))
    np.testing.assert_allclose(np.tril(L), expected, rtol=0, atol=TOL * np.abs(expected).max())
    # Not positive definite past the blocks: the last diagonal fails.
    G[n - 1, n - 1] = -1.0
    assert not kernels._cholesky(G, 0.0, L)


def test_cholesky_after_shift(gen):
    V = np.linalg.qr(gen.normal(size=(5, 5)))[0]
    G = V @ np.diag([0.1, 0.5, 1.0, 2.0, 3.0]) @ V.T
    before, L = G.copy(), np.empty((5, 5))
    assert kernels._cholesky(G, 0.09, L)
    np.testing.assert_allclose(np.tril(L) @ np.tril(L).T, G - 0.09 * np.eye(5), atol=TOL)
    assert not kernels._cholesky(G, 0.11, L)
    assert not kernels._cholesky(np.full((2, 2), np.nan), 0.0, np.empty((2, 2)))
    np.testing.assert_array_equal(G, before)


def test_box_bounds(gen):
    q, known = gen.normal(size=6), gen.normal(size=6)
    bounded = np.array([0, 2, 5])
    lower, upper = -gen.uniform(1, 2, 3), gen.uniform(1, 2, 3)
    lo, hi = np.empty(3), np.empty(3)
    kernels.box_bounds(q, known, bounded, lower, upper, lo, hi)
    start = q[bounded] + known[bounded]
    np.testing.assert_allclose(lo, lower - start, rtol=0, atol=TOL)
    np.testing.assert_allclose(hi, upper - start, rtol=0, atol=TOL)


def test_clamp_bounds_keeps_nan():
    lo, hi = np.empty(3), np.empty(3)
    kernels.clamp_bounds(
        np.array([-np.inf, -1.0, np.nan]), np.array([np.inf, 1.0, 2.0]), 1e30, lo, hi
    )
    np.testing.assert_array_equal(lo[:2], [-1e30, -1.0])
    np.testing.assert_array_equal(hi, [1e30, 1.0, 2.0])
    assert np.isnan(lo[2])


def test_all_within():
    q = np.array([0.0, 1.0, 2.0])
    index = np.array([0, 2])
    assert kernels.all_within(q, index, np.array([-1.0, 1.0]), np.array([1.0, 2.0]))
    assert not kernels.all_within(q, index, np.array([-1.0, 2.5]), np.array([1.0, 3.0]))
    q[2] = np.nan
    assert not kernels.all_within(q, index, np.array([-1.0, -np.inf]), np.array([1.0, np.inf]))


def test_prescribe():
    q = np.array([0.5, 1.0, 2.0, 3.0])
    dq = np.zeros(4)
    index = np.array([3, 1])
    values = np.array([2.0, 1.5])
    assert kernels.prescribe(q, index, values, np.array([0.0, 0.0]), np.array([4.0, 2.0]), dq)
    np.testing.assert_array_equal(dq, [0.0, 0.5, 0.0, -1.0])
    assert not kernels.prescribe(q, index, values, np.array([0.0, 0.0]), np.array([4.0, 1.0]), dq)


def test_coupled_change(gen):
    n = 6
    C = np.zeros((1, n))
    C[0, [1, 3, 4]] = 1.0  # joint 1 is fixed (its change known), 3 and 4 free
    free = np.array([0, 2, 3, 4, 5])
    q, dq_fixed = gen.normal(size=n), np.zeros(n)
    dq_fixed[1] = 0.2
    value = np.array([0.3])
    C_pinv = np.linalg.pinv(C[:, free])
    known = np.empty(n)
    kernels.coupled_change(q, dq_fixed, C, value, C_pinv, free, known)
    assert known[1] == 0.2
    np.testing.assert_allclose(C @ (q + known), value, rtol=0, atol=TOL)
    np.testing.assert_allclose(known[free], C_pinv @ (value - C @ (q + dq_fixed)), rtol=0, atol=TOL)


def test_finish_step(gen):
    q, known = gen.normal(size=5), gen.normal(size=5)
    Z, y = gen.normal(size=(5, 3)), gen.normal(size=3)
    locked, clip = np.array([0]), np.array([2, 3])
    lower, upper = np.array([-0.1, -10.0]), np.array([0.1, 10.0])
    dq, q_next = np.empty(5), np.empty(5)
    assert kernels.finish_step(q, known, Z, y, locked, clip, lower, upper, dq, q_next)
    np.testing.assert_allclose(dq, known + Z @ y, rtol=0, atol=TOL)
    expected = q + known + Z @ y
    expected[0] = q[0]
    expected[clip] = np.clip(expected[clip], lower, upper)
    np.testing.assert_allclose(q_next, expected, rtol=0, atol=TOL)
    assert q_next[0] == q[0]
    # It answers whether q⁺ is finite (its squares' sum, as squares_finite): a NaN or a
    # value beyond 1e154 in an unclipped coordinate is not.
    for bad in (np.nan, 1e155):
        far = y.copy()
        far[0] = bad
        assert not kernels.finish_step(q, known, Z, far, locked, clip, lower, upper, dq, q_next)


def test_restore_and_clip_answers_whether_the_result_is_finite(gen):
    q = gen.normal(size=4)
    q_next = q + 0.5
    assert kernels.restore_and_clip(q, q_next, np.array([1]), np.array([2]), np.array([-0.1]),
                                    np.array([0.1]))  # fmt: skip
    assert q_next[1] == q[1] and q_next[2] == min(max(q[2] + 0.5, -0.1), 0.1)
    q_next[3] = np.inf
    assert not kernels.restore_and_clip(q, q_next, np.zeros(0, dtype=int), np.array([2]),
                                        np.array([-0.1]), np.array([0.1]))  # fmt: skip


@pytest.mark.parametrize("gamma", [0.1, 1e-3])
def test_damped_pseudoinverse_step(gen, gamma):
    J, rhs, qdot_s = gen.normal(size=(3, 5)), gen.normal(size=3), gen.normal(size=5)
    qdot = np.empty(5)
    assert kernels.damped_pseudoinverse_step(J, rhs, qdot_s, gamma**2, qdot)
    J_plus = J.T @ np.linalg.inv(J @ J.T + gamma**2 * np.eye(3))
    expected = J_plus @ rhs + (np.eye(5) - J_plus @ J) @ qdot_s
    np.testing.assert_allclose(qdot, expected, rtol=0, atol=1e-10)


def test_damped_pseudoinverse_step_reports_a_singular_undamped_gram():
    J = np.array([[1.0, 0.0], [2.0, 0.0]])  # rank 1: JJᵀ is singular
    qdot = np.empty(2)
    assert not kernels.damped_pseudoinverse_step(J, np.ones(2), np.zeros(2), 0.0, qdot)


@pytest.mark.parametrize("bounded", [True, False])
def test_restrict_level(gen, bounded):
    M, b = gen.normal(size=(5, 8)), gen.normal(size=5)
    N = np.linalg.qr(gen.normal(size=(8, 3)))[0]
    y = gen.normal(size=8) * 0.1
    C = gen.normal(size=(4, 8)) if bounded else np.zeros((0, 8))
    lower, upper = -np.ones(C.shape[0]), np.ones(C.shape[0])
    MN, r = np.empty((5, 3)), np.empty(5)
    CN, lo, hi = np.empty((C.shape[0], 3)), np.empty(C.shape[0]), np.empty(C.shape[0])
    kernels.restrict_level(M, b, N, y, C, lower, upper, MN, r, CN, lo, hi)
    np.testing.assert_allclose(MN, M @ N, rtol=0, atol=TOL)
    np.testing.assert_allclose(r, b - M @ y, rtol=0, atol=TOL)
    if bounded:
        np.testing.assert_allclose(CN, C @ N, rtol=0, atol=TOL)
        np.testing.assert_allclose(lo, np.minimum(lower - C @ y, 0), rtol=0, atol=TOL)
        np.testing.assert_allclose(hi, np.maximum(upper - C @ y, 0), rtol=0, atol=TOL)


def test_joint_limit_rows_are_gathered_as_the_dense_sums_give_them(gen):
    # Rows of C with one non-zero (joint limits, one with a negative scale), a row
    # with two and a row of zeros: box_columns finds the first kind only, and the
    # gathered restriction equals the summed one (box = -1 everywhere) bit for bit
    # (assert_array_equal takes -0.0 for 0.0: the sign of an exact zero may differ).
    n, dim = 9, 4
    C = np.zeros((6, n))
    C[0, 2], C[1, 0], C[2, 8], C[3, 5] = 1.0, -1.0, 2.5, -0.5
    C[4, [1, 3]] = gen.normal(size=2)
    box = kernels.box_columns(C)
    np.testing.assert_array_equal(box, [2, 0, 8, 5, -1, -1])
    M, b = gen.normal(size=(3, n)), gen.normal(size=3)
    N, y = np.linalg.qr(gen.normal(size=(n, dim)))[0], 0.1 * gen.normal(size=n)
    lower, upper = -np.ones(6), np.ones(6)
    gathered = [np.empty((3, dim)), np.empty(3), np.empty((6, dim)), np.empty(6), np.empty(6)]
    summed = [np.empty_like(a) for a in gathered]
    kernels.restrict_boxed_level(M, b, N, y, C, box, lower, upper, *gathered)
    kernels.restrict_boxed_level(M, b, N, y, C, np.full(6, -1), lower, upper, *summed)
    for got, expected in zip(gathered, summed):
        np.testing.assert_array_equal(got, expected)
    columns = [2, 0, 8, 5]
    scale = C[range(4), columns]
    np.testing.assert_array_equal(gathered[2][:4], scale[:, None] * N[columns])
    restricted = [np.empty_like(a) for a in gathered]
    kernels.restrict_level(M, b, N, y, C, lower, upper, *restricted)
    for got, expected in zip(restricted, gathered):
        np.testing.assert_array_equal(got, expected)


def _hand_down_by_numpy(G, sigma0, tolerance, N, P):
    """The hand-down of the docstring, written with NumPy's eigensolver."""
    sigma2, V = np.linalg.eigh(G)
    top = max(sigma2[-1], 0.0)
    floor = max(sigma0, max(tolerance, 1e-8) * np.sqrt(top))
    weak = sigma2 <= floor**2
    W, s2 = V[:, weak], sigma2[weak].copy()
    s2[s2 <= 1e-13 * top] = 0.0
    gap = sigma0**2 - s2
    price = np.where(gap > 1e-12 * sigma0**2, s2 / np.where(gap > 0, gap, 1.0), 0.0)
    kept = W.T @ P @ W if P.size else np.zeros((W.shape[1],) * 2)
    return (W if N.size == 0 else N @ W), kept + np.diag(price)


@pytest.mark.parametrize("with_basis", [False, True])
def test_hand_down_keeps_the_weak_directions_and_prices_them(gen, with_basis):
    # σ² of 0 (null), 1e-6 (weak: below σ0² = 1e-4), 5e-5 (weak), 1, 2 (strong).
    V = np.linalg.qr(gen.normal(size=(5, 5)))[0]
    G = V @ np.diag([0.0, 1e-6, 5e-5, 1.0, 2.0]) @ V.T
    N = np.linalg.qr(gen.normal(size=(7, 5)))[0] if with_basis else np.zeros((0, 0))
    P = np.eye(5) * 0.3 if with_basis else np.zeros((0, 0))
    new_N, new_P = kernels.hand_down(G, 3, 1e-2, 1e-9, N, P)
    ref_N, ref_P = _hand_down_by_numpy(G, 1e-2, 1e-9, N, P)
    assert new_N.shape == ref_N.shape == ((7 if with_basis else 5), 3)
    # Eigenvectors are defined up to sign: compare what does not depend on it.
    np.testing.assert_allclose(new_N @ new_N.T, ref_N @ ref_N.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(new_N @ new_P @ new_N.T, ref_N @ ref_P @ ref_N.T, atol=1e-10)
    assert np.sort(np.diag(new_P) - (0.3 if with_basis else 0.0)) == pytest.approx(
        [0.0, 1e-6 / (1e-4 - 1e-6), 5e-5 / (1e-4 - 5e-5)], rel=1e-6, abs=1e-9
    )


def test_hand_down_without_weak_directions_leaves_no_freedom(gen):
    V = np.linalg.qr(gen.normal(size=(4, 4)))[0]
    G = V @ np.diag([0.5, 1.0, 2.0, 3.0]) @ V.T
    N, P = kernels.hand_down(G, 6, 1e-2, 1e-9, np.zeros((0, 0)), np.zeros((0, 0)))
    assert N.shape == (4, 0) and P.shape == (0, 0)


@pytest.mark.parametrize("rank_deficient", [False, True])
@pytest.mark.parametrize("m, n", [(4, 9), (10, 17)])  # 10 rows: columns four at a time
def test_householder_basis_spans_the_rows_and_their_complement(gen, rank_deficient, m, n):
    B = gen.normal(size=(m, n))
    if rank_deficient:
        B[2] = 0.0  # a zero column of Bᵀ: no reflection
        B[3] = B[0] - B[1]
    R, Q = np.empty((m, m)), np.empty((n, n))
    kernels._householder_basis(B, R, Q)
    np.testing.assert_allclose(Q.T @ Q, np.eye(n), rtol=0, atol=1e-14)
    np.testing.assert_allclose(Q[:, :m] @ R, B.T, rtol=0, atol=1e-14 * np.sqrt(m))
    np.testing.assert_allclose(B @ Q[:, m:], 0.0, rtol=0, atol=1e-14 * np.sqrt(m))
    assert np.all(np.tril(R, -1) == 0.0)


def _price_in_y(N: np.ndarray, P: np.ndarray) -> np.ndarray:
    """A hand-down's price over y, N P Nᵀ (zero for a penalty of shape (0, 0))."""
    return np.zeros((N.shape[0], N.shape[0])) if P.shape == (0, 0) else N @ P @ N.T


@pytest.mark.parametrize("with_basis", [False, True])
@pytest.mark.parametrize("case", ["generic", "weak", "rank_deficient", "tiny"])
def test_hand_down_rows_equals_the_full_hand_down(gen, with_basis, case):
    # The rows-space hand-down against the eigensolve of G: the same freedom (its
    # projector N Nᵀ) and the same price (N P Nᵀ), whatever basis either picks.
    rows, dim = 5, 12
    U = np.linalg.qr(gen.normal(size=(rows, rows)))[0]
    V = np.linalg.qr(gen.normal(size=(dim, rows)))[0]
    sigma = {
        "generic": [0.5, 1.0, 2.0, 3.0, 4.0],
        "weak": [1e-3, 5e-3, 0.02, 1.0, 2.0],  # two weak (σ < σ0 = 1e-2), priced
        "rank_deficient": [0.0, 0.0, 0.3, 1.0, 2.0],
        "tiny": [1e-4, 2e-4, 3e-4, 4e-4, 5e-4],  # every row weak
    }[case]
    MN = U @ np.diag(sigma) @ V.T
    N = np.linalg.qr(gen.normal(size=(dim + 3, dim)))[0] if with_basis else np.zeros((0, 0))
    P = np.diag(gen.uniform(0.0, 1.0, dim)) if with_basis else np.zeros((0, 0))
    full_N, full_P = kernels.hand_down(MN.T @ MN, rows, 1e-2, 1e-9, N, P)
    new_N, new_P = kernels.hand_down_rows(MN, 1e-2, 1e-9, N, P)
    assert new_N.shape == full_N.shape and new_P.shape == full_P.shape
    np.testing.assert_allclose(new_N.T @ new_N, np.eye(new_N.shape[1]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_N @ new_N.T, full_N @ full_N.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        _price_in_y(new_N, new_P), _price_in_y(full_N, full_P), rtol=0, atol=1e-10
    )
    # No price at all (only null directions handed down, nothing priced above) is
    # "no penalty", shape (0, 0), which the levels below skip.
    assert (new_P.shape == (0, 0)) == (case in ("generic", "rank_deficient") and not with_basis)
    # The prices themselves, where the spectrum is known: σ²/(σ0² - σ²) per weak σ.
    if case == "weak":
        W = (N @ V if with_basis else V)[:, :2]  # the weak directions, in y
        above = N @ P @ N.T if with_basis else np.zeros((dim, dim))  # the price before
        kept = W.T @ (_price_in_y(new_N, new_P) - above) @ W
        price = [s * s / (1e-4 - s * s) for s in sigma[:2]]
        np.testing.assert_allclose(np.diag(kept), price, rtol=1e-8, atol=0)


@pytest.mark.parametrize("weak", [False, True])
def test_a_top_level_with_zero_columns_hands_them_down_as_they_are(gen, weak):
    # Two "feet" of 3 rows each on a shared base (columns 0-2) and a limb of their own
    # (3-4 and 5-6), over 12 unknowns: columns 7-11 are exactly zero. The hand-down
    # factors the 7 used columns only: the same freedom and price as the eigensolve
    # of G (to 1e-10: both orthonormal to round-off), the unused unknowns handed down
    # as unit vectors after the used columns' directions.
    rows, dim = 6, 12
    MN = np.zeros((rows, dim))
    MN[:3, [0, 1, 2, 3, 4]] = gen.normal(size=(3, 5))
    MN[3:, [0, 1, 2, 5, 6]] = gen.normal(size=(3, 5))
    if weak:  # one row nearly dependent on the others: a weak, priced direction
        MN[2] = MN[0] + MN[1] + 1e-3 * MN[2]
    full_N, full_P = kernels.hand_down(MN.T @ MN, rows, 1e-2, 1e-9, np.zeros((0, 0)),
                                       np.zeros((0, 0)))  # fmt: skip
    new_N, new_P = kernels.hand_down_rows(MN, 1e-2, 1e-9, np.zeros((0, 0)), np.zeros((0, 0)))
    assert new_N.shape == full_N.shape and new_P.shape == full_P.shape
    assert (new_P.shape == (0, 0)) == (not weak)
    np.testing.assert_allclose(new_N.T @ new_N, np.eye(new_N.shape[1]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_N @ new_N.T, full_N @ full_N.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        _price_in_y(new_N, new_P), _price_in_y(full_N, full_P), rtol=0, atol=1e-10
    )
    unused = new_N[:, -5:]
    np.testing.assert_array_equal(unused, np.eye(dim)[:, 7:])
    np.testing.assert_array_equal(new_N[7:, :-5], 0.0)


@pytest.mark.parametrize("bounded", [False, True])
def test_free_minimiser_solves_and_checks_the_bounds(gen, bounded):
    A = gen.normal(size=(6, 6))
    H, g = A @ A.T + 0.1 * np.eye(6), gen.normal(size=6)
    expected = -np.linalg.solve(H, g)
    C = gen.normal(size=(4, 6)) if bounded else np.zeros((0, 6))
    Cu = C @ expected
    u = np.empty(6)
    # Bounds just around C u: met; then one row's upper bound just below it: not met.
    assert kernels.free_minimiser(H, g, C, Cu - 1e-9, Cu + 1e-9, u)
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-12)
    if bounded:
        upper = Cu + 1e-9
        upper[2] = Cu[2] - 1e-9
        assert not kernels.free_minimiser(H, g, C, Cu - 1e-9, upper, u)
        assert kernels.free_minimiser(H, g, C, np.full(4, -np.inf), np.full(4, np.inf), u)
        assert not kernels.free_minimiser(H, g, C, np.full(4, np.nan), np.full(4, np.inf), u)
    not_definite = H - 10.0 * np.abs(np.linalg.eigvalsh(H)).max() * np.eye(6)
    assert not kernels.free_minimiser(not_definite, g, C, Cu - 1, Cu + 1, u)
    assert not kernels.free_minimiser(H, np.full(6, np.nan), C, Cu - 1, Cu + 1, u)


def test_squares_finite():
    assert kernels.squares_finite(np.array([1.0, -2.0, 1e150]))
    for bad in (np.nan, np.inf, 1e160):
        assert not kernels.squares_finite(np.array([1.0, bad]))
    assert kernels.squares_finite(np.zeros(0))


def test_rows_squares_finite_is_squares_finite_of_every_row(gen):
    table = gen.normal(size=(50, 4))
    assert kernels.rows_squares_finite(table)
    assert kernels.rows_squares_finite(np.zeros((0, 3)))
    for bad in (np.nan, np.inf, 1e160):
        broken = table.copy()
        broken[37, 2] = bad  # one entry of one row
        assert not kernels.rows_squares_finite(broken)
        assert [kernels.squares_finite(row) for row in broken].count(False) == 1


@pytest.mark.parametrize("rows", [1, 4, 8])
def test_row_space_minimiser_is_the_free_minimiser(gen, rows):
    # u = (MN)ᵀ (MN (MN)ᵀ + εI)⁻¹ r against the dim × dim solve of the same cost, and
    # the same verdict on the bounds (one row that it meets, one that it breaks).
    dim = 9
    MN, r, eps = gen.normal(size=(rows, dim)), gen.normal(size=rows), 1e-3
    H = MN.T @ MN + eps * np.eye(dim)
    expected = np.linalg.solve(H, MN.T @ r)
    C = gen.normal(size=(2, dim))
    Cu = C @ expected
    lower, upper = Cu - 1.0, Cu + 1.0
    u = np.empty(dim)
    assert kernels.row_space_minimiser(MN, r, eps, C, lower, upper, u)
    np.testing.assert_allclose(u, expected, rtol=1e-10, atol=1e-12)
    upper[1] = Cu[1] - 1e-6  # the minimiser now breaks row 1's upper bound
    assert not kernels.row_space_minimiser(MN, r, eps, C, lower, upper, u)
    bad = MN.copy()
    bad[0, 0] = np.nan
    assert not kernels.row_space_minimiser(bad, r, eps, C[:0], lower[:0], upper[:0], u)


def test_the_row_space_skips_zero_columns_to_the_bit(gen):
    # Columns that are zero in every row add only zeros to K's sums: the minimiser is
    # the same, bit for bit, as that of the rows without those columns (and 0 there).
    rows, used = 5, [0, 2, 3, 7, 8, 10, 11]
    compact = gen.normal(size=(rows, len(used)))
    MN = np.zeros((rows, 12))
    MN[:, used] = compact
    r, eps, none = gen.normal(size=rows), 1e-6, np.zeros((0, 12))
    u, u_compact = np.empty(12), np.empty(len(used))
    assert kernels.row_space_minimiser(MN, r, eps, none, np.zeros(0), np.zeros(0), u)
    assert kernels.row_space_minimiser(compact, r, eps, none[:, :7], np.zeros(0), np.zeros(0),
                                       u_compact)  # fmt: skip
    np.testing.assert_array_equal(u[used], u_compact)
    np.testing.assert_array_equal(np.delete(u, used), 0.0)


def test_meets_rows_checks_every_row_and_refuses_nan(gen):
    C, u = gen.normal(size=(3, 4)), gen.normal(size=4)
    Cu = C @ u
    assert kernels.meets_rows(C, Cu - 1e-9, Cu + 1e-9, u)
    assert kernels.meets_rows(C[:0], np.zeros(0), np.zeros(0), u)  # no rows: met
    upper = Cu + 1e-9
    upper[2] = Cu[2] - 1e-6  # the last row broken
    assert not kernels.meets_rows(C, Cu - 1e-9, upper, u)
    u_nan = u.copy()
    u_nan[1] = np.nan
    assert not kernels.meets_rows(C, np.full(3, -np.inf), np.full(3, np.inf), u_nan)
