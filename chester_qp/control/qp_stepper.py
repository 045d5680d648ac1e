r"""The QP modes' step: ``"hqp"`` (strict priority) and ``"weighted"`` (one QP).

From the configuration :math:`q` and the fixed joints' change, every task's rows
:math:`A\,\Delta q \approx r` are reduced to :math:`M y \approx b` in the free
unknowns (:class:`~.reduction.Reduction`), bounded by :math:`l \le C y \le h`, and
solved level by level (:func:`~.hierarchy.solve_cascade`) or as one weighted QP
(:func:`~.hierarchy.solve_weighted_rows`); the solution is finished into
:math:`q + \Delta q`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError
from ..kernels import squares_finite
from .hierarchy import HierarchyResult, Level, solve_cascade, solve_weighted_rows
from .kinematics import KinematicsUpdate
from .records import StepDetails, StepInfo
from .reduction import Reduction
from .stack import TaskStack

__all__ = ["QPSettings", "QPStepper", "TaskReport"]


@dataclass
class QPSettings:
    """The numbers of the QP modes (see :class:`~chester_qp.Controller`)."""

    mode: str
    solver: str
    backends: list
    level_backends: list
    damping: np.ndarray
    singular_threshold: np.ndarray
    sv_tolerance: float
    level_weights: np.ndarray


@dataclass
class TaskReport:
    """What a step's record says of the tasks: their names, the residual above which a
    task is out of reach, and which tasks report a condition number over which
    columns."""

    names: list[str]
    reach_tolerance: float
    condition_tasks: list[int]
    condition_columns: list[np.ndarray]

    def details(
        self,
        stack: TaskStack,
        A: np.ndarray,
        misfit: np.ndarray,
        level_residuals: np.ndarray,
        active: list[str],
    ) -> StepDetails:
        """Per-task figures of a step from its rows ``A`` and misfit ``A Δq − r``."""
        norms = stack.task_norms(misfit)
        blocks = stack.condition_blocks(A, self.condition_tasks, self.condition_columns)
        return StepDetails(
            level_residuals=level_residuals,
            task_residuals=dict(zip(self.names, norms.tolist())),
            out_of_reach={
                self.names[i]: float(norms[i]) for i in np.flatnonzero(norms > self.reach_tolerance)
            },
            active=active,
            condition_blocks=([self.names[i] for i in self.condition_tasks], blocks),
        )

    def non_finite_error(self, stack: TaskStack, r: np.ndarray) -> InvalidInputError:
        """The error for tasks whose wanted change is not finite, or so large that its
        square is not (a gain, cost or target beyond any robot's scale)."""
        bad = [self.names[i] for i in stack.non_finite(r)]
        return InvalidInputError(
            f"tasks {bad} have a non-finite or overflowing gain, cost or target (their "
            "wanted change squared is not finite): set ones of a robot's scale"
        )


class QPStepper:
    """Steps of the ``"hqp"`` and ``"weighted"`` modes.

    Parameters
    ----------
    reduction, stack
        The controller's reduced problem and task stack.
    kinematics
        The forward kinematics of a step.
    settings
        The mode, backends and numbers.
    report
        What the step's record says of the tasks.
    """

    def __init__(
        self,
        reduction: Reduction,
        stack: TaskStack,
        kinematics: KinematicsUpdate,
        settings: QPSettings,
        report: TaskReport,
    ) -> None:
        self.reduction, self.stack, self.kinematics = reduction, stack, kinematics
        self.settings, self.report = settings, report
        self._row_weights = np.repeat(
            settings.level_weights, [s.stop - s.start for s in stack.level_slices]
        )
        self._weighted_damping = float(settings.damping[0])

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step from ``q`` with the fixed joints' change ``dq_fixed``."""
        t0 = time.perf_counter()
        self.kinematics(q)
        A, r = self.stack.evaluate(self.kinematics.configuration, dt)
        if not squares_finite(r):
            raise self.report.non_finite_error(self.stack, r)
        t1 = time.perf_counter()
        # The known part of Δq: fixed joints, and the share of the free ones that the
        # couplings force (x₀); the free rest is Δq_F = x₀ + Z y.
        known, M, b = self.reduction.reduce(A, r, q, dq_fixed)
        C, lower, upper = self.reduction.inequalities(q, known, dt, self.kinematics.configuration)
        t2 = time.perf_counter()
        result = self._solve(M, b, C, lower, upper)
        t3 = time.perf_counter()
        dq, q_next = self.reduction.finish(q, known, result.y)
        q_seen = q_next.copy()  # q_next is the caller's: the details keep their own
        info = StepInfo(
            mode=self.settings.mode,
            solver=self.settings.solver,
            timings={
                "kinematics": t1 - t0,
                "assembly": t2 - t1,
                "solve": t3 - t2,
                "qp": sum(result.solve_times),
            },
            freedom=result.freedom,
            fallback_solver=result.fallback_used,
            unsolved_levels=result.unsolved,
            details=lambda: self.report.details(
                self.stack,
                A,
                A @ dq - r,
                result.residuals,
                self.reduction.bounds.active(q_seen),
            ),
        )
        return q_next, info

    def _solve(
        self,
        M: np.ndarray,
        b: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> HierarchyResult:
        s = self.settings
        if s.mode == "hqp":
            return solve_cascade(
                [Level(M[rows], b[rows]) for rows in self.stack.level_slices],
                C,
                lower,
                upper,
                s.backends,
                s.damping,
                s.sv_tolerance,
                s.singular_threshold,
                s.level_backends,
            )
        return solve_weighted_rows(
            M,
            b,
            self._row_weights,
            self.stack.level_slices,
            C,
            lower,
            upper,
            s.backends,
            self._weighted_damping,
        )
