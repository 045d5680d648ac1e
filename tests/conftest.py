"""Shared fixtures: one Chester per test session (loading it takes a few ms, but tests
that step controllers reuse it so that MuJoCo scratch data is warmed)."""

import numpy as np
import pytest

import chester_qp as cq


@pytest.fixture(scope="session")
def robot() -> cq.Chester:
    return cq.Chester()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def random_configuration(robot: cq.Robot, rng: np.random.Generator) -> np.ndarray:
    """A configuration drawn uniformly within the limits (world joints within ±2)."""
    lower = np.maximum(robot.lower, -2.0)
    upper = np.minimum(robot.upper, 2.0)
    return rng.uniform(lower, upper)
