r"""The damping task: the smallest step, a regularisation for the last level.

.. math:: e = 0,\quad J = I_{n_v},\quad r = 0

Its rows ask every dof to stay still, :math:`\|W\Delta q\|^2`: in the last level,
they pick, of the steps the levels above leave open, the shortest (weighted by the
cost), and keep that level's problem well posed wherever no other task reaches.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np

from ..errors import TaskDefinitionError, as_number, as_numbers
from ..jit import kernel
from ..model.frames import FrameRequests
from ..model.robot import Robot
from .base import Task, TaskRows

__all__ = ["DampingRows", "DampingTask", "damping_rows"]


@kernel
def damping_rows(start, cost, A, r, E):
    r"""The stack's rows of a damping task from row ``start``: :math:`A_{start+i,\,i} =
    c_i`, :math:`r = 0`, :math:`e = 0` (NumPy: ``A[start:start+nv] = np.diag(cost)``)."""
    for i in range(cost.size):
        A[start + i, i] = cost[i]
        r[start + i] = 0.0
        E[start + i] = 0.0


class DampingTask(Task):
    r"""Every dof toward standing still: :math:`e = 0`, :math:`J = I`, :math:`r = 0`.

    The rows are :math:`W\Delta q \approx 0`, ``nv`` of them (one per dof of the
    model the task meets). Put it in the last level as a regularisation: it picks the
    smallest step among those the levels above leave equally good.

    Parameters
    ----------
    cost
        Weight of the rows: one number for every dof, or one per dof (then the task
        fits models with that many dofs only).
    name
        Name used in records.
    """

    linear = True

    def __init__(
        self, cost: float | Sequence[float] | np.ndarray = 1.0, name: str = "damping"
    ) -> None:
        self._uniform: float | None = None  # the one cost of every dof, if one was given
        # The rows are known when the task meets a model (check, or mink's solve_ik):
        # one per dof. Until then, one row, or one per cost given.
        super().__init__(name, int(np.size(cost)) or 1, 0.0, cost)
        # mink's constructor sets the cost again, as an array: one number stays one.
        if np.ndim(cost) == 0:
            self.cost = cost

    def _checked_cost(self, value: float | Sequence[float] | np.ndarray) -> np.ndarray:
        if np.ndim(value) == 0:
            self._uniform = as_number(
                value, f"{self.label}: cost", TaskDefinitionError, minimum=0.0
            )
            return np.full(self._dim, self._uniform)
        array = as_numbers(
            value, self._dim, f"{self.label}: cost (one number or one per dof)",
            TaskDefinitionError, minimum=0.0,
        )  # fmt: skip
        self._uniform = None
        return array

    def fit(self, nv: int) -> None:
        """Lay the task out for a model of ``nv`` dofs (a cost per dof must have as
        many values)."""
        if self._uniform is not None:
            self._dim = int(nv)
            self._cost = np.full(self._dim, self._uniform)
        elif self._dim != nv:
            raise TaskDefinitionError(
                f"{self.label}: cost has {self._dim} values, one per dof, but the model "
                f"has {nv} dofs"
            )

    @property
    def target_velocity(self) -> np.ndarray:
        """Zero on every row."""
        return np.zeros(self.dim)

    def check(self, robot: Robot) -> None:
        """Lay the task out for the robot's dofs."""
        self.fit(robot.mj_model.nv)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """Every dof."""
        return np.arange(robot.mj_model.nv)

    def _evaluate_alone(
        self, configuration: mink.Configuration, dt: float, weighted: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.fit(configuration.model.nv)  # mink's solve_ik passes any model
        return super()._evaluate_alone(configuration, dt, weighted)

    def __repr__(self) -> str:
        cost = self._uniform if self._uniform is not None else self.cost.tolist()
        return f"DampingTask(cost={cost}, name={self.name!r})"


class DampingRows(TaskRows[DampingTask]):
    """Every damping task of a stack, ``nv`` rows each."""

    def __init__(
        self,
        tasks: Sequence[DampingTask],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        for task in tasks:
            if task.dim != model.nv:
                raise TaskDefinitionError(
                    f"{task.label}: laid out for {task.dim} dofs, the model has "
                    f"{model.nv}; check it against the robot first (cq.Controller does)"
                )
        self._ones = np.ones(model.nv)

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The damping tasks' rows (see :class:`TaskRows`)."""
        for task, start in zip(self.tasks, self.starts):
            damping_rows(start, task.cost if weighted else self._ones, A, r, E)


DampingTask.rows_type = DampingRows
