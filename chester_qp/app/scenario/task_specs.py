"""A scenario's tasks: what each ``[tasks.NAME]`` table builds and what a run does with it.

The table's ``type`` says what the task is; :data:`TASK_KINDS` maps every type to the
function that reads its table, and is the one list of the types a file may give. The
tasks themselves are chester_qp's :class:`~chester_qp.PointTask` and
:class:`~chester_qp.PostureTask`, which check their own settings (gain, cost, axes,
targets); the scenario only names the file and table when they refuse one.

A spec pairs the task with what the scenario knows of it: its level and, for a point
task, its goal. A run asks every spec for its targets before each step and for its
error after it, without asking what kind of task it holds.

Point and posture tasks may bound their values (``lower``, ``upper``: one number or
one per row; ``track = false`` for a task that only bounds, which then needs no goal):
their error is then how far their value lies outside its bounds. A
``collision_avoidance`` task keeps pairs of collision shapes apart at its level
(:class:`~chester_qp.CollisionAvoidance`); its error is how far its pairs come within
``min_distance``. The same keys, in ``[[constraints.collision_avoidance]]``, make it a
hard constraint (:func:`read_collision_constraints`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar, TypeVar, cast

import mink
import mujoco
import numpy as np

from ...constraints import CollisionAvoidance
from ...errors import InvalidInputError, ScenarioError
from ...model.robot import Robot
from ...tasks import ComTask, DampingTask, FrameTask, PointTask, PostureTask, Task
from ...tasks.frame import rotation_target, so3_log
from .goals import read_goals
from .tables import Table
from .trajectories import JointMotion, PointGoal

__all__ = [
    "TASK_KINDS",
    "CollisionSpec",
    "ComSpec",
    "DampingSpec",
    "FrameSpec",
    "PointSpec",
    "PostureSpec",
    "TaskSpec",
    "read_collision_constraints",
    "read_tasks",
]


def bound_excess(task: Task, value: np.ndarray) -> np.ndarray:
    """How far every row's value lies outside the task's bounds (0 within)."""
    return np.maximum(np.maximum(task.lower - value, value - task.upper), 0.0)


_Spec = TypeVar("_Spec", bound="_SpecBase")


class _SpecBase:
    """What every kind of task spec does alike: its copy, and (for a kind without a
    moving goal) no goal and nothing to set at a step. The kinds that have more
    override them."""

    kind: ClassVar[str]
    name: str
    task: Any

    def copy(self: _Spec, memo: dict[int, Any]) -> _Spec:
        """The spec with a copy of its task (``memo``: :func:`copy.deepcopy`'s, holding
        what stays shared); the rest of the spec (goals, held targets), which does not
        change, is shared."""
        return replace(self, task=copy.deepcopy(self.task, memo))  # type: ignore[type-var]

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """No point goal: an :class:`~chester_qp.InvalidInputError`."""
        kind = self.kind.replace("_", " ")
        raise InvalidInputError(f"{self.name!r} is a {kind} task: it has no goal")

    def set_target(self, t_previous: float, t: float) -> None:
        """Nothing: the task's target does not move."""


