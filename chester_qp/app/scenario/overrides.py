"""Changes to a scenario file's values, addressed by their dotted paths in the TOML.

An override ``{"tasks.front_right_toe.gain": 30.0}`` replaces (or adds) one value of
the parsed file before :func:`~chester_qp.load_scenario` validates it, so an
overridden value is checked exactly as the same value written in the file would be.
A key is the TOML path of the value: table names and the key, joined by dots; a name
that holds a dot or other punctuation is quoted as in TOML
(``constraints.coupling.0.coefficients."attach-board"``), and an array of tables is
indexed by a whole number (``constraints.coupling.0.value``), and so is a list
(``controller.damping.0``, level 0's damping). A bare name with ``*``, ``?`` or
``[...]`` is a pattern (:mod:`fnmatch`) that sets the value in every table of the file
it matches: ``tasks.*_toe.gain`` is the gain of the four toe tasks at once.

What an override may address
----------------------------
Every table on the way to the key must exist in the file, except the scenario's own
top-level tables (``[controller]``, ``[render]``, …), which the file may leave out: a
mistyped task name is refused with the close matches rather than read as a new table.
The last name may be new to its table (``controller.reach_tolerance``): the loader then
refuses it if the table has no such key, naming the valid ones. Values are TOML values:
numbers, strings, bools, lists and tables of them (NumPy scalars and tuples are taken
as the numbers and lists they hold).
"""

from __future__ import annotations

import copy
import fnmatch
import math
import re
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ...errors import ScenarioError, UnknownNameError

__all__ = ["apply_overrides", "parse_assignment", "split_key", "toml_value"]

# One segment of a dotted key: a bare TOML key or a double-quoted one.
_SEGMENT = re.compile(r'\s*(?:"((?:[^"\\]|\\.)*)"|([A-Za-z0-9_*?\[\]-]+))\s*(?:\.|$)')


def split_key(key: object) -> list[str]:
    """The names of a dotted key (``'tasks."a.b".gain'`` → ``["tasks", "a.b", "gain"]``).

    Raises
    ------
    ScenarioError
        ``key`` is not a string of dotted TOML names.
    """
    if not isinstance(key, str) or not key.strip():
        raise ScenarioError(f"an override's key must be a dotted TOML path, got {key!r}")
    names, position = [], 0
    while position < len(key):
        match = _SEGMENT.match(key, position)
        if match is None or match.end() == position:
            raise ScenarioError(
                f"override key {key!r} is not a dotted TOML path (names of letters, digits, "
                "'_' and '-', or double-quoted, joined by dots)"
            )
        quoted, bare = match.groups()
        names.append(bare if bare is not None else quoted.replace('\\"', '"'))
        position = match.end()
    if key.rstrip().endswith("."):
        raise ScenarioError(f"override key {key!r} ends with a dot")
    return names


