"""The checks of what a controller step is given: ``q`` and ``dt``."""

from __future__ import annotations

from collections.abc import Sequence

import mink
import numpy as np

from ..errors import InvalidInputError, holds_bool_or_text
from ..kernels import squares_finite
from ..model.robot import Robot

__all__ = ["StepInput"]


class StepInput:
    """Checks a step's ``q`` and ``dt``, and tells the tasks a new ``dt``.

    Parameters
    ----------
    robot
        The robot (``q`` has one value per joint of it).
    tasks
        Every task of the controller: those with ``set_dt`` are told a new ``dt``
        (mink's own solver asks them for their residual with it).
    """

    def __init__(self, robot: Robot, tasks: Sequence[mink.Task]) -> None:
        self.robot = robot
        self._q_shape = (robot.nq,)
        self._timed = [task for task in tasks if hasattr(task, "set_dt")]
        self._dt: float | None = None

    def __call__(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
        """``(q, dt)`` as a float array and a float.

        Raises
        ------
        InvalidInputError
            ``q`` of the wrong length, not real or not finite; ``dt`` not a finite
            number of seconds > 0.
        """
        if type(q) is not np.ndarray or q.dtype != np.float64:
            if np.iscomplexobj(q):
                raise InvalidInputError(f"q must be real numbers, got complex values {q!r}")
            try:
                q = np.asarray(q, dtype=float)
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"q must be {self.robot.nq} numbers (one per joint), got {q!r}"
                ) from None
        # q·q is finite exactly when every value is (short of values beyond 1e154,
        # which the detailed check then reports as the limits' business).
        if q.shape != self._q_shape or not squares_finite(q):
            self.robot.check_configuration(q)  # raises with the joints named
        # The float of the last step passes as it is; anything else is checked.
        if type(dt) is not float or dt != self._dt:
            dt = self._checked_dt(dt)
            if dt != self._dt:
                for task in self._timed:
                    task.set_dt(dt)
                self._dt = dt
        return q, dt

    @staticmethod
    def _checked_dt(dt: float) -> float:
        if holds_bool_or_text(dt):  # True would be a step of 1 s, "0.01" a number
            raise InvalidInputError(f"dt must be a number of seconds > 0, got {dt!r}")
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise InvalidInputError(f"dt must be a number of seconds > 0, got {dt!r}") from None
        if not dt > 0 or dt == float("inf"):
            raise InvalidInputError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        return dt
