"""The replay's plots: tracking errors and condition numbers over the run, drawn up to
the time shown.

One uPlot chart each, in the GUI panel, its time axis fixed to the whole run: the
curves end at the time the timeline shows, so scrubbing and playing draw them back
and forth with the robot. A run's point tasks are grouped as its summary groups them
(:meth:`~chester_qp.Rollout.task_groups`); a group's curve is the largest error (or
condition number) of its tasks at each step. Long runs are thinned to at most
:data:`MAX_POINTS` samples (every k-th step): the chart is a few hundred pixels wide.
An infinite condition number (a task with fewer free joints than rows) is drawn at
:data:`CONDITION_CAP`, the chart's top.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..rollout import Rollout

__all__ = ["COLOURS", "CONDITION_CAP", "MAX_POINTS", "RunPlots", "group_curves"]

#: Samples per curve, at most.
MAX_POINTS = 600
#: Where an infinite (or larger) condition number is drawn.
CONDITION_CAP = 1e6
#: Line colours, one per curve in turn.
COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def group_curves(rollout: Rollout, label: str, kind: str) -> dict[str, np.ndarray]:
    """``{"LABEL group": (N,)}``: per task group, the largest tracking error (mm,
    ``kind="error"``) or condition number (``kind="condition"``, at most
    :data:`CONDITION_CAP`) of its tasks."""
    table = rollout.task_error if kind == "error" else rollout.condition
    scale = 1e3 if kind == "error" else 1.0
    curves = {}
    for group, names in rollout.task_groups().items():
        curve = scale * np.max(np.stack([table[n] for n in names]), axis=0)
        if kind == "condition":
            curve = np.where(np.isnan(curve), CONDITION_CAP, np.minimum(curve, CONDITION_CAP))
        curves[f"{label} {group}"] = curve
    return curves


class RunPlots:
    """The error and condition charts of one or more runs.

    Parameters
    ----------
    server
        The viser server whose GUI gets the charts.
    rollouts, labels
        The runs and their names in the legend (runs of the same ``dt``; the
        charts span the first run's times).
    """

    def __init__(self, server: Any, rollouts: Sequence[Rollout], labels: Sequence[str]) -> None:
        import viser.uplot as uplot  # the server exists, so viser is there

        steps = min(r.steps for r in rollouts)
        stride = max(1, int(np.ceil(steps / MAX_POINTS)))
        self._rows = np.arange(0, steps, stride)
        self._t = np.asarray(rollouts[0].t[self._rows], dtype=float)
        self.charts: dict[str, Any] = {}
        self._curves: dict[str, list[np.ndarray]] = {}
        span = (
            float(self._t[0]),
            float(self._t[-1]) if self._t.size > 1 else float(self._t[0]) + 1,
        )
        titles = {"error": "tracking error (mm)", "condition": "condition number"}
        gui = server.gui
        with gui.add_folder("Plots"):
            for kind, title in titles.items():
                curves: dict[str, np.ndarray] = {}
                for rollout, label in zip(rollouts, labels):
                    curves.update(group_curves(rollout, label, kind))
                self._curves[kind] = [
                    np.asarray(c[self._rows], dtype=float) for c in curves.values()
                ]
                series = [uplot.Series(label="t (s)")]
                for i, name in enumerate(curves):
                    series.append(
                        uplot.Series(label=name, stroke=COLOURS[i % len(COLOURS)], width=1.5)
                    )
                scales: dict[str, Any] = {"x": uplot.Scale(time=False, range=span)}
                if kind == "condition":
                    scales["y"] = uplot.Scale(distr=3)
                self.charts[kind] = gui.add_uplot(
                    data=self._data(kind, self._t.size),
                    series=tuple(series),
                    title=title,
                    scales=scales,
                    aspect=1.6,
                )
        self.count = self._t.size

    def _data(self, kind: str, count: int) -> tuple[np.ndarray, ...]:
        count = max(count, 1)
        return (self._t[:count], *(c[:count] for c in self._curves[kind]))

    def mark(self, row: int) -> None:
        """Draw the curves up to the logged step ``row``."""
        count = int(np.searchsorted(self._rows, int(row), side="right"))
        if count == self.count:
            return
        self.count = count
        for kind, chart in self.charts.items():
            chart.data = self._data(kind, count)
