"""The weighted QP in one compiled call (weighted_kernel.py) and the class that solves
a stack's weighted QP through it, step after step (hierarchy.CompiledWeighted), against
solve_weighted_rows, the same kernels called one after the other."""

import numpy as np
import pytest

from chester_qp.control.active_set import WorkingSet
from chester_qp.control.hierarchy import CompiledWeighted, solve_weighted_rows
from chester_qp.errors import SolverError
from chester_qp.solvers import DaqpBackend, QPBackend

DAMPING = 1e-6
SLICES = [slice(0, 3), slice(3, 10)]
WEIGHTS = np.repeat([1.0, 0.1], [3, 7])


class Recording(QPBackend):
    """An exact backend that says it was called and returns a fixed point."""

    name = "recording"
    exact = True

    def __init__(self, answer):
        self.answer, self.calls = answer, 0

    def solve(self, H, g, C, lower, upper):
        self.calls += 1
        return self.answer.copy()


class Refusing(QPBackend):
    name = "refusing"
    exact = True

    def solve(self, H, g, C, lower, upper):
        return None


def _drifting(rng, steps=25):
    """A two-level stack under box bounds whose wanted values walk past the bounds and
    back, as a controller's do step after step: ``(M, b, C, lower, upper)``."""
    n = 7
    M0 = rng.normal(size=(3, n))
    b0, b1, drift = rng.normal(size=3) * 0.1, rng.normal(size=n), rng.normal(size=n)
    M = np.vstack([M0, np.eye(n)])
    C, lower, upper = np.eye(n), -0.3 * np.ones(n), 0.3 * np.ones(n)
    for t in range(steps):
        wave = np.sin(0.3 * t)
        b = np.concatenate([b0 * wave, b1 * wave + 0.5 * drift * t / steps])
        yield M, b, C, lower, upper


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_weighted_qp_is_solve_weighted_rows_to_the_bit(seed):
    # The same kernels on the same numbers in the same order, each with its own working
    # set carried from step to step: the same y, bit for bit, and the same record.
    rng = np.random.default_rng(2100 + seed)
    compiled = CompiledWeighted(SLICES, 7, [DaqpBackend()], DAMPING)
    working = WorkingSet()
    active = 0
    for M, b, C, lower, upper in _drifting(rng):
        fast = compiled.solve(M, b, WEIGHTS, C, lower, upper)
        general = solve_weighted_rows(
            M, b, WEIGHTS, SLICES, C, lower, upper, [DaqpBackend()], DAMPING, working=working
        )
        np.testing.assert_array_equal(fast.y, general.y)
        np.testing.assert_array_equal(fast.residuals, general.residuals)
        assert fast.freedom == general.freedom == [7, 7]
        assert fast.fallback_used is general.fallback_used is None
        np.testing.assert_array_equal(compiled.working.sides(7), working.sides(7))
        active += np.sum(working.sides(7) != 0)
    assert active > 10  # bounds were held, step after step


def test_a_qp_the_compiled_method_cannot_solve_goes_to_the_backends():
    # Bounds that no y meets (lower > upper on a row): the compiled method fails, the
    # backends are asked in turn, and the working set starts the next step cold.
    rng = np.random.default_rng(2200)
    M, b, C, lower, upper = next(_drifting(rng))
    lower, upper = lower.copy(), upper.copy()
    lower[2], upper[2] = 0.5, 0.4
    answer = np.full(7, 0.25)
    recording = Recording(answer)
    compiled = CompiledWeighted(SLICES, 7, [Refusing(), recording], DAMPING)
    result = compiled.solve(M, b, WEIGHTS, C, lower, upper)
    assert recording.calls == 1
    np.testing.assert_array_equal(result.y, answer)
    assert result.fallback_used == "recording"
    assert not np.any(compiled.working.sides(7))


def test_a_qp_no_backend_solves_is_a_solver_error_of_level_0():
    rng = np.random.default_rng(2300)
    M, b, C, lower, upper = next(_drifting(rng))
    lower, upper = lower.copy(), upper.copy()
    lower[0], upper[0] = 1.0, -1.0
    compiled = CompiledWeighted(SLICES, 7, [Refusing()], DAMPING)
    with pytest.raises(SolverError, match=r"level 0.*refusing returned nothing"):
        compiled.solve(M, b, WEIGHTS, C, lower, upper)
