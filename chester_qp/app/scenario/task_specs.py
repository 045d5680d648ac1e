"""A scenario's tasks: what each ``[tasks.NAME]`` table builds and what a run does with it.

The table's ``type`` says what the task is; :data:`TASK_KINDS` maps every type to the
function that reads its table, and is the one list of the types a file may give. The
tasks themselves are chester_qp's :class:`~chester_qp.PointTask` and
:class:`~chester_qp.PostureTask`, which check their own settings (gain, cost, axes,
targets); the scenario only names the file and table when they refuse one.

A spec pairs the task with what the scenario knows of it: its level and, for a point
task, its goal. A run asks every spec for its targets before each step and for its
error after it, without asking what kind of task it holds.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import mink
import numpy as np

from ...errors import InvalidInputError, ScenarioError
from ...model.robot import Robot
from ...tasks import PointTask, PostureTask
from .goals import read_goals
from .tables import Table
from .trajectories import JointMotion, PointGoal

__all__ = ["TASK_KINDS", "PointSpec", "PostureSpec", "TaskSpec", "read_tasks"]


@dataclass
class PointSpec:
    """A point task of a scenario and its goal.

    Attributes
    ----------
    name
        The task's name (the table's name in the file).
    level
        Its priority level, 0 first.
    task
        The task; every controller built for the scenario shares it.
    goal
        Where the point is wanted over time (set once every goal of the file is read).
    """

    kind: ClassVar[str] = "point"
    name: str
    level: int
    task: PointTask
    goal: PointGoal | None = None

    def copy(self, memo: dict[int, Any]) -> PointSpec:
        """The spec with a copy of its task (``memo``: :func:`copy.deepcopy`'s, holding
        what stays shared); the goal, which does not change, is shared."""
        return replace(self, task=copy.deepcopy(self.task, memo))

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of the goal at ``t``."""
        if self.goal is None:
            raise ScenarioError(f"point task {self.name!r} has no goal")
        return self.goal(t)

    def set_target(self, t_previous: float, t: float) -> None:
        """The target for the step from ``t_previous`` to ``t``: the goal's position at
        ``t_previous`` (where the configuration is) and its velocity at ``t``."""
        position, _ = self.goal_at(t_previous)
        _, velocity = self.goal_at(t)
        self.task.set_target(position, velocity)

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """:math:`p(q) - p_d(t)` on the task's axes, at the configuration."""
        goal, _ = self.goal_at(t)
        return self.task.on_axes(self.task.position(configuration) - goal)


@dataclass
class PostureSpec:
    """A posture task of a scenario: its joints keep the file's targets.

    Attributes
    ----------
    name, level, task
        As for :class:`PointSpec`.
    """

    kind: ClassVar[str] = "posture"
    name: str
    level: int
    task: PostureTask

    def copy(self, memo: dict[int, Any]) -> PostureSpec:
        """The spec with a copy of its task (see :meth:`PointSpec.copy`)."""
        return replace(self, task=copy.deepcopy(self.task, memo))

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """A posture has no point goal: an :class:`~chester_qp.InvalidInputError`."""
        raise InvalidInputError(f"{self.name!r} is a posture task: it has no point goal")

    def set_target(self, t_previous: float, t: float) -> None:
        """Nothing: a posture's targets do not move."""

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """:math:`q_S - q_d` at the configuration."""
        return configuration.data.qpos[self.task.dofs(configuration.model)] - self.task.target


TaskSpec = PointSpec | PostureSpec

# Point specs whose goal is still to be read, with their goal tables, by name.
_Goals = dict[str, tuple[PointSpec, Table]]


def _level(table: Table) -> int:
    level = table.get("level", int)
    if level < 0:
        raise table.error("level", f"must be >= 0, got {level}")
    return level


def _point(table: Table, name: str, robot: Robot, goals: _Goals) -> TaskSpec:
    table.allow("type", "level", "frame", "relative_to", "axes", "gain", "cost", "goal")
    level = _level(table)
    frame = table.value("frame")
    table.resolve("frame", robot.body_id)
    relative_to = table.value("relative_to", None)
    if relative_to is not None:
        table.resolve("relative_to", robot.body_id)
    with table.checking():
        task = PointTask(
            frame,
            relative_to,
            axes=table.value("axes", "xyz"),
            gain=table.value("gain"),
            cost=table.value("cost", 1.0),
            name=name,
        )
    spec = PointSpec(name, level, task)
    goals[name] = (spec, table.table("goal"))
    return spec


def _posture(table: Table, name: str, robot: Robot, goals: _Goals) -> TaskSpec:
    table.allow("type", "level", "gain", "cost", "targets")
    level = _level(table)
    targets = table.table("targets")
    for joint in targets.data:
        targets.resolve(joint, robot.joint_index, joint)
    with table.checking():
        task = PostureTask(
            dict(targets.data), gain=table.value("gain"), cost=table.value("cost", 1.0), name=name
        )
    return PostureSpec(name, level, task)


#: The ``type`` of a ``[tasks.NAME]`` table → the function that reads it. A reader
#: returns the spec; a point reader also leaves its goal table to be read once every
#: task is known (a goal may follow another task's).
TASK_KINDS: Mapping[str, Callable[[Table, str, Robot, _Goals], TaskSpec]] = {
    "point": _point,
    "posture": _posture,
}


def read_tasks(
    table: Table, robot: Robot, q_start: np.ndarray, motions: Mapping[str, JointMotion]
) -> list[TaskSpec]:
    """The ``[tasks]`` table: one spec per task, in the file's order.

    Parameters
    ----------
    table
        The ``[tasks]`` table.
    robot
        The robot the names refer to.
    q_start, motions
        The start configuration and the prescribed joints' motions, which goals use.
    """
    if not table.data:
        raise table.error("tasks", "a scenario needs at least one task")
    specs = []
    goals: _Goals = {}
    for name in table.data:
        if not name.strip() or name != name.strip():
            raise table.error(
                repr(name), "a task's name must be non-empty, without spaces at either end"
            )
        task = table.table(name)
        spec = TASK_KINDS[task.choice("type", list(TASK_KINDS))](task, name, robot, goals)
        if spec.task.name != name:  # the run records a task under its table's name
            raise task.error(None, f"the task took the name {spec.task.name!r} instead")
        specs.append(spec)
    read = read_goals(
        {name: goal for name, (_, goal) in goals.items()},
        {name: spec.task for name, (spec, _) in goals.items()},
        robot,
        q_start,
        motions,
    )
    for name, (spec, _) in goals.items():
        spec.goal = read[name]
    return specs
