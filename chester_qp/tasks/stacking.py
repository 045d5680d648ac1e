"""How a stack sees any task: one of chester_qp's own or a plain :class:`mink.Task`.

This is the only place that tells the two apart; the stack and the steppers call the
functions here and the :class:`~chester_qp.tasks.base.TaskRows` they return.
"""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np

from ..errors import TaskDefinitionError
from ..model.robot import Robot
from .base import Task, TaskRows
from .mink_task import MinkTaskRows, check_mink_task, mink_task_rows

__all__ = ["check_task", "row_count", "rows_type_of", "task_name", "task_rows"]


def task_name(task: object, index: int) -> str:
    """A task's name for records: its ``name`` attribute, else class and position."""
    return getattr(task, "name", None) or f"{type(task).__name__}_{index}"


def check_task(task: object, robot: Robot, name: str) -> None:
    """Check a task against a robot (raises ``ChesterError``)."""
    if isinstance(task, Task):
        task.check(robot)
    elif isinstance(task, mink.Task):
        check_mink_task(task, name)
    else:
        raise TaskDefinitionError(
            f"{task!r} is not a task: use a chester_qp task (cq.PointTask, cq.PostureTask, "
            "...) or any mink.Task (tasks that only give a Hessian, mink.BaseTask, cannot "
            "be prioritised)"
        )


def rows_type_of(task: mink.Task) -> type[TaskRows[Any]]:
    """The compiled evaluation that serves ``task`` in a stack."""
    return task.rows_type if isinstance(task, Task) else MinkTaskRows


def row_count(task: mink.Task, model: mujoco.MjModel) -> int:
    """Number of rows ``task`` takes in a stack."""
    return task.dim if isinstance(task, Task) else mink_task_rows(task, model)


def task_rows(
    task: mink.Task, configuration: mink.Configuration, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Rows and wanted change :math:`(J, r)` of any task alone, for a step of ``dt``.

    chester_qp's tasks give their own; a plain :class:`mink.Task` gives mink's
    residual :math:`(\mathrm{cost}\odot J,\ -\mathrm{cost}\odot \alpha e)` (without its
    Levenberg–Marquardt rows).
    """
    if isinstance(task, Task):
        return task.rows(configuration, dt)
    jac, wanted, _ = task.compute_qp_residual(configuration)
    return jac, wanted
