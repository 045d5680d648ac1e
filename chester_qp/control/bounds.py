r"""Inequalities on a step, in the free unknowns :math:`y` of
:math:`\Delta q = x_k + Z y`: joint position and speed bounds,

.. math:: \max(l - q, -\dot q_{max}\Delta t) - x_k \le Z y \le
          \min(h - q, \dot q_{max}\Delta t) - x_k

on the free joints that have one, and every constraint's own rows
:math:`G \Delta q \le h`, as :math:`G Z y \le h - G x_k`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import numpy as np

from ..constraints.base import Constraint
from ..errors import ConstraintConflictError, InvalidInputError
from ..kernels import all_within, box_bounds
from ..model.dofs import Dofs
from ..model.robot import Robot

__all__ = ["Bounds", "Inequalities", "JointBounds"]

#: ``(C, l, h)`` of a step's ``l ≤ C y ≤ h``, or three ``None`` for none.
Inequalities = tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]

_START_SLACK = 1e-9  # how far outside its limits a free joint may start (round-off)


class JointBounds:
    """Position bounds and speeds of every joint, from the constraints that give them.

    Parameters
    ----------
    robot
        The robot.
    constraints
        Every constraint.
    names
        A name per dof, for messages.

    Attributes
    ----------
    lower, upper
        Position bounds (``±inf`` where none).
    speed
        Max speeds (``inf`` where none).
    limited
        Whether any constraint bounds positions.
    """

    def __init__(
        self, robot: Robot, constraints: Sequence[Constraint], names: Sequence[str]
    ) -> None:
        n = robot.nv
        self.lower, self.upper = np.full(n, -np.inf), np.full(n, np.inf)
        self.speed = np.full(n, np.inf)
        self.limited = False
        for c in constraints:
            bounds = c.position_bounds(robot)
            if bounds is not None:
                self.lower = np.maximum(self.lower, bounds[0])
                self.upper = np.minimum(self.upper, bounds[1])
                self.limited = True
            speed = c.speed_bounds(robot)
            if speed is not None:
                self.speed = np.minimum(self.speed, speed)
        shut = [names[int(j)] for j in np.flatnonzero(self.lower > self.upper)]
        if shut:
            raise ConstraintConflictError(f"the position bounds leave no range to {shut}")

    @property
    def speed_bounded(self) -> bool:
        """Whether any joint has a speed bound."""
        return bool(np.isfinite(self.speed).any())


class Bounds:
    """The inequalities of every step of a controller.

    Parameters
    ----------
    dofs
        The robot's dofs.
    joints
        The dofs' position bounds and speeds.
    per_step
        Constraints whose rows are evaluated at every step.
    free
        Indices of the free joints.
    Z_full
        The map ``y ↦ Δq`` of the free part of the step (zero rows on fixed joints).
    coupled
        Which joints a coupling relates (they are not clipped).
    check_start
        Whether a step's ``q`` must start within the position bounds.
    """

    def __init__(
        self,
        dofs: Dofs,
        joints: JointBounds,
        per_step: Sequence[Constraint],
        free: np.ndarray,
        Z_full: np.ndarray,
        coupled: np.ndarray,
        check_start: bool,
    ) -> None:
        self.dofs, self.joints, self.per_step = dofs, joints, list(per_step)
        #: The per-step constraints' rows of the last step's ``C``: ``(constraint,
        #: rows)`` for each that had rows (for the step's record).
        self.step_blocks: list[tuple[Constraint, slice]] = []
        lo, hi, speed = joints.lower, joints.upper, joints.speed
        self.free, self.Z_full = free, Z_full
        fixed = np.ones(dofs.nv, dtype=bool)
        fixed[free] = False
        # The rows of the free joints that have a position or speed bound.
        bounded = ~fixed & (np.isfinite(lo) | np.isfinite(hi) | np.isfinite(speed))
        self.bounded = np.flatnonzero(bounded)
        self.C_bounds = Z_full[self.bounded]
        self.speed_bounded = joints.speed_bounded
        self._lower_b, self._upper_b = lo[self.bounded], hi[self.bounded]
        # q's free joints must start within their limits (a QP mode keeps them there).
        check = np.flatnonzero(~fixed & np.isfinite(lo) & np.isfinite(hi))
        self.start_check = (
            (check, lo[check] - _START_SLACK, hi[check] + _START_SLACK)
            if joints.limited and check_start
            else None
        )
        # Hinge and slide dofs only: ball and free joints have no value to clip.
        clippable = ~fixed & ~coupled & dofs.scalar
        clip = np.flatnonzero(clippable) if joints.limited else np.zeros(0, dtype=int)
        self.clip = (clip, lo[clip], hi[clip])
        #: ``(bounded, lower, upper, C)`` when a step's inequalities are the free
        #: joints' position bounds alone (no speed bounds, no per-step constraint's
        #: rows, some bounded joint): :meth:`inequalities` is then
        #: ``(C, lower - s, upper - s)`` with ``s = (q + x_k)[bounded]``, which a
        #: caller may compute in its own kernel (``box_bounds``); ``None`` otherwise.
        self.box_only = (
            (self.bounded, self._lower_b, self._upper_b, self.C_bounds)
            if not self.per_step and not self.speed_bounded and self.bounded.size
            else None
        )

    def speed_step(self, dt: float) -> np.ndarray | None:
        """How far each free joint may move in a step of ``dt`` (``None`` without speed
        bounds)."""
        return self.joints.speed[self.free] * dt if self.speed_bounded else None

    def within_limits(self, q: np.ndarray, at: np.ndarray, clip: bool) -> np.ndarray:
        """``q`` (whose values per dof are ``at``), or a copy clipped into the limits
        when ``clip``; else raise if a free joint starts outside them."""
        if self.start_check is None:
            return q
        index, lower, upper = self.start_check
        if all_within(at, index, lower, upper):
            return q
        values = at[index]
        lo, hi = self.joints.lower, self.joints.upper
        if clip:
            q = q.copy()
            q[self.dofs.qpos[index]] = np.clip(values, lo[index], hi[index])
            return q
        names = self.dofs.names
        bad = [
            f"{names[j]} = {at[j]:.6g} not in [{lo[j]:.6g}, {hi[j]:.6g}]"
            for j, v, low, high in zip(index, values, lower, upper)
            if not low <= v <= high
        ]
        raise InvalidInputError(
            "q is outside the joint limits: "
            + "; ".join(bad)
            + " (pass outside_limits='clip' to clip it into them)"
        )

    def inequalities(
        self,
        q: np.ndarray,
        known: np.ndarray,
        dt: float,
        configuration: mink.Configuration,
    ) -> Inequalities:
        """``(C, l, h)`` of ``l ≤ C y ≤ h`` for this step (``None``s for none), with
        ``q`` given per dof."""
        b = self.bounded
        if self.speed_bounded:
            step = self.joints.speed[b] * dt
            lower = np.maximum(self.joints.lower[b] - q[b], -step) - known[b]
            upper = np.minimum(self.joints.upper[b] - q[b], step) - known[b]
        else:
            lower, upper = np.empty(b.size), np.empty(b.size)
            box_bounds(q, known, b, self._lower_b, self._upper_b, lower, upper)
        C = self.C_bounds
        if self.per_step:
            Cs, ls, us = [C], [lower], [upper]
            blocks, start = [], C.shape[0]
            for constraint in self.per_step:
                rows = constraint.inequalities(configuration, dt)
                if rows is None:
                    continue
                G, h = rows
                blocks.append((constraint, slice(start, start + h.size)))
                start += h.size
                Cs.append(G @ self.Z_full)
                us.append(h - G @ known)
                ls.append(np.full(h.shape, -np.inf))
            C, lower, upper = np.vstack(Cs), np.concatenate(ls), np.concatenate(us)
            self.step_blocks = blocks
        if C.shape[0] == 0:
            return None, None, None
        return C, lower, upper

    def active(self, q_next: np.ndarray, tol: float = 1e-9) -> list[str]:
        """The free joints that end on a limit, as ``"joint>=lower"``/``"joint<=upper"``."""
        free, names = self.free, self.dofs.names
        at = self.dofs.values(q_next)
        at_lower = free[at[free] <= self.joints.lower[free] + tol]
        at_upper = free[at[free] >= self.joints.upper[free] - tol]
        return [f"{names[j]}>=lower" for j in at_lower] + [f"{names[j]}<=upper" for j in at_upper]
