"""The condition numbers of a step's records, against NumPy's SVD."""

import numpy as np
import pytest

from chester_qp.control.linalg import condition_numbers, stacked_condition_numbers


def svd_condition(J):
    s = np.linalg.svd(J, compute_uv=False)
    return s[..., 0] / s[..., -1]


@pytest.mark.parametrize("shape", [(1, 3), (2, 5), (3, 3), (3, 4), (6, 12)])
def test_random_matrices_match_the_svd(shape):
    J = np.random.default_rng(sum(shape)).standard_normal((300, *shape))
    # Well-conditioned random matrices: the ratio of singular values to round-off.
    np.testing.assert_allclose(stacked_condition_numbers(J), svd_condition(J), rtol=1e-12)


@pytest.mark.parametrize("kappa", [1e2, 1e4, 1e6, 1e7])
def test_near_singular_matrices_keep_their_relative_accuracy(kappa):
    rng = np.random.default_rng(3)
    U = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    V = np.linalg.qr(rng.standard_normal((5, 5)))[0]
    J = (U * np.array([1.0, 0.3, 1.0 / kappa])) @ V[:3]
    # Plane rotations keep σ_min to about ε κ relative: within 100 ε κ.
    got = condition_numbers([J])[0]
    assert got == pytest.approx(kappa, rel=100 * np.finfo(float).eps * kappa)


def test_rank_loss_and_too_few_columns_are_infinite():
    rng = np.random.default_rng(4)
    J = rng.standard_normal((3, 4))
    J[2] = 2.0 * J[0]  # rank 2
    blocks = [J, np.zeros((3, 4)), rng.standard_normal((3, 2)), np.zeros((0, 3))]
    assert np.all(np.isinf(condition_numbers(blocks)))


def test_mixed_shapes_keep_their_order():
    rng = np.random.default_rng(5)
    blocks = [rng.standard_normal(s) for s in [(3, 4), (2, 2), (3, 4), (1, 3)]]
    expected = [svd_condition(J) for J in blocks]
    np.testing.assert_allclose(condition_numbers(blocks), expected, rtol=1e-12)
