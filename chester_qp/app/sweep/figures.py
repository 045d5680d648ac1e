"""A sweep's table as figures: heat maps over two keys, Pareto fronts, the best rows.

- :func:`plot_heatmap`: one summary figure over two swept keys, every other key
  reduced by ``min`` or ``median`` (cells with no successful row are blank);
- :func:`pareto_front` and :func:`plot_pareto`: the rows no other row beats on two
  figures at once (both minimised), drawn over every row;
- :func:`best_settings`: the rows of least objective, as a text table.

Settings of interest (a report's gains) are marked on either figure with ``marks``:
``{label: {key: value}}``. Only rows whose ``status`` is ``"ok"`` are drawn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ...errors import InvalidInputError, UnknownNameError
from ..files import atomic_path
from ..summary import format_number
from .objective import Objective

__all__ = [
    "best_settings",
    "pareto_front",
    "plot_heatmap",
    "plot_pareto",
    "save_sweep_figures",
    "swept_keys",
]

_REDUCERS = ("min", "median")
_DPI = 130


def swept_keys(frame: Any) -> list[str]:
    """The settings columns of a sweep's table (those between ``id`` and ``seed``)."""
    columns = list(frame.columns)
    if "id" not in columns or "seed" not in columns:
        raise InvalidInputError("not a sweep's table: it has no 'id' and 'seed' columns")
    return columns[columns.index("id") + 1 : columns.index("seed")]


def _column(frame: Any, name: str, what: str) -> None:
    if name not in frame.columns:
        raise InvalidInputError(f"{what}: {UnknownNameError('column', name, frame.columns)}")


def _ok(frame: Any) -> Any:
    return frame[frame["status"] == "ok"] if "status" in frame.columns else frame


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained", dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path | None) -> None:
    if path is not None:
        path = Path(path)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix[1:] or None)


def _matches(frame: Any, settings: Mapping[str, Any]) -> Any:
    mask = np.ones(len(frame), dtype=bool)
    for key, value in settings.items():
        _column(frame, key, "a mark")
        mask &= np.isclose(frame[key].to_numpy(dtype=float), float(value))
    return mask


def plot_heatmap(
    frame: Any,
    x: str,
    y: str,
    figure: str,
    reduce: str = "min",
    marks: Mapping[str, Mapping[str, Any]] | None = None,
    path: str | Path | None = None,
    title: str | None = None,
) -> Figure:
    """A heat map of ``figure`` over the swept keys ``x`` and ``y``.

    Parameters
    ----------
    frame
        A sweep's table.
    x, y
        Two swept keys (columns).
    figure
        The column drawn (a summary figure, or ``objective``).
    reduce
        How the rows of one ``(x, y)`` cell are reduced: ``"min"`` or ``"median"``.
    marks
        ``{label: {x: value, y: value}}``: cells to outline and label.
    path
        Where to save (format from the suffix), whole or not at all.
    """
    for name in (x, y, figure):
        _column(frame, name, "heat map")
    if reduce not in _REDUCERS:
        raise InvalidInputError(f"reduce must be one of {', '.join(_REDUCERS)}, got {reduce!r}")
    ok = _ok(frame)
    grid = ok.pivot_table(index=y, columns=x, values=figure, aggfunc=reduce)
    fig = _figure(6.4, 4.8)
    ax = fig.add_subplot()
    values = grid.to_numpy(dtype=float)
    image = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(image, ax=ax, label=f"{figure} ({reduce} over the other keys)")
    ax.set_xticks(range(grid.shape[1]), [format_number(v) for v in grid.columns])
    ax.set_yticks(range(grid.shape[0]), [format_number(v) for v in grid.index])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if np.isfinite(values[i, j]):
                ax.text(j, i, format_number(values[i, j]), ha="center", va="center",
                        fontsize=7, color="white")  # fmt: skip
    for label, settings in (marks or {}).items():
        if x in settings and y in settings:
            j = int(np.argmin(np.abs(grid.columns.to_numpy(dtype=float) - float(settings[x]))))
            i = int(np.argmin(np.abs(grid.index.to_numpy(dtype=float) - float(settings[y]))))
            ax.add_patch(
                Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2)
            )
            ax.annotate(label, (j, i + 0.3), color="red", ha="center", fontsize=8)
    ax.set_title(title or f"{figure} over {x} and {y}")
    _save(fig, path)
    return fig


