r"""The report's controller: a damped pseudoinverse per point task, posture in its
null space (the ``"dls"`` mode of :class:`~chester_qp.Controller`).

For every point task of level 0, with :math:`J` its Jacobian over the free joints of
its chain (locked and prescribed columns are dropped, which is the report's zeroing
of columns), at the configuration whose prescribed joints are already at their new
values:

.. math::

    J^+ = J^T (J J^T + \gamma^2 I)^{-1},\qquad
    \dot q = J^+\big(v_d + \lambda (p_d - p)\big) + (I - J^+ J)\,\dot q_s,

with :math:`\dot q_s = \dot q_d + \lambda_s (q_d - q)` on the joints of level 1's
postures (zero elsewhere), then :math:`q \mathrel{+}= \Delta t\,\dot q` on the chain,
and couplings set exactly by their joints that no chain moves. Joint limits are
ignored, as the report did. Every task is padded to the same rows × columns and the
linear algebra runs once over the whole batch: zero rows and columns change neither
:math:`J^+` on the others nor the projector on them.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from .errors import TaskDefinitionError
from .records import StepDetails, StepInfo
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
        stack = controller._stack
        self.tasks: list[PointTask] = list(levels[0])
        self.names = controller.task_names[: len(self.tasks)]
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
        self._postures: list[PostureTask] = list(levels[1]) if len(levels) == 2 else []
        # Gather indices of the padded batch: rows of the stack, columns of q.
        T = len(self.tasks)
        R = max(t.dim for t in self.tasks)
        K = max(c.size for c in self.columns)
        self._row = np.zeros((T, R), dtype=int)
        self._col = np.zeros((T, K), dtype=int)
        self._row_mask = np.zeros((T, R))
        self._col_mask = np.zeros((T, K))
        for i, (task, cols) in enumerate(zip(self.tasks, self.columns)):
            self._row[i, : task.dim] = np.arange(stack.starts[i], stack.starts[i] + task.dim)
            self._row_mask[i, : task.dim] = 1.0
            self._col[i, : cols.size] = cols
            self._col_mask[i, : cols.size] = 1.0
        self._mask = self._row_mask[:, :, None] * self._col_mask[:, None, :]
        self._used = self._col_mask.astype(bool)
        self._targets = self._col[self._used]  # the joints q̇ is added to, in batch order
        self._eye_rows = np.eye(R)
        self._eye_cols = np.eye(K)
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
            dependent = np.array(dependent)
            self._coupling_solvers.append(
                (row, c.value, dependent, row[dependent] / (row[dependent] @ row[dependent]))
            )

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step of the report's controller from ``q``; see the module docstring."""
        controller = self.controller
        t0 = time.perf_counter()
        # Step 1: the prescribed joints take their new values before anything is
        # evaluated (the report's order).
        q_eval = q + dq_fixed
        controller.configuration.update(q_eval)
        A, r = controller._stack.evaluate(controller.configuration, dt)
        costs = np.concatenate([t.cost for t in self.tasks])
        row_cost = np.where(costs > 0, costs, 1.0)[self._row - self._row[0, 0]]
        # The stack holds cost·J and cost·Δt·(v_d + λ(p_d − p)); the report has no cost.
        J = A[self._row[:, :, None], self._col[:, None, :]] * (self._mask / row_cost[:, :, None])
        rhs = r[self._row] * (self._row_mask / (dt * row_cost))
        qdot_s = self._posture_velocity(q_eval)[self._col] * self._col_mask
        t1 = time.perf_counter()
        Jt = J.transpose(0, 2, 1)
        J_pinv = Jt @ np.linalg.inv(J @ Jt + (self.gamma**2) * self._eye_rows)
        projector = self._eye_cols - J_pinv @ J
        qdot = (J_pinv @ rhs[..., None] + projector @ qdot_s[..., None])[..., 0]
        t2 = time.perf_counter()
        q_next = q_eval
        q_next[self._targets] += dt * qdot[self._used]
        for row, value, dependent, share in self._coupling_solvers:
            q_next[dependent] -= share * (row @ q_next - value)
        info = StepInfo(
            mode="dls",
            solver="dls",
            level_residuals=np.array([dt * np.linalg.norm(np.einsum("tij,tj->ti", J, qdot) - rhs)]),
            timings={"kinematics": t1 - t0, "assembly": 0.0, "solve": t2 - t1},
            details=lambda: self._details(J, qdot, rhs, dt, q_next),
        )
        return q_next, info

    def _details(
        self, J: np.ndarray, qdot: np.ndarray, rhs: np.ndarray, dt: float, q_next: np.ndarray
    ) -> StepDetails:
        from .controller import condition_number

        controller = self.controller
        # How far each damped step falls short of its wanted change.
        achieved = np.einsum("tij,tj->ti", J, qdot)
        residual = dt * np.linalg.norm(achieved - rhs, axis=1)
        condition = {}
        for i, (name, task, cols) in enumerate(zip(self.names, self.tasks, self.columns)):
            condition[name] = condition_number(J[i, : task.dim, : cols.size])
        tolerance = controller.reach_tolerance
        return StepDetails(
            task_residuals=dict(zip(self.names, residual.tolist())),
            out_of_reach={n: float(v) for n, v in zip(self.names, residual) if v > tolerance},
            condition=condition,
            active=controller._active(q_next) if controller.joint_limits else [],
        )

    def _posture_velocity(self, q: np.ndarray) -> np.ndarray:
        """``q̇_s`` over all joints: the postures' ``v + λ (q_d − q)``, zero elsewhere."""
        qdot = np.zeros(q.size)
        model = self.controller.configuration.model
        for posture in self._postures:
            dofs = posture.dofs(model)
            qdot[dofs] = posture.target_velocity + posture.gain * (posture.target - q[dofs])
        return qdot
