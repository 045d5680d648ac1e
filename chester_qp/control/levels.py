"""Checks of a controller's levels of tasks, before anything is laid out."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import mink

from ..errors import TaskDefinitionError
from ..model.robot import Robot
from ..tasks import check_task, task_name
from .reduction import Reduction

__all__ = ["check_levels", "check_tasks_can_move"]


def check_levels(levels: object, robot: Robot) -> tuple[list[list[mink.Task]], list[str]]:
    """The levels as lists, and every task's name; refuses empty levels, tasks that
    are not tasks or stand twice, and repeated names."""
    if isinstance(levels, (str, bytes)) or not isinstance(levels, Sequence) or not levels:
        raise TaskDefinitionError("levels must be a non-empty list of lists of tasks")
    # Every task is a mink.Task (chester_qp's are too) once check_task has passed it.
    checked: list[list[mink.Task]] = []
    for k, level in enumerate(levels):
        if isinstance(level, mink.Task) or not isinstance(level, Sequence):
            raise TaskDefinitionError(
                f"level {k} must be a list of tasks, got {type(level).__name__}: "
                "write levels=[[task_a, task_b], [task_c]]"
            )
        if not level:
            raise TaskDefinitionError(f"level {k} is empty: every level needs a task")
        checked.append(list(level))
    tasks = [task for level in checked for task in level]
    names = [task_name(t, i) for i, t in enumerate(tasks)]
    for task, name in zip(tasks, names):
        check_task(task, robot, name)
    seen: set[int] = set()
    for task in tasks:
        if id(task) in seen:
            raise TaskDefinitionError(f"{task!r} stands in the stack twice")
        seen.add(id(task))
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise TaskDefinitionError(f"task names must be unique; repeated: {dupes}")
    return checked, names


def check_tasks_can_move(
    tasks: Sequence[object], names: Sequence[str], robot: Robot, reduction: Reduction
) -> None:
    """Refuse a native task whose every joint is fixed (it could never move); warn when
    a task that selects joints names some fixed ones (those rows cannot be served)."""
    for name, task in zip(names, tasks):
        moving = getattr(task, "moving_dofs", None)
        if moving is None:  # a mink task: its Jacobian is its own business
            continue
        dofs = moving(robot)
        fixed = [reduction.dofs.names[j] for j in dofs if reduction.fixed.is_fixed[j]]
        if len(fixed) == len(dofs):
            raise TaskDefinitionError(
                f"task {name!r} ({task!r}): every joint that moves it, {fixed}, is locked "
                "or prescribed; it can never move"
            )
        if fixed and getattr(task, "selects_joints", False):
            warnings.warn(
                f"task {name!r}: joints {fixed} are locked or prescribed; their rows "
                "cannot be served",
                stacklevel=4,
            )
