"""The settings a sweep runs: a grid of listed values and random draws of distributions.

A space maps dotted scenario keys (see :mod:`chester_qp.app.scenario.overrides`) to

- a list of values: the grid is the product of every listed key's values;
- a distribution: :class:`Uniform`, :class:`LogUniform` or :class:`Choice` (or the
  tables ``{uniform = [low, high]}``, ``{log_uniform = [low, high]}``,
  ``{choice = [a, b, …]}`` of a space file), drawn ``samples`` times for every point
  of the grid.

Every point gets a seed: the draws of point ``i`` come from
``numpy.random.default_rng(seed_i)`` with ``seed_i`` derived from the sweep's seed and
``i`` (:func:`sample_seed`), so a point's row holds what reproduces its draws alone.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import ScenarioError
from ..scenario.overrides import split_key, toml_value

__all__ = ["Choice", "Distribution", "LogUniform", "Space", "Uniform", "sample_seed"]


def _bound(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise ScenarioError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    return number


@dataclass(frozen=True)
class Uniform:
    """Values drawn uniformly in ``[low, high]``."""

    low: float
    high: float

    def check(self, key: str) -> None:
        """Refuse bounds that are not finite numbers with ``low < high``."""
        low = _bound(self.low, f"space {key}: uniform low")
        high = _bound(self.high, f"space {key}: uniform high")
        if not low < high:
            raise ScenarioError(f"space {key}: uniform needs low < high, got [{low}, {high}]")

    def draw(self, rng: np.random.Generator) -> float:
        """One value."""
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class LogUniform:
    """Values whose logarithm is drawn uniformly: ``exp(U(log low, log high))``."""

    low: float
    high: float

    def check(self, key: str) -> None:
        """Refuse bounds that are not finite numbers with ``0 < low < high``."""
        low = _bound(self.low, f"space {key}: log_uniform low")
        high = _bound(self.high, f"space {key}: log_uniform high")
        if not 0 < low < high:
            raise ScenarioError(
                f"space {key}: log_uniform needs 0 < low < high, got [{low}, {high}]"
            )

    def draw(self, rng: np.random.Generator) -> float:
        """One value."""
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each as likely."""

    values: tuple[Any, ...]

    def __init__(self, values: Sequence[Any]) -> None:
        object.__setattr__(self, "values", tuple(values))

    def check(self, key: str) -> None:
        """Refuse an empty choice."""
        if not self.values:
            raise ScenarioError(f"space {key}: choice needs at least one value")

    def draw(self, rng: np.random.Generator) -> Any:
        """One value."""
        return self.values[int(rng.integers(len(self.values)))]


Distribution = Uniform | LogUniform | Choice

# The tables of a space file that stand for a distribution.
_TABLES = {"uniform": Uniform, "log_uniform": LogUniform, "choice": Choice}


def sample_seed(seed: int, index: int) -> int:
    """The seed of point ``index`` of a sweep seeded ``seed`` (a 63-bit integer)."""
    state = np.random.SeedSequence([int(seed), int(index)]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))


def _distribution(key: str, value: Any) -> Distribution | None:
    """The distribution ``value`` stands for, or None for a list of grid values."""
    if isinstance(value, (Uniform, LogUniform, Choice)):
        value.check(key)
        return value
    if isinstance(value, Mapping):
        if len(value) != 1 or next(iter(value)) not in _TABLES:
            raise ScenarioError(
                f"space {key}: a table stands for a distribution and has one key of "
                f"{', '.join(_TABLES)}; got {dict(value)!r}"
            )
        kind, args = next(iter(value.items()))
        if not isinstance(args, (list, tuple)):
            raise ScenarioError(f"space {key}: {kind} takes a list, got {args!r}")
        if kind == "choice":
            made: Distribution = Choice(args)
        elif len(args) != 2:
            raise ScenarioError(f"space {key}: {kind} takes [low, high], got {args!r}")
        else:
            made = _TABLES[kind](*args)
        made.check(key)
        return made
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) == 0:
            raise ScenarioError(f"space {key}: a grid needs at least one value, got []")
        return None
    raise ScenarioError(
        f"space {key}: give a list of values (a grid) or a distribution (Uniform, "
        f"LogUniform, Choice, or a table {{uniform|log_uniform|choice = [...]}}); got {value!r}"
    )


class Space:
    """The points of a sweep: a grid times random draws.

    Parameters
    ----------
    space
        ``{dotted key: list of values or distribution}``.
    samples
        Draws of the distributions per grid point; required when there is one, and
        1 (the grid alone) when there is none.
    seed
        The seed the points' seeds derive from.

    Raises
    ------
    ScenarioError
        A key that is no dotted path, an empty grid or choice, bounds that are not
        finite with ``low < high`` (``0 < low`` for a log-uniform), an unknown
        distribution table, or ``samples`` missing or not a whole number >= 1.
    """

    def __init__(self, space: Mapping[str, Any], samples: int | None = None, seed: int = 0) -> None:
        if not isinstance(space, Mapping) or not space:
            raise ScenarioError(f"a space maps dotted keys to values; got {space!r}")
        self.grid: dict[str, list[Any]] = {}
        self.distributions: dict[str, Distribution] = {}
        for key, value in space.items():
            split_key(key)
            distribution = _distribution(key, value)
            if distribution is None:
                self.grid[key] = [toml_value(v, f"space {key}") for v in value]
            else:
                self.distributions[key] = distribution
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ScenarioError(f"a sweep's seed must be a whole number, got {seed!r}")
        self.seed = int(seed)
        if self.distributions and samples is None:
            raise ScenarioError(
                f"space {', '.join(self.distributions)}: distributions need samples (the "
                "draws per grid point)"
            )
        samples = 1 if samples is None else samples
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise ScenarioError(f"samples must be a whole number >= 1, got {samples!r}")
        self.samples = int(samples)

    @property
    def keys(self) -> list[str]:
        """The swept keys: the grid's, then the distributions'."""
        return [*self.grid, *self.distributions]

    def __len__(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.samples

    def points(self) -> list[tuple[int, dict[str, Any]]]:
        """Every point as ``(seed, {key: value})``, in a fixed order."""
        points = []
        index = 0
        for values in itertools.product(*self.grid.values()):
            for _ in range(self.samples):
                seed = sample_seed(self.seed, index) if self.distributions else self.seed
                rng = np.random.default_rng(seed)
                drawn = {k: toml_value(d.draw(rng), k) for k, d in self.distributions.items()}
                points.append((seed, {**dict(zip(self.grid, values)), **drawn}))
                index += 1
        return points

    def values_to_check(self) -> dict[str, list[Any]]:
        """Per key, values that stand for what it may take: every grid value and
        choice, a distribution's bounds."""
        values: dict[str, list[Any]] = {k: list(v) for k, v in self.grid.items()}
        for key, d in self.distributions.items():
            values[key] = list(d.values) if isinstance(d, Choice) else [d.low, d.high]
        return values
