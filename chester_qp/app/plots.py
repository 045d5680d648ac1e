"""The report's figures from a run's record, for one run or several on the same axes.

- :func:`plot_joints`: the joint values over time, in panels of joints (by default
  Chester's, :data:`~chester_qp.app.chester_defaults.JOINT_PANELS`: one per leg and
  two for the prescribed base motion);
- :func:`plot_condition`: condition numbers of a group of toes' Jacobians (the
  scenario's ``[summary]`` groups), on a log scale;
- :func:`plot_tracking`: the toes' tracking errors over time, in mm;
- :func:`save_figures`: all of them as PNG files.

Every function takes a :class:`~chester_qp.Rollout`, the path of a saved log, or a
list of them (a comparison: each run gets its own line style and is labelled by its
mode), returns the :class:`matplotlib.figure.Figure` and saves it when given a path.

Figures are drawn on matplotlib's Agg canvas directly, without :mod:`matplotlib.pyplot`:
nothing opens a window or needs a display, the global backend a user has chosen is
left alone, and figures are not kept alive by pyplot's registry (a long batch of
plots does not pile up open figures).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import InvalidInputError
from .chester_defaults import JOINT_LABELS, JOINT_PANELS
from .clearance import GUARD_PREFIX
from .files import atomic_path
from .rollout import TASK_GROUPS, Rollout
from .summary import format_number, run_labels

__all__ = [
    "plot_clearance",
    "plot_condition",
    "plot_joints",
    "plot_tracking",
    "save_figures",
]

_STYLES: tuple[Literal["-", "--", ":", "-."], ...] = ("-", "--", ":", "-.")
_DPI = 130

RolloutLike = Rollout | str | Path
Rollouts = RolloutLike | Sequence[RolloutLike]


def _as_list(rollouts: Rollouts) -> list[Rollout]:
    """One or several rollouts (or paths of saved logs) as a non-empty list."""
    items = [rollouts] if isinstance(rollouts, (Rollout, str, Path)) else list(rollouts)
    if not items:
        raise InvalidInputError("no rollout to plot: give a Rollout or a list of them")
    out = []
    for item in items:
        if isinstance(item, (str, Path)):
            item = Rollout.load(item)
        if not isinstance(item, Rollout):
            raise InvalidInputError(
                f"cannot plot {type(item).__name__}: give a Rollout or the path of a saved log"
            )
        if item.steps == 0:
            raise InvalidInputError(f"the {item.mode} rollout of {item.scenario!r} has no steps")
        out.append(item)
    return out


def _labels(rollouts: list[Rollout]) -> list[str]:
    return run_labels(rollouts)


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained", dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _title(rollouts: list[Rollout], what: str) -> str:
    scenarios = ", ".join(dict.fromkeys(r.scenario for r in rollouts))
    # Wrapped: the labels of several runs would run past the figure's edges.
    return textwrap.fill(f"Chester {scenarios}: {what} ({' vs '.join(_labels(rollouts))})", 90)


def _style_legend(fig: Figure, rollouts: list[Rollout]) -> None:
    """A legend of the runs' line styles, when several runs share the axes."""
    if len(rollouts) < 2:
        return
    handles = [
        Line2D([], [], color="0.2", linestyle=_STYLES[i % len(_STYLES)], label=label)
        for i, label in enumerate(_labels(rollouts))
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), title="run")


def _save(fig: Figure, path: str | Path | None) -> None:
    """Save ``fig`` at ``path`` (its format from the suffix), whole or not at all."""
    if path is not None:
        path = Path(path)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix[1:] or None)


def _time_axis(ax, rollouts: list[Rollout]) -> None:
    ax.set_xlim(0.0, max(float(r.t[-1]) for r in rollouts))
    ax.grid(True, alpha=0.3)


