"""Plain-text tables of a run's headline figures, and their JSON file.

:func:`format_summary` turns one :meth:`Rollout.summary() <chester_qp.Rollout.summary>`
(or several, side by side) into the table that ``chester-qp run``, ``chester-qp
compare`` and ``examples/skate.py`` print. :func:`save_summary` writes the same dicts
as strict JSON.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from .files import write_json

__all__ = ["format_number", "format_summary", "load_summary", "run_labels", "save_summary"]


def run_labels(runs: Sequence[Any]) -> list[str]:
    """Short, distinct names for runs: their mode, with the solver where it is not implied.

    Parameters
    ----------
    runs
        Rollouts (objects with ``mode`` and ``solver``) or summary dicts.

    Returns
    -------
    list of str
        ``"hqp"``, ``"dls"``, … ; ``"hqp (osqp)"`` when two runs share a mode; a
        trailing ``#2`` when even that repeats; runs of several scenarios are named
        by scenario first (``"skate hqp"``, ``"skate_clearance hqp"``).
    """

    def field(run: Any, key: str) -> str:
        return str(run[key] if isinstance(run, Mapping) else getattr(run, key))

    def scenario(run: Any) -> str:
        return str(run.get("scenario", "") if isinstance(run, Mapping) else run.scenario)

    names = list(dict.fromkeys(scenario(r) for r in runs))
    if len(names) > 1:  # runs of several scenarios: each one's runs, named by scenario
        labels = [""] * len(runs)
        for name in names:
            index = [i for i, r in enumerate(runs) if scenario(r) == name]
            for i, label in zip(index, run_labels([runs[i] for i in index])):
                labels[i] = f"{name} {label}"
        return labels
    modes = [field(r, "mode") for r in runs]
    solvers = [field(r, "solver") for r in runs]
    labels = [
        f"{m} ({s})" if modes.count(m) > 1 and s not in (m, "dls") else m
        for m, s in zip(modes, solvers)
    ]
    seen: dict[str, int] = {}
    unique = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        unique.append(label if labels.count(label) == 1 else f"{label} #{seen[label]}")
    return unique


def _value(x: Any) -> float:
    """A number from a summary, where JSON files carry non-finite ones as strings."""
    if x is None:
        return math.nan
    return float(x)


def format_number(x: Any) -> str:
    """A number in few characters: 3 significant digits, no exponent for ordinary sizes."""
    x = _value(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    a = abs(x)
    if a == 0:
        return "0"
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 1:
        return f"{x:.2f}"
    if a >= 1e-3:
        return f"{x:.3g}"
    return f"{x:.1e}"


def _rows(summary: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """``(section, label, cell)`` of one run; rows missing from the run are left out."""
    rows: list[tuple[str, str, str]] = []
    for toe, s in summary.get("toes", {}).items():
        rms, peak = format_number(s["rms_mm"]), format_number(s["max_mm"])
        cell = f"{rms} / {peak}  [{s['out_of_reach_steps']}]"
        rows.append(("Toe error, RMS / max mm  [steps out of reach]", toe, cell))
    tracking = summary.get("tracking", {})
    for group, g in tracking.items():
        for window, rms in g.get("rms_mm", {}).items():
            window = window.replace("s", " s") if window != "all" else "whole run"
            rows.append(
                ("Tracking RMS per window (mm)", f"{group:<6} {window}", format_number(rms))
            )
    for group, g in tracking.items():
        cell = f"{format_number(g['condition_median'])} / {format_number(g['condition_max'])}"
        rows.append(("Condition number of the toe Jacobians, median / max", group, cell))
    limits = summary.get("joint_limits")
    if limits:
        cell = f"{format_number(limits['max_excess'])}  [{limits['steps_outside']}]"
        rows.append(("Joint limits", "max excess (rad)  [steps outside]", cell))
    elbow = summary.get("elbow_down")
    if elbow:
        held = "yes" if elbow["held"] else "no"
        cell = f"{held}  [{elbow['flips']}]  {format_number(elbow['max_foot_rad'])}"
        rows.append(("Elbow down", "held  [flips]  highest foot (rad)", cell))
    board = summary.get("board")
    if board:
        rows.append(
            ("Board", "coupling max error (rad)", format_number(board["max_coupling_error"]))
        )
    names = {"legs": "between legs", "board": "board legs to board"}
    for key, distance in summary.get("clearance", {}).items():
        rows.append(
            ("Clearance, smallest (mm)", names.get(key, key), format_number(_value(distance) * 1e3))
        )
    for name, guard in summary.get("guarded", {}).items():
        minimum = format_number(_value(guard["min_distance_m"]) * 1e3)
        cell = (
            f"{format_number(_value(guard['smallest_m']) * 1e3)}"
            f"  [{guard['steps_under']} of {guard['steps_measured']}]"
        )
        rows.append(
            (
                "Collision avoidance, smallest mm  [measured steps under min_distance]",
                f"{name} (min {minimum} mm)",
                cell,
            )
        )
    timing = summary.get("timing")
    if timing:
        cell = f"{format_number(timing['median_us'])} / {format_number(timing['p99_us'])}"
        rows.append(("Controller time", "per step, median / p99 (µs)", cell))
        rows.append(
            ("Controller time", "real-time factor", f"{format_number(timing['real_time_factor'])}x")
        )
    if "infeasible_steps" in summary:
        rows.append(
            ("Controller time", "infeasible steps (held)", str(summary["infeasible_steps"]))
        )
    return rows


def format_summary(summaries: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> str:
    """The table of one run's summary, or of several runs side by side.

    Parameters
    ----------
    summaries
        One dict from :meth:`chester_qp.Rollout.summary` (or read back with
        :func:`load_summary`), or a list of them: one column per run, labelled by
        :func:`run_labels`.

    Returns
    -------
    str
        A plain-text table (no trailing newline): per toe the RMS and largest error
        and the steps it was out of reach; the tracking RMS of the left and right
        groups per time window; the condition numbers; joint-limit excess; the
        elbow-down check; the board coupling error; clearances; per collision
        avoidance, its smallest distance and the measured steps under its
        ``min_distance``; controller time.
    """
    runs = [summaries] if isinstance(summaries, Mapping) else list(summaries)
    if not runs:
        return "(no runs)"
    per_run = [{(s, label): cell for s, label, cell in _rows(run)} for run in runs]
    # Rows in first-seen order across runs, so that a row only one run has still shows.
    order: list[tuple[str, str]] = []
    for table in per_run:
        order.extend(key for key in table if key not in order)
    first = runs[0]
    title = f"{first.get('scenario', '?')}: {format_number(first.get('duration_s', math.nan))} s"
    title += f", {first.get('steps', '?')} steps"
    headers = run_labels(runs)
    if len(runs) == 1:
        headers = [f"{headers[0]} ({first['solver']})" if first["solver"] != "dls" else "dls"]
    label_width = max([len(title)] + [len(label) + 2 for _, label in order])
    widths = [
        max([len(h)] + [len(table.get(key, "")) for key in order])
        for h, table in zip(headers, per_run)
    ]

    def line(label: str, cells: Sequence[str]) -> str:
        return "  ".join([label.ljust(label_width), *(c.rjust(w) for c, w in zip(cells, widths))])

    lines = [line(title, headers), "-" * len(line(title, headers))]
    section = None
    for key in order:
        if key[0] != section:
            section = key[0]
            lines.append(section)
        lines.append(line("  " + key[1], [table.get(key, "–") for table in per_run]))
    return "\n".join(line_.rstrip() for line_ in lines)


def save_summary(
    summary: Mapping[str, Any] | Sequence[Mapping[str, Any]], path: str | Path
) -> Path:
    """Write a summary (or a list of them) to ``path`` as strict, indented JSON.

    Non-finite numbers (a condition number of a rank-deficient Jacobian is ``inf``)
    are written as the strings ``"inf"``, ``"-inf"`` and ``"nan"``.

    The file is whole or absent: it is written beside ``path`` and takes its name only
    when complete (see :mod:`chester_qp.app.files`).

    Returns
    -------
    Path
        The file written.
    """
    return write_json(summary, path)


def load_summary(path: str | Path) -> Any:
    """Read a file written by :func:`save_summary` (``"inf"`` strings stay strings;
    :func:`format_summary` reads them).

    Raises
    ------
    InvalidInputError
        The file cannot be read or is not JSON (the message names it).
    """
    try:
        return json.loads(Path(path).read_text("utf-8"))
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"{path}: not a summary file: {error}") from None
