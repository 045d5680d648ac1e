"""An expression of a rollout's figures: what a tuner minimises and a sweep ranks by.

An objective is an arithmetic expression whose names are the columns of a sweep's
rows (the summary flattened with dots, and the swept keys)::

    tracking.left.rms_mm.all + tracking.right.rms_mm.all + 10 * joint_limits.steps_outside

A column whose name is not a dotted chain of identifiers (a window such as
``tracking.left.rms_mm.0-10s``, a swept key such as ``tasks.*_toe.gain``) is written
``f["..."]``. Numbers, ``+ - * / **``, comparisons (``(x > 5) * 100``: true is 1),
and ``abs``, ``min``, ``max`` (of two values), ``log``, ``sqrt`` are allowed; nothing
else is evaluated. The same expression is evaluated on one row (a dict) or on a whole
table (a DataFrame, column by column).
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from ...errors import InvalidInputError, UnknownNameError

__all__ = ["Objective"]

_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Gt: np.greater,
    ast.GtE: np.greater_equal,
    ast.Lt: np.less,
    ast.LtE: np.less_equal,
}
_FUNCTIONS: dict[str, Callable[..., Any]] = {
    "abs": np.abs,
    "min": np.minimum,
    "max": np.maximum,
    "log": np.log,
    "sqrt": np.sqrt,
}


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a chain of attributes on a name, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return ".".join([node.id, *reversed(parts)])
    return None


class Objective:
    """A checked expression of a row's figures.

    Parameters
    ----------
    text
        The expression (see the module's notes).

    Raises
    ------
    InvalidInputError
        Not an expression, or one with anything but the allowed operations.
    """

    def __init__(self, text: str) -> None:
        if not isinstance(text, str) or not text.strip():
            raise InvalidInputError(f"an objective is an expression of figures, got {text!r}")
        self.text = text.strip()
        try:
            self._tree = ast.parse(self.text, mode="eval").body
        except SyntaxError as error:
            raise InvalidInputError(
                f"objective {self.text!r}: not an expression: {error.msg}"
            ) from None
        self.names: list[str] = []
        self._check(self._tree)

    def _refuse(self, node: ast.AST) -> InvalidInputError:
        part = ast.get_source_segment(self.text, node) or type(node).__name__
        return InvalidInputError(
            f"objective {self.text!r}: {part!r} is not allowed (figures by name or "
            f'f["name"], numbers, + - * / **, comparisons, {", ".join(_FUNCTIONS)})'
        )

    def _column(self, node: ast.AST) -> str | None:
        name = _dotted(node)
        if name is not None and name not in _FUNCTIONS:
            return name
        if (
            isinstance(node, ast.Subscript)
            and isinstance(node.value, ast.Name)
            and node.value.id == "f"
            and isinstance(node.slice, ast.Constant)
            and isinstance(node.slice.value, str)
        ):
            return node.slice.value
        return None

    def _check(self, node: ast.AST) -> None:
        column = self._column(node)
        if column is not None:
            if column not in self.names:
                self.names.append(column)
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            pass
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            self._check(node.left)
            self._check(node.right)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            self._check(node.operand)
        elif isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
            self._check(node.left)
            self._check(node.comparators[0])
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCTIONS
            and not node.keywords
            and len(node.args) == (2 if node.func.id in ("min", "max") else 1)
        ):
            for arg in node.args:
                self._check(arg)
        else:
            raise self._refuse(node)

    def check_columns(self, columns: Iterable[str]) -> None:
        """Refuse names that are not among ``columns`` (with the close matches)."""
        known = list(columns)
        for name in self.names:
            if name not in known:
                error = UnknownNameError("figure", name, known)
                raise InvalidInputError(f"objective {self.text!r}: {error}")

    def __call__(self, row: Mapping[str, Any]) -> Any:
        """The value on one row (a float; NaN where a figure is missing) or, given a
        DataFrame, on every row (an array)."""
        with np.errstate(all="ignore"):
            value = self._evaluate(self._tree, row)
        return np.asarray(value, dtype=float) if np.ndim(value) else float(value)

    def _evaluate(self, node: ast.AST, row: Mapping[str, Any]) -> Any:
        column = self._column(node)
        if column is not None:
            value: Any = row[column] if column in row else np.nan
            if np.ndim(value):  # a table's column: missing figures are NaN
                return np.array([np.nan if v is None else v for v in value], dtype=float)
            return np.nan if value is None else float(value)
        if isinstance(node, ast.Constant):
            return float(node.value)  # type: ignore[arg-type]  # _check: a number
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](
                self._evaluate(node.left, row), self._evaluate(node.right, row)
            )
        if isinstance(node, ast.UnaryOp):
            operand = self._evaluate(node.operand, row)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Compare):
            left = self._evaluate(node.left, row)
            right = self._evaluate(node.comparators[0], row)
            return np.asarray(_COMPARE[type(node.ops[0])](left, right), dtype=float)
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        return _FUNCTIONS[node.func.id](*(self._evaluate(a, row) for a in node.args))