def plot_joints(
    rollouts: Rollouts,
    path: str | Path | None = None,
    panels: Sequence[tuple[str, Sequence[str], str]] | None = None,
    labels: Mapping[str, str] | None = None,
) -> Figure:
    """The joint values over time, in panels of joints drawn together.

    Parameters
    ----------
    rollouts
        One run or several; several share the axes, one line style per run.
    path
        Where to save the figure (PNG, PDF, SVG, … by the suffix); not saved if None.
    panels
        ``(title, joints, axis label)`` of every panel; default Chester's
        (:data:`~chester_qp.app.chester_defaults.JOINT_PANELS`). Joints the runs do
        not have are left out, and so are panels left empty.
    labels
        Legend labels of some joints (default
        :data:`~chester_qp.app.chester_defaults.JOINT_LABELS`); others are labelled
        by their names.

    Returns
    -------
    matplotlib.figure.Figure
        The panels, two per row, each with one line per joint and run.
    """
    runs = _as_list(rollouts)
    names = runs[0].joint_names
    labels = JOINT_LABELS if labels is None else labels
    drawn = [
        (title, [j for j in joints if j in names], unit)
        for title, joints, unit in (JOINT_PANELS if panels is None else panels)
    ]
    panels = [panel for panel in drawn if panel[1]]
    if not panels:
        raise InvalidInputError(f"none of the joints to plot is in the run: {names}")
    cols = 2
    rows = -(-len(panels) // cols)
    fig = _figure(14.0, 2.8 * rows + 1.0)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    for ax, (title, joints, unit) in zip(axes, panels):
        for c, joint in enumerate(joints):
            for i, run in enumerate(runs):
                ax.plot(
                    run.t,
                    run.joint(joint),
                    color=f"C{c}",
                    linestyle=_STYLES[i % len(_STYLES)],
                    linewidth=1.3,
                    label=labels.get(joint, joint) if i == 0 else "_nolegend_",
                    gid="data",
                )
        ax.set_title(title)
        ax.set_ylabel(unit)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small")
        _time_axis(ax, runs)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    # Only the bottom row of visible panels carries the time labels.
    for k, ax in enumerate(axes[: len(panels)]):
        if k + cols >= len(panels):
            ax.set_xlabel("time (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(_title(runs, "joint values"))
    _style_legend(fig, runs)
    _save(fig, path)
    return fig


def _group(run: Rollout, side: str) -> list[str]:
    """The point tasks of one group (:meth:`Rollout.task_groups`), or every one."""
    if side == "all":
        return list(run.condition)
    groups = run.task_groups()
    if side not in groups:
        raise InvalidInputError(
            f"the run of {run.scenario!r} names no {side} toes ([summary] "
            f"{TASK_GROUPS[side]}); use side='all' to draw every point task: "
            f"{list(run.condition)}"
        )
    return groups[side]


def _toe_lines(runs: list[Rollout], side: str):
    """``(colour, style, run, task, label)`` of every toe line of a figure.

    One run: a colour per toe. Several: a colour per run and a line style per toe,
    since a side's two toes often lie on top of each other and the runs are what
    the comparison is about.
    """
    labels = _labels(runs)
    lines = []
    for i, run in enumerate(runs):
        for k, name in enumerate(_group(run, side)):
            if len(runs) == 1:
                lines.append((f"C{k}", "-", run, name, name))
            else:
                style = _STYLES[k % len(_STYLES)]
                lines.append((f"C{i}", style, run, name, f"{labels[i]}: {name}"))
    return lines


def plot_condition(
    rollouts: Rollouts, side: str = "left", path: str | Path | None = None
) -> Figure:
    r"""Condition numbers :math:`\sigma_{max}/\sigma_{min}` of the toes' Jacobians, log scale.

    Parameters
    ----------
    rollouts
        One run or several; several share the axes, one line style per run.
    side
        ``"left"`` or ``"right"`` (the toes the scenario's ``[summary]`` names
        ``left_toes``/``right_toes``), or ``"all"`` for every point task.
    path
        Where to save the figure; not saved if None.

    Returns
    -------
    matplotlib.figure.Figure
        One axes with one line per toe and run. Steps at which a Jacobian lost rank
        (an infinite condition number) leave a gap; the legend counts them.
    """
    sides = (*TASK_GROUPS, "all")
    if side not in sides:
        raise InvalidInputError(f"side must be one of {sides}, got {side!r}")
    runs = _as_list(rollouts)
    fig = _figure(10.0, 4.8)
    ax = fig.subplots()
    for color, style, run, name, label in _toe_lines(runs, side):
        cond = np.asarray(run.condition[name], dtype=float)
        singular = int(np.count_nonzero(~np.isfinite(cond)))
        if singular:
            label += f" ({singular} steps rank-deficient)"
        ax.plot(
            run.t,
            np.where(np.isfinite(cond), cond, np.nan),
            color=color,
            linestyle=style,
            linewidth=1.2,
            label=label,
            gid="data",
        )
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("condition number (σmax / σmin)")
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.1)
    ax.set_xlim(0.0, max(float(r.t[-1]) for r in runs))
    ax.legend(loc="upper left", fontsize="small", framealpha=0.85)
    toes = "toe" if side == "all" else f"{side} toes'"
    fig.suptitle(_title(runs, f"condition numbers of the {toes} Jacobians"))
    _save(fig, path)
    return fig


def plot_tracking(rollouts: Rollouts, path: str | Path | None = None) -> Figure:
    r"""The toes' tracking errors :math:`\|p_d(t_k) - p(q_k)\|` over time, in mm.

    Parameters
    ----------
    rollouts
        One run or several (one colour per run then).
    path
        Where to save the figure; not saved if None.

    Returns
    -------
    matplotlib.figure.Figure
        One panel for the left toes and one for the right (or one for every point task
        when the scenario names no sides), one line per toe and run. The scenario's
        summary windows are marked, each with the side's RMS error per run.
    """
    runs = _as_list(rollouts)
    labels = _labels(runs)
    settings = runs[0].summary_settings
    sides = list(runs[0].task_groups())
    fig = _figure(12.0, 3.0 * len(sides) + 0.6)
    axes = fig.subplots(len(sides), 1, sharex=True, squeeze=False).ravel()
    end = max(float(r.t[-1]) for r in runs)
    windows = [(a, min(b, end)) for a, b in settings.get("windows", []) if a < end]
    for ax, side in zip(axes, sides):
        peak = 0.0
        for color, style, run, name, label in _toe_lines(runs, side):
            error = np.asarray(run.task_error[name]) * 1e3
            peak = max(peak, float(np.nanmax(error)))
            ax.plot(
                run.t, error, color=color, linestyle=style, linewidth=1.1, label=label, gid="data"
            )
        # Headroom above the data for the windows' RMS figures.
        headroom = 1.15 + 0.12 * (len(runs) + 1)  # one text line per run, and a title
        ax.set_ylim(0.0, headroom * peak if peak > 0 else 1.0)
        blend = ax.get_xaxis_transform()
        for start, stop in windows:
            if start > 0:
                ax.axvline(start, color="0.5", linewidth=0.8, linestyle=":")
            rms = [r.window_rms(_group(r, side), start, stop) for r in runs]
            # One line per run, so that narrow windows' figures do not run into each
            # other.
            if len(runs) == 1:
                note = f"{start:g}–{stop:g} s: RMS {format_number(rms[0])} mm"
            else:
                lines = [f"{label} {format_number(v)}" for label, v in zip(labels, rms)]
                note = f"{start:g}–{stop:g} s, RMS mm\n" + "\n".join(lines)
            ax.text(
                (start + stop) / 2,
                0.97,
                note,
                transform=blend,
                ha="center",
                va="top",
                fontsize="small",
                color="0.25",
            )
        ax.set_title("toes" if side == "all" else f"{side} toes")
        ax.set_ylabel("tracking error (mm)")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small")
        _time_axis(ax, runs)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(_title(runs, "toe tracking errors"))
    _save(fig, path)
    return fig


_CLEARANCE_TITLES = {"legs": "between different legs", "board": "board legs to the board"}


def _plotted_clearance(run: Rollout) -> list[str]:
    """The clearance keys a figure shows: the legs' and the board's (the guarded
    pairs' distances are the summary's, with the steps under ``min_distance``)."""
    return [k for k in run.clearance if not k.startswith(GUARD_PREFIX)]


def plot_clearance(rollouts: Rollouts, path: str | Path | None = None) -> Figure:
    """The smallest distances between the legs' collision shapes, and from the board
    legs to the board, over time, in mm (see :class:`~chester_qp.app.clearance.Clearance`).

    Parameters
    ----------
    rollouts
        One run or several (a colour per run: with and without collision avoidance,
        say, on the same axes).
    path
        Where to save the figure; not saved if None.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per distance the runs measured, one line per run, its smallest value
        in the legend.

    Raises
    ------
    InvalidInputError
        When no run measured clearances.
    """
    runs = [r for r in _as_list(rollouts) if _plotted_clearance(r)]
    if not runs:
        raise InvalidInputError("no clearance to plot: the runs measured none")
    labels = _labels(runs)
    keys = list(dict.fromkeys(k for r in runs for k in _plotted_clearance(r)))
    fig = _figure(12.0, 2.8 * len(keys) + 0.6)
    axes = fig.subplots(len(keys), 1, sharex=True, squeeze=False).ravel()
    for ax, key in zip(axes, keys):
        for i, (run, label) in enumerate(zip(runs, labels)):
            if key not in run.clearance:
                continue
            distance = np.asarray(run.clearance[key]) * 1e3
            t = np.asarray(run.t)[run.clearance_steps]
            ax.plot(
                t,
                distance,
                color=f"C{i}",
                linewidth=1.1,
                label=f"{label}: smallest {format_number(float(distance.min()))} mm",
                gid="data",
            )
        ax.set_title(_CLEARANCE_TITLES.get(key, key))
        ax.set_ylabel("distance (mm)")
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="upper right", fontsize="small")
        _time_axis(ax, runs)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(_title(runs, "clearance of the collision shapes"))
    _save(fig, path)
    return fig


def save_figures(rollouts: Rollouts, folder: str | Path, prefix: str = "") -> list[Path]:
    """Write the report's figures and the tracking errors as PNG files.

    Parameters
    ----------
    rollouts
        One run or several (drawn on the same axes).
    folder
        Where to write; created if missing.
    prefix
        Put before every file name (e.g. ``"compare_"``).

    Returns
    -------
    list of Path
        ``joints.png``, ``condition_left.png``, ``condition_right.png`` (or
        ``condition.png`` when the scenario names no sides), ``tracking.png`` and,
        when a run measured them, ``clearance.png``.
    """
    runs = _as_list(rollouts)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{prefix}joints.png"]
    plot_joints(runs, paths[-1])
    for side in runs[0].task_groups():
        name = "condition.png" if side == "all" else f"condition_{side}.png"
        paths.append(folder / f"{prefix}{name}")
        plot_condition(runs, side, paths[-1])
    paths.append(folder / f"{prefix}tracking.png")
    plot_tracking(runs, paths[-1])
    if any(_plotted_clearance(r) for r in runs):
        paths.append(folder / f"{prefix}clearance.png")
        plot_clearance(runs, paths[-1])
    return paths