@dataclass
class PointSpec(_SpecBase):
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

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of the goal at ``t``."""
        if self.goal is None:
            raise ScenarioError(f"point task {self.name!r} has no goal")
        return self.goal(t)

    def set_target(self, t_previous: float, t: float) -> None:
        """The target for the step from ``t_previous`` to ``t``: the goal's position at
        ``t_previous`` (where the configuration is) and its velocity at ``t`` (nothing
        for a task that only bounds its point)."""
        if self.goal is None and not self.task.tracks:
            return
        position, _ = self.goal_at(t_previous)
        _, velocity = self.goal_at(t)
        self.task.set_target(position, velocity)

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """:math:`p(q) - p_d(t)` on the task's axes, at the configuration; for a task
        that only bounds its point, how far the point lies outside its bounds."""
        position = self.task.on_axes(self.task.position(configuration))
        if not self.task.tracks:
            return bound_excess(self.task, position)
        goal, _ = self.goal_at(t)
        return position - self.task.on_axes(goal)


@dataclass
class PostureSpec(_SpecBase):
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

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """:math:`q_S - q_d` at the configuration; for a posture that only bounds its
        joints, how far they lie outside their bounds."""
        values = configuration.data.qpos[self.task.dofs(configuration.model)]
        if not self.task.tracks:
            return bound_excess(self.task, values)
        return values - self.task.target


@dataclass
class CollisionSpec(_SpecBase):
    """A collision avoidance task of a scenario.

    Attributes
    ----------
    name, level, task
        As for :class:`PointSpec`.
    """

    kind: ClassVar[str] = "collision_avoidance"
    name: str
    level: int
    task: CollisionAvoidance

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """How far every pair comes within ``min_distance`` (0 for those that keep it)."""
        task = self.task
        distances = task.distances(configuration.model, configuration.data)
        return np.maximum(task.min_distance - distances, 0.0)


@dataclass
class FrameSpec(_SpecBase):
    """A frame task of a scenario: its position follows a point goal (the kinds of a
    point task's ``goal``), its orientation is held.

    Attributes
    ----------
    name, level, task
        As for :class:`PointSpec`.
    rotation
        The held orientation :math:`R_d` (3×3), in the task's ``relative_to``.
    goal
        Where the frame's origin is wanted over time (``None`` for a task without
        position axes).
    """

    kind: ClassVar[str] = "frame"
    name: str
    level: int
    task: FrameTask
    rotation: np.ndarray
    goal: PointGoal | None = None

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of the frame's goal at ``t``."""
        if self.goal is None:
            raise InvalidInputError(f"frame task {self.name!r} has no position goal")
        return self.goal(t)

    def set_target(self, t_previous: float, t: float) -> None:
        """The goal's position at ``t_previous`` with its velocity at ``t`` (as a point
        task's), and the held orientation."""
        if self.goal is None:
            self.task.set_target(orientation=self.rotation)
            return
        position, _ = self.goal(t_previous)
        _, velocity = self.goal(t)
        self.task.set_target(position, self.rotation, velocity=velocity)

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        r""":math:`p(q) - p_d(t)` on the task's position axes (m); for a task without
        them, the rotation vector :math:`\log(R_d^T R)` on its orientation axes
        (rad)."""
        position, rotation = self.task.pose(configuration)
        if self.goal is not None:
            index = self.task.axis_indices
            return position[index] - self.goal(t)[0][index]
        relative = self.rotation.T @ rotation
        angle = np.empty(3)
        so3_log(np.ascontiguousarray(relative), angle)
        return angle[self.task.orientation_indices]


@dataclass
class ComSpec(_SpecBase):
    """A centre of mass task of a scenario, held at its target.

    Attributes
    ----------
    name, level, task
        As for :class:`PointSpec`.
    target
        The held centre of mass ``(3,)``, in the world.
    """

    kind: ClassVar[str] = "com"
    name: str
    level: int
    task: ComTask
    target: np.ndarray

    def goal_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The held target and a zero velocity."""
        return self.target, np.zeros(3)

    def set_target(self, t_previous: float, t: float) -> None:
        """The held target."""
        self.task.set_target(self.target)

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """:math:`c(q) - c_d` on the task's axes (m)."""
        index = self.task.axis_indices
        return self.task.position(configuration)[index] - self.target[index]


@dataclass
class DampingSpec(_SpecBase):
    """A damping task of a scenario (the smallest step, for the last level).

    Attributes
    ----------
    name, level, task
        As for :class:`PointSpec`.
    """

    kind: ClassVar[str] = "damping"
    name: str
    level: int
    task: DampingTask

    def error(self, configuration: mink.Configuration, t: float) -> np.ndarray:
        """Nothing to report: an empty error."""
        return np.zeros(0)


TaskSpec = PointSpec | PostureSpec | CollisionSpec | FrameSpec | ComSpec | DampingSpec

# Point and frame specs whose goal is still to be read, with their goal tables, by name.
_Goals = dict[str, tuple[PointSpec | FrameSpec, Table]]


def _level(table: Table) -> int:
    level = table.get("level", int)
    if level < 0:
        raise table.error("level", f"must be >= 0, got {level}")
    return level


