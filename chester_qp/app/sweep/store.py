"""A sweep's rows on disk: each finished row its own file, and the table of them all.

The folder of a sweep holds

- ``rows/ID.json``: one file per finished rollout, named by its job's id, written
  whole or not at all (:func:`~chester_qp.app.files.atomic_path`: a temporary name
  in the same folder, synced, then renamed). A sweep killed at any moment, even by
  SIGKILL, leaves every finished row and at worst a hidden temporary file, which
  :class:`RowStore` ignores and removes once its writer is gone
  (:func:`~chester_qp.app.files.remove_leftovers`);
- ``results.parquet``: the table of every row, rewritten whole (the same way) as rows
  finish and at the end; it is derived from ``rows/``, which is what counts.

Rows are JSON with Python's non-finite numbers (``NaN``, ``Infinity``) kept as
numbers, so that a condition number of ``inf`` reads back as one.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..files import atomic_path, remove_leftovers, writable_folder
from .deps import require

__all__ = ["RowStore"]


class RowStore:
    """The rows of a sweep in ``folder``.

    Parameters
    ----------
    folder
        The sweep's folder (created if missing; refused at once if it cannot be
        written to).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = writable_folder(folder, "sweep folder")
        self.rows_dir = self.folder / "rows"
        self.rows_dir.mkdir(exist_ok=True)
        remove_leftovers(self.rows_dir)  # writes cut short by a kill (never a live one)
        remove_leftovers(self.folder)

    @property
    def results(self) -> Path:
        """The Parquet table of every row."""
        return self.folder / "results.parquet"

    def ids(self) -> set[str]:
        """The ids of the rows on disk."""
        return {p.stem for p in self.rows_dir.glob("*.json") if not p.name.startswith(".")}

    def write(self, row: Mapping[str, Any]) -> Path:
        """Put one row on disk, whole or not at all."""
        path = self.rows_dir / f"{row['id']}.json"
        text = json.dumps(dict(row))  # in its order: the columns keep it
        with atomic_path(path) as tmp:
            tmp.write_text(text + "\n", "utf-8")
        return path

    def read(self, ids: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """The rows on disk (those of ``ids``, by default all), in the order of ``ids``
        or of their file names."""
        names = sorted(self.ids()) if ids is None else list(ids)
        return [json.loads((self.rows_dir / f"{i}.json").read_text("utf-8")) for i in names]

    def write_table(self, rows: list[dict[str, Any]], columns: list[str]) -> Path:
        """(Re)write ``results.parquet`` with ``rows``, ``columns`` first, whole or not
        at all."""
        frame = table(rows, columns)
        with atomic_path(self.results) as tmp:
            frame.to_parquet(tmp, index=False)
        return self.results


def table(rows: list[dict[str, Any]], columns: list[str]) -> Any:
    """A :class:`pandas.DataFrame` of ``rows``: ``columns`` first, then every other
    column in first-seen order."""
    pd = require("pandas")
    order = list(columns)
    for row in rows:
        order.extend(k for k in row if k not in order)
    return pd.DataFrame.from_records(rows, columns=order)
