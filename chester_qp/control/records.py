"""What a controller step reports.

Timings and the solver's account (freedom, fall-backs, unsolved levels) are set during
the step; the residuals of the levels and of the tasks, reach, condition numbers and
active limits are derived from copies of the step's matrices the first time they are
read, so a loop that does not read them does not pay for them. The condition numbers
are computed apart, when first read: a caller recording many steps takes their
matrices (:attr:`StepInfo.condition_blocks`) and computes them all at once with
:func:`~chester_qp.control.linalg.condition_numbers`, which gives each the same number.

A caller that records every step of a run needs less still: the step's rows, its
change and its wanted change (:attr:`StepInfo.rows`, a :class:`StepRows`) are all
the tasks' residuals, reach and condition numbers are made of. It copies them as they
come and derives the figures of many steps at once (:meth:`FigureLayout.residuals`,
:meth:`FigureLayout.condition`), the same numbers as :attr:`StepInfo.task_residuals`
and :attr:`StepInfo.condition` give step by step, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .linalg import condition_numbers, stacked_condition_numbers

if TYPE_CHECKING:
    from .top_level import TopLevelCorrection

__all__ = ["DeferredDetails", "FigureLayout", "StepDetails", "StepInfo", "StepRows"]


@dataclass(frozen=True)
class FigureLayout:
    """Where a controller's task figures lie in its steps' rows: the same for every
    step of one controller.

    A step's misfit is ``J x − r`` (:class:`StepRows`); task ``i``'s residual is
    ``scale · ‖misfit[starts[i] : starts[i] + sizes[i]]‖``, its condition number that
    of ``J[condition_rows[k]][:, condition_columns[k]] / condition_divisors[k]``.

    Attributes
    ----------
    names
        Every task's name, in the rows' order.
    tracking
        Per task, whether it reports a residual (a task that only bounds its value
        has none).
    starts
        Per task, its first row of the misfit.
    reach_tolerance
        The residual above which a task is out of reach.
    condition_names
        The tasks that report a condition number.
    condition_rows, condition_columns
        Per such task, its rows of ``J`` and the columns of the joints it may move.
    condition_divisors
        Per such task, what its rows are divided by (the costs they are weighted by,
        ``(rows, 1)``), or None.
    dot_norms
        The residuals' norms as ``sqrt(v · v)`` of each task's slice (BLAS's dot, as
        :func:`numpy.linalg.norm` of one vector), else as the square root of the
        slice's sum of squares (as :meth:`~chester_qp.control.stack.TaskStack.task_norms`):
        each is the order of operations of the step-by-step figure it stands for.
    """

    names: tuple[str, ...]
    tracking: np.ndarray
    starts: np.ndarray
    reach_tolerance: float
    condition_names: tuple[str, ...] = ()
    condition_rows: tuple[np.ndarray | slice, ...] = ()
    condition_columns: tuple[np.ndarray | slice, ...] = ()
    condition_divisors: tuple[np.ndarray | None, ...] = ()
    dot_norms: bool = False

    def residuals(self, misfit: np.ndarray, scale: np.ndarray | float = 1.0) -> np.ndarray:
        """``(steps, tasks)`` residuals of a stack of misfits ``(steps, rows)`` (0 for
        the tasks that report none), times ``scale`` (one per step, or one for all)."""
        if self.dot_norms:
            ends = [*self.starts[1:].tolist(), misfit.shape[1]]
            norms = np.empty((misfit.shape[0], len(self.names)))
            for i, (a, z) in enumerate(zip(self.starts.tolist(), ends)):
                # One product per step, which numpy hands to BLAS's dot: the order
                # of sums of numpy.linalg.norm of the step's own slice.
                block = np.ascontiguousarray(misfit[:, a:z])
                norms[:, i] = np.sqrt(np.matmul(block[:, None, :], block[:, :, None])[:, 0, 0])
        else:
            norms = np.sqrt(np.add.reduceat(misfit * misfit, self.starts, axis=1))
        norms *= np.reshape(scale, (-1, 1))
        norms[:, ~self.tracking] = 0.0
        return norms

    def out_of_reach(self, residuals: np.ndarray) -> np.ndarray:
        """``(steps, tasks)``: whether each task's residual exceeds the tolerance."""
        return residuals > self.reach_tolerance

    def condition(self, J: np.ndarray) -> np.ndarray:
        """``(steps, tasks with a condition number)`` condition numbers from a stack of
        rows ``(steps, rows, columns)``, each as
        :func:`~chester_qp.control.linalg.condition_numbers` gives it alone."""
        out = np.empty((J.shape[0], len(self.condition_names)))
        for k, (rows, cols, divisor) in enumerate(
            zip(self.condition_rows, self.condition_columns, self.condition_divisors)
        ):
            block = J[:, rows][:, :, cols]
            if divisor is not None:
                block = block / divisor
            out[:, k] = stacked_condition_numbers(block)
        return out

    @classmethod
    def of_blocks(
        cls,
        names: Sequence[str],
        blocks: Sequence[tuple[slice, slice]],
        reach_tolerance: float,
    ) -> FigureLayout:
        """The layout of a block-diagonal ``J``: task ``i`` owns rows and columns
        ``blocks[i]``, reports a residual and a condition number (norms by BLAS's dot)."""
        return cls(
            names=tuple(names),
            tracking=np.ones(len(names), dtype=bool),
            starts=np.array([rows.start for rows, _ in blocks], dtype=int),
            reach_tolerance=float(reach_tolerance),
            condition_names=tuple(names),
            condition_rows=tuple(rows for rows, _ in blocks),
            condition_columns=tuple(cols for _, cols in blocks),
            condition_divisors=(None,) * len(names),
            dot_norms=True,
        )


