"""The task stack's rows, laid out once and filled at every step.

A controller's levels are stacked into one matrix ``A`` (rows × joints) and one vector
``r``; each task owns a fixed slice of rows and each level a fixed range. Point tasks
are evaluated together (:class:`~chester_qp.kinematics.FrameBatch`), any other task by
its own :func:`~chester_qp.tasks.task_rows`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import numpy as np

from ..kernels import point_rows, posture_rows
from ..model.frames import FrameBatch
from ..tasks import PointTask, PostureTask, task_rows

__all__ = ["TaskStack"]


class TaskStack:
    """Row layout and evaluation of a controller's levels.

    Parameters
    ----------
    levels
        The tasks, by level.
    model
        The MuJoCo model the tasks run on.
    columns
        For every point task (in stack order), the joints it may move; condition
        numbers are taken over those columns.
    """

    def __init__(
        self,
        levels: Sequence[Sequence[mink.Task]],
        model,
        columns: Sequence[np.ndarray],
    ) -> None:
        self.tasks = [t for level in levels for t in level]
        self.nv = model.nv
        # A mink task's cost has one entry per row of its error (and a target need not
        # be set yet to know it).
        sizes = [int(getattr(task, "dim", None) or np.size(task.cost)) for task in self.tasks]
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
        # Point tasks: which rows of the batch's (n, 3) output go where in A.
        self.points = [i for i, t in enumerate(self.tasks) if isinstance(t, PointTask)]
        # Postures: their rows are a constant selection; only the wanted change moves.
        self.postures = [
            (i, self.starts[i] + np.arange(t.dim, dtype=np.int64), t.dofs(model).astype(np.int64))
            for i, t in enumerate(self.tasks)
            if isinstance(t, PostureTask)
        ]
        self.others = [
            i for i, t in enumerate(self.tasks) if not isinstance(t, (PointTask, PostureTask))
        ]
        self.batch = None
        if self.points:
            points = [self.tasks[i] for i in self.points]
            bodies, refs = zip(*(t._ids(model) for t in points))
            self.batch = FrameBatch(model, bodies, refs)
            self._point_tasks = points
            # Every point row: (task, axis, index on the task's axes, row of the stack).
            self._row_map = np.array(
                [
                    (k, axis, local, self.starts[i] + local)
                    for k, (i, t) in enumerate(zip(self.points, points))
                    for local, axis in enumerate(t._rows)
                ],
                dtype=np.int64,
            )
            self._condition_groups = self._group_for_condition(points, columns)

    @staticmethod
    def _group_for_condition(points: Sequence[PointTask], columns: Sequence[np.ndarray]):
        """Point tasks grouped by (rows, columns) shape, for one batched SVD per group."""
        groups: dict[tuple[int, int], list[int]] = {}
        for k, (task, cols) in enumerate(zip(points, columns)):
            groups.setdefault((task.dim, len(cols)), []).append(k)
        result = []
        for (m, c), members in groups.items():
            tasks = np.array(members)
            rows = np.array([points[k]._rows for k in members]).reshape(len(members), m)
            cols = np.array([columns[k] for k in members], dtype=int).reshape(len(members), c)
            result.append((m, c, tasks, rows, cols))
        return result

    def evaluate(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""``(A, r)``: every task's cost-weighted rows and wanted change (new arrays at
        every call, so that a step's record may keep them)."""
        A, r = np.zeros((self.rows, self.nv)), np.empty(self.rows)
        if self.batch is not None:
            positions, jacobians = self.batch.evaluate(configuration.data)
            # Targets, gains and costs are read at every step: a user may retune a
            # task live. (Read past the properties, which checked them when set.)
            tasks = self._point_tasks
            point_rows(
                positions,
                jacobians,
                self._row_map,
                tuple([t._target_position for t in tasks]),
                tuple([t._target_velocity for t in tasks]),
                tuple([t._cost for t in tasks]),
                tuple([t._gain for t in tasks]),
                dt,
                A,
                r,
            )
        qpos = configuration.data.qpos
        for i, rows, dofs in self.postures:
            task = self.tasks[i]
            posture_rows(
                qpos,
                dofs,
                rows,
                task._cost,
                task._gain,
                task._target,
                task._target_velocity,
                dt,
                A,
                r,
            )
        for i in self.others:
            jac, wanted = task_rows(self.tasks[i], configuration, dt)
            A[self.task_slices[i]] = jac
            r[self.task_slices[i]] = wanted
        return A, r

    def task_norms(self, values: np.ndarray) -> np.ndarray:
        """Norm of every task's slice of a stacked vector."""
        return np.sqrt(np.add.reduceat(values * values, self.starts))

    def snapshot(self) -> np.ndarray | None:
        """A copy of the point tasks' Jacobians as last evaluated."""
        return None if self.batch is None else self.batch.jacobians.copy()

    def condition_numbers(self, jacobians: np.ndarray | None = None) -> np.ndarray:
        """Condition number of every point task's Jacobian over its columns:
        ``σ_max/σ_min``, ``inf`` if it has fewer columns than rows or no rank.

        ``jacobians`` is a :meth:`snapshot`; by default the last evaluation.
        """
        cond = np.full(len(self.points), np.inf)
        if self.batch is None:
            return cond
        if jacobians is None:
            jacobians = self.batch.jacobians
        for m, c, tasks, rows, cols in self._condition_groups:
            if c < m or c == 0:
                continue
            J = jacobians[tasks[:, None, None], rows[:, :, None], cols[:, None, :]]
            # σ² are the eigenvalues of J Jᵀ (m × m, m ≤ c): cheaper than an SVD here.
            sigma2 = np.linalg.eigvalsh(J @ J.transpose(0, 2, 1))
            ok = sigma2[:, 0] > 1e-16 * sigma2[:, -1]
            cond[tasks[ok]] = np.sqrt(sigma2[ok, -1] / sigma2[ok, 0])
        return cond
