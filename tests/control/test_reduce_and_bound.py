"""The reduction's kernel: the same numbers as reduce_rows and box_bounds."""

import numpy as np
import pytest

from chester_qp import kernels
from chester_qp.control.reduction import reduce_and_bound


def _reference(A, r, known, Z, q, bounded, lower, upper):
    M, b = np.empty((A.shape[0], Z.shape[1])), np.empty(A.shape[0])
    lo, hi = np.empty(bounded.size), np.empty(bounded.size)
    kernels.reduce_rows(A, r, known, Z, M, b)
    kernels.box_bounds(q, known, bounded, lower, upper, lo, hi)
    return M, b, lo, hi


def _ours(A, r, known, Z, selected, q, bounded, lower, upper):
    M, b = np.full((A.shape[0], Z.shape[1]), 7.0), np.full(A.shape[0], 7.0)
    lo, hi = np.full(bounded.size, 7.0), np.full(bounded.size, 7.0)
    reduce_and_bound(A, r, known, Z, selected, q, bounded, lower, upper, M, b, lo, hi)
    return M, b, lo, hi


@pytest.mark.parametrize("poison", [None, np.nan, np.inf])
def test_a_selecting_z_gives_reduce_rows_numbers_bit_for_bit(poison):
    rng = np.random.default_rng(3)
    nv, free = 6, np.array([0, 2, 3, 5])
    A = rng.normal(size=(5, nv))
    A[rng.random(A.shape) < 0.4] = 0.0
    A[1, 2] = -0.0  # a negative zero reads as +0.0, as the sum gives it
    if poison is not None:
        A[3, 1] = poison  # on a fixed joint: times Z's zeros, NaN over the whole row
    r, q, known = rng.normal(size=5), rng.normal(size=nv), rng.normal(size=nv)
    Z = np.zeros((nv, free.size))
    Z[free, np.arange(free.size)] = 1.0
    bounded, lower, upper = free[:3], -np.ones(3), np.ones(3)
    expected = _reference(A, r, known, Z, q, bounded, lower, upper)
    got = _ours(A, r, known, Z, free.astype(np.int64), q, bounded, lower, upper)
    for e, g in zip(expected, got):
        np.testing.assert_array_equal(g, e)
        assert np.array_equal(np.signbit(g), np.signbit(e))
    if poison is not None:
        assert np.isnan(got[0][3]).all()


def test_a_general_z_is_reduce_rows():
    rng = np.random.default_rng(4)
    A, r, known = rng.normal(size=(4, 5)), rng.normal(size=4), rng.normal(size=5)
    Z, q = rng.normal(size=(5, 3)), rng.normal(size=5)
    bounded, lower, upper = np.array([1, 4]), -np.ones(2), np.ones(2)
    expected = _reference(A, r, known, Z, q, bounded, lower, upper)
    got = _ours(A, r, known, Z, np.zeros(0, dtype=np.int64), q, bounded, lower, upper)
    for e, g in zip(expected, got):
        np.testing.assert_array_equal(g, e)
