r"""Position limits as hard inequalities: :math:`q_{lo} \le q + \Delta q \le q_{hi}`."""

from __future__ import annotations

import numpy as np

from ..errors import ConstraintConflictError, as_number
from ..model.dofs import Dofs
from ..model.robot import Robot
from .base import Constraint

__all__ = ["JointLimits"]


class JointLimits(Constraint):
    r"""Position limits as hard inequalities: :math:`q_{lo} \le q + \Delta q \le q_{hi}`.

    Parameters
    ----------
    margin
        Distance kept from every limit (rad or m); 0 uses the model's limits as they are.
    """

    name = "JointLimits"
    unique = True

    def __init__(self, margin: float = 0.0) -> None:
        self.margin = as_number(margin, "JointLimits: margin", minimum=0.0)

    def bounds(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position bounds of every dof (``±inf`` where a joint has
        none, as ball and free joints)."""
        return robot.dof_lower + self.margin, robot.dof_upper - self.margin

    def check(self, robot: Robot) -> None:
        """Refuse a margin that leaves a joint no range."""
        lo, hi = self.bounds(robot)
        shut = [Dofs(robot).names[j] for j in np.flatnonzero(lo > hi)]
        if shut:
            raise ConstraintConflictError(
                f"JointLimits(margin={self.margin:g}) leaves no range to "
                f"{shut}: the margin must be below half of every joint's range"
            )

    def position_bounds(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of :meth:`bounds`."""
        return self.bounds(robot)
