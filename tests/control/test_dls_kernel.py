"""The dls step's compiled call, ``report_step``, against the NumPy statement of its
docstring, and its unusual outcomes (non-finite rows, a singular J at γ = 0, a step
that diverges)."""

import numpy as np
import pytest

from chester_qp.control.dls_stepper import (
    DIVERGED,
    NOT_FINITE,
    SINGULAR,
    STEPPED,
    report_step,
    step_parts,
)

NV = 9
ROWS = np.arange(5)  # two tasks: rows 0–1 and 2–4
COLUMNS = np.array([1, 2, 4, 5, 6, 8])  # their chains: 1, 2, 4 and 5, 6, 8
POSTURE_ROWS = np.array([5, 6])  # a posture on joints 2 and 6
POSTURE_AT = np.array([1, 4])  # those joints' places among COLUMNS
# Round-off only: the kernel and NumPy solve the same 5 × 5 system differently.
TOL = 1e-12


def stack_rows(rng):
    """Block-diagonal task rows over the chains, the posture's selection rows."""
    A = np.zeros((7, NV))
    A[0:2, [1, 2, 4]] = rng.normal(size=(2, 3))
    A[2:5, [5, 6, 8]] = rng.normal(size=(3, 3))
    A[5, 2] = A[6, 6] = 1.0
    return A, rng.normal(size=7)


def no_coupling():
    return np.zeros((0, NV)), np.zeros(0), np.zeros(0, dtype=int), np.zeros((0, 0))


def one_coupling():
    """q₀ + q₃ = 0.1, held by joint 3 (no chain moves it)."""
    C = np.zeros((1, NV))
    C[0, [0, 3]] = 1.0
    dependent = np.array([3])
    return C, np.array([0.1]), dependent, np.linalg.pinv(C[:, dependent])


def numpy_step(A, r, gamma2, q, dt, C, value, dependent, C_pinv):
    """The NumPy statement of ``report_step``'s docstring."""
    J = A[ROWS][:, COLUMNS]
    rhs = r[ROWS]
    qdot_s = np.zeros(COLUMNS.size)
    qdot_s[POSTURE_AT] = r[POSTURE_ROWS]
    G = J @ J.T + gamma2 * np.eye(ROWS.size)
    qdot = qdot_s + J.T @ np.linalg.solve(G, rhs - J @ qdot_s)
    q = q.copy()
    q[COLUMNS] += dt * qdot
    if C.shape[0]:
        q[dependent] -= C_pinv @ (C @ q - value)
    return J, rhs, qdot_s, qdot, q


def call(A, r, gamma2, q, dt, coupling):
    return report_step(A, r, ROWS, COLUMNS, POSTURE_ROWS, POSTURE_AT, gamma2, q, dt, *coupling)


@pytest.mark.parametrize("coupling", [no_coupling(), one_coupling()], ids=["free", "coupled"])
@pytest.mark.parametrize("gamma2", [0.0, 0.01])
def test_report_step_is_its_numpy_statement(coupling, gamma2):
    rng = np.random.default_rng(7)
    for _ in range(5):
        A, r = stack_rows(rng)
        q = rng.normal(size=NV)
        expected = numpy_step(A, r, gamma2, q, 0.01, *coupling)
        q_step = q.copy()
        status, out = call(A, r, gamma2, q_step, 0.01, coupling)
        assert status == STEPPED
        got = step_parts(out, ROWS.size, COLUMNS.size)
        for name, mine, theirs in zip(("J", "rhs", "qdot_s", "qdot", "q"), got, expected):
            np.testing.assert_allclose(mine, theirs, atol=TOL, rtol=0, err_msg=name)
        np.testing.assert_array_equal(q_step, got[4])  # q stepped in place, and its copy
        assert not A.any()  # left zeroed for the next evaluation
        if coupling[0].shape[0]:
            assert abs(q_step[0] + q_step[3] - 0.1) <= TOL


def test_report_step_parts_are_views_of_out():
    A, r = stack_rows(np.random.default_rng(1))
    status, out = call(A, r, 0.01, np.zeros(NV), 0.01, no_coupling())
    assert status == STEPPED
    J, rhs, _, qdot, q = step_parts(out, ROWS.size, COLUMNS.size)
    assert J.shape == (ROWS.size, COLUMNS.size) and qdot.shape == (COLUMNS.size,)
    assert q.shape == (NV,) and rhs.shape == (ROWS.size,)
    J[0, 0] = 12.5
    assert out[0] == 12.5


def test_report_step_refuses_rows_whose_squares_overflow():
    A, r = stack_rows(np.random.default_rng(2))
    r[6] = 1e200  # the posture's row: its square overflows
    q = np.zeros(NV)
    status, _ = call(A, r, 0.01, q, 0.01, no_coupling())
    assert status == NOT_FINITE
    assert not q.any() and not A.any()


def test_report_step_at_a_singular_J_without_damping_leaves_q():
    A, r = stack_rows(np.random.default_rng(3))
    A[1] = 0.0  # a task row no chain joint moves: J J^T is singular
    q = np.ones(NV)
    status, _ = call(A, r, 0.0, q, 0.01, no_coupling())
    assert status == SINGULAR
    np.testing.assert_array_equal(q, np.ones(NV))
    status, _ = call(*stack_rows(np.random.default_rng(3)), 0.0, q, 0.01, no_coupling())
    assert status == STEPPED  # the same rows without the zero row step


def test_report_step_tells_a_step_that_diverges():
    A, r = stack_rows(np.random.default_rng(4))
    status, _ = call(A, r, 0.01, np.zeros(NV), np.inf, no_coupling())
    assert status == DIVERGED
