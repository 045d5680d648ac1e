"""A run's inputs of each step, known ahead, set in one compiled call.

Before each step a run sets the prescribed joints' values (the motions' values and
the travel's joints moved on from the configuration) and the point tasks' targets
(a goal's position at the step's start and its velocity at its end). Where all of it
is known ahead but the travel's sum with the configuration, :class:`AheadMotion` holds
the motion's tables and :func:`fused_setter` joins them with the targets' tables
(:meth:`~chester_qp.tasks.point.PointTargets.live`) into one table of every step's
inputs: each step is then one call of :func:`step_inputs` (a compiled call's fixed
cost grows with its arrays, so the tables are joined into one). The values are
the same numbers as those set one by one: copies, and the travel's one addition per
joint.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ...jit import kernel
from ...tasks.point import PointTargets

__all__ = ["AheadMotion", "fused_setter", "step_inputs"]

# No targets: what step_inputs takes for a run without point targets.
_NO_LIVE = np.zeros(0)


@dataclass(frozen=True)
class AheadMotion:
    """The prescribed joints' values of every step, known ahead but for the travel's
    sum with the configuration: ``set_motion(k, q_previous)`` writes step ``k``'s into
    the constraint's own array.

    Attributes
    ----------
    row
        The array the constraint reads its values from
        (:meth:`~chester_qp.Prescribed.values_in_place`).
    ahead
        ``(steps + 1, values)``: per step ``k``, the motions' values, then the
        travel's displacements of its joints (the last ``moved.size`` values).
    moved
        The travel's joints (indices in ``q``), in the order of their values.
    wrap_at, at, to
        The value that jumps back to ``to`` once it reaches ``at`` (``wrap_at`` −1
        for none).
    """

    row: np.ndarray
    ahead: np.ndarray
    moved: np.ndarray
    wrap_at: int
    at: float
    to: float

    def __call__(self, k: int, q_previous: np.ndarray) -> None:
        step_inputs(
            k, q_previous, self.row, self.ahead, self.moved, self.wrap_at, self.at, self.to,
            _NO_LIVE,
        )  # fmt: skip


def fused_setter(
    motion: AheadMotion, targets: Sequence[PointTargets], steps: int
) -> Callable[[int, np.ndarray], None] | None:
    """``set_inputs(k, q_previous)``: ``motion(k, q_previous)`` and the targets of
    step ``k`` (``1 … steps``: sample ``k − 1``'s positions and sample ``k``'s
    velocities of every table, as
    :meth:`~chester_qp.tasks.point.PointTargets.in_place`'s call sets them) in one
    compiled call; None when a table has fewer than ``steps + 1`` samples (the
    caller sets them as it would otherwise, which names the sample missing)."""
    if min(t.samples for t in targets) < steps + 1:
        return None
    live, positions, velocities = PointTargets.live(targets)
    # Row k: step k's prescribed values then its targets, positions then velocities,
    # as live holds them (row 0, before the first step, has none): one table.
    wanted = np.zeros((steps + 1, live.size))
    wanted[1:, : positions.shape[1]] = positions[:steps]
    wanted[1:, positions.shape[1] :] = velocities[1 : steps + 1]
    table = np.ascontiguousarray(np.concatenate([motion.ahead[: steps + 1], wanted], 1))
    row, moved = motion.row, motion.moved
    wrap_at, at, to = motion.wrap_at, motion.at, motion.to

    def set_inputs(k: int, q_previous: np.ndarray) -> None:
        step_inputs(k, q_previous, row, table, moved, wrap_at, at, to, live)

    return set_inputs


@kernel
def step_inputs(k, q_previous, row, ahead, moved, wrap_at, at, to, live):
    r"""Step ``k``'s inputs from row ``k`` of ``ahead``: the prescribed values into
    ``row``, then the targets, the rest of the row, into ``live``. In NumPy::

        n = row.size
        row[:] = ahead[k, :n]
        c = n - moved.size
        row[c:] = q_previous[moved] + ahead[k, c:n]
        if wrap_at >= 0 and row[wrap_at] >= at:
            row[wrap_at] = to
        live[:] = ahead[k, n:]

    (:math:`q_{j} + s\,\Delta t\, d_j(t_k)`: one addition per joint, the same as
    :meth:`~chester_qp.app.scenario.travel.Travel.translation`'s sum). One table and
    few arrays: a compiled call's fixed cost grows with the arrays it is given."""
    n = row.size
    c = n - moved.size
    for j in range(c):
        row[j] = ahead[k, j]
    for j in range(moved.size):
        row[c + j] = q_previous[moved[j]] + ahead[k, c + j]
    if wrap_at >= 0 and row[wrap_at] >= at:
        row[wrap_at] = to
    for i in range(live.size):
        live[i] = ahead[k, n + i]
