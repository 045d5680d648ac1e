r"""Linear equalities between joints, held exactly by a fixed parametrisation.

With the fixed joints' change :math:`\Delta q_X` known, the couplings
:math:`C (q + \Delta q) = v` leave :math:`C_F \Delta q_F = v - C q - C_X \Delta q_X` on
the free joints, whose solutions are :math:`\Delta q_F = x_0 + Z y`: :math:`x_0` the
least change that holds them (:math:`C_F^+` times the right-hand side) and :math:`Z`
an orthonormal basis of the null space of :math:`C_F`, computed once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..constraints.base import Constraint
from ..errors import ConstraintConflictError
from ..kernels import coupled_change
from ..model.robot import Robot
from .fixed_joints import Problem

__all__ = ["Couplings"]

_SLACK = 1e-12  # how far a needed sum may lie outside its reach (round-off)


def null_space(matrix: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal null-space basis and pseudoinverse of a full-row-rank ``matrix``."""
    if matrix.shape[0] == 0:
        return np.eye(n), np.zeros((n, 0))
    _, s, vt = np.linalg.svd(matrix, full_matrices=True)
    return vt[s.size :].T.copy(), np.linalg.pinv(matrix)


class Couplings:
    """Every equality row of a controller's constraints, over its free joints.

    Parameters
    ----------
    robot
        The robot.
    constraints
        Every constraint; those with :meth:`~Constraint.equalities` are kept.
    fixed, free
        Indices of the fixed and free joints.
    lower, upper
        Position bounds of every joint (``±inf`` where none).
    limited
        Whether position limits hold (reach is then checked against them).
    """

    def __init__(
        self,
        robot: Robot,
        constraints: Sequence[Constraint],
        fixed: np.ndarray,
        free: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        limited: bool,
    ) -> None:
        rows, values, self.owners = [], [], []
        for c in constraints:
            C, v = c.equalities(robot)
            rows.append(C)
            values.append(v)
            self.owners.extend([c] * len(v))
        n = robot.nv
        self.C = np.concatenate(rows).reshape(-1, n) if rows else np.zeros((0, n))
        self.value = np.concatenate(values) if values else np.zeros(0)
        self.fixed, self.free, self.limited = fixed, free, limited
        self.C_F, self.C_fixed = self.C[:, free], self.C[:, fixed]
        self._check_holdable()
        self.Z, self.C_pinv = null_space(self.C_F, free.size)
        self.coupled_free = np.zeros(n, dtype=bool)
        if self.count:
            self.coupled_free[free[np.any(self.C_F != 0, axis=0)]] = True
        # The range each coupling's free joints can sum to within their limits.
        self._lower, self._upper = lower, upper
        self.reach = self.reach_within(lower[free], upper[free])
        over_fixed = np.any(self.C_fixed != 0, axis=1)
        self._moving = np.flatnonzero(over_fixed)
        #: Whether a step must check, within the position limits, the couplings that
        #: relate fixed joints (whose values move the sum the free joints must reach).
        self.fixed_reach_checked = bool(self._moving.size) and limited
        self._count = self.value.size
        if limited:
            still = np.flatnonzero(~over_fixed)
            problem = self._reach_problem(still, self.value[still])
            if problem is not None:
                raise ConstraintConflictError(problem[0])

    @property
    def count(self) -> int:
        """Number of equality rows."""
        return self.value.size

    def labels(self) -> str:
        """The constraints, for messages."""
        return ", ".join(c.label for c in dict.fromkeys(self.owners))

    def _check_holdable(self) -> None:
        for c, row in zip(self.owners, self.C_F):
            if not np.any(row):
                raise ConstraintConflictError(
                    f"{c.label} relates only fixed joints "
                    "(locked or prescribed): it cannot be held by the controller"
                )
        if self.count and np.linalg.matrix_rank(self.C_F) < self.count:
            raise ConstraintConflictError(
                f"the couplings {self.labels()} are linearly dependent on the free joints: "
                "remove the redundant one"
            )

    def known_change(self, q: np.ndarray, dq_fixed: np.ndarray) -> np.ndarray:
        r"""The known part of :math:`\Delta q`: :math:`\Delta q_X` on the fixed joints and
        :math:`x_0` on the free ones."""
        if not self._count:
            return dq_fixed
        known = np.empty(q.size)
        coupled_change(q, dq_fixed, self.C, self.value, self.C_pinv, self.free, known)
        return known

    def errors(self, q: np.ndarray) -> np.ndarray:
        """``C q − v`` of every equality at ``q`` (given per dof)."""
        return self.C @ q - self.value

    def reach_within(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """``(2, couplings)``: the least and greatest sum each coupling's free joints
        reach with values in ``[lower, upper]`` (±inf for unbounded joints)."""
        C = self.C_F
        with np.errstate(invalid="ignore", over="ignore"):
            ends = np.stack([C * lower, C * upper])
            ends = np.where(C != 0, ends, 0.0)  # 0 · inf: a joint outside the coupling
            return np.stack([ends.min(axis=0).sum(axis=1), ends.max(axis=0).sum(axis=1)])

    def problem(
        self, q: np.ndarray, dq_fixed: np.ndarray, speed_step: np.ndarray | None
    ) -> Problem | None:
        """A coupling that no free joint values within their limits (and within
        ``speed_step`` of ``q``, with speed limits) can satisfy at the end of this step.
        Couplings over free joints only, with position limits alone, were checked once
        when built."""
        if speed_step is not None and self.count:
            # Speed limits bound how far the free joints get in this step.
            free = self.free
            reach = self.reach_within(
                np.maximum(self._lower[free], q[free] - speed_step),
                np.minimum(self._upper[free], q[free] + speed_step),
            )
            rows = np.arange(self.count)
            need = self.value - self.C_fixed @ (q + dq_fixed)[self.fixed]
            return self._reach_problem(rows, need, reach)
        if not self._moving.size or not self.limited:
            return None
        # What the free joints of each coupling must sum to, against what they can.
        rows = self._moving
        need = self.value[rows] - self.C_fixed[rows] @ (q + dq_fixed)[self.fixed]
        return self._reach_problem(rows, need)

    def _reach_problem(
        self, rows: np.ndarray, need: np.ndarray, reach: np.ndarray | None = None
    ) -> Problem | None:
        """The first of ``rows`` whose needed sum lies outside its reach, if any."""
        speed = reach is not None
        reach = self.reach if reach is None else reach
        low, high = reach[0, rows], reach[1, rows]
        bad = np.flatnonzero((need < low - _SLACK) | (need > high + _SLACK))
        if bad.size == 0:
            return None
        i = int(bad[0])
        row = int(rows[i])
        c = self.owners[row]
        limits = [
            name for name, on in (("JointLimits", self.limited), ("VelocityLimits", speed)) if on
        ]
        return (
            f"{c.label} = {float(self.value[row])} and {' and '.join(limits)} "
            f"cannot all hold: its free joints reach [{low[i]:.6g}, {high[i]:.6g}]"
            f"{' in this step' if speed else ''}, need {need[i]:.6g}",
            [type(c).__name__, *limits],
        )
