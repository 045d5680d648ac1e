"""Where a scenario wants each point, over time: the ``goal`` tables of its point tasks.

A goal table's ``kind`` names a point goal of :mod:`.trajectories`; :data:`POINT_GOALS`
maps every kind to the function that reads its table, and is the one list of the
kinds a file may give. Every kind takes

- ``at``: the point the goal is built around, ``"zero"`` (where the task's frame is at
  ``q = 0``), ``"start"`` (where it is at the start configuration) or ``[x, y, z]``
  in the task's ``relative_to`` frame;
- ``rotate_by = JOINT`` and ``axis``: turn the goal's shape by a prescribed joint's
  value about that axis.

A ``"relative"`` goal follows another point task's goal; :func:`read_goals` reads
every goal after the one it follows and refuses goals that follow each other round.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ...errors import check_name
from ...model.robot import Robot
from ...tasks import PointTask
from .tables import Table
from .trajectories import (
    Ellipse,
    FigureEight,
    Hold,
    JointMotion,
    PointGoal,
    Relative,
    Rotation,
)

__all__ = ["POINT_GOALS", "GoalContext", "read_goals"]

_COMMON = ("kind", "at", "rotate_by", "axis")


@dataclass(frozen=True)
class GoalContext:
    """What a goal table may refer to.

    Attributes
    ----------
    robot
        The robot, for the positions ``at`` names.
    q_start
        The start configuration (``at = "start"``).
    motions
        The prescribed joints' motions (``rotate_by``).
    tasks
        The point tasks by name (``to`` of a relative goal).
    goal
        The goal of a point task by name, read on first use.
    """

    robot: Robot
    q_start: np.ndarray
    motions: Mapping[str, JointMotion]
    tasks: Mapping[str, PointTask]
    goal: Callable[[str], PointGoal]


def _position_at(table: Table, task: PointTask, context: GoalContext) -> np.ndarray:
    """The point ``at`` names, for ``task``'s frame in its ``relative_to`` frame."""
    at = table.get("at", (str, list), "zero")
    if isinstance(at, list):
        return table.vector("at")
    if at not in ("zero", "start"):
        raise table.error("at", f"unknown value {at!r}; valid: zero, start, or [x, y, z]")
    q = np.zeros(context.robot.nq) if at == "zero" else context.q_start
    return context.robot.frame_position(q, task.frame, task.relative_to)


def _rotation(table: Table, motions: Mapping[str, JointMotion]) -> Rotation | None:
    """The rotation ``rotate_by`` and ``axis`` give, if any."""
    if not table.has("rotate_by"):
        if table.has("axis"):
            raise table.error("axis", "goes with rotate_by")
        return None
    joint = table.get("rotate_by", str)
    if joint not in motions:
        raise table.error(
            "rotate_by",
            f"{joint!r} is not a prescribed joint with a time function; "
            f"valid: {', '.join(motions) or 'none'}",
        )
    with table.checking("axis"):
        return Rotation(motions[joint], table.value("axis"))


def _hold(table: Table, task: PointTask, context: GoalContext) -> PointGoal:
    table.allow(*_COMMON)
    if _rotation(table, context.motions) is not None:
        raise table.error("rotate_by", "a hold goal has nothing to rotate")
    return Hold(_position_at(table, task, context))


def _ellipse(table: Table, task: PointTask, context: GoalContext) -> PointGoal:
    table.allow(*_COMMON, "omega", "sin", "cos", "offset")
    rotation = _rotation(table, context.motions)
    return Ellipse(
        _position_at(table, task, context),
        table.vector("sin"),
        table.vector("cos"),
        table.number("omega"),
        table.vector("offset", default=None),
        rotation,
    )


def _figure_eight(table: Table, task: PointTask, context: GoalContext) -> PointGoal:
    table.allow(*_COMMON, "omega", "width", "height")
    rotation = _rotation(table, context.motions)
    return FigureEight(
        _position_at(table, task, context),
        table.vector("width"),
        table.vector("height"),
        table.number("omega"),
        rotation,
    )


def _relative(table: Table, task: PointTask, context: GoalContext) -> PointGoal:
    table.allow(*_COMMON, "to")
    rotation = _rotation(table, context.motions)
    other = table.value("to")
    with table.checking("to"):
        check_name("point task", other, context.tasks, show_all=True)
    # The same ``at`` for both: the goal keeps the two frames' distance there.
    vector = _position_at(table, task, context) - _position_at(table, context.tasks[other], context)
    return Relative(context.goal(other), vector, rotation)


#: The ``kind`` of a goal table → the function that reads it.
POINT_GOALS: Mapping[str, Callable[[Table, PointTask, GoalContext], PointGoal]] = {
    "hold": _hold,
    "ellipse": _ellipse,
    "figure_eight": _figure_eight,
    "relative": _relative,
}


def read_goals(
    tables: Mapping[str, Table],
    tasks: Mapping[str, PointTask],
    robot: Robot,
    q_start: np.ndarray,
    motions: Mapping[str, JointMotion],
) -> dict[str, PointGoal]:
    """The goal of every point task.

    Parameters
    ----------
    tables
        Every point task's goal table, by task name.
    tasks
        The point tasks, by name.
    robot, q_start, motions
        The robot, the start configuration and the prescribed joints' motions.

    Returns
    -------
    dict
        ``{task name: goal}``, in the order of ``tables``.
    """
    goals: dict[str, PointGoal] = {}
    reading: set[str] = set()

    def goal(name: str) -> PointGoal:
        if name not in goals:
            table = tables[name]
            if name in reading:
                raise table.error("to", f"goals refer to each other in a cycle at {name!r}")
            reading.add(name)
            kind = table.choice("kind", list(POINT_GOALS))
            goals[name] = POINT_GOALS[kind](table, tasks[name], context)
        return goals[name]

    context = GoalContext(robot, q_start, motions, tasks, goal)
    for name in tables:
        goal(name)
    return {name: goals[name] for name in tables}
