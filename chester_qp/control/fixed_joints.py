r"""Joints whose change is known before anything is solved: locked ones keep their
values (:math:`\Delta q_S = 0`), prescribed ones take given values
(:math:`\Delta q_S = v - q_S`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..constraints.base import Constraint
from ..errors import ConstraintConflictError, InvalidInputError
from ..kernels import prescribe
from ..model.robot import Robot

__all__ = ["FixedJoints"]

# Why a step's hard constraints cannot hold: (message, names of the constraints).
Problem = tuple[str, list[str]]


class FixedJoints:
    """The locked and prescribed joints of a controller.

    Parameters
    ----------
    robot
        The robot.
    constraints
        Every constraint; those with locked or prescribed joints are kept.
    lower, upper
        Bounds a prescription must respect (``±inf`` for none), per joint.
    speed
        Max speed of every dof (``inf`` where unbounded).
    names
        A name per dof, for messages.

    Raises
    ------
    ConstraintConflictError
        A joint fixed by two constraints.
    """

    def __init__(
        self,
        robot: Robot,
        constraints: Sequence[Constraint],
        lower: np.ndarray,
        upper: np.ndarray,
        speed: np.ndarray,
        names: Sequence[str],
    ) -> None:
        self.nv = robot.nv
        owner: dict[int, str] = {}
        locked: list[int] = []
        self.prescriptions: list[tuple[Constraint, list[str], np.ndarray]] = []
        for c in constraints:
            held, moved = c.locked_dofs(robot), c.prescribed_dofs(robot)
            for j in [*held, *moved]:
                if j in owner:
                    raise ConstraintConflictError(
                        f"joint {names[j]!r} is fixed twice: by {owner[j]} and by "
                        f"{c.label}; a joint is either locked or prescribed, once"
                    )
                owner[j] = c.label
            locked.extend(int(j) for j in held)
            if len(moved):
                moved_names = [names[j] for j in moved]
                self.prescriptions.append((c, moved_names, np.asarray(moved, dtype=int)))
        self.locked = np.array(sorted(locked), dtype=int)
        self.is_fixed = np.zeros(robot.nv, dtype=bool)
        self.is_fixed[list(owner)] = True
        self.fixed = np.flatnonzero(self.is_fixed)
        self.free = np.flatnonzero(~self.is_fixed)
        self._bounded = [(lower[idx], upper[idx]) for _, _, idx in self.prescriptions]
        self._speed = speed
        self._speed_bounded = bool(np.isfinite(speed).any())
        # Without prescriptions the fixed joints' change is zero at every step: one
        # array serves them all (a step only reads it).
        self._no_change = np.zeros(self.nv) if not self.prescriptions else None

    def change(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, Problem | None]:
        """``Δq`` of the fixed joints (zero elsewhere), and why it is infeasible, if so;
        ``q`` given per dof (:meth:`~chester_qp.model.dofs.Dofs.values`). Without
        prescriptions it is the same array of zeros at every step: read it, do not
        write it.

        Raises
        ------
        InvalidInputError
            A prescription without values.
        """
        if self._no_change is not None:
            return self._no_change, None
        dq = np.zeros(self.nv)
        problem = None
        for (c, names, idx), (lower, upper) in zip(self.prescriptions, self._bounded):
            values = c.values
            if values is None:
                raise InvalidInputError(f"{c.label}: call set_values() before the step")
            inside = prescribe(q, idx, values, lower, upper, dq)
            if problem is not None:
                continue
            if not inside:
                bad = [
                    f"{names[i]} = {values[i]:.6g} outside [{lower[i]:.6g}, {upper[i]:.6g}]"
                    for i in np.flatnonzero((values < lower) | (values > upper))
                ]
                problem = (
                    f"{c.name} and JointLimits cannot both hold: {'; '.join(bad)}",
                    [c.name, "JointLimits"],
                )
            elif self._speed_bounded:
                problem = self._too_fast(c, names, idx, dq, dt)
        return dq, problem

    def _too_fast(
        self, c: Constraint, names: list[str], idx: np.ndarray, dq: np.ndarray, dt: float
    ) -> Problem | None:
        step = self._speed[idx] * dt
        fast = np.flatnonzero(np.abs(dq[idx]) > step)
        if not fast.size:
            return None
        bad = [
            f"{names[i]} moves {dq[idx][i]:.6g} in one step, at most {step[i]:.6g}" for i in fast
        ]
        return (
            f"{c.name} and VelocityLimits cannot both hold: {'; '.join(bad)}",
            [c.name, "VelocityLimits"],
        )
