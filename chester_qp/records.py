"""What a controller step reports."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["StepInfo"]


@dataclass
class StepInfo:
    """The record of one controller step.

    Attributes
    ----------
    mode, solver
        How the step was solved.
    level_residuals
        ``‖A_k Δq − r_k‖`` of every priority level (cost-weighted task units).
    task_residuals
        The same per task: how much of its wanted change the step could not give.
    out_of_reach
        The tasks whose residual exceeded the controller's ``reach_tolerance``, with
        that residual: the goal cannot be met within the constraints and higher levels.
    condition
        Condition number of every point task's Jacobian over the joints it may move
        (``inf`` where it has fewer such joints than rows, or lost rank).
    active
        The joints that end the step on a limit, as ``"joint>=lower"``/``"joint<=upper"``.
    freedom
        Dimension of the space each level was solved in (strict priority).
    timings
        Seconds spent in ``kinematics``, ``assembly``, ``solve`` and ``total``.
    fallback_solver
        The backend that solved a level after the chosen one failed, if any.
    infeasible
        Why the step was not taken, when the controller holds on infeasible steps.
    """

    mode: str
    solver: str
    level_residuals: np.ndarray
    task_residuals: dict[str, float]
    out_of_reach: dict[str, float]
    condition: dict[str, float]
    active: list[str] = field(default_factory=list)
    freedom: list[int] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    fallback_solver: str | None = None
    infeasible: str | None = None

    @property
    def solve_time(self) -> float:
        """Seconds spent in the QP backends (or the pseudoinverse, in ``dls``)."""
        return self.timings.get("solve", 0.0)