def _bounds(table: Table) -> dict[str, Any]:
    """``lower``, ``upper`` (one number or a list) and ``track`` (true or false) of a
    task table, as its constructor's keywords (``None`` where not given)."""
    bounds = {key: table.get(key, (float, list), None) for key in ("lower", "upper")}
    for key, value in bounds.items():
        if isinstance(value, list) and not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            raise table.error(key, f"must be a number or a list of numbers, got {value!r}")
    bounds["track"] = table.get("track", bool, None)
    return bounds


def _point(table: Table, name: str, robot: Robot, goals: _Goals) -> TaskSpec:
    table.allow(
        "type",
        "level",
        "frame",
        "relative_to",
        "axes",
        "gain",
        "cost",
        "goal",
        "lower",
        "upper",
        "track",
    )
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
            **_bounds(table),
        )
    spec = PointSpec(name, level, task)
    if task.tracks or table.has("goal"):
        goals[name] = (spec, table.table("goal"))
    return spec


def _orientation(table: Table, task: FrameTask, robot: Robot, q_start: np.ndarray) -> np.ndarray:
    """``orientation``: ``"start"`` (the frame's at the start configuration, the
    default), ``"zero"`` (at ``q = 0``'s hinges, MuJoCo's ``qpos0``) or a unit
    quaternion ``[w, x, y, z]``, in the task's ``relative_to``."""
    value = table.get("orientation", (str, list), "start")
    if isinstance(value, list):
        with table.checking("orientation"):
            return rotation_target(table.vector("orientation", 4), "orientation")
    if value not in ("start", "zero"):
        raise table.error(
            "orientation", f"unknown value {value!r}; valid: start, zero, or [w, x, y, z]"
        )
    q = q_start if value == "start" else robot.mj_model.qpos0.copy()
    return robot.frame_pose(q, task.frame, task.relative_to)[1]


def _frame(table: Table, name: str, robot: Robot, goals: _Goals, q_start: np.ndarray) -> TaskSpec:
    table.allow(
        "type", "level", "frame", "relative_to", "axes", "orientation_axes", "gain", "cost",
        "orientation_cost", "goal", "orientation",
    )  # fmt: skip
    level = _level(table)
    frame = table.value("frame")
    table.resolve("frame", robot.body_id)
    relative_to = table.value("relative_to", None)
    if relative_to is not None:
        table.resolve("relative_to", robot.body_id)
    with table.checking():
        task = FrameTask(
            frame,
            relative_to,
            axes=table.value("axes", "xyz"),
            orientation_axes=table.value("orientation_axes", "xyz"),
            gain=table.value("gain"),
            cost=table.value("cost", 1.0),
            orientation_cost=table.value("orientation_cost", None),
            name=name,
        )
    spec = FrameSpec(name, level, task, _orientation(table, task, robot, q_start))
    if task.axis_indices.size:
        goals[name] = (spec, table.table("goal"))
    elif table.has("goal"):
        raise table.error("goal", "a frame task without position axes has no position goal")
    return spec


def _com(table: Table, name: str, robot: Robot, goals: _Goals, q_start: np.ndarray) -> TaskSpec:
    table.allow("type", "level", "axes", "gain", "cost", "target")
    level = _level(table)
    with table.checking():
        task = ComTask(
            axes=table.value("axes", "xyz"),
            gain=table.value("gain"),
            cost=table.value("cost", 1.0),
            name=name,
        )
    target = table.get("target", (str, list), "start")
    if isinstance(target, list):
        return ComSpec(name, level, task, np.asarray(table.vector("target"), dtype=float))
    if target != "start":
        raise table.error("target", f"unknown value {target!r}; valid: start or [x, y, z]")
    return ComSpec(name, level, task, _com_at(robot, q_start))


def _com_at(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The robot's centre of mass at ``q`` (the tree of body 1, as :class:`ComTask`)."""
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.mj_model, data)
    mujoco.mj_comPos(robot.mj_model, data)
    return data.subtree_com[1].copy()


def _damping(table: Table, name: str, robot: Robot, goals: _Goals, q_start: np.ndarray) -> TaskSpec:
    table.allow("type", "level", "cost")
    level = _level(table)
    with table.checking():
        task = DampingTask(cost=table.value("cost", 1.0), name=name)
    return DampingSpec(name, level, task)