def pareto_front(frame: Any, a: str, b: str) -> Any:
    """The rows that no other row beats on both ``a`` and ``b`` (each minimised),
    sorted by ``a``; rows of failed rollouts and non-finite figures are left out."""
    for name in (a, b):
        _column(frame, name, "Pareto front")
    ok = _ok(frame)
    values = ok[[a, b]].to_numpy(dtype=float)
    finite = np.all(np.isfinite(values), axis=1)
    ok, values = ok[finite], values[finite]
    order = np.lexsort((values[:, 1], values[:, 0]))
    front, best_b = [], np.inf
    for k in order:
        if values[k, 1] < best_b:
            front.append(k)
            best_b = values[k, 1]
    return ok.iloc[front]


def plot_pareto(
    frame: Any,
    a: str,
    b: str,
    color_by: str | None = None,
    marks: Mapping[str, Mapping[str, Any]] | None = None,
    path: str | Path | None = None,
    title: str | None = None,
    log: Sequence[str] = (),
) -> Figure:
    """Every row on ``(a, b)`` axes and their Pareto front (both minimised).

    Parameters
    ----------
    frame
        A sweep's table.
    a, b
        The two figures (columns), on the x and y axes.
    color_by
        A column whose values tell the points apart (e.g. ``controller.mode``).
    marks
        ``{label: {key: value, …}}``: rows to ring and label.
    path
        Where to save, whole or not at all.
    log
        The axes (``"x"``, ``"y"``) drawn on a log scale.
    """
    fig = _figure(6.4, 4.8)
    ax = fig.add_subplot()
    ok = _ok(frame)
    groups = [(None, ok)] if color_by is None else list(ok.groupby(color_by))
    for key, group in groups:
        label = None if key is None else str(key)
        color = f"C{len(ax.lines)}"  # the points and their front in one colour
        ax.scatter(group[a], group[b], s=10, alpha=0.5, color=color, label=label)
        front = pareto_front(group, a, b)
        ax.step(front[a], front[b], where="post", linewidth=1.5, color=color)
    for label, settings in (marks or {}).items():
        rows = ok[_matches(ok, settings)]
        ax.scatter(rows[a], rows[b], s=80, facecolors="none", edgecolors="red", linewidths=1.5)
        for _, row in rows.iterrows():
            ax.annotate(label, (row[a], row[b]), color="red", fontsize=8,
                        xytext=(4, 4), textcoords="offset points")  # fmt: skip
    if "x" in log:
        ax.set_xscale("log")
    if "y" in log:
        ax.set_yscale("log")
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.grid(True, alpha=0.3)
    if color_by is not None:
        ax.legend(title=color_by)
    ax.set_title(title or f"Pareto front: {a} against {b}")
    _save(fig, path)
    return fig


def best_settings(frame: Any, objective: str, count: int = 5) -> str:
    """The ``count`` rows of least ``objective`` as a text table: the swept keys,
    the objective and the figures it names."""
    goal = Objective(objective)
    goal.check_columns(frame.columns)
    ok = _ok(frame).copy()
    ok["objective"] = goal(ok)
    ok = ok[np.isfinite(ok["objective"].to_numpy(dtype=float))].nsmallest(count, "objective")
    columns = [*swept_keys(frame), "objective", *goal.names]
    columns = list(dict.fromkeys(c for c in columns if c in ok.columns))
    cells = [[str(c) for c in columns]] + [
        [format_number(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)
         for v in row]
        for row in ok[columns].itertuples(index=False)
    ]  # fmt: skip
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "-" * len(lines[0]))
    return f"best {len(ok)} of {len(frame)} by {goal.text}:\n" + "\n".join(lines)


def save_sweep_figures(frame: Any, out: str | Path, objective: str | None = None) -> list[Path]:
    """The heat maps of ``objective`` (or the right toes' tracking RMS) over every
    pair of numeric swept keys, and the Pareto front of the tracking RMS against the
    largest condition number, into ``out``."""
    out = Path(out)
    frame = frame.copy()
    figure = "tracking.right.rms_mm.all"
    if objective:
        frame["objective"] = Objective(objective)(frame)
        figure = "objective"
    keys = [k for k in swept_keys(frame) if frame[k].dtype.kind in "if" and frame[k].nunique() > 1]
    written = []
    for i, x in enumerate(keys):
        for y in keys[i + 1 :]:
            path = out / f"heatmap_{_file_part(x)}__{_file_part(y)}.png"
            plot_heatmap(frame, x, y, figure, path=path)
            written.append(path)
    a, b = "tracking.right.rms_mm.all", "tracking.right.condition_max"
    if a in frame.columns and b in frame.columns:
        path = out / "pareto.png"
        color = "controller.mode" if "controller.mode" in frame.columns else None
        plot_pareto(frame, a, b, color_by=color, path=path, log="y")
        written.append(path)
    return written


def _file_part(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key).strip("_")