class StepRows(NamedTuple):
    """What a step's task figures are made of: its rows ``J``, its change ``x`` and
    its wanted change ``r`` (the misfit ``J x − r``), with the ``layout`` that says
    where each task lies and the ``scale`` of its residuals. The arrays are the
    step's own: a caller keeping them copies them."""

    J: np.ndarray
    x: np.ndarray
    r: np.ndarray
    layout: FigureLayout
    scale: float = 1.0


class DeferredDetails:
    """A step's :class:`StepDetails`, computed when called, and its :class:`StepRows`
    (what a recorder derives the task figures of many steps from at once).

    Parameters
    ----------
    compute
        Computes the details.
    rows
        The step's rows.
    """

    __slots__ = ("compute", "rows")

    def __init__(self, compute: Callable[[], StepDetails], rows: StepRows) -> None:
        self.compute, self.rows = compute, rows

    def __call__(self) -> StepDetails:
        return self.compute()


@dataclass
class StepDetails:
    """Per-task details of a step (see :class:`StepInfo`)."""

    level_residuals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    task_residuals: dict[str, float] = field(default_factory=dict)
    out_of_reach: dict[str, float] = field(default_factory=dict)
    condition: dict[str, float] = field(default_factory=dict)
    active: list[str] = field(default_factory=list)
    #: The matrices whose condition numbers ``condition`` holds, by task, while they
    #: are still to be computed (``condition`` is then empty).
    condition_blocks: tuple[list[str], list[np.ndarray]] | None = None
    active_bounds: list[list[str]] = field(default_factory=list)
    bound_violations: list[dict[str, float]] = field(default_factory=list)
    active_constraints: dict[str, list[str]] = field(default_factory=dict)
    constraint_violations: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class StepInfo:
    """The record of one controller step.

    Attributes
    ----------
    mode, solver
        How the step was solved.
    level_residuals
        ``‖A_k Δq − r_k‖`` of every priority level (cost-weighted task units).
    timings
        Seconds spent in ``kinematics``, ``assembly``, ``solve`` (and ``qp``, the time
        inside the backends) and ``total``.
    freedom
        Dimension of the space each level was solved in (strict priority).
    fallback_solver
        The backend that solved a level after the chosen one failed, if any.
    infeasible
        Why the step was not taken, when the controller holds on infeasible steps.
    unsolved_levels
        Levels below the first whose QP no backend solved: they kept the step of the
        levels above (always feasible), and got nothing of their own.
    top_level_correction
        What the Gauss–Newton corrections of level 0 after the step did (the
        controller's ``top_level_corrections``; None without them). The residuals
        and rows of the record are the QP step's, before them.
    task_residuals
        ``{task: ‖J Δq − r‖}``: how much of its wanted change the step could not give.
    out_of_reach
        The tasks whose residual exceeded the controller's ``reach_tolerance``, with
        that residual: the goal cannot be met within the constraints and higher levels.
    condition
        Condition number of every point task's Jacobian over the joints it may move
        (``inf`` where it has fewer such joints than rows, or lost rank).
    active
        The joints that end the step on a limit, as ``"joint>=lower"``/``"joint<=upper"``.
    active_bounds
        Per level, the bounded tasks' rows that end the step on their bound (named
        ``"task[row]"``, or by the pair of shapes for collision avoidance).
    bound_violations
        Per level, the bounded rows the step could not keep within their bounds, with
        by how much (in the rows' cost-weighted units per step, as the residuals): a
        violation the level accepted because the levels above left no way to avoid it.
    active_constraints
        Per hard constraint whose rows have names (a collision avoidance given as a
        constraint: by pair of shapes, ``"a|b"``), its rows that end the step on their
        bound. A hard constraint holds at every level, so it has no level of its own.
    constraint_violations
        Per such hard constraint, its rows beyond their bound, with by how much (m of
        the distance's change over the step, for collision avoidance): only a step no
        backend solved within the constraints leaves any.
    """

    mode: str
    solver: str
    timings: dict[str, float] = field(default_factory=dict)
    freedom: list[int] = field(default_factory=list)
    fallback_solver: str | None = None
    infeasible: str | None = None
    unsolved_levels: list[int] = field(default_factory=list)
    top_level_correction: TopLevelCorrection | None = None
    details: Callable[[], StepDetails] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def _details(self) -> StepDetails:
        return self.details() if self.details is not None else StepDetails()

    @property
    def level_residuals(self) -> np.ndarray:
        """``‖A_k Δq − r_k‖`` of every level."""
        return self._details.level_residuals

    @property
    def task_residuals(self) -> dict[str, float]:
        """``{task: ‖J Δq − r‖}``."""
        return self._details.task_residuals

    @property
    def out_of_reach(self) -> dict[str, float]:
        """The tasks out of reach this step, with their residual."""
        return self._details.out_of_reach

    @cached_property
    def condition(self) -> dict[str, float]:
        """Condition number of every point task's Jacobian."""
        details = self._details
        if details.condition_blocks is None:
            return details.condition
        names, blocks = details.condition_blocks
        return dict(zip(names, condition_numbers(blocks).tolist()))

    @property
    def condition_blocks(self) -> tuple[list[str], list[np.ndarray]] | None:
        """``(tasks, matrices)``: the Jacobians whose condition numbers
        :attr:`condition` gives, for a caller that computes those of many steps at
        once (:func:`~chester_qp.control.linalg.condition_numbers`); None when the
        step has none to compute."""
        return self._details.condition_blocks

    @property
    def active(self) -> list[str]:
        """The joints that end the step on a limit."""
        return self._details.active

    @property
    def active_bounds(self) -> list[list[str]]:
        """Per level, the bounded rows on their bound."""
        return self._details.active_bounds

    @property
    def bound_violations(self) -> list[dict[str, float]]:
        """Per level, the bounded rows outside their bound, with by how much."""
        return self._details.bound_violations

    @property
    def active_constraints(self) -> dict[str, list[str]]:
        """Per hard constraint with named rows, its rows on their bound."""
        return self._details.active_constraints

    @property
    def constraint_violations(self) -> dict[str, dict[str, float]]:
        """Per hard constraint with named rows, its rows beyond their bound, with by
        how much."""
        return self._details.constraint_violations

    @property
    def rows(self) -> StepRows | None:
        """The step's rows, change and wanted change (:class:`StepRows`), from which
        its task residuals, reach and condition numbers follow; None for a step that
        has none (a held step, a custom stepper)."""
        return getattr(self.details, "rows", None)

    @property
    def solve_time(self) -> float:
        """Seconds spent solving (the QPs, or the pseudoinverse in ``dls``)."""
        return self.timings.get("solve", 0.0)
