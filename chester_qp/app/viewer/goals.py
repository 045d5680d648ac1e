r"""The points a scenario's tasks track, in the world: goals and where the points are.

A point task's goal :math:`p_d` lives in its ``relative_to`` frame :math:`R`; the
viewer draws it in the world,

.. math:: w = x_R(q) + R_R(q)\, p_d, \qquad p_d = R_R(q)^\top (w - x_R(q)),

the second for a goal the user places in the world (a dragged gizmo), which then
moves with its frame as the first puts it back. :class:`PointGoals` does both for
every point task of a scenario; :func:`goal_tracks` gives, for a whole run, where
each goal and each tracked point was at every step (the replay's markers and traces).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ...model.robot import Robot

__all__ = ["GoalTracks", "PointGoals", "goal_tracks"]


@dataclass(frozen=True)
class _Point:
    name: str
    frame: str
    relative_to: str | None
    offset: np.ndarray | None
    free_axes: np.ndarray


class PointGoals:
    """The point tasks of a scenario, between their frames and the world.

    Parameters
    ----------
    scenario
        A :class:`~chester_qp.Scenario`; its point tasks are taken in file order.

    Notes
    -----
    The frames' poses come from forward kinematics in MuJoCo data of its own (posed
    once per configuration asked): one instance serves one thread, and no other
    object's kinematics is touched.
    """

    def __init__(self, scenario: object) -> None:
        self.scenario = scenario
        self.robot: Robot = scenario.robot  # type: ignore[attr-defined]
        self._data = mujoco.MjData(self.robot.mj_model)
        self._posed: bytes | None = None
        self.points = [
            _Point(
                spec.name,
                spec.task.frame,
                spec.task.relative_to,
                spec.task.offset,
                np.setdiff1d(np.arange(3), spec.task.axis_indices),
            )
            for spec in scenario.task_specs  # type: ignore[attr-defined]
            if spec.kind == "point"
        ]
        self.names = [p.name for p in self.points]

    def _pose(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of ``frame`` at ``q``."""
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if key != self._posed:
            self._data.qpos[:] = self.robot.check_configuration(q)
            mujoco.mj_kinematics(self.robot.mj_model, self._data)
            self._posed = key
        body, offset, rotation = self.robot.frame_body(frame)
        x_b, r_b = self._data.xpos[body], self._data.xmat[body].reshape(3, 3)
        return x_b + r_b @ offset, r_b @ rotation

    def _reference(self, q: np.ndarray, point: _Point) -> tuple[np.ndarray, np.ndarray]:
        if point.relative_to is None:
            return np.zeros(3), np.eye(3)
        return self._pose(q, point.relative_to)

    def to_world(self, q: np.ndarray, name: str, position: np.ndarray) -> np.ndarray:
        """A position in the task's ``relative_to`` frame, at ``q``, in the world."""
        x, rotation = self._reference(q, self.points[self.names.index(name)])
        return x + rotation @ np.asarray(position, dtype=float)

    def from_world(self, q: np.ndarray, name: str, world: np.ndarray) -> np.ndarray:
        """A world position, at ``q``, in the task's ``relative_to`` frame."""
        x, rotation = self._reference(q, self.points[self.names.index(name)])
        return rotation.T @ (np.asarray(world, dtype=float) - x)

    def goal_world(self, q: np.ndarray, name: str, t: float) -> np.ndarray:
        """The scenario's goal of task ``name`` at time ``t``, in the world at ``q``.

        On the axes the task does not control, the goal is where the point is: the
        marker shows what the task asks for, not a coordinate nothing tracks.
        """
        goal, _ = self.scenario.goal(name, t)  # type: ignore[attr-defined]
        return self.to_world(q, name, self.fill_free_axes(q, name, goal))

    def fill_free_axes(self, q: np.ndarray, name: str, position: np.ndarray) -> np.ndarray:
        """``position`` (in the task's frame) with its uncontrolled axes set to where the
        task's point is at ``q``."""
        point = self.points[self.names.index(name)]
        position = np.array(position, dtype=float)
        if point.free_axes.size:
            here = self.from_world(q, name, self.tracked_world(q, name))
            position[point.free_axes] = here[point.free_axes]
        return position

    def tracked_world(self, q: np.ndarray, name: str) -> np.ndarray:
        """Where the task's point is, in the world, at ``q``."""
        point = self.points[self.names.index(name)]
        x, rotation = self._pose(q, point.frame)
        return x if point.offset is None else x + rotation @ point.offset


@dataclass(frozen=True)
class GoalTracks:
    """Goals and tracked points of a run, in the world, one row per logged step.

    Attributes
    ----------
    names
        The point tasks.
    goal, point
        ``{task: (N, 3)}``: the goal, and where the task's point was.
    """

    names: list[str]
    goal: dict[str, np.ndarray]
    point: dict[str, np.ndarray]


def goal_tracks(scenario: object, q: np.ndarray, t: np.ndarray) -> GoalTracks:
    """Where every point task's goal and point were at each logged step.

    Parameters
    ----------
    scenario
        The scenario the run is of.
    q, t
        The log's configurations ``(N, nq)`` and times ``(N,)``: row ``k`` is the
        configuration at ``t[k]``, whose goal is the goal at ``t[k]``.
    """
    goals = PointGoals(scenario)
    goal = {n: np.zeros((len(t), 3)) for n in goals.names}
    point = {n: np.zeros((len(t), 3)) for n in goals.names}
    for k in range(len(t)):
        for name in goals.names:
            goal[name][k] = goals.goal_world(q[k], name, float(t[k]))
            point[name][k] = goals.tracked_world(q[k], name)
    return GoalTracks(list(goals.names), goal, point)
