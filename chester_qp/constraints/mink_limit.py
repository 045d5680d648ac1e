r"""Any :class:`mink.Limit` as a hard constraint: its :math:`G\,\Delta q \le h` at every
step (velocity limits, collision avoidance, ...)."""

from __future__ import annotations

from typing import cast

import mink
import numpy as np

from .base import Constraint

__all__ = ["MinkLimit"]


class MinkLimit(Constraint):
    """A :class:`mink.Limit`, asked for its inequalities at every step.

    A controller wraps every ``mink.Limit`` it is given in one of these.

    Parameters
    ----------
    limit
        The mink limit.
    """

    per_step = True

    def __init__(self, limit: mink.Limit) -> None:
        self.limit = limit
        self.name = type(limit).__name__

    def inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """mink's ``G Δq ≤ h``, or ``None`` when the limit says it is inactive."""
        ineq = self.limit.compute_qp_inequalities(configuration, dt)
        if ineq.inactive:
            return None
        # mink's Constraint is inactive exactly when G and h are both None, and its
        # limits build them together: an active one has both.
        return cast(np.ndarray, ineq.G), cast(np.ndarray, ineq.h)