def _posture(table: Table, name: str, robot: Robot, goals: _Goals) -> TaskSpec:
    table.allow("type", "level", "gain", "cost", "targets", "lower", "upper", "track")
    level = _level(table)
    targets = table.table("targets")
    for joint in targets.data:
        targets.resolve(joint, robot.joint_index, joint)
    with table.checking():
        task = PostureTask(
            dict(targets.data),
            gain=table.value("gain"),
            cost=table.value("cost", 1.0),
            name=name,
            **_bounds(table),
        )
    return PostureSpec(name, level, task)


_COLLISION_KEYS = ("pairs", "min_distance", "detection_distance", "gain", "cost")


def _collision_avoidance(table: Table, name: str, robot: Robot) -> CollisionAvoidance:
    """A :class:`~chester_qp.CollisionAvoidance` from its table's keys: ``pairs`` (a
    list of ``[first, second]`` selections, each a geom or body name, ``"prefix*"``,
    ``"*"``, or a list of those), ``min_distance``, ``detection_distance``, ``gain``,
    ``cost``."""
    pairs = table.get("pairs", list)
    if not pairs or not all(isinstance(p, list) and len(p) == 2 for p in pairs):
        raise table.error(
            "pairs",
            'must be a list of [first, second] selections, e.g. [["front_left_*", '
            f'"front_right_*"]], got {pairs!r}',
        )
    with table.checking("pairs"):
        task = CollisionAvoidance(
            [(p[0], p[1]) for p in pairs],
            min_distance=table.number("min_distance", 0.02, minimum=0.0),
            detection_distance=table.number("detection_distance", None),
            gain=table.number("gain", 20.0, positive=True),
            cost=table.number("cost", 1.0, minimum=0.0),
            name=name,
        )
        task.check(robot)
    return task


def _collision(table: Table, name: str, robot: Robot, goals: _Goals) -> TaskSpec:
    table.allow("type", "level", *_COLLISION_KEYS)
    return CollisionSpec(name, _level(table), _collision_avoidance(table, name, robot))


def read_collision_constraints(tables: list[Table], robot: Robot) -> list[CollisionAvoidance]:
    """``[[constraints.collision_avoidance]]``: collision avoidance as hard
    constraints (the keys of a ``collision_avoidance`` task, and ``name``)."""
    found = []
    for i, table in enumerate(tables):
        table.allow("name", *_COLLISION_KEYS)
        name = table.get("name", str, f"collision_avoidance_{i}")
        found.append(_collision_avoidance(table, name, robot))
    return found


#: The ``type`` of a ``[tasks.NAME]`` table → the function that reads it. A reader
#: returns the spec; a point reader also leaves its goal table to be read once every
#: task is known (a goal may follow another task's).
TASK_KINDS: Mapping[str, Callable[[Table, str, Robot, _Goals], TaskSpec]] = {
    "point": _point,
    "posture": _posture,
    "collision_avoidance": _collision,
}
#: The types whose reader also takes the start configuration (an orientation or a
#: centre of mass held where the start puts it).
STARTED_KINDS: Mapping[str, Callable[[Table, str, Robot, _Goals, np.ndarray], TaskSpec]] = {
    "frame": _frame,
    "com": _com,
    "damping": _damping,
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
        kind = task.choice("type", [*TASK_KINDS, *STARTED_KINDS])
        if kind in STARTED_KINDS:
            spec = STARTED_KINDS[kind](task, name, robot, goals, q_start)
        else:
            spec = TASK_KINDS[kind](task, name, robot, goals)
        if spec.task.name != name:  # the run records a task under its table's name
            raise task.error(None, f"the task took the name {spec.task.name!r} instead")
        specs.append(spec)
    read = read_goals(
        {name: goal for name, (_, goal) in goals.items()},
        # A frame task's goal is its origin's, as a point task's (the frame and its
        # relative_to are all a goal reads of its task).
        {name: cast(PointTask, spec.task) for name, (spec, _) in goals.items()},
        robot,
        q_start,
        motions,
    )
    for name, (spec, _) in goals.items():
        spec.goal = read[name]
    return specs
