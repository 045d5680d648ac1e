r"""Hard constraints: they hold exactly (equalities) or never break (inequalities),
at every step and every priority level.

Equalities fix joints or relate them linearly; the controller removes them from the
unknowns before anything is solved. Inequalities bound :math:`\Delta q`. Any
:class:`mink.Limit` (velocity limits, collision avoidance, ...) may stand beside them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ..errors import ConstraintConflictError, InvalidInputError, as_number, as_numbers
from ..model.robot import Robot

__all__ = ["Coupling", "JointLimits", "JointLock", "Prescribed", "VelocityLimits"]


class JointLimits:
    r"""Position limits as hard inequalities: :math:`q_{lo} \le q + \Delta q \le q_{hi}`.

    Parameters
    ----------
    margin
        Distance kept from every limit (rad or m); 0 uses the model's limits as they are.
    """

    name = "JointLimits"

    def __init__(self, margin: float = 0.0) -> None:
        self.margin = as_number(margin, "JointLimits: margin", minimum=0.0)

    def bounds(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position bounds of every joint."""
        return robot.lower + self.margin, robot.upper - self.margin


class VelocityLimits:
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
        """Max speed of every joint (``inf`` where unbounded)."""
        speed = np.full(robot.nq, np.inf)
        for joint, value in self.limits.items():
            speed[robot.joint_index(joint)] = value
        return speed


class _JointSet:
    def __init__(self, joints: Iterable[str], what: str) -> None:
        try:
            joints = [joints] if isinstance(joints, str) else list(joints)
        except TypeError:
            raise InvalidInputError(f"{what}: give joint names, got {joints!r}") from None
        if not joints or not all(isinstance(j, str) for j in joints):
            raise InvalidInputError(f"{what}: give at least one joint, by name; got {joints!r}")
        if len(set(joints)) != len(joints):
            raise ConstraintConflictError(f"{what}: a joint is named twice in {joints}")
        self.joints = joints

    def indices(self, robot: Robot) -> np.ndarray:
        """Indices in ``q`` of the joints."""
        return np.array([robot.joint_index(j) for j in self.joints], dtype=int)


class JointLock(_JointSet):
    r"""Joints that keep their values exactly: :math:`\Delta q_S = 0`.

    Parameters
    ----------
    joints
        Joint names (the report locks ``front_left_shoulder`` and ``rear_left_shoulder``).
    """

    name = "JointLock"

    def __init__(self, joints: Iterable[str]) -> None:
        super().__init__(joints, "JointLock")


class Prescribed(_JointSet):
    r"""Joints moved to given values at every step, exactly: :math:`q_S + \Delta q_S = v`.

    The controller compensates their motion in every task, since their change enters
    the same QP. Give the values for the step with :meth:`set_values` before each step.

    Parameters
    ----------
    joints
        Joint names (the skate's world and base joints).
    """

    name = "Prescribed"

    def __init__(self, joints: Iterable[str]) -> None:
        super().__init__(joints, "Prescribed")
        self._values: np.ndarray | None = None

    @property
    def values(self) -> np.ndarray | None:
        """The values the joints take at the end of the next step (``None`` until
        set); setting them is :meth:`set_values`."""
        return self._values

    @values.setter
    def values(self, values: Mapping[str, float] | Sequence[float]) -> None:
        self.set_values(values)

    def set_values(self, values: Mapping[str, float] | Sequence[float]) -> None:
        """The values the joints take at the end of the next step."""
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
            array = np.array(values, dtype=float)  # a copy: the caller may reuse its own
        except (TypeError, ValueError):
            array = np.full(len(self.joints) + 1, np.nan)
        if array.shape != (len(self.joints),) or not math.isfinite(array @ array):
            raise InvalidInputError(
                f"Prescribed.set_values: need {len(self.joints)} finite values for "
                f"{self.joints}, got {values!r}"
            )
        self._values = array


class Coupling:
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
        """The relation's coefficients as a row over all joints."""
        row = np.zeros(robot.nq)
        for joint, c in self.coefficients.items():
            row[robot.joint_index(joint)] = c
        return row

    def error(self, robot: Robot, q: np.ndarray) -> float:
        r"""How far ``q`` is from the relation: :math:`\sum_j c_j q_j - v`."""
        return float(self.row(robot) @ q - self.value)