def toml_value(value: object, key: str) -> Any:
    """``value`` as the TOML value it stands for (NumPy scalars as numbers, tuples and
    arrays as lists); a ScenarioError naming ``key`` for anything TOML cannot hold."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if math.isnan(value):
            raise ScenarioError(f"override {key}: NaN is not a value a scenario may hold")
        return value
    if isinstance(value, (list, tuple)):
        return [toml_value(v, key) for v in value]
    if isinstance(value, Mapping):
        return {str(k): toml_value(v, key) for k, v in value.items()}
    raise ScenarioError(
        f"override {key}: {value!r} ({type(value).__name__}) is not a TOML value (a number, "
        "string, bool, or a list or table of them)"
    )


def apply_overrides(
    data: Mapping[str, Any],
    overrides: Mapping[str, Any],
    file: str,
    top_tables: Sequence[str],
) -> dict[str, Any]:
    """A copy of a parsed scenario file with ``overrides`` applied.

    Parameters
    ----------
    data
        The file as :mod:`tomllib` read it (not changed).
    overrides
        ``{dotted key: value}``.
    file
        The file's name, which messages start with.
    top_tables
        The top-level tables a scenario may have (an override may create them).

    Raises
    ------
    ScenarioError
        A key that is no dotted path, a table on its way that the file does not have
        (with the close matches), a path through a value that is not a table, an array
        index out of range, or a value TOML cannot hold.
    """
    if not isinstance(overrides, Mapping):
        raise ScenarioError(
            f"overrides must map dotted keys to values, got {type(overrides).__name__}"
        )
    result = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        names, patterns = _names(key)
        value = toml_value(value, key)
        for path in _expand(result, names, patterns, key, file):
            node: Any = result
            for depth, name in enumerate(path[:-1]):
                node = _descend(node, name, path[: depth + 1], key, file, top_tables)
            if isinstance(node, list):
                node[_index(node, path[-1], path, key, file)] = copy.deepcopy(value)
            else:
                node[path[-1]] = copy.deepcopy(value)
    return result


def _names(key: object) -> tuple[list[str], list[bool]]:
    """The names of ``key`` and whether each is a pattern (bare, with ``*?[``)."""
    names = split_key(key)
    quoted = [m.group(1) is not None for m in _SEGMENT.finditer(str(key))]
    patterns = [not q and any(c in n for c in "*?[") for n, q in zip(names, quoted)]
    return names, patterns


def _expand(
    data: dict[str, Any], names: list[str], patterns: list[bool], key: str, file: str
) -> list[list[str]]:
    """The concrete paths of a key whose names may be patterns: each pattern replaced
    by every name of the file's table there that it matches (at least one)."""
    paths: list[tuple[list[str], Any]] = [([], data)]
    for name, pattern in zip(names, patterns):
        step = []
        for path, node in paths:
            if not pattern:
                child = node.get(name) if isinstance(node, dict) else None
                step.append(([*path, name], child))
                continue
            keys = list(node) if isinstance(node, dict) else []
            found = [k for k in keys if fnmatch.fnmatchcase(k, name)]
            if not found:
                raise ScenarioError(
                    f"{file}: override {key}: the pattern {name!r} matches nothing in "
                    f"[{_place(path)}]"
                )
            step.extend(([*path, k], node[k]) for k in found)
        paths = step
    return [path for path, _ in paths]


def _place(names: Sequence[str]) -> str:
    return ".".join(names) if names else "top level"


def _descend(
    node: Any, name: str, path: Sequence[str], key: str, file: str, top_tables: Sequence[str]
) -> Any:
    """The table or array at ``name`` of ``node`` (``path`` leads to it), for override
    ``key``; the scenario's top-level tables are created when the file lacks them."""
    if isinstance(node, list):
        child = node[_index(node, name, path, key, file)]
    elif name in node:
        child = node[name]
    elif len(path) == 1 and name in top_tables:
        child = node[name] = {}
    else:
        tables = [k for k, v in node.items() if isinstance(v, (dict, list))]
        if len(path) == 1:
            tables = sorted(set(tables) | set(top_tables))
        error = UnknownNameError("table", name, tables, show_all=len(tables) <= 12)
        raise ScenarioError(f"{file}: override {key}: [{_place(path)}] is not in the file: {error}")
    if not isinstance(child, (dict, list)):
        raise ScenarioError(
            f"{file}: override {key}: {_place(path)} is a value ({child!r}), not a table"
        )
    return child


def _index(items: list, name: str, path: Sequence[str], key: str, file: str) -> int:
    """The position ``name`` gives in an array of ``len(items)``."""
    if not name.isdigit() or int(name) >= len(items):
        raise ScenarioError(
            f"{file}: override {key}: {_place(path[:-1])} is an array of {len(items)}: "
            f"index it with a whole number 0..{len(items) - 1}, got {name!r}"
        )
    return int(name)


def parse_assignment(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of the command line's ``--set``: the key and its TOML value.

    VALUE is read as TOML (``30``, ``1e-4``, ``[1e-4, 1e-6]``, ``true``, ``"dls"``);
    one that is not TOML is taken as a string (``--set controller.mode=dls``).

    Raises
    ------
    ScenarioError
        No ``=``, or an empty key.
    """
    key, equals, raw = text.partition("=")
    if not equals or not key.strip():
        raise ScenarioError(f"--set takes KEY=VALUE (e.g. tasks.elbow_down.gain=5), got {text!r}")
    split_key(key.strip())
    try:
        value = tomllib.loads(f"value = {raw.strip()}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip(), value
