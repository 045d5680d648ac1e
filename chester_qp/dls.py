r"""The report's controller: a damped pseudoinverse per point task, posture in its
null space (the ``"dls"`` mode of :class:`~chester_qp.Controller`).

For every point task of level 0, with :math:`J` its Jacobian over the free joints of
its chain (locked and prescribed columns are dropped, which is the report's zeroing
of columns), at the configuration whose prescribed joints are already at their new
values:

.. math::

    J^+ = J^T (J J^T + \gamma^2 I)^{-1},\qquad
    \dot q = J^+\big(v_d + \lambda (p_d - p)\big) + (I - J^+ J)\,\dot q_s,

with :math:`\dot q_s = \lambda_s (q_d - q)` on the joints of level 1's postures (zero
elsewhere), then :math:`q \mathrel{+}= \Delta t\,\dot q` on the chain, and couplings
set exactly by their joints that no chain moves. Joint limits are ignored, as the
report did. The point tasks are stacked into one batch so that the per-task linear
algebra is a few array operations.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from .errors import TaskDefinitionError
from .records import StepInfo
from .tasks import PointTask, PostureTask

if TYPE_CHECKING:
    from .controller import Controller

__all__ = ["ReportDLS"]


class ReportDLS:
    """The damped-pseudoinverse step of a controller in ``"dls"`` mode.

    Parameters
    ----------
    controller
        The controller whose tasks and constraints it serves.
    gamma
        Damping γ of the pseudoinverse.
    """

    def __init__(self, controller: Controller, gamma: float) -> None:
        self.controller = controller
        self.gamma = float(gamma)
        levels = controller.levels
        if (
            len(levels) > 2
            or not all(isinstance(t, PointTask) for t in levels[0])
            or (len(levels) == 2 and not all(isinstance(t, PostureTask) for t in levels[1]))
        ):
            raise TaskDefinitionError(
                "mode 'dls' (the report's controller) takes point tasks in level 0 and, "
                "optionally, posture tasks in level 1; use mode 'hqp' or 'weighted' for "
                "other stacks"
            )
        robot = controller.robot
        self.tasks: list[PointTask] = list(levels[0])
        names = dict(zip(map(id, controller.tasks), controller.task_names))
        self.names = [names[id(t)] for t in self.tasks]
        self.columns = [controller._task_columns(t) for t in self.tasks]
        moved: dict[int, str] = {}
        for name, cols in zip(self.names, self.columns):
            for j in cols:
                if j in moved:
                    raise TaskDefinitionError(
                        f"mode 'dls': joint {robot.joint_names[j]!r} moves both "
                        f"{moved[j]!r} and {name!r}; the report's controller needs "
                        "separate chains"
                    )
                moved[j] = name
        # The posture of level 1, as target, velocity and gain per joint.
        n = robot.nq
        self._posture_gain = np.zeros(n)
        self._posture_target = np.zeros(n)
        self._postures: list[PostureTask] = list(levels[1]) if len(levels) == 2 else []
        # Every task is padded to the same rows × columns; zero rows and columns
        # change neither J⁺ on the others nor the null-space projector on them.
        self._rows = max(t.dim for t in self.tasks)
        self._cols = max(c.size for c in self.columns)
        T = len(self.tasks)
        self._col_index = np.zeros((T, self._cols), dtype=int)
        self._col_mask = np.zeros((T, self._cols), dtype=bool)
        for i, cols in enumerate(self.columns):
            self._col_index[i, : cols.size] = cols
            self._col_mask[i, : cols.size] = True
        self._eye_rows = np.eye(self._rows)
        self._eye_cols = np.eye(self._cols)
        # Couplings are set by their joints that no chain moves.
        self._coupling_solvers = []
        for c, row in zip(controller.couplings, controller._C):
            dependent = [
                j for j in np.flatnonzero(row) if j not in moved and not controller._is_fixed[j]
            ]
            if not dependent:
                raise TaskDefinitionError(
                    f"mode 'dls': coupling {c.name} {c.coefficients} has no free joint "
                    "outside the point tasks' chains to hold it"
                )
            self._coupling_solvers.append((row, c.value, np.array(dependent)))

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step of the report's controller from ``q``; see the module docstring."""
        controller = self.controller
        t0 = time.perf_counter()
        # Step 1: the prescribed joints take their new values before anything is
        # evaluated (the report's order).
        q_eval = q + dq_fixed
        configuration = controller.configuration
        configuration.update(q_eval)
        T, R, K = len(self.tasks), self._rows, self._cols
        J = np.zeros((T, R, K))
        rhs = np.zeros((T, R))
        for i, (task, cols) in enumerate(zip(self.tasks, self.columns)):
            jac = task.compute_jacobian(configuration)
            J[i, : task.dim, : cols.size] = jac[:, cols]
            error = task.target_position - task.position(configuration)[task._rows]
            rhs[i, : task.dim] = task.target_velocity + task.gain * error
        qdot_s = self._posture_velocity(q_eval)[self._col_index] * self._col_mask
        t1 = time.perf_counter()
        Jt = J.transpose(0, 2, 1)
        gram = J @ Jt + (self.gamma**2) * self._eye_rows
        J_pinv = Jt @ np.linalg.inv(gram)
        projector = self._eye_cols - J_pinv @ J
        qdot = (J_pinv @ rhs[..., None])[..., 0] + (projector @ qdot_s[..., None])[..., 0]
        t2 = time.perf_counter()
        q_next = q_eval.copy()
        for i, cols in enumerate(self.columns):
            q_next[cols] += dt * qdot[i, : cols.size]
        for row, value, dependent in self._coupling_solvers:
            # Spread the correction over the dependent joints (one for Chester's board).
            error = row @ q_next - value
            q_next[dependent] -= row[dependent] * error / (row[dependent] @ row[dependent])
        condition = {}
        for i, name in enumerate(self.names):
            block = J[i, : self.tasks[i].dim, : self.columns[i].size]
            condition[name] = controller_condition(block)
        residual = {}
        for i, name in enumerate(self.names):
            # How far the damped step falls short of the wanted task velocity.
            dim, ncol = self.tasks[i].dim, self.columns[i].size
            achieved = J[i, :dim, :ncol] @ qdot[i, :ncol]
            residual[name] = float(dt * np.linalg.norm(achieved - rhs[i, :dim]))
        info = StepInfo(
            mode="dls",
            solver="dls",
            level_residuals=np.array([np.sqrt(sum(v * v for v in residual.values()))]),
            task_residuals=residual,
            out_of_reach={n: v for n, v in residual.items() if v > controller.reach_tolerance},
            condition=condition,
            active=controller._active(q_next) if controller.joint_limits else [],
            timings={"kinematics": t1 - t0, "assembly": 0.0, "solve": t2 - t1},
        )
        return q_next, info

    def _posture_velocity(self, q: np.ndarray) -> np.ndarray:
        """``q̇_s`` over all joints: the postures' ``v + λ (q_d − q)``, zero elsewhere."""
        qdot = np.zeros(q.size)
        for posture in self._postures:
            dofs = posture.dofs(self.controller.configuration.model)
            qdot[dofs] = posture.target_velocity + posture.gain * (posture.target - q[dofs])
        return qdot


def controller_condition(J: np.ndarray) -> float:
    """Condition number of a task Jacobian (see :func:`chester_qp.controller.condition_number`)."""
    from .controller import condition_number

    return condition_number(J)
