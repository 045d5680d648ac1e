r"""A linear relation between joints, held exactly: :math:`\sum_j c_j q_j = v`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import InvalidInputError, as_number, as_numbers
from ..model.robot import Robot
from .base import Constraint, scalar_dof

__all__ = ["Coupling"]


class Coupling(Constraint):
    r"""A linear relation between joints, held exactly: :math:`\sum_j c_j q_j = v`.

    Chester's board: ``Coupling({"attach-board": 1, "front_left_leg": 1,
    "front_left_foot": 1})`` keeps the board parallel to the body.

    Parameters
    ----------
    coefficients
        ``{joint: coefficient}``, at least one non-zero.
    value
        The constant :math:`v`.
    name
        Name used in messages and records.
    """

    def __init__(
        self, coefficients: Mapping[str, float], value: float = 0.0, name: str = "Coupling"
    ) -> None:
        if not isinstance(coefficients, Mapping) or not coefficients:
            raise InvalidInputError(f"{name}: give a non-empty {{joint: coefficient}} mapping")
        coeffs = as_numbers(
            list(coefficients.values()), len(coefficients), f"{name}: the coefficients"
        )
        if not np.any(coeffs != 0):
            raise InvalidInputError(
                f"{name}: one coefficient at least must be non-zero, got {dict(coefficients)}"
            )
        self.coefficients = dict(zip(coefficients, coeffs.tolist()))
        self.value = as_number(value, f"{name}: value")
        self.name = name

    @property
    def joints(self) -> list[str]:
        """The joints the relation involves."""
        return list(self.coefficients)

    def row(self, robot: Robot) -> np.ndarray:
        """The relation's coefficients as a row over the dofs (``(nv,)``); every joint
        must be a hinge or a slide (:class:`InvalidInputError` otherwise)."""
        row = np.zeros(robot.nv)
        for joint, c in self.coefficients.items():
            row[scalar_dof(robot, joint)] = c
        return row

    def error(self, robot: Robot, q: np.ndarray) -> float:
        r"""How far ``q`` is from the relation: :math:`\sum_j c_j q_j - v`."""
        values = [q[robot.joint_index(joint)] for joint in self.coefficients]
        return float(np.dot(list(self.coefficients.values()), values) - self.value)

    @property
    def label(self) -> str:
        """``Coupling 'name' {joint: coefficient}``."""
        return f"Coupling {self.name!r} {self.coefficients}"

    def check(self, robot: Robot) -> None:
        """Check the joints' names."""
        self.row(robot)

    def equalities(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        """The one row of the relation and its value."""
        return self.row(robot)[None, :], np.array([self.value])
