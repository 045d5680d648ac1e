"""The task stack's rows, laid out once and filled at every step.

A controller's levels are stacked into one matrix ``A`` (rows × joints) and one vector
``r``; each task owns a fixed slice of rows and each level a fixed range. Tasks of one
type are evaluated together by their type's :class:`~chester_qp.tasks.TaskRows`, after
one pass of frame kinematics for all of them
(:class:`~chester_qp.model.frames.FrameRequests`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import mink
import mujoco
import numpy as np

from ..kernels import squares_finite
from ..model.frames import FrameRequests
from ..tasks import Task, TaskRows, row_count, rows_type_of
from .linalg import condition_numbers

__all__ = ["TaskStack"]


class TaskStack:
    """Row layout and evaluation of a controller's levels.

    Parameters
    ----------
    levels
        The tasks, by level.
    model
        The MuJoCo model the tasks run on.
    """

    def __init__(self, levels: Sequence[Sequence[mink.Task]], model: mujoco.MjModel) -> None:
        self.tasks = [t for level in levels for t in level]
        self.nv = model.nv
        sizes = [row_count(task, model) for task in self.tasks]
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        self.sizes = np.array(sizes, dtype=int)
        self.rows = int(np.sum(sizes))
        self.task_slices = [slice(s, s + n) for s, n in zip(self.starts, self.sizes)]
        self.level_slices = []
        first = 0
        for level in levels:
            last = first + len(level)
            self.level_slices.append(
                slice(int(self.starts[first]), int(self.starts[last - 1] + self.sizes[last - 1]))
            )
            first = last
        # Tasks of one type are evaluated together, in the order types first appear.
        by_type: dict[type[TaskRows[Any]], list[int]] = {}
        for i, task in enumerate(self.tasks):
            by_type.setdefault(rows_type_of(task), []).append(i)
        self.frames = FrameRequests(model)
        self.groups = [
            kind([self.tasks[i] for i in members], self.starts[members], model, self.frames)
            for kind, members in by_type.items()
        ]
        self.frames.build()
        # The one pass of frame kinematics of every step (None: no task reads frames).
        self._batch = self.frames.batch
        self._lay_out_bounds(levels)

    def _lay_out_bounds(self, levels: Sequence[Sequence[mink.Task]]) -> None:
        """Which rows of every level are equalities (tasks that track their target)
        and which bound a value (bounded tasks), fixed when the stack is built."""
        bounded = [isinstance(t, Task) and t.bounded for t in self.tasks]
        tracking = [not isinstance(t, Task) or t.tracks for t in self.tasks]
        #: The tasks that bound their values, in stack order.
        self.bounded_tasks = [i for i, b in enumerate(bounded) if b]
        self.has_bounds = bool(self.bounded_tasks)
        #: Every level's equality rows: its slice when all its tasks track.
        self.equality_rows: list[slice | np.ndarray] = []
        #: Every level's bounded rows, as a slice of :meth:`bounds`' rows.
        self.bound_slices: list[slice] = []
        first, start = 0, 0
        for level, rows in zip(levels, self.level_slices):
            members = range(first, first + len(level))
            if all(tracking[i] for i in members):
                self.equality_rows.append(rows)
            else:
                self.equality_rows.append(
                    np.concatenate(
                        [
                            np.arange(self.starts[i], self.starts[i] + self.sizes[i])
                            for i in members
                            if tracking[i]
                        ]
                        + [np.zeros(0, dtype=int)]
                    )
                )
            count = sum(int(self.sizes[i]) for i in members if bounded[i])
            self.bound_slices.append(slice(start, start + count))
            start += count
            first += len(level)
        self.bound_rows = np.concatenate(
            [np.arange(self.starts[i], self.starts[i] + self.sizes[i]) for i in self.bounded_tasks]
            + [np.zeros(0, dtype=int)]
        ).astype(int)

    def bounds(
        self, E: np.ndarray, dt: float, weighted: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""``(lo, hi)`` of the bounded tasks' rows this step, ``lo ≤ A[bound_rows] Δq ≤ hi``
        (see :meth:`chester_qp.tasks.Task.bound_rows`), from the errors ``E`` of
        :meth:`evaluate_errors`; ``∓inf`` where a row has no bound this step."""
        los, his = [], []
        for i in self.bounded_tasks:
            task = cast(Task, self.tasks[i])
            cost = task.cost if weighted else np.ones(task.dim)
            lo, hi = task.bound_rows(E[self.task_slices[i]], dt, cost)
            los.append(lo)
            his.append(hi)
        if not los:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(los), np.concatenate(his)

    def row_labels(self) -> list[str]:
        """A label for every bounded row (see :meth:`bounds`)."""
        return [
            cast(Task, self.tasks[i]).row_label(k)
            for i in self.bounded_tasks
            for k in range(self.sizes[i])
        ]

    @property
    def needs_com(self) -> bool:
        """Whether an evaluation reads MuJoCo's own Jacobians (mink tasks, or frames on
        ball and free joints), which need ``mj_comPos`` after the kinematics."""
        return self.frames.needs_com or any(group.needs_com for group in self.groups)

    @property
    def needs_constraints(self) -> bool:
        """Whether an evaluation may read MuJoCo's rows of the model's equality
        constraints (mink tasks), which ``mj_makeConstraint`` makes."""
        return any(group.needs_constraints for group in self.groups)

    def evaluate(
        self, configuration: mink.Configuration, dt: float, weighted: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""``(A, r)``: every task's rows and wanted change, cost-weighted unless
        ``weighted`` is false (new arrays at every call, so that a step's record may
        keep them)."""
        A, r, _ = self.evaluate_errors(configuration, dt, weighted)
        return A, r

    def evaluate_errors(
        self,
        configuration: mink.Configuration,
        dt: float,
        weighted: bool = True,
        errors: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, r, E)``: :meth:`evaluate`'s rows with every row's error ``E``, written
        into ``errors`` if given (``(rows,)``: a caller that does not keep ``E`` saves
        a new array per step)."""
        A, r = np.zeros((self.rows, self.nv)), np.empty(self.rows)
        E = np.zeros(self.rows) if errors is None else errors
        self.evaluate_into(configuration, dt, weighted, A, r, E)
        return A, r, E

    def task_norms(self, values: np.ndarray) -> np.ndarray:
        """Norm of every task's slice of a stacked vector."""
        return np.sqrt(np.add.reduceat(values * values, self.starts))

    def non_finite(self, r: np.ndarray) -> list[int]:
        """Tasks whose wanted change is not finite, or so large that its square is not."""
        return [i for i, rows in enumerate(self.task_slices) if not squares_finite(r[rows])]

    def condition_blocks(
        self, A: np.ndarray, tasks: Sequence[int], columns: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """The Jacobians of ``tasks`` over their ``columns``, from the stack's
        cost-weighted rows ``A`` (rows of cost 0 are not controlled and are left out):
        the matrices :meth:`condition_numbers` takes the condition numbers of."""
        blocks = []
        for i, cols in zip(tasks, columns):
            rows = A[self.task_slices[i]]
            cost = np.asarray(getattr(self.tasks[i], "cost", 1.0), dtype=float)
            if cost.shape == rows.shape[:1] and bool(np.all(cost > 0)):
                blocks.append(rows[:, cols] / cost[:, None])  # every row kept, sooner
                continue
            cost = np.broadcast_to(cost, (rows.shape[0],))
            kept = cost > 0
            blocks.append(rows[kept][:, cols] / cost[kept, None])
        return blocks

    def condition_numbers(
        self, A: np.ndarray, tasks: Sequence[int], columns: Sequence[np.ndarray]
    ) -> np.ndarray:
        """Condition number of the Jacobians of ``tasks`` over their ``columns``
        (:meth:`condition_blocks`; see
        :func:`~chester_qp.control.linalg.condition_numbers`)."""
        return condition_numbers(self.condition_blocks(A, tasks, columns))

    def evaluate_into(
        self,
        configuration: mink.Configuration,
        dt: float,
        weighted: bool,
        A: np.ndarray,
        r: np.ndarray,
        E: np.ndarray,
    ) -> None:
        """:meth:`evaluate_errors` into the caller's own arrays, for a stepper that
        keeps them from step to step instead of taking new ones.

        Parameters
        ----------
        configuration
            The configuration, its kinematics up to date.
        dt, weighted
            As for :meth:`evaluate`.
        A
            ``(rows, nv)``, all zeros when called (every task type writes only the
            entries of its own rows that it uses): gets every task's rows.
        r, E
            ``(rows,)``: get every row's wanted change and error.
        """
        if self._batch is not None:
            self._batch.evaluate(configuration.data)
        for group in self.groups:
            group.evaluate(configuration, self.frames, dt, weighted, A, r, E)
