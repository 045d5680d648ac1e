r"""Joint speed bounds as hard inequalities: :math:`|\Delta q| \le \dot q_{max}\,\Delta t`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import InvalidInputError, as_number
from ..model.robot import Robot
from .base import Constraint, scalar_dof

__all__ = ["VelocityLimits"]


class VelocityLimits(Constraint):
    r"""Joint speed bounds as hard inequalities: :math:`|\Delta q| \le \dot q_{max}\,\Delta t`.

    Off unless added: the model's own velocity limits (0.5–0.7) are far below what the
    skate asks of the legs.

    Parameters
    ----------
    limits
        ``{joint: max speed}``; joints not named are not bounded.
    """

    name = "VelocityLimits"

    def __init__(self, limits: Mapping[str, float]) -> None:
        if not isinstance(limits, Mapping) or not limits:
            raise InvalidInputError("VelocityLimits: give a non-empty {joint: max speed} mapping")
        self.limits = {
            joint: as_number(value, f"VelocityLimits: the speed of {joint!r}", minimum=0.0)
            for joint, value in limits.items()
        }
        zero = [joint for joint, value in self.limits.items() if value == 0]
        if zero:
            raise InvalidInputError(
                f"VelocityLimits: speeds must be > 0, got 0 for {zero} (lock them instead)"
            )

    def speeds(self, robot: Robot) -> np.ndarray:
        """Max speed of every dof (``inf`` where unbounded; hinges and slides only)."""
        speed = np.full(robot.nv, np.inf)
        for joint, value in self.limits.items():
            speed[scalar_dof(robot, joint)] = value
        return speed

    def check(self, robot: Robot) -> None:
        """Check the joints' names."""
        self.speeds(robot)

    def speed_bounds(self, robot: Robot) -> np.ndarray:
        """The speeds of :meth:`speeds`."""
        return self.speeds(robot)
