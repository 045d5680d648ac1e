"""A loaded scenario: its robot, tasks, constraints and motion, ready to run.

:class:`Scenario` holds what :func:`~chester_qp.load_scenario` read from a file. It
builds controllers for it (:meth:`Scenario.build_controller`), gives the prescribed
joints' values and the point tasks' targets of every step, and runs it
(:meth:`Scenario.run`), returning everything the run recorded as a
:class:`~chester_qp.Rollout`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...constraints import Coupling, JointLimits, JointLock, Prescribed
from ...control.controller import Controller
from ...errors import ChesterError, ScenarioError
from ...model.robot import Robot
from ...tasks import PointTask, PostureTask
from ..clearance import Clearance
from ..rollout import Rollout
from .recorder import Recorder
from .task_specs import TaskSpec
from .trajectories import JointMotion
from .travel import Travel

__all__ = ["Scenario"]


@dataclass
class Scenario:
    """A loaded scenario; build it with :func:`~chester_qp.load_scenario`.

    Attributes
    ----------
    name, description, path
        What it is and where it came from.
    robot
        The robot it runs on.
    dt, duration
        Control step and default run length (s).
    q_start
        Start configuration.
    controller_settings
        Keyword arguments of :class:`~chester_qp.Controller` (mode, solver, damping…),
        as the file gives them.
    joint_limits
        Whether controllers keep the joint limits (:class:`~chester_qp.JointLimits`).
    locked, couplings
        The locked joints and the couplings.
    motions
        ``{joint: motion}`` of the joints the scenario moves by a function of time.
    travel
        The translation along the heading, or None.
    task_specs
        The tasks with their levels and goals, in the file's order.
    summary_settings
        What the summary of a run groups and checks (the ``[summary]`` table).
    render
        The video's settings (the ``[render]`` table).
    clearance_checker
        What measures the legs' clearance after a run (as ``[summary]`` names the
        legs and the board), or None.
    """

    name: str
    description: str
    path: Path
    robot: Robot
    dt: float
    duration: float
    q_start: np.ndarray
    controller_settings: dict[str, Any]
    joint_limits: bool
    locked: list[str]
    couplings: list[Coupling]
    motions: dict[str, JointMotion]
    travel: Travel | None
    task_specs: list[TaskSpec]
    summary_settings: dict[str, Any] = field(default_factory=dict)
    render: dict[str, Any] = field(default_factory=dict)
    clearance_checker: Clearance | None = None

    # -- building --------------------------------------------------------------------

    @property
    def prescribed_joints(self) -> list[str]:
        """Joints the scenario moves itself (time functions first, then the travel)."""
        names = list(self.motions)
        if self.travel is not None:
            for j in self.travel.joints:
                name = self.robot.joint_names[j]
                if name not in names:
                    names.append(name)
        return names

    @property
    def task_names(self) -> list[str]:
        """Names of the scenario's tasks, in file order."""
        return [spec.name for spec in self.task_specs]

    def task(self, name: str) -> PointTask | PostureTask:
        """The task object called ``name`` (shared by every controller built)."""
        for spec in self.task_specs:
            if spec.name == name:
                return spec.task
        raise ChesterError(f"scenario {self.name!r} has no task {name!r}: {self.task_names}")

    def build_controller(self, **overrides: Any) -> tuple[Controller, Prescribed | None]:
        """A controller for this scenario and its :class:`~chester_qp.Prescribed`
        constraint.

        Parameters
        ----------
        overrides
            Replace entries of :attr:`controller_settings` (``mode``, ``solver``,
            ``damping``, …); None leaves the file's.

        Returns
        -------
        tuple
            The controller, and the constraint whose values
            :meth:`prescribed_values` gives (None when nothing is prescribed).
        """
        settings = {**self.controller_settings}
        settings.update({k: v for k, v in overrides.items() if v is not None})
        levels: list[list] = [[] for _ in range(1 + max(s.level for s in self.task_specs))]
        for spec in self.task_specs:
            levels[spec.level].append(spec.task)
        constraints: list[object] = []
        if self.joint_limits:
            constraints.append(JointLimits())
        if self.locked:
            constraints.append(JointLock(self.locked))
        prescribed = Prescribed(self.prescribed_joints) if self.prescribed_joints else None
        if prescribed is not None:
            constraints.append(prescribed)
        constraints.extend(self.couplings)
        return Controller(self.robot, levels, constraints, **settings), prescribed

    # -- the motion ------------------------------------------------------------------

    def prescribed_values(self, t: float, q_previous: np.ndarray) -> np.ndarray:
        """Values of :attr:`prescribed_joints` at the end of the step that ends at ``t``."""
        values = {name: motion(t)[0] for name, motion in self.motions.items()}
        if self.travel is not None:
            self.travel.move(values, q_previous, self.dt, self.robot.joint_names)
        return np.array([values[name] for name in self.prescribed_joints])

    def set_targets(self, t_previous: float, t: float) -> None:
        """Point goals for the step from ``t_previous`` to ``t``: the goal's position at
        ``t_previous`` (where the configuration is) and its velocity at ``t``."""
        for spec in self.task_specs:
            spec.set_target(t_previous, t)

    def goal(self, name: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of a point task's goal at ``t``."""
        for spec in self.task_specs:
            if spec.name == name:
                return spec.goal_at(t)
        raise ChesterError(f"scenario {self.name!r} has no point task {name!r}")

    # -- running ---------------------------------------------------------------------

    def run(
        self,
        duration: float | None = None,
        mode: str | None = None,
        solver: str | None = None,
        progress: Callable[[int, int], None] | None = None,
        clearance: bool = True,
        **overrides: Any,
    ) -> Rollout:
        """Run the scenario and record every step.

        Parameters
        ----------
        duration
            Seconds to run (default: the file's ``duration``).
        mode, solver
            Controller mode (``"hqp"``, ``"weighted"``, ``"dls"``) and QP backend;
            default: the file's.
        progress
            Called as ``progress(step, total)`` after every step.
        clearance
            Measure the distances between legs and to the board (MuJoCo distance
            queries every ``clearance_every`` steps), if the scenario names them.
        overrides
            Further :class:`~chester_qp.Controller` settings.

        Returns
        -------
        Rollout
            Every step's configuration, errors, residuals and timings.
        """
        duration = self.duration if duration is None else float(duration)
        if not np.isfinite(duration) or duration <= 0:
            raise ScenarioError(f"duration must be a finite number of seconds > 0, got {duration}")
        controller, prescribed = self.build_controller(mode=mode, solver=solver, **overrides)
        steps = max(1, round(duration / self.dt))
        recorder = Recorder(self, controller, steps)
        q = self.q_start.copy()
        for k in range(1, steps + 1):
            t_prev, t = (k - 1) * self.dt, k * self.dt
            if prescribed is not None:
                prescribed.set_values(self.prescribed_values(t, q))
            self.set_targets(t_prev, t)
            start = time.perf_counter()
            q_next, info = controller.step(q, self.dt)
            elapsed = time.perf_counter() - start
            recorder.record(k - 1, t, q, q_next, info, elapsed)
            q = q_next
            if progress is not None:
                progress(k, steps)
        return recorder.finish(clearance)
