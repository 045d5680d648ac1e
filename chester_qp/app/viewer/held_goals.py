"""The goals a user holds in a live session, and the targets the controller gets.

A point task follows its scenario goal until the user places it; from then the
session holds that goal in the task's ``relative_to`` frame (a toe target moves with
the body, as the scenario's goals do). :class:`HeldGoals` keeps those goals for the
two threads that read them (the control thread sets the targets from them, the frame
thread draws them) and gives the targets of one step and the goals in the world.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from .goals import PointGoals

__all__ = ["HeldGoals"]


class HeldGoals:
    """The held goals of a scenario's point tasks, in their tasks' frames.

    Parameters
    ----------
    scenario
        The session's :class:`~chester_qp.Scenario` (its tasks get the targets).
    """

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario
        self._lock = threading.Lock()
        self._held: dict[str, np.ndarray] = {}

    def hold(self, name: str, position: np.ndarray) -> None:
        """Hold task ``name``'s goal at ``position`` (in its frame)."""
        with self._lock:
            self._held[name] = np.array(position, dtype=float)

    def release(self) -> None:
        """Let every task follow its scenario goal again."""
        with self._lock:
            self._held.clear()

    def copy(self) -> dict[str, np.ndarray]:
        """The held goals by task, copies."""
        with self._lock:
            return {name: value.copy() for name, value in self._held.items()}

    def set_targets(self, names: list[str], motion: bool, t_previous: float, t: float) -> None:
        """Give the scenario's tasks the targets of the step from ``t_previous`` to ``t``.

        With ``motion`` the scenario sets every target (its goals and their velocities);
        without it the point goals stand where they were at ``t_previous``, at zero
        velocity. A held goal replaces its task's scenario goal, also at rest.
        """
        scenario = self.scenario
        if motion:
            scenario.set_targets(t_previous, t)
        else:
            for name in names:
                scenario.task(name).set_target(scenario.goal(name, t_previous)[0], np.zeros(3))
        for name, position in self.copy().items():
            scenario.task(name).set_target(position, np.zeros(3))

    def world(
        self,
        goals: PointGoals,
        q: np.ndarray,
        t: float,
        held: dict[str, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """Every point task's goal in the world at ``q`` and time ``t``: held (the
        goals :meth:`copy` gave, or now) or the scenario's (on the axes a task does
        not control, where its point is)."""
        held = self.copy() if held is None else held
        out = {}
        for name in goals.names:
            position = held.get(name)
            if position is None:
                out[name] = goals.goal_world(q, name, t)
            else:
                out[name] = goals.to_world(q, name, goals.fill_free_axes(q, name, position))
        return out
