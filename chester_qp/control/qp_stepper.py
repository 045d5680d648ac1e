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
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any, NamedTuple

import numpy as np

from ..errors import InvalidInputError
from ..tasks import Task
from .active_set import WorkingSet
from .feedforward import CurvatureFeedforward
from .hierarchy import (
    CompiledCascade,
    CompiledWeighted,
    HierarchyResult,
    Level,
    bound_violation,
    solve_cascade,
    solve_weighted_rows,
)
from .kinematics import KinematicsUpdate
from .records import DeferredDetails, FigureLayout, StepDetails, StepInfo, StepRows
from .reduction import Reduction
from .stack import TaskStack
from .top_level import TopLevelCorrector
from .wanted_change import WantedChange

__all__ = ["HardBlock", "QPSettings", "QPStepper", "TaskBounds", "TaskReport"]


class TaskBounds(NamedTuple):
    """The bounded tasks' rows of a step in the free unknowns, ``lo ≤ G y ≤ hi``, and
    which of them every level keeps this step (indices into them)."""

    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    per_level: list[np.ndarray]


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
    residual_damping: float = 0.0
    #: Level 0's curvature feedforward (:mod:`~.feedforward`).
    curvature_feedforward: bool = False


@dataclass
class TaskReport:
    """What a step's record says of the tasks: their names, the residual above which a
    task is out of reach, and which tasks report a condition number over which
    columns."""

    names: list[str]
    reach_tolerance: float
    condition_tasks: list[int]
    condition_columns: list[np.ndarray]
    # Per stack (by id): its layout, and the count of costs set it was built after
    # (Task.costs_set).
    _layouts: dict[int, tuple[FigureLayout, int]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def rows(self, stack: TaskStack, A: np.ndarray, dq: np.ndarray, r: np.ndarray) -> StepRows:
        """A step's :class:`~.records.StepRows`: its rows ``A``, change ``dq`` and wanted
        change ``r``, with the stack's :meth:`layout`."""
        return StepRows(A, dq, r, self.layout(stack))

    def layout(self, stack: TaskStack) -> FigureLayout:
        """Where the figures :meth:`details` gives lie in ``stack``'s rows (built once,
        and again after a task is given a new cost: the tasks reporting a condition
        number are chester_qp's, whose cost setter counts every cost set in
        :attr:`Task.costs_set`, so the check at every step is one comparison)."""
        kept = self._layouts.get(id(stack))
        if kept is not None and kept[1] == Task.costs_set:
            return kept[0]
        built_after = Task.costs_set
        tasks = [stack.tasks[i] for i in self.condition_tasks]
        costs = [np.asarray(getattr(t, "cost", 1.0), dtype=float) for t in tasks]
        rows: list[np.ndarray | slice] = []
        divisors: list[np.ndarray | None] = []
        for i, cost in zip(self.condition_tasks, costs):
            # The rows and divisors of TaskStack.condition_blocks: rows of cost 0 are
            # not controlled and are left out.
            task_rows = stack.task_slices[i]
            size = task_rows.stop - task_rows.start
            if cost.shape == (size,) and bool(np.all(cost > 0)):
                rows.append(task_rows)
                divisors.append(cost[:, None].copy())
                continue
            cost = np.broadcast_to(cost, (size,))
            chosen = cost > 0
            rows.append(task_rows.start + np.flatnonzero(chosen))
            divisors.append(cost[chosen, None].copy())
        layout = FigureLayout(
            names=tuple(self.names),
            tracking=np.array([getattr(t, "tracks", True) for t in stack.tasks], dtype=bool),
            starts=np.asarray(stack.starts, dtype=int),
            reach_tolerance=float(self.reach_tolerance),
            condition_names=tuple(self.names[i] for i in self.condition_tasks),
            condition_rows=tuple(rows),
            condition_columns=tuple(self.condition_columns),
            condition_divisors=tuple(divisors),
        )
        self._layouts[id(stack)] = (layout, built_after)
        return layout

    def block_layout(self, names: list[str], blocks: list[tuple[slice, slice]]) -> FigureLayout:
        """:meth:`FigureLayout.of_blocks` of a block-diagonal ``J`` (the ``dls``
        mode's), built once."""
        key = -1  # no stack's id: the one layout of a dls controller's blocks
        kept = self._layouts.get(key)
        if kept is None:
            kept = (FigureLayout.of_blocks(names, blocks, self.reach_tolerance), 0)
            self._layouts[key] = kept
        return kept[0]

    def details(
        self,
        stack: TaskStack,
        A: np.ndarray,
        misfit: np.ndarray,
        level_residuals: np.ndarray,
        active: list[str],
        result: HierarchyResult | None = None,
        bounds: TaskBounds | None = None,
        hard: tuple[list[HardBlock], np.ndarray | None, np.ndarray | None] | None = None,
    ) -> StepDetails:
        """Per-task figures of a step from its rows ``A`` and misfit ``A Δq − r``
        (tasks that only bound their value have no residual), and the state of every
        level's inequality rows from the ``result`` and its task ``bounds``, and of the
        hard constraints' labelled rows (``hard``: their blocks, ``C`` and ``h``)."""
        norms = stack.task_norms(misfit)
        blocks = stack.condition_blocks(A, self.condition_tasks, self.condition_columns)
        tracking = [getattr(t, "tracks", True) for t in stack.tasks]
        far = norms > self.reach_tolerance
        details = StepDetails(
            level_residuals=level_residuals,
            task_residuals={n: v for n, v, t in zip(self.names, norms.tolist(), tracking) if t},
            out_of_reach={
                self.names[i]: float(norms[i]) for i in np.flatnonzero(far) if tracking[i]
            },
            active=active,
            condition_blocks=([self.names[i] for i in self.condition_tasks], blocks),
        )
        if result is not None and bounds is not None:
            details.active_bounds, details.bound_violations = _bound_states(
                stack.row_labels(), result, bounds
            )
        if result is not None and hard is not None and hard[0]:
            details.active_constraints, details.constraint_violations = _constraint_states(
                *hard, result.y
            )
        return details

    def non_finite_error(self, stack: TaskStack, r: np.ndarray) -> InvalidInputError:
        """The error for tasks whose wanted change is not finite, or so large that its
        square is not (a gain, cost or target beyond any robot's scale)."""
        bad = [self.names[i] for i in stack.non_finite(r)]
        return InvalidInputError(
            f"tasks {bad} have a non-finite or overflowing gain, cost or target (their "
            "wanted change squared is not finite): set ones of a robot's scale"
        )


def _bound_states(
    labels: list[str], result: HierarchyResult, bounds: TaskBounds, tol: float = 1e-9
) -> tuple[list[list[str]], list[dict[str, float]]]:
    """Every level's bounded rows that end the step on their bound (active), and those
    outside it with by how much (violated), in the rows' cost-weighted units per step."""
    active: list[list[str]] = []
    violated: list[dict[str, float]] = []
    Gy = bounds.G @ result.y
    for index in bounds.per_level:
        value, lo, hi = Gy[index], bounds.lo[index], bounds.hi[index]
        miss = bound_violation(value, lo, hi)
        at = (np.abs(value - lo) <= tol) | (np.abs(value - hi) <= tol)
        active.append([labels[i] for i, a, m in zip(index, at, miss) if a and m <= tol])
        violated.append({labels[i]: float(m) for i, m in zip(index, miss) if m > tol})
    return active, violated


class HardBlock(NamedTuple):
    """A hard constraint's rows of a step's ``C`` whose rows have names: the
    constraint's name, the rows, and a function of ``pairs`` giving the rows' names."""

    name: str
    rows: slice
    labels: Callable[[np.ndarray], list[str]]
    pairs: np.ndarray


def _hard_blocks(blocks: list[tuple[Any, slice]]) -> list[HardBlock]:
    """The blocks of a step's hard constraints that name their rows (collision
    avoidance: by pair of shapes), with what names them this step."""
    return [
        HardBlock(c.name, rows, c.step_row_labels, c.step_rows)
        for c, rows in blocks
        if hasattr(c, "step_row_labels")
    ]


def _constraint_states(
    blocks: list[HardBlock],
    C: np.ndarray | None,
    upper: np.ndarray | None,
    y: np.ndarray,
    tol: float = 1e-9,
) -> tuple[dict[str, list[str]], dict[str, dict[str, float]]]:
    """Per hard constraint, its rows ``C y ≤ h`` that end the step on their bound
    (active) and those beyond it with by how much (violated), in the rows' units."""
    active: dict[str, list[str]] = {}
    violated: dict[str, dict[str, float]] = {}
    if C is None or upper is None:
        return active, violated
    for block in blocks:
        excess = C[block.rows] @ y - upper[block.rows]
        labels = block.labels(block.pairs)
        active[block.name] = [n for n, e in zip(labels, excess) if abs(e) <= tol]
        violated[block.name] = {n: float(e) for n, e in zip(labels, excess) if e > tol}
    return active, violated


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
    corrector
        The corrections of level 0 after every step (:mod:`~.top_level`), if any.
    """

    def __init__(
        self,
        reduction: Reduction,
        stack: TaskStack,
        kinematics: KinematicsUpdate,
        settings: QPSettings,
        report: TaskReport,
        corrector: TopLevelCorrector | None = None,
    ) -> None:
        self.reduction, self.stack, self.kinematics = reduction, stack, kinematics
        self.settings, self.report = settings, report
        self._row_weights = np.repeat(
            settings.level_weights, [s.stop - s.start for s in stack.level_slices]
        )
        self._weighted_damping = float(settings.damping[0])
        # The rows' errors are read by the bounded tasks only: without them, one array
        # serves every step.
        self._errors = None if stack.has_bounds else np.zeros(stack.rows)
        self._has_bounds = stack.has_bounds
        self._wanted = WantedChange(stack, settings.residual_damping)
        # The weighted QP's rows held at a bound, the next step's start.
        self._working = WorkingSet()
        # Whether a step's record names some hard constraint's rows (collision
        # avoidance's pairs): without one, a step gathers no blocks.
        self._labelled = any(hasattr(c, "step_row_labels") for c in reduction.per_step)
        # The strict cascade of a stack without inequality rows or curvature floors is
        # prepared once and solved in one compiled call per step.
        self._compiled: CompiledCascade | None = None
        if settings.mode == "hqp" and not stack.has_bounds and not settings.residual_damping:
            self._compiled = CompiledCascade(
                [s.stop - s.start for s in stack.level_slices],
                reduction.unknowns,
                settings.level_backends or [settings.backends] * len(stack.level_slices),
                settings.damping,
                settings.singular_threshold,
                settings.sv_tolerance,
                fixed_rows=reduction.box_only,
            )
        # The weighted QP of such a stack, under hard inequalities that keep their
        # meaning from step to step (the joints' position bounds), is solved in one
        # compiled call when its first backend is exact.
        self._compiled_weighted: CompiledWeighted | None = None
        if (
            settings.mode == "weighted"
            and not stack.has_bounds
            and not settings.residual_damping
            and settings.backends[0].exact
            and reduction.box_only
        ):
            self._compiled_weighted = CompiledWeighted(
                stack.level_slices, reduction.unknowns, settings.backends, settings.damping[0]
            )
        # Without a curved task in level 0 its value is the step's prediction:
        # nothing to correct, and nothing to pay for.
        self._corrector = corrector if corrector is not None and corrector.active else None
        self._level0 = stack.level_slices[0]
        # Level 0's curvature feedforward, on its position rows (the corrector then
        # corrects only the steps that have no miss to take off).
        self._feedforward: CurvatureFeedforward | None = None
        if settings.curvature_feedforward:
            top = sum(1 for rows in stack.task_slices if rows.stop <= self._level0.stop)
            feedforward = CurvatureFeedforward(stack, top)
            self._feedforward = feedforward if feedforward.active else None

    def step(self, q: np.ndarray, dq_fixed: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """One step from ``q`` with the fixed joints' change ``dq_fixed``."""
        t0 = time.perf_counter()
        self.kinematics(q)
        A, r, E = self.stack.evaluate_errors(self.kinematics.configuration, dt, True, self._errors)
        t1 = time.perf_counter()
        # The QP sees the capped wanted change; the record measures the step against
        # the full one.
        wanted = self._wanted.capped(A, r)
        if wanted is None:
            raise self.report.non_finite_error(self.stack, r)
        fed = None
        if self._feedforward is not None:  # the last step's miss taken off, if any
            fed = self._feedforward.wanted(q, E, wanted, dt)
            wanted = wanted if fed is None else fed
        # The known part of Δq: fixed joints, and the share of the free ones that the
        # couplings force (x₀); the free rest is Δq_F = x₀ + Z y.
        known, M, b, (C, lower, upper) = self.reduction.reduce(
            A, wanted, q, dq_fixed, dt, self.kinematics.configuration
        )
        labelled = self._labelled and C is not None
        hard = _hard_blocks(self.reduction.bounds.step_blocks) if labelled else []
        bounds = self._task_bounds(M, b, r, E, dt) if self._has_bounds else None
        t2 = time.perf_counter()
        result = self._solve(M, b, C, lower, upper, bounds)
        t3 = time.perf_counter()
        dq, q_next = self.reduction.finish(q, known, result.y)
        timings = {
            "kinematics": t1 - t0,
            "assembly": t2 - t1,
            "solve": t3 - t2,
            "qp": sum(result.solve_times),
        }
        feedforward = self._feedforward
        correction = None
        corrector = self._corrector if feedforward is None or fed is None else None
        if corrector is not None:
            # The record's rows and residuals stay the QP step's (its linear account);
            # the correction says what it did apart.
            top = self._level0
            q_next, correction, timings["correction"] = corrector(q_next, dq, A[top], E[top], dt)
        # q_next is the caller's: the details and the feedforward keep their own.
        q_seen = q_next.copy()
        if feedforward is not None:
            feedforward.predict(q_seen, A, dq, dt)
            if corrector is not None:
                feedforward.carry(q_seen, corrector.first_miss)
        info = StepInfo(
            mode=self.settings.mode,
            solver=self.settings.solver,
            timings=timings,
            top_level_correction=correction,
            freedom=result.freedom,
            fallback_solver=result.fallback_used,
            unsolved_levels=result.unsolved,
            details=DeferredDetails(
                lambda: self.report.details(
                    self.stack,
                    A,
                    A @ dq - r,
                    result.residuals,
                    self.reduction.bounds.active(q_seen),
                    result,
                    bounds,
                    (hard, C, upper),
                ),
                self.report.rows(self.stack, A, dq, r),
            ),
        )
        return q_next, info

    def _task_bounds(
        self, M: np.ndarray, b: np.ndarray, r: np.ndarray, E: np.ndarray, dt: float
    ) -> TaskBounds:
        r"""The bounded tasks' rows in the free unknowns, level by level: with
        :math:`A\,\Delta q = A x_k + M y` and :math:`A x_k = r - b`,
        :math:`lo - (r - b) \le M y \le hi - (r - b)`; rows without a bound this step
        are left out."""
        rows = self.stack.bound_rows
        lo, hi = self.stack.bounds(E, dt)
        shift = r[rows] - b[rows]
        lo, hi, G = lo - shift, hi - shift, M[rows]
        kept = np.isfinite(lo) | np.isfinite(hi)
        per_level = []
        for s in self.stack.bound_slices:
            index = s.start + np.flatnonzero(kept[s])
            per_level.append(index)
        return TaskBounds(G, lo, hi, per_level)

    def _solve(
        self,
        M: np.ndarray,
        b: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
        bounds: TaskBounds | None,
    ) -> HierarchyResult:
        s = self.settings
        if bounds is not None:
            return self._solve_bounded(M, b, C, lower, upper, bounds)
        if self._compiled is not None:
            return self._compiled.solve(M, b, C, lower, upper)
        if self._compiled_weighted is not None and C is not None:
            assert lower is not None and upper is not None
            return self._compiled_weighted.solve(M, b, self._row_weights, C, lower, upper)
        if s.mode == "hqp":
            slices = self.stack.level_slices
            return self._cascade(M, b, slices, [Level(M[r], b[r]) for r in slices], C, lower, upper)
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
            curvature=self._wanted.weighted_curvature(M, b, self._row_weights),
            working=self._working,
        )

    def _cascade(
        self,
        M: np.ndarray,
        b: np.ndarray,
        rows: list,
        levels: list[Level],
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> HierarchyResult:
        """The strict cascade over ``levels`` (whose equality rows are ``rows`` of
        ``M`` and ``b``), each level damped for its residual (see
        :mod:`~.wanted_change`)."""
        s = self.settings
        return solve_cascade(
            levels,
            C,
            lower,
            upper,
            s.backends,
            s.damping,
            s.sv_tolerance,
            s.singular_threshold,
            s.level_backends,
            self._wanted.level_curvature(M, b, rows),
        )

    def _solve_bounded(
        self,
        M: np.ndarray,
        b: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
        bounds: TaskBounds,
    ) -> HierarchyResult:
        """:meth:`_solve` for a stack with bounded tasks: every level's equality rows
        (of the tasks that track) and its inequality rows."""
        s = self.settings
        G, lo, hi, index = bounds
        equalities = self.stack.equality_rows
        if s.mode == "hqp":
            levels = [
                Level(M[rows], b[rows], G[ix], lo[ix], hi[ix])
                for rows, ix in zip(equalities, index)
            ]
            return self._cascade(M, b, equalities, levels, C, lower, upper)
        every = np.concatenate([np.arange(M.shape[0])[rows] for rows in equalities])
        sizes = np.cumsum([0] + [np.arange(M.shape[0])[rows].size for rows in equalities])
        slices = [slice(int(a), int(z)) for a, z in pairwise(sizes)]
        kept = np.concatenate(index)
        counts = np.cumsum([0] + [ix.size for ix in index])
        weights = np.repeat(s.level_weights, [ix.size for ix in index])
        return solve_weighted_rows(
            M[every],
            b[every],
            self._row_weights[every],
            slices,
            C,
            lower,
            upper,
            s.backends,
            self._weighted_damping,
            (
                G[kept],
                lo[kept],
                hi[kept],
                weights,
                [slice(int(a), int(z)) for a, z in pairwise(counts)],
            ),
            self._wanted.weighted_curvature(M[every], b[every], self._row_weights[every], every),
            self._working,
        )
