"""The record of a scenario's run, filled step by step into a :class:`~chester_qp.Rollout`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mink
import numpy as np

from ..rollout import Rollout

if TYPE_CHECKING:
    from ...control.controller import Controller
    from ...control.records import StepInfo
    from .scenario import Scenario

__all__ = ["Recorder"]


class Recorder:
    """Fills a :class:`~chester_qp.Rollout` step by step.

    Parameters
    ----------
    scenario
        The scenario being run.
    controller
        The controller running it.
    steps
        How many steps the run has.
    """

    @staticmethod
    def bytes_per_step(scenario: Scenario) -> float:
        """The memory a run's record takes per step (bytes): the arrays
        :meth:`__init__` allocates and the clearance :meth:`finish` measures, per step."""
        n, tasks = scenario.robot.nq, len(scenario.task_specs)
        points = sum(1 for s in scenario.task_specs if s.kind == "point")
        # t, step_time, coupling_error, limit_excess; q and qdot; infeasible; per task
        # its error and residual and whether it was out of reach; per point task its
        # condition number.
        width: float = 8 * 4 + 8 * 2 * n + 1 + tasks * (8 + 8 + 1) + points * 8
        if scenario.clearance_checker is not None:
            every = int(scenario.summary_settings.get("clearance_every", 5))
            # the steps measured, their distances, and the configurations measured
            width += 8 * (1 + len(scenario.clearance_checker.keys) + n) / max(1, every)
        return width

    def __init__(self, scenario: Scenario, controller: Controller, steps: int) -> None:
        self.scenario, self.controller, self.steps = scenario, controller, steps
        n = scenario.robot.nq
        self.t = np.zeros(steps)
        self.q = np.zeros((steps, n))
        self.qdot = np.zeros((steps, n))
        self.step_time = np.zeros(steps)
        self.coupling_error = np.zeros(steps)
        self.limit_excess = np.zeros(steps)
        self.infeasible = np.zeros(steps, dtype=bool)
        names = scenario.task_names
        self.task_error = {name: np.zeros(steps) for name in names}
        self.task_residual = {name: np.zeros(steps) for name in names}
        self.out_of_reach = {name: np.zeros(steps, dtype=bool) for name in names}
        # Condition numbers are those of point tasks' Jacobians.
        self.points = [s.name for s in scenario.task_specs if s.kind == "point"]
        self.condition = {name: np.zeros(steps) for name in self.points}
        self.configuration = mink.Configuration(scenario.robot.mj_model)

    def record(
        self, i: int, t: float, q: np.ndarray, q_next: np.ndarray, info: StepInfo, elapsed: float
    ) -> None:
        """Record step ``i``, which went from ``q`` to ``q_next`` and ended at ``t``.

        Parameters
        ----------
        i, t
            The step's row and the time at its end.
        q, q_next
            The configurations before and after it.
        info
            What the controller said of it.
        elapsed
            Seconds the controller took.
        """
        scenario, robot = self.scenario, self.scenario.robot
        self.t[i] = t
        self.q[i] = q_next
        self.qdot[i] = (q_next - q) / scenario.dt
        self.step_time[i] = elapsed
        if scenario.couplings:
            self.coupling_error[i] = float(np.max(np.abs(self.controller.coupling_errors(q_next))))
        self.limit_excess[i] = float(
            max(np.max(robot.lower - q_next), np.max(q_next - robot.upper), 0.0)
        )
        self.infeasible[i] = info.infeasible is not None
        self.configuration.update(q_next)
        for spec in scenario.task_specs:
            name = spec.name
            self.task_error[name][i] = float(np.linalg.norm(spec.error(self.configuration, t)))
            self.task_residual[name][i] = info.task_residuals.get(name, 0.0)
            self.out_of_reach[name][i] = name in info.out_of_reach
        for name in self.points:
            self.condition[name][i] = info.condition.get(name, np.nan)

    def finish(self, clearance: bool) -> Rollout:
        """The :class:`~chester_qp.Rollout` of the steps recorded.

        Parameters
        ----------
        clearance
            Also measure the smallest distances between the legs and to the board,
            every ``clearance_every`` steps (when the scenario names the legs).
        """
        scenario, controller = self.scenario, self.controller
        rollout = Rollout(
            scenario=scenario.name,
            mode=controller.mode,
            solver=controller.solver if controller.mode != "dls" else "dls",
            dt=scenario.dt,
            joint_names=list(scenario.robot.joint_names),
            t=self.t,
            q=self.q,
            qdot=self.qdot,
            task_error=self.task_error,
            task_residual=self.task_residual,
            out_of_reach=self.out_of_reach,
            condition=self.condition,
            step_time=self.step_time,
            coupling_error=self.coupling_error,
            limit_excess=self.limit_excess,
            infeasible=self.infeasible,
            summary_settings=dict(scenario.summary_settings),
        )
        if clearance and scenario.clearance_checker is not None:
            every = int(scenario.summary_settings.get("clearance_every", 5))
            steps = np.arange(0, self.steps, max(1, every))
            rollout.clearance_steps = steps
            rollout.clearance = scenario.clearance_checker.over(self.q[steps])
        return rollout
