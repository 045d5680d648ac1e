r"""The report's controller, step for step (the ``"dls"`` mode).

The compatibility mode of the student report "Chester that Dawg" (Vazquez, Moran and
Zhang, ME/CS 133A final project report): a damped pseudoinverse per toe, the
elbow-down posture in its null space. For every level-0 task (a task whose
``dls_role`` is ``"chain"``), with :math:`J` its Jacobian over the free joints of its
chain (locked and prescribed columns are dropped, which is the report's zeroing of
columns), at the configuration whose prescribed joints are already at their new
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

A step evaluates the stack's rows (through the tasks' own
:class:`~chester_qp.tasks.TaskRows`) into arrays the stepper keeps, then makes one
compiled call, :func:`report_step`: it takes :math:`J` over the chains' columns, the
wanted changes and :math:`\dot q_s`, solves, integrates and couples, and hands back
what the step's record reads, in one array.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import mink
import numpy as np

from ..errors import InvalidInputError, TaskDefinitionError
from ..jit import kernel
from ..kernels import damped_pseudoinverse_step, integrate_and_couple, squares_finite
from ..model.robot import Robot
from ..tasks import Task
from .kinematics import KinematicsUpdate
from .qp_stepper import TaskReport
from .records import FigureLayout, StepDetails, StepInfo, StepRows
from .reduction import Reduction
from .stack import TaskStack

__all__ = ["DLSStepper", "PackedRows", "report_step", "step_parts"]

# What report_step did, besides the step itself.
STEPPED, NOT_FINITE, SINGULAR, DIVERGED = 0, 1, 2, 3


@kernel
def report_step(
    A, r, rows, columns, posture_rows, posture_at, gamma2, q, dt, C, value, dependent, C_pinv
):
    r"""The report's step from the stack's unweighted rows ``(A, r)`` (a step of 1 s),
    in one compiled call. In NumPy::

        J = A[rows][:, columns]
        rhs = r[rows]
        qdot_s = np.zeros(columns.size)
        qdot_s[posture_at] = r[posture_rows]
        G = J @ J.T + gamma2 * np.eye(rows.size)
        qdot = qdot_s + J.T @ np.linalg.solve(G, rhs - J @ qdot_s)
        q[columns] += dt * qdot
        if C.shape[0]:
            q[dependent] -= C_pinv @ (C @ q - value)
        A[:] = 0.0

    (by :func:`~chester_qp.kernels.damped_pseudoinverse_step` and
    :func:`~chester_qp.kernels.integrate_and_couple`, so that the step is theirs to
    the last bit). ``A`` is left all zeros, as the next evaluation of the stack's rows
    wants it.

    Returns
    -------
    status
        ``STEPPED`` (0); ``NOT_FINITE`` (1): :math:`\sum r_i^2` is not finite, nothing
        but ``J``, ``rhs`` and ``qdot_s`` computed; ``SINGULAR`` (2): :math:`G` is not
        positive definite (only at :math:`\gamma = 0` with a singular :math:`J`),
        ``q`` untouched; ``DIVERGED`` (3): the new ``q`` is not finite.
    out
        A new array of ``J`` (row by row), ``rhs``, ``qdot_s``, ``qdot`` and a copy of
        the new ``q``, one after the other (see :func:`step_parts`): one array,
        since every array a kernel hands back costs a Python call.
    """
    m, n = rows.size, columns.size
    out = np.zeros(m * n + m + 2 * n + q.size)
    J, rhs, qdot_s, qdot, q_seen = step_parts(out, m, n)
    for i in range(m):
        rhs[i] = r[rows[i]]
        for c in range(n):
            J[i, c] = A[rows[i], columns[c]]
    for i in range(posture_at.size):
        qdot_s[posture_at[i]] = r[posture_rows[i]]
    A[:] = 0.0
    if not squares_finite(r):
        return NOT_FINITE, out
    if not damped_pseudoinverse_step(J, rhs, qdot_s, gamma2, qdot):
        return SINGULAR, out
    if not integrate_and_couple(q, columns, qdot, dt, C, value, dependent, C_pinv):
        return DIVERGED, out
    q_seen[:] = q
    return STEPPED, out


@kernel
def step_parts(out, m, n):
    """``(J, rhs, qdot_s, qdot, q)``: views of :func:`report_step`'s ``out`` for ``m``
    rows and ``n`` columns (``J`` is ``(m, n)``)."""
    J = out[: m * n].reshape((m, n))
    rhs = out[m * n : m * n + m]
    qdot_s = out[m * n + m : m * n + m + n]
    qdot = out[m * n + m + n : m * n + m + 2 * n]
    return J, rhs, qdot_s, qdot, out[m * n + m + 2 * n :]


class DLSStepper:
    """Steps of the report's damped-pseudoinverse controller.

    Parameters
    ----------
    robot
        The robot.
    levels
        The tasks by level: level 0 of ``"chain"`` tasks, an optional level 1 of
        ``"posture"`` tasks (see :attr:`chester_qp.tasks.Task.dls_role`).
    reduction, stack, kinematics
        The controller's reduced problem, task stack and forward kinematics.
    report
        What the step's record says of the tasks.
    gamma
        Damping γ of the pseudoinverse.

    Raises
    ------
    TaskDefinitionError
        What the report's controller does not have: other stacks, tasks sharing a
        joint, task costs, posture joints outside the chains, speed or per-step
        limits, couplings it cannot hold.
    """

    def __init__(
        self,
        robot: Robot,
        levels: Sequence[Sequence[mink.Task]],
        reduction: Reduction,
        stack: TaskStack,
        kinematics: KinematicsUpdate,
        report: TaskReport,
        gamma: float,
    ) -> None:
        _check_levels(levels)
        if not reduction.dofs.identity:
            raise TaskDefinitionError(
                "mode 'dls' (the report's controller) takes robots of hinge and slide "
                "joints only; use mode 'hqp' or 'weighted' for ball and free joints"
            )
        self.reduction, self.stack, self.kinematics = reduction, stack, kinematics
        self.report, self.gamma2 = report, float(gamma) ** 2
        # _check_levels passed only tasks with a dls_role, an attribute of chester_qp's
        # own Task: those are Tasks.
        self.tasks = cast("list[Task]", list(levels[0]))
        self.names = report.names[: len(self.tasks)]
        self.columns = [reduction.task_columns(t.moving_dofs(robot)) for t in self.tasks]
        moved = _check_separate_chains(robot, self.names, self.columns)
        self._postures = cast("list[Task]", list(levels[1])) if len(levels) == 2 else []
        # No joint moves two tasks, so the level-0 rows over the union of the chains'
        # columns form a block-diagonal J whose damped pseudoinverse is, block by
        # block, each task's own: the whole batch is one small SPD solve.
        self._rows = np.arange(stack.level_slices[0].stop)  # level 0's rows: the first
        self._cols = np.concatenate(self.columns)
        row_ends = np.cumsum([t.dim for t in self.tasks])
        col_ends = np.cumsum([c.size for c in self.columns])
        self._blocks = [
            (slice(int(re - t.dim), int(re)), slice(int(ce - c.size), int(ce)))
            for t, c, re, ce in zip(self.tasks, self.columns, row_ends, col_ends)
        ]
        self._coupling = self._coupling_solver(moved)
        self._refuse_what_the_report_has_not(robot)
        # What a step's record derives its task figures from: J, q̇ and the wanted
        # change, where step_parts lays them out in report_step's array.
        m, n = self._rows.size, self._cols.size
        self.packing = PackedRows(
            layout=report.block_layout(self.names, self._blocks),
            J_at=slice(0, m * n),
            J_shape=(m, n),
            x_at=slice(m * n + m + n, m * n + m + 2 * n),
            r_at=slice(m * n, m * n + m),
        )
        # Every posture row selects one joint: where its q̇_s goes among the columns.
        position = {int(j): i for i, j in enumerate(self._cols)}
        posture_rows = stack.level_slices[1] if self._postures else slice(0, 0)
        self._posture_rows = np.arange(stack.rows)[posture_rows]
        # The stack's rows are written here at every step (report_step leaves A zeroed
        # for the next one); the errors are not read.
        self._A = np.zeros((stack.rows, stack.nv))
        self._r = np.empty(stack.rows)
        self._errors = np.empty(stack.rows)
        self._posture_at = np.array(
            [position[int(j)] for p in self._postures for j in p.moving_dofs(robot)], dtype=int
        )
        self._posture_columns = np.array(sorted(set(self._posture_at.tolist())), dtype=int)

    def _coupling_solver(self, moved: dict[int, str]) -> tuple:
        """``(C, v, dependent joints, C_d⁺)``: the couplings are set, all together, by
        their joints that no chain moves (no rows when there are no couplings)."""
        couplings = self.reduction.couplings
        C = couplings.C
        is_fixed = self.reduction.fixed.is_fixed
        dependent = np.array(
            [
                j
                for j in np.flatnonzero(np.any(C != 0, axis=0))
                if j not in moved and not is_fixed[j]
            ],
            dtype=int,
        )
        if couplings.count and (
            dependent.size == 0 or np.linalg.matrix_rank(C[:, dependent]) < C.shape[0]
        ):
            raise TaskDefinitionError(
                f"mode 'dls': the couplings {couplings.labels()} need as many independent "
                "free joints outside the point tasks' chains as there are couplings, to "
                "hold them"
            )
        return C, couplings.value, dependent, np.linalg.pinv(C[:, dependent])

    def _refuse_what_the_report_has_not(self, robot: Robot) -> None:
        """The report's controller has no speed limits, no other limits, no task costs,
        and moves posture joints only in a point task's chain: refuse what it would
        otherwise silently ignore. (Joint limits are accepted and ignored, as the report
        did: that is what the comparison with the QP modes shows.)"""
        if self.reduction.joints.speed_bounded or self.reduction.per_step:
            raise TaskDefinitionError(
                "mode 'dls' (the report's controller) has no VelocityLimits or mink limits: "
                "remove them, or use mode 'hqp' or 'weighted'"
            )
        for name, task in zip(self.names, self.tasks):
            if task.bounded:
                raise TaskDefinitionError(
                    f"mode 'dls' has no inequality tasks (the report's controller): task "
                    f"{name!r} bounds its value; use mode 'hqp' or 'weighted'"
                )
            if np.any(task.cost != 1.0):
                raise TaskDefinitionError(
                    f"mode 'dls' has no task costs (the report's controller): task {name!r} "
                    f"has cost {task.cost.tolist()}; leave it at 1 or use 'hqp' or 'weighted'"
                )
        in_chains = set(self._cols.tolist())
        for posture in self._postures:
            outside = [
                robot.joint_names[j] for j in posture.moving_dofs(robot) if j not in in_chains
            ]
            if outside:
                raise TaskDefinitionError(
                    f"mode 'dls': posture {posture.name!r} names {outside}, which no point "
                    "task's chain moves; the report's controller only moves a posture in a "
                    "point task's null space"
                )

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step of the report's controller from ``q``; see the module docstring."""
        t0 = time.perf_counter()
        # Step 1: the prescribed joints take their new values before anything is
        # evaluated (the report's order).
        q_next = q + dq_fixed
        self.kinematics(q_next)
        # Unit costs and a step of 1 s: J and v_d + λ (p_d − p), q̇_d + λ (q_d − q).
        A, r = self._A, self._r
        self.stack.evaluate_into(self.kinematics.configuration, 1.0, False, A, r, self._errors)
        t1 = time.perf_counter()
        # q̇ = J⁺ rhs + (I − J⁺J) q̇_s = q̇_s + Jᵀ (JJᵀ + γ²I)⁻¹ (rhs − J q̇_s), and q
        # integrated in place, in one call.
        status, out = report_step(
            A,
            r,
            self._rows,
            self._cols,
            self._posture_rows,
            self._posture_at,
            self.gamma2,
            q_next,
            dt,
            *self._coupling,
        )
        if status != STEPPED:
            self._unusual(status, q_next, out, dt)
        t2 = time.perf_counter()
        info = StepInfo(
            mode="dls",
            solver="dls",
            timings={"kinematics": t1 - t0, "assembly": 0.0, "solve": t2 - t1},
            details=_ReportRecord(self, out, dt),
        )
        return q_next, info

    def _unusual(self, status: int, q_next: np.ndarray, out: np.ndarray, dt: float) -> None:
        """Finish a step :func:`report_step` did not: the pseudoinverse's limit at
        γ = 0 and a singular J (written into ``out``), or the error to raise."""
        if status == NOT_FINITE:
            raise self.report.non_finite_error(self.stack, self._r)
        J, rhs, qdot_s, qdot, q_seen = step_parts(out, self._rows.size, self._cols.size)
        if status == SINGULAR:
            qdot[:] = qdot_s + np.linalg.pinv(J) @ (rhs - J @ qdot_s)
            if integrate_and_couple(q_next, self._cols, qdot, dt, *self._coupling):
                q_seen[:] = q_next  # q_next is the caller's; the details keep their own
                return
        raise InvalidInputError("the dls step produced a non-finite configuration")

    def details(self, out: np.ndarray, dt: float) -> StepDetails:
        """The :class:`StepDetails` of a step from :func:`report_step`'s array ``out``."""
        J, rhs, qdot_s, qdot, q_next = step_parts(out, self._rows.size, self._cols.size)
        misfit, posture_misfit = J @ qdot - rhs, qdot - qdot_s
        # How far each damped step falls short of its wanted change.
        residual = [dt * float(np.linalg.norm(misfit[rows])) for rows, _ in self._blocks]
        blocks = [J[rows, cols] for rows, cols in self._blocks]
        tolerance = self.report.reach_tolerance
        levels = [dt * math.sqrt(misfit @ misfit)]
        if self._postures:  # the posture's wanted change against what the step gave
            off = posture_misfit[self._posture_columns]
            levels.append(dt * math.sqrt(off @ off))
        limited = self.reduction.joints.limited
        return StepDetails(
            level_residuals=np.array(levels),
            task_residuals=dict(zip(self.names, residual)),
            out_of_reach={n: v for n, v in zip(self.names, residual) if v > tolerance},
            active=self.reduction.bounds.active(q_next) if limited else [],
            condition_blocks=(list(self.names), blocks),
        )


