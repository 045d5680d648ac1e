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
ignored, as the report did. No joint moves two tasks, so the tasks' Jacobians over
the union of their chains form one block-diagonal matrix whose damped pseudoinverse
is each task's own, block by block: the whole step is one small Cholesky solve,
:math:`\dot q = \dot q_s + J^T (J J^T + \gamma^2 I)^{-1} (v - J \dot q_s)`.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InvalidInputError, TaskDefinitionError
from ..kernels import damped_pseudoinverse_step, integrate_and_couple, point_rows, posture_rows
from ..tasks import PointTask, PostureTask
from .records import StepDetails, StepInfo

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
        # No joint moves two tasks, so the point rows over the union of the chains'
        # columns form a block-diagonal J whose damped pseudoinverse is, block by
        # block, each task's own: the whole batch is one small SPD solve.
        self._rows = np.concatenate(
            [np.arange(stack.starts[i], stack.starts[i] + t.dim) for i, t in enumerate(self.tasks)]
        )
        self._cols = np.concatenate(self.columns)
        self._blocks = [
            (slice(int(a), int(a) + t.dim), slice(int(b), int(b) + c.size))
            for t, c, a, b in zip(
                self.tasks,
                self.columns,
                np.cumsum([0] + [t.dim for t in self.tasks])[:-1],
                np.cumsum([0] + [c.size for c in self.columns])[:-1],
            )
        ]
        self._batch = stack.batch
        nv = controller.robot.mj_model.nv
        # The point rows as the stack lays them out, but numbered from 0 and with the
        # tasks' own gains on v_d + λ (p_d − p) (cost 1, a step of 1 s).
        row_map = stack._row_map[: self._rows.size].copy()
        row_map[:, 3] = np.arange(self._rows.size)
        self._row_map = row_map
        self._unit_costs = tuple(np.ones(t.dim) for t in self.tasks)
        self._point_J = np.zeros((self._rows.size, nv))
        self._rhs = np.zeros(self._rows.size)
        self._gamma2 = self.gamma**2
        # Couplings are set, all together, by their joints that no chain moves:
        # (C, v, those joints, C_d⁺), with no rows when there are no couplings.
        C = controller._C
        dependent = np.array(
            [
                j
                for j in np.flatnonzero(np.any(C != 0, axis=0))
                if j not in moved and not controller._is_fixed[j]
            ],
            dtype=int,
        )
        if controller.couplings and (
            dependent.size == 0 or np.linalg.matrix_rank(C[:, dependent]) < C.shape[0]
        ):
            names = ", ".join(f"{c.name} {c.coefficients}" for c in controller.couplings)
            raise TaskDefinitionError(
                f"mode 'dls': the couplings {names} need as many independent free "
                "joints outside the point tasks' chains as there are couplings, to hold "
                "them"
            )
        self._coupling = (C, controller._C_value, dependent, np.linalg.pinv(C[:, dependent]))
        self._refuse_what_the_report_has_not(controller)
        # Where the postures' joints sit among the chains' columns.
        position = {int(j): i for i, j in enumerate(self._cols)}
        self._posture_columns = np.array(
            sorted(
                {
                    position[robot.joint_index(j)]
                    for posture in self._postures
                    for j in posture.joints
                }
            ),
            dtype=int,
        )

        # Every posture's joints as positions among the chains' columns, where its
        # q̇_s = v_d + λ (q_d − q) is written (zero on the other columns).
        self._posture_scatter = [
            (
                posture,
                posture.dofs(controller.robot.mj_model).astype(np.int64),
                np.array([position[robot.joint_index(j)] for j in posture.joints], dtype=np.int64),
                np.ones(posture.dim),
            )
            for posture in self._postures
        ]
        self._qdot_s = np.zeros(self._cols.size)
        self._scratch = np.zeros((self._cols.size, nv))

    def _refuse_what_the_report_has_not(self, controller: Controller) -> None:
        """The report's controller has no speed limits, no other limits, no task costs,
        and moves posture joints only in a point task's chain: refuse what it would
        otherwise silently ignore. (Joint limits are accepted and ignored, as the report
        did: that is what the comparison with the QP modes shows.)"""
        if controller.velocity_limits or controller.mink_limits:
            raise TaskDefinitionError(
                "mode 'dls' (the report's controller) has no VelocityLimits or mink limits: "
                "remove them, or use mode 'hqp' or 'weighted'"
            )
        for name, task in zip(self.names, self.tasks):
            if np.any(task.cost != 1.0):
                raise TaskDefinitionError(
                    f"mode 'dls' has no task costs (the report's controller): task {name!r} "
                    f"has cost {task.cost.tolist()}; leave it at 1 or use 'hqp' or 'weighted'"
                )
        in_chains = set(self._cols.tolist())
        robot = controller.robot
        for posture in self._postures:
            outside = [j for j in posture.joints if robot.joint_index(j) not in in_chains]
            if outside:
                raise TaskDefinitionError(
                    f"mode 'dls': posture {posture.name!r} names {outside}, which no point "
                    "task's chain moves; the report's controller only moves a posture in a "
                    "point task's null space"
                )

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step of the report's controller from ``q``; see the module docstring."""
        controller = self.controller
        t0 = time.perf_counter()
        # Step 1: the prescribed joints take their new values before anything is
        # evaluated (the report's order).
        q_eval = q + dq_fixed
        controller._update_kinematics(q_eval)
        # The point tasks' own kinematics, without the QP modes' stacked rows.
        positions, jacobians = self._batch.evaluate(controller.configuration.data)
        tasks = self.tasks
        rhs = self._rhs
        finite = point_rows(
            positions,
            jacobians,
            self._row_map,
            tuple([t._target_position for t in tasks]),
            tuple([t._target_velocity for t in tasks]),
            self._unit_costs,
            tuple([t._gain for t in tasks]),
            1.0,
            self._point_J,
            rhs,
        )
        if not finite:
            stacked = np.zeros(controller._stack.rows)
            stacked[self._rows] = rhs
            raise controller._non_finite_task(stacked)
        J = self._point_J[:, self._cols]  # rows of the tasks × the chains' columns
        qdot_s = self._qdot_s
        for posture, dofs, where, ones in self._posture_scatter:
            posture_rows(
                q_eval,
                dofs,
                where,
                ones,
                posture._gain,
                posture._target,
                posture._target_velocity,
                1.0,
                self._scratch,
                qdot_s,
            )
        t1 = time.perf_counter()
        # q̇ = J⁺ rhs + (I − J⁺J) q̇_s = q̇_s + Jᵀ (JJᵀ + γ²I)⁻¹ (rhs − J q̇_s)
        qdot = np.empty(self._cols.size)
        if not damped_pseudoinverse_step(J, rhs, qdot_s, self._gamma2, qdot):
            # γ = 0 at a singular J: the pseudoinverse's limit
            qdot = qdot_s + np.linalg.pinv(J) @ (rhs - J @ qdot_s)
        t2 = time.perf_counter()
        q_next = q_eval
        if not integrate_and_couple(q_next, self._cols, qdot, dt, *self._coupling):
            raise InvalidInputError("the dls step produced a non-finite configuration")
        q_seen = q_next.copy()  # q_next is the caller's; the details keep their own
        rhs, qdot_s = rhs.copy(), qdot_s.copy()  # reused by the next step
        info = StepInfo(
            mode="dls",
            solver="dls",
            timings={"kinematics": t1 - t0, "assembly": 0.0, "solve": t2 - t1},
            details=lambda: self._details(J, J @ qdot - rhs, qdot - qdot_s, dt, q_seen),
        )
        return q_next, info

    def _details(
        self,
        J: np.ndarray,
        misfit: np.ndarray,
        posture_misfit: np.ndarray,
        dt: float,
        q_next: np.ndarray,
    ) -> StepDetails:
        from .controller import condition_number

        controller = self.controller
        # How far each damped step falls short of its wanted change.
        residual = [dt * float(np.linalg.norm(misfit[rows])) for rows, _ in self._blocks]
        condition = {
            name: condition_number(J[rows, cols])
            for name, (rows, cols) in zip(self.names, self._blocks)
        }
        tolerance = controller.reach_tolerance
        levels = [dt * math.sqrt(misfit @ misfit)]
        if self._postures:  # the posture's wanted change against what the step gave
            off = posture_misfit[self._posture_columns]
            levels.append(dt * math.sqrt(off @ off))
        return StepDetails(
            level_residuals=np.array(levels),
            task_residuals=dict(zip(self.names, residual)),
            out_of_reach={n: v for n, v in zip(self.names, residual) if v > tolerance},
            condition=condition,
            active=controller._active(q_next) if controller.joint_limits else [],
        )
