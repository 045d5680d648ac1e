"""What a controller step reports.

Timings and the solver's account (freedom, fall-backs, unsolved levels) are set during
the step; the residuals of the levels and of the tasks, reach, condition numbers and
active limits are derived from copies of the step's matrices the first time they are
read, so a loop that does not read them does not pay for them. The condition numbers
are computed apart, when first read: a caller recording many steps takes their
matrices (:attr:`StepInfo.condition_blocks`) and computes them all at once with
:func:`~chester_qp.control.linalg.condition_numbers`, which gives each the same number.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .linalg import condition_numbers

__all__ = ["StepDetails", "StepInfo"]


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
    def solve_time(self) -> float:
        """Seconds spent solving (the QPs, or the pseudoinverse in ``dls``)."""
        return self.timings.get("solve", 0.0)