class _ReportRecord:
    """A dls step's details and rows, worked out from :func:`report_step`'s array
    when read (a step whose record nobody reads pays for neither).

    A recorder of many steps may keep ``out`` itself (a new array each step, which
    nothing writes once the step has returned) with :attr:`packing`, which says
    where the rows lie in it, and unpack a whole batch of them at once
    (:meth:`PackedRows.unpack`); ``dt`` is the scale of the step's residuals.
    """

    __slots__ = ("dt", "out", "stepper")

    def __init__(self, stepper: DLSStepper, out: np.ndarray, dt: float) -> None:
        self.stepper, self.out, self.dt = stepper, out, dt

    def __call__(self) -> StepDetails:
        return self.stepper.details(self.out, self.dt)

    @property
    def packing(self) -> PackedRows:
        """Where the step's rows lie in :attr:`out` (the same for every step of the
        stepper)."""
        return self.stepper.packing

    @property
    def rows(self) -> StepRows:
        """The step's :class:`~chester_qp.control.records.StepRows`: ``J`` over the
        chains' columns, ``q̇`` and the wanted change, views of the step's array."""
        return self.stepper.packing.rows(self.out, self.dt)


@dataclass(frozen=True)
class PackedRows:
    """Where a dls step's rows lie in :func:`report_step`'s array (see
    :func:`step_parts`): ``J`` (row by row), the change ``x`` (``q̇``) and the wanted
    change ``r`` (``rhs``), so that the misfit is ``J x − r``.

    Attributes
    ----------
    layout
        Where each task lies in the rows.
    J_at, J_shape
        ``J``'s elements in the array, and its shape ``(rows, columns)``.
    x_at, r_at
        The change's and the wanted change's elements in the array.
    """

    layout: FigureLayout
    J_at: slice
    J_shape: tuple[int, int]
    x_at: slice
    r_at: slice

    def rows(self, out: np.ndarray, scale: float) -> StepRows:
        """One step's :class:`~chester_qp.control.records.StepRows`, views of its
        array ``out``."""
        return StepRows(
            out[self.J_at].reshape(self.J_shape), out[self.x_at], out[self.r_at], self.layout,
            scale,
        )  # fmt: skip

    def unpack(self, outs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(J, x, r)`` of many steps' arrays stacked ``(steps, size)``: ``(steps,
        rows, columns)``, ``(steps, columns)`` and ``(steps, rows)``, each a contiguous
        copy, laid out as each step's own views (:meth:`rows`) are, so that products
        of them sum in the same order."""
        J = np.ascontiguousarray(outs[:, self.J_at]).reshape(len(outs), *self.J_shape)
        return J, np.ascontiguousarray(outs[:, self.x_at]), np.ascontiguousarray(outs[:, self.r_at])


def _check_levels(levels: Sequence[Sequence[mink.Task]]) -> None:
    # Only chester_qp's own tasks declare a role; any other task has none.
    roles = [[t.dls_role if isinstance(t, Task) else None for t in level] for level in levels]
    if (
        len(levels) > 2
        or any(role != "chain" for role in roles[0])
        or (len(levels) == 2 and any(role != "posture" for role in roles[1]))
    ):
        raise TaskDefinitionError(
            "mode 'dls' (the report's controller) takes point tasks in level 0 and, "
            "optionally, posture tasks in level 1; use mode 'hqp' or 'weighted' for "
            "other stacks"
        )


def _check_separate_chains(
    robot: Robot, names: Sequence[str], columns: Sequence[np.ndarray]
) -> dict[int, str]:
    """The joint → task map of the chains; refuse a joint that moves two tasks."""
    moved: dict[int, str] = {}
    for name, cols in zip(names, columns):
        for j in cols:
            if j in moved:
                raise TaskDefinitionError(
                    f"mode 'dls': joint {robot.joint_names[j]!r} moves both "
                    f"{moved[j]!r} and {name!r}; the report's controller needs "
                    "separate chains"
                )
            moved[j] = name
    return moved
