r"""Joints moved to given values at every step, exactly: :math:`q_S + \Delta q_S = v`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ..errors import InvalidInputError, holds_bool_or_text
from ..kernels import squares_finite
from ..model.robot import Robot
from .base import JointSet, scalar_dof

__all__ = ["Prescribed"]

_FLOAT = np.dtype(float)


class Prescribed(JointSet):
    r"""Joints moved to given values at every step, exactly: :math:`q_S + \Delta q_S = v`.

    The controller compensates their motion in every task, since their change enters
    the same QP. Give the values for the step with :meth:`set_values` before each step.

    Parameters
    ----------
    joints
        Joint names (the skate's world and base joints).
    """

    def __init__(self, joints: Iterable[str]) -> None:
        super().__init__(joints, "Prescribed")
        self._values: np.ndarray | None = None
        self._shape = (len(self.joints),)

    @property
    def values(self) -> np.ndarray | None:
        """The values the joints take at the end of the next step (``None`` until
        set); setting them is :meth:`set_values`."""
        return self._values

    @values.setter
    def values(self, values: Mapping[str, float] | Sequence[float] | np.ndarray) -> None:
        self.set_values(values)

    def set_values(self, values: Mapping[str, float] | Sequence[float] | np.ndarray) -> None:
        """The values the joints take at the end of the next step."""
        if type(values) is np.ndarray and values.dtype == _FLOAT:
            # The common call (a float vector, as a run gives at every step): its copy
            # and one compiled finiteness test (a NumPy dot product goes through BLAS,
            # whose fixed cost is most of a short vector's), then the same checks as any
            # other input.
            array = values.copy()
            if array.shape == self._shape and squares_finite(array):
                self._values = array
                return
        if isinstance(values, Mapping):
            missing = [j for j in self.joints if j not in values]
            extra = [j for j in values if j not in self.joints]
            if missing or extra:
                raise InvalidInputError(
                    f"Prescribed.set_values: expected values for {self.joints}; "
                    f"missing {missing}, not prescribed {extra}"
                )
            values = [values[j] for j in self.joints]
        try:
            # A copy (the caller may reuse its own); text and bools are not numbers.
            if holds_bool_or_text(values):
                raise TypeError
            array = np.array(values, dtype=float)
        except (TypeError, ValueError):
            array = np.full(len(self.joints) + 1, np.nan)
        if array.shape != self._shape or not squares_finite(array):
            raise InvalidInputError(
                f"Prescribed.set_values: need {len(self.joints)} finite values for "
                f"{self.joints}, got {values!r}"
            )
        self._values = array

    def values_in_place(self) -> np.ndarray:
        """The array the constraint reads its values from at every step, for a caller
        that writes each step's values into it in place instead of calling
        :meth:`set_values` (a run, which sets new values at every step from tables it
        checked once).

        What is written there is not checked: the caller gives finite values, one per
        joint, in :attr:`joints`' order. :meth:`set_values` gives the constraint a new
        array, which the one returned here then no longer sets.

        Raises
        ------
        InvalidInputError
            No values set yet (:meth:`set_values` first: it checks them).
        """
        if self._values is None:
            raise InvalidInputError(
                f"Prescribed.values_in_place: call set_values() first, for {self.joints}"
            )
        return self._values

    def check(self, robot: Robot) -> None:
        """Check that every joint exists and is a hinge or a slide (a value each)."""
        for joint in self.joints:
            scalar_dof(robot, joint)

    def prescribed_dofs(self, robot: Robot) -> np.ndarray:
        """The dofs of the prescribed joints."""
        return np.array([scalar_dof(robot, j) for j in self.joints], dtype=int)
