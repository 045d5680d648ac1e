"""The tables of a scenario file, read with errors that name the file, table and key.

A :class:`Table` wraps one TOML table of a scenario file. Its look-ups check what only
the file can get wrong (a key that does not exist, a string where a number belongs)
and raise a :class:`~chester_qp.ScenarioError` naming the file, the table and the key.
What chester_qp's own constructors check (a gain, the axes of a point task, the
controller's settings, joint and frame names) is handed to them as written, inside
:meth:`Table.checking`, which turns their error into a ScenarioError at the table or
key the value came from.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from ...errors import ChesterError, ScenarioError, check_name

__all__ = ["Table"]

# How a message names the TOML type it wanted.
_KIND_NAMES = {
    float: "a number",
    int: "a whole number",
    str: "a string",
    list: "a list",
    dict: "a table",
    bool: "true or false",
}


class Table:
    """One table of a scenario file.

    Parameters
    ----------
    data
        The table as :mod:`tomllib` read it.
    where
        Its name in messages: ``"tasks.front_left_toe"``, or ``"top level"`` for the
        file itself.
    file
        The file's name, which every message starts with.

    Notes
    -----
    A ``default`` of ``...`` (the default of every look-up) makes the key required.
    """

    def __init__(self, data: Mapping[str, Any], where: str, file: str) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{file}: [{where}] must be a table, got {data!r}")
        self.data, self.where, self.file = data, where, file

    def error(self, key: str | None, message: str) -> ScenarioError:
        """A :class:`~chester_qp.ScenarioError` at ``key`` of this table (or at the
        table itself, for ``None``)."""
        place = f"[{self.where}]" if key is None else f"[{self.where}] {key}:"
        return ScenarioError(f"{self.file}: {place} {message}")

    @contextmanager
    def checking(self, key: str | None = None) -> Iterator[None]:
        """Run a check of chester_qp's on a value of this table: a
        :class:`~chester_qp.ChesterError` raised inside becomes a ScenarioError at
        ``key`` (or at the table, when the check takes several keys at once)."""
        try:
            yield
        except ScenarioError:
            raise
        except ChesterError as error:
            raise self.error(key, str(error)) from None

    def allow(self, *keys: str) -> None:
        """Refuse any key not in ``keys``."""
        for key in self.data:
            if key not in keys:
                raise self.error(key, f"unknown key; valid keys: {', '.join(sorted(keys))}")

    def has(self, key: str) -> bool:
        """Whether the table gives ``key``."""
        return key in self.data

    def value(self, key: str, default: Any = ...) -> Any:
        """The value of ``key`` as written, for a constructor that checks it."""
        if key not in self.data:
            if default is ...:
                raise self.error(key, "is required")
            return default
        return self.data[key]

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        """The value of ``key``, of the TOML type ``kind`` (an int is taken as a float)."""
        if key not in self.data:
            return self.value(key, default)
        value = self.data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(_KIND_NAMES.get(k, k.__name__) for k in kinds)
            raise self.error(key, f"must be {names}, got {value!r}")
        return value

    def number(
        self, key: str, default: Any = ..., minimum: float | None = None, positive: bool = False
    ) -> Any:
        """A finite number, optionally ``>= minimum`` or ``> 0``."""
        value = self.get(key, float, default)
        if value is None:
            return value
        if not np.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum:g}, got {value!r}")
        return value

    def names(self, key: str) -> list[str]:
        """A list of names (strings) at ``key``; empty when the key is missing."""
        value = self.get(key, list, [])
        odd = [v for v in value if not isinstance(v, str)]
        if odd:
            raise self.error(key, f"must be a list of names (strings), got {odd[0]!r} in it")
        return value

    def angle(self, key: str, default: Any = ...) -> Any:
        """A number given in SI units as ``key`` or in degrees as ``key_deg``."""
        if self.has(f"{key}_deg"):
            if self.has(key):
                raise self.error(key, f"give {key} or {key}_deg, not both")
            return float(np.deg2rad(self.number(f"{key}_deg")))
        return self.number(key, default)

    def vector(self, key: str, size: int = 3, default: Any = ...) -> Any:
        """``size`` finite numbers as an array (``None`` stays ``None``)."""
        value = self.get(key, list, default)
        if value is None:
            return value
        if len(value) != size or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            raise self.error(key, f"must be a list of {size} numbers, got {value!r}")
        array = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(array)):
            raise self.error(key, f"must be finite, got {value!r}")
        return array

    def choice(self, key: str, choices: Sequence[str], default: Any = ...) -> Any:
        """The value of ``key``, one of ``choices``."""
        value = self.value(key, default)
        with self.checking(key):
            return check_name(key, value, choices, show_all=True)

    def resolve(self, key: str, find: Callable[[Any], int], name: Any = ...) -> int:
        """What ``find`` (``robot.joint_index``, ``robot.body_id``) makes of a name:
        ``name``, or by default the value of ``key``. An unknown name is a
        ScenarioError at ``key`` with the close matches."""
        with self.checking(key):
            return find(self.value(key) if name is ... else name)

    def table(self, key: str, default: Any = ...) -> Table:
        """The sub-table ``key`` (``default``: the contents when it is missing)."""
        value = self.get(key, dict, default)
        where = key if self.where == "top level" else f"{self.where}.{key}"
        return Table(value if value is not None else {}, where, self.file)

    def tables(self, key: str) -> list[Table]:
        """The array of tables ``key`` (``[[key]]`` in the file); none if missing."""
        where = key if self.where == "top level" else f"{self.where}.{key}"
        return [
            Table(item, f"{where}[{i}]", self.file)
            for i, item in enumerate(self.get(key, list, []))
        ]
