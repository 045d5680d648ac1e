"""The exceptions of chester_qp.

Every error the framework raises on purpose derives from :class:`ChesterError`, so a
user can catch them all in one place. Messages name the offending input and, where
there is a fixed set of valid choices, list them.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

import numpy as np

__all__ = [
    "ChesterError",
    "ConcurrentUseError",
    "ConstraintConflictError",
    "InfeasibleStep",
    "InvalidInputError",
    "MissingDependencyError",
    "ScenarioError",
    "SolverError",
    "TaskDefinitionError",
    "UnknownNameError",
]


class ChesterError(Exception):
    """Root of every exception raised by chester_qp."""


class UnknownNameError(ChesterError, KeyError):
    """A joint, frame, solver, mode or other name that does not exist.

    Parameters
    ----------
    kind
        What the name stands for (``"joint"``, ``"frame"``, ``"solver"``, ...).
    name
        The name that was given.
    choices
        The valid names; the closest ones are suggested in the message.
    show_all
        List every valid choice rather than only the close matches (for short lists
        such as modes or solvers).
    """

    def __init__(
        self, kind: str, name: object, choices: Iterable[str], show_all: bool = False
    ) -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        close = difflib.get_close_matches(str(name), self.choices, n=3, cutoff=0.5)
        message = f"unknown {kind} {name!r}"
        if show_all:
            message += f"; valid choices: {', '.join(self.choices)}"
        elif close:
            message += f"; did you mean {' or '.join(repr(c) for c in close)}?"
        else:
            message += f" ({len(self.choices)} {kind}s exist, e.g. {self.choices[:4]})"
        super().__init__(message)

    def __str__(self) -> str:  # KeyError would quote the whole message otherwise
        return str(self.args[0])


class InvalidInputError(ChesterError, ValueError):
    """A value of the wrong shape, a non-finite number, or one out of its range."""


class TaskDefinitionError(ChesterError, ValueError):
    """A task that cannot be built as given (axes, gains, targets, joints)."""


class ConstraintConflictError(ChesterError, ValueError):
    """Constraints that contradict each other or the model."""


class InfeasibleStep(ChesterError):
    """The hard constraints of a step cannot all hold at once.

    Parameters
    ----------
    message
        What cannot hold.
    constraints
        Names of the constraints involved.
    """

    def __init__(self, message: str, constraints: Iterable[str] = ()) -> None:
        self.constraints = list(constraints)
        super().__init__(message)


class ConcurrentUseError(ChesterError, RuntimeError):
    """An object that steps one call at a time (a controller) was called from a second
    thread while a call was running (use one controller per thread, or processes), or
    after it left its data to another (``Controller.release``)."""


class SolverError(ChesterError):
    """A QP backend that is unknown, not installed, or failed on a problem.

    Parameters
    ----------
    message
        What went wrong.
    solver
        The backend's name.
    level
        The priority level whose QP failed, if any.
    """

    def __init__(self, message: str, solver: str = "", level: int | None = None) -> None:
        self.solver = solver
        self.level = level
        super().__init__(message)


class ScenarioError(ChesterError, ValueError):
    """A scenario file that cannot be read or does not describe a valid scenario."""


class MissingDependencyError(ChesterError, ImportError):
    """An optional dependency that a feature needs is not installed; the message says
    which extra of chester_qp installs it (``pip install "chester_qp[sweep]"``)."""


def check_name(kind: str, name: str, choices: Iterable[str], show_all: bool = False) -> str:
    """Return ``name`` if it is one of ``choices``, else raise :class:`UnknownNameError`."""
    pool = choices if isinstance(choices, (set, frozenset, dict)) else set(choices)
    try:
        known = name in pool
    except TypeError:  # an unhashable value (a list, a dict) is no name at all
        known = False
    if not known:
        raise UnknownNameError(kind, name, pool, show_all=show_all)
    return name


def holds_bool_or_text(value: object) -> bool:
    """Whether ``value`` is, or holds, a bool or text, which NumPy would silently take
    as numbers (``True`` as 1, ``"20"`` as 20): what a check of numbers refuses first."""
    if isinstance(value, (bool, np.bool_, str, bytes, np.str_, np.bytes_)):
        return True
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "bUSV":
            return True
        return value.dtype.kind == "O" and any(holds_bool_or_text(v) for v in value.flat)
    if isinstance(value, (list, tuple)):
        return any(holds_bool_or_text(v) for v in value)
    return False


def as_numbers(
    value: object,
    size: int,
    what: str,
    error: type[ChesterError] = InvalidInputError,
    minimum: float | None = None,
) -> np.ndarray:
    """``value`` as ``size`` finite floats (one number is repeated), or ``error``.

    Parameters
    ----------
    value
        A number or ``size`` numbers. Bools and text are refused, even where NumPy
        would read them as numbers (``True``, ``"20"``).
    what
        How the message names the input (``"PointTask 'toe': gain"``).
    minimum
        The least value allowed, if any.
    """
    if holds_bool_or_text(value):
        count = "a number" if size == 1 else f"a number or {size} numbers"
        raise error(f"{what} must be {count}, not a bool or text; got {value!r}")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind == "c":  # NumPy would drop the imaginary part with a warning
            raise TypeError("complex")
        array = np.array(raw, dtype=float)
        array = np.full(size, float(array)) if array.ndim == 0 else array.reshape(-1)
    except (TypeError, ValueError, OverflowError):  # not numbers, or ints beyond floats
        array = None
    if not (
        array is not None
        and array.shape == (size,)
        and bool(np.all(np.isfinite(array)))
        and (minimum is None or bool(np.all(array >= minimum)))
    ):
        bound = "" if minimum is None else f" and >= {minimum:g}"
        count = "a number" if size == 1 else f"a number or {size} numbers"
        raise error(f"{what} must be {count}, finite{bound}; got {value!r}")
    return array


def as_number(
    value: object,
    what: str,
    error: type[ChesterError] = InvalidInputError,
    minimum: float | None = None,
) -> float:
    """``value`` as one finite float (see :func:`as_numbers`; bools and text are
    refused)."""
    if isinstance(value, (list, tuple, np.ndarray)) and np.size(value) != 1:
        raise error(f"{what} must be a number; got {value!r}")
    return float(as_numbers(value, 1, what, error, minimum)[0])
