r"""Level 0's curvature feedforward: the last step's second-order miss, taken off the
next step's wanted change.

A QP step is linear. For a level-0 row whose value is a position :math:`p` (a point
task's, the centre of mass's, a frame task's position rows), the step predicts
:math:`p + J\,\Delta q`, and the configuration it ends on gives

.. math:: p' = p + J\,\Delta q + m,\qquad
          m = \tfrac12\,\Delta q^T \nabla^2 p\,\Delta q + O(\|\Delta q\|^3),

the curvature's share (see :mod:`~.top_level`). In ``hqp`` the lower levels are served
in full, so :math:`\Delta q` is long and :math:`m` is what is left of level 0's
tracking: about 1–10 µm on a quadruped's or a humanoid's feet at 10 ms steps. When
the motion is smooth, :math:`m` changes little from one step to the next, so the next
step asks its rows for

.. math:: r - W\,m

instead of :math:`r` (:math:`W` the rows' costs): the second-order term it adds
cancels the one the last step left, up to how much that term changed between the two
steps (on Go1 and G1 at 10 ms steps, the error falls from about 1e-6 to 1e-8 m).

It costs a few vector operations per step. A step has a miss to use only when it
starts where the previous one ended (the same ``q``) and the rows' costs are the same;
the first step, or one from a configuration set from outside, has none, and the
controller then corrects level 0 once after it instead (:mod:`~.top_level`), so that
no step is left with the whole second-order error. Its own linear account (the
step's record: rows, residuals) is the step's without the feedforward.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from ..tasks import ComTask, FrameTask, PointTask, Task
from .stack import TaskStack

__all__ = ["CurvatureFeedforward", "miss_of_last_step", "miss_taken_off", "predicted_values"]


@kernel
def miss_taken_off(E, rows, targets, q, after, miss, costs, r, values, out):
    r"""The rows' values now, :math:`v = e + p_d` (``E[rows]`` plus every task's
    ``targets`` in turn, into ``values``), and ``out`` the wanted change ``r`` with
    the last step's miss taken off on ``rows`` when this step starts where that one
    ended (``q`` equal to ``after``, value for value): :math:`r - W (v - v_{pred})`
    with ``miss`` the prediction :math:`v_{pred}` and ``costs`` :math:`W`, or, for a
    ``costs`` of size 0, :math:`r - d` with ``miss`` the miss :math:`d = W m` itself.
    Returns whether it was taken off (``out`` is ``r`` otherwise)."""
    i = 0
    for t in targets:
        for a in range(t.size):
            values[i] = E[rows[i]] + t[a]
            i += 1
    out[:] = r
    if after.size != q.size or miss.size != rows.size:
        return False
    for j in range(q.size):
        if q[j] != after[j]:
            return False
    for i in range(rows.size):
        if costs.size:
            out[rows[i]] -= costs[i] * (values[i] - miss[i])
        else:
            out[rows[i]] -= miss[i]
    return True


@kernel
def predicted_values(values, A, rows, dq, inverse, predicted):
    r"""The step's prediction of the rows' values, :math:`v + J\,\Delta q` with
    :math:`J\,\Delta q = W^{-1} (A\,\Delta q)` on ``rows`` (``inverse``: :math:`1/W`,
    0 for a row of cost 0), into ``predicted``."""
    for i in range(rows.size):
        row = A[rows[i]]
        s = 0.0
        for j in range(dq.size):
            s += row[j] * dq[j]
        predicted[i] = values[i] + s * inverse[i]


@kernel
def miss_of_last_step(E, rows, targets, q, after, A, dq, inverse, carried, costs, r, values, out):
    r""":func:`miss_taken_off` with the last step's prediction made first: from its
    rows ``A`` and change ``dq`` (:func:`predicted_values`, with the last step's values
    still in ``values`` and ``inverse`` :math:`1/W`), taken off with ``costs``; or,
    for an ``A`` of no rows, the ``carried`` miss itself (``costs`` then of size 0,
    ``carried`` of size 0 for no miss to use). The same numbers as the two kernels one
    after the other, the prediction made at the next step instead of at the end of
    its own."""
    if A.shape[0] == 0:
        return miss_taken_off(E, rows, targets, q, after, carried, costs, r, values, out)
    predicted = np.empty(rows.size)
    predicted_values(values, A, rows, dq, inverse, predicted)
    return miss_taken_off(E, rows, targets, q, after, predicted, costs, r, values, out)


#: The task types whose first ``axis_indices.size`` rows are a position on its axes,
#: with their target on those axes as ``target_position``.
POSITION_TASKS = (PointTask, ComTask, FrameTask)


class CurvatureFeedforward:
    """The feedforward of a stack's level-0 position rows.

    Parameters
    ----------
    stack
        The controller's task stack.
    level_tasks
        How many tasks level 0 has (the first of the stack's tasks).
    """

    def __init__(self, stack: TaskStack, level_tasks: int) -> None:
        rows, self._tasks = [], []
        for i in range(level_tasks):
            task = stack.tasks[i]
            # A bounded task's rows also bound its value from the step's own wanted
            # change: left as they are.
            if isinstance(task, POSITION_TASKS) and not task.bounded:
                start = int(stack.starts[i])
                rows.append(np.arange(start, start + task.axis_indices.size))
                self._tasks.append(task)
        self.rows = np.concatenate(rows + [np.zeros(0, dtype=int)]).astype(int)
        self._sizes = [task.axis_indices.size for task in self._tasks]
        self._values = np.zeros(self.rows.size)
        # The last step's rows and change (its prediction of the rows' values is made
        # from them at the next step), the configuration it ended on and the costs it
        # was taken with (None: no step to go on from).
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._after: np.ndarray | None = None
        self._kept_costs: tuple[np.ndarray, np.ndarray, bool, int] | None = None
        self._dt = 0.0  # the last step's length
        # A corrected step's own miss, cost-weighted (its correction removed it, so the
        # next step measures none of it): the next step takes it off instead.
        self._carried: np.ndarray | None = None
        self._none = np.zeros(0)
        self._no_rows = np.zeros((0, 0))

    @property
    def active(self) -> bool:
        """Whether level 0 has rows to feed forward."""
        return self.rows.size > 0

    def _row_costs(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """The rows' costs, their inverses (0 where a cost is 0: a row not controlled
        predicts no miss), and whether they changed since the last step (made again
        only after a cost was set: :attr:`Task.costs_set` counts every one)."""
        kept = self._kept_costs
        if kept is not None and kept[3] == Task.costs_set:
            return kept[0], kept[1], False
        costs = np.concatenate(
            [np.broadcast_to(t.cost, (t.dim,))[:n] for t, n in zip(self._tasks, self._sizes)]
            + [np.zeros(0)]
        )
        inverse = np.divide(1.0, costs, out=np.zeros_like(costs), where=costs > 0)
        changed = kept is None or not np.array_equal(costs, kept[0])
        self._kept_costs = (costs, inverse, changed, Task.costs_set)
        return costs, inverse, changed

    def wanted(self, q: np.ndarray, E: np.ndarray, r: np.ndarray, dt: float) -> np.ndarray | None:
        """The step's wanted change from ``q`` with the last step's miss taken off
        (``r`` is the wanted change, ``E`` the rows' errors at ``q``, ``dt`` the step);
        None when the step has no miss to use (then :meth:`wanted` changed nothing and
        the caller corrects level 0 after the step). A step of another length than
        the last has none: the miss grows with the square of the step."""
        costs, inverse, changed = self._row_costs()
        last, carried, after = self._last, self._carried, self._after
        self._last = self._carried = None
        none = self._none
        A, dq, miss, weights = self._no_rows, none, none, costs
        if after is None or changed or dt != self._dt:
            after = none  # no miss to use: the values alone
        elif carried is not None:
            miss, weights = carried, none
        elif last is not None:
            A, dq = last
        else:
            after = none
        out = np.empty(r.size)
        targets = tuple([task.target_position for task in self._tasks])
        taken = miss_of_last_step(E, self.rows, targets, q, after, A, dq, inverse, miss,
                                  weights, r, self._values, out)  # fmt: skip
        return out if taken else None

    def predict(self, q_next: np.ndarray, A: np.ndarray, dq: np.ndarray, dt: float) -> None:
        r"""Keep what the next step predicts the rows' values from, :math:`p + J\,\Delta q`
        (:func:`miss_of_last_step`): this step's rows ``A`` (cost-weighted, :math:`W J`)
        at its start and its change ``dq``, for the next step from ``q_next`` of the
        same length ``dt``; rows of cost 0 (not controlled) predict no miss. All three
        are kept as they are: the caller hands over arrays nothing writes again."""
        self._last, self._dt, self._after = (A, dq), dt, q_next

    def carry(self, q_next: np.ndarray, miss: np.ndarray) -> None:
        """After a step whose level 0 was corrected to ``q_next``: the next step from
        there takes off the step's own ``miss`` (its curvature error :math:`d` on
        level 0's rows, cost-weighted, as the correction measured it)."""
        self._carried = miss[self.rows]
        self._last = None
        self._after = q_next  # as predict's, kept as it is
