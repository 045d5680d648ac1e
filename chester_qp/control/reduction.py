r"""The reduced problem of a step: what the constraints leave the steppers to choose.

Built once per controller, from its constraints through the hooks of
:class:`~chester_qp.constraints.base.Constraint`:

1. the fixed joints' change is known (:class:`~.fixed_joints.FixedJoints`): locks do
   not move, prescribed joints go to their given values;
2. couplings then fix an affine part of the rest, :math:`\Delta q_F = x_0 + Z y`
   (:class:`~.couplings.Couplings`), so that :math:`\Delta q = x_k + Z y` with
   :math:`x_k` known;
3. a stack's rows :math:`A\,\Delta q \approx r` become :math:`M y \approx b` with
   :math:`M = A Z` and :math:`b = r - A x_k`;
4. every inequality becomes :math:`l \le C y \le h` (:class:`~.bounds.Bounds`);
5. a solution :math:`y` is finished into :math:`q + \Delta q` with the equalities
   restored exactly.

The QP stepper (``hqp``, ``weighted``) uses all of it; the report's stepper (``dls``)
the fixed joints, the free joints and the couplings' equalities.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import numpy as np

from ..constraints import Constraint, MinkLimit
from ..errors import ConstraintConflictError, InvalidInputError
from ..jit import kernel
from ..kernels import (
    box_bounds,
    finish_step,
    reduce_rows,
    restore_and_clip,
    squares_finite,
    step_change,
)
from ..model.dofs import Dofs
from ..model.robot import Robot
from .bounds import Bounds, Inequalities, JointBounds
from .couplings import Couplings
from .fixed_joints import FixedJoints, Problem

__all__ = ["Reduction", "as_constraints", "reduce_and_bound"]


@kernel
def reduce_and_bound(A, r, known, Z, selected, q, bounded, lower, upper, M, b, lo, hi):
    r""":func:`~chester_qp.kernels.reduce_rows` and the joints' position bounds
    (:func:`~chester_qp.kernels.box_bounds`) in one call, for a step whose only
    inequalities those are: :math:`M = A Z`, :math:`b = r - A x_k` and
    :math:`l - s_b \le C y \le h - s_b` with :math:`s = q + x_k`.

    ``selected`` (size ``ny``, or 0 for a general ``Z``) says that ``Z`` only selects
    columns, :math:`Z_{j,c} = [j = \text{selected}_c]` (no couplings): then
    :math:`M_{i,c} = A_{i,\text{selected}_c}`, read instead of summed, the same
    numbers (a sum of one product by 1 and of zeros; a zero entry gives ``+0.0``, as
    the sum does)."""
    if selected.size == 0:
        reduce_rows(A, r, known, Z, M, b)
    else:
        rows, nv = A.shape
        ny = selected.size
        for i in range(rows):
            s = r[i]
            finite = True
            for j in range(nv):
                a = A[i, j]
                s -= a * known[j]
                finite = finite and a - a == 0.0  # not inf, not NaN
            b[i] = s
            if finite:
                for c in range(ny):
                    a = A[i, selected[c]]
                    M[i, c] = a if a != 0.0 else 0.0
                continue
            # A non-finite entry times Z's zeros is NaN: the row as reduce_rows sums it.
            reduce_rows(A[i : i + 1], r[i : i + 1], known, Z, M[i : i + 1], b[i : i + 1])
    box_bounds(q, known, bounded, lower, upper, lo, hi)


def as_constraints(constraints: Sequence[object]) -> list[Constraint]:
    """The constraints as :class:`Constraint` objects (a :class:`mink.Limit` wrapped
    in :class:`~chester_qp.constraints.MinkLimit`); anything else is refused."""
    if not isinstance(constraints, Sequence) or isinstance(constraints, str):
        raise ConstraintConflictError(
            f"constraints must be a list, e.g. [cq.JointLimits()]; got {constraints!r}"
        )
    checked: list[Constraint] = []
    for c in constraints:
        if isinstance(c, mink.Limit):
            c = MinkLimit(c)
        if not isinstance(c, Constraint):
            raise ConstraintConflictError(
                f"{c!r} is not a constraint: use JointLimits, VelocityLimits, JointLock, "
                "Prescribed, Coupling, another chester_qp Constraint or a mink.Limit"
            )
        if c.unique and any(type(other) is type(c) for other in checked):
            raise ConstraintConflictError(f"{c.name} is given twice")
        checked.append(c)
    return checked


def _selected_columns(Z: np.ndarray) -> np.ndarray:
    """The row of the one 1 of every column of ``Z`` when ``Z`` only selects rows (every
    column a unit vector, every other entry 0); an empty array otherwise."""
    ones = Z == 1.0
    if Z.shape[1] == 0 or not (np.all(ones.sum(axis=0) == 1) and np.all(ones | (Z == 0.0))):
        return np.zeros(0, dtype=np.int64)
    return np.argmax(ones, axis=0).astype(np.int64)


class Reduction:
    """A controller's constraints, reduced once to the unknowns of every step.

    Parameters
    ----------
    robot
        The robot.
    constraints
        The hard constraints (see :func:`as_constraints`).
    enforce_limits
        Whether position bounds bind prescriptions and the start configuration (the
        report's controller ignores joint limits).
    """

    def __init__(
        self, robot: Robot, constraints: Sequence[object], enforce_limits: bool = True
    ) -> None:
        self.robot = robot
        self.dofs = Dofs(robot)
        self.constraints = as_constraints(constraints)
        for c in self.constraints:
            c.check(robot)
        self.joints = JointBounds(robot, self.constraints, self.dofs.names)
        n = robot.nv
        lo, hi = self.joints.lower, self.joints.upper
        if not enforce_limits:
            lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
        self.fixed = FixedJoints(
            robot, self.constraints, lo, hi, self.joints.speed, self.dofs.names
        )
        self.couplings = Couplings(
            robot,
            self.constraints,
            self.fixed.fixed,
            self.fixed.free,
            self.joints.lower,
            self.joints.upper,
            self.joints.limited,
        )
        # Z as a map from y to the whole Δq (zero rows for fixed joints).
        self.Z_full = np.zeros((n, self.couplings.Z.shape[1]))
        self.Z_full[self.fixed.free] = self.couplings.Z
        self.per_step = [c for c in self.constraints if c.per_step]
        self._locked_coordinates = self.dofs.coordinates(self.fixed.locked)
        # Where each prescription's values go in q.
        self._prescribed_at = [(c, self.dofs.qpos[idx]) for c, _, idx in self.fixed.prescriptions]
        self.bounds = Bounds(
            self.dofs,
            self.joints,
            self.per_step,
            self.fixed.free,
            self.Z_full,
            self.couplings.coupled_free,
            check_start=enforce_limits,
        )
        # The coordinates of the joints a step clips (their dofs', on the manifold).
        self._clip_at = self.dofs.qpos[self.bounds.clip[0]]
        # What a step reads, fixed here: whether q and Δq index the same coordinates
        # (then q is its own per-dof values), the size of y, and whether a coupling can
        # fail at a step at all (with speed limits, or over fixed joints within
        # position limits; see Couplings.problem).
        self._identity = self.dofs.identity
        self._unknowns = self.Z_full.shape[1]
        self._speed_bounded = self.bounds.speed_bounded
        self._couplings_checked = self.couplings.count > 0 and (
            self._speed_bounded or self.couplings.fixed_reach_checked
        )
        # Without per-step constraints or speed bounds a step's inequalities are the
        # joints' position bounds alone, computed with the rows in one kernel.
        self._box = self.bounds.box_only
        # Without couplings Z only selects the free joints' columns: M = A Z is then
        # read from A (reduce_and_bound), not multiplied out.
        self._selected = _selected_columns(self.Z_full)
        # Nothing fixed and nothing coupled (Z = I, x_k = 0): the reduced problem is the
        # stack's own, M = A and b = r, and Δq = y; nothing to copy or multiply out.
        self._whole = bool(np.array_equal(self._selected, np.arange(n)))
        self._prescribed = bool(self._prescribed_at)
        # The last start's q and its per-dof values, for the reduction of the same step
        # (the same array, not changed in between): not taken twice.
        self._started: tuple[np.ndarray | None, np.ndarray] = (None, np.zeros(0))

    # -- what it is ------------------------------------------------------------------

    @property
    def free(self) -> np.ndarray:
        """Indices of the joints the steppers move (not locked, not prescribed)."""
        return self.fixed.free

    @property
    def unknowns(self) -> int:
        """Dimension of ``y``."""
        return self._unknowns

    @property
    def box_only(self) -> bool:
        """Whether a step's only hard inequalities are the joints' position bounds:
        the same rows at every step, whose sides a QP's working set keeps from one step
        to the next."""
        return self._box is not None

    def of_type(self, kind: type) -> list[Constraint]:
        """The constraints of one type (for a controller's attributes)."""
        return [c for c in self.constraints if isinstance(c, kind)]

    def task_columns(self, dofs: np.ndarray) -> np.ndarray:
        """The free ones among ``dofs``."""
        return np.array([j for j in dofs if not self.fixed.is_fixed[j]], dtype=int)

    # -- a step ----------------------------------------------------------------------

    def start(
        self, q: np.ndarray, dt: float, clip: bool, relax: bool, couplings: bool
    ) -> tuple[np.ndarray, np.ndarray, Problem | None]:
        """The start of a step from ``q``: ``(q, dq_fixed, problem)``.

        ``q`` is checked against the position bounds (clipped into them when
        ``clip``), ``dq_fixed`` is the fixed joints' change (zero elsewhere), and
        ``problem`` says why the hard constraints cannot hold this step: a
        prescription beyond a bound (not with ``relax``: the prescription wins), or,
        with ``couplings``, a coupling that cannot hold within the bounds.

        Raises
        ------
        InvalidInputError
            ``q`` outside the position bounds (without ``clip``), a prescription
            without values.
        """
        at = q if self._identity else self.dofs.values(q)
        checked = self.bounds.within_limits(q, at, clip)
        if checked is not q:  # clipped
            q = checked
            at = q if self._identity else self.dofs.values(q)
        if not self._identity:
            self._started = (q, at)
        dq_fixed, problem = self.fixed.change(at, dt)
        if relax:
            problem = None
        if problem is None and couplings and self._couplings_checked:
            speed = self.bounds.speed_step(dt) if self._speed_bounded else None
            problem = self.couplings.problem(at, dq_fixed, speed)
        return q, dq_fixed, problem

    def coupling_errors(self, q: np.ndarray) -> np.ndarray:
        """``C q − v`` of every coupling at ``q``."""
        return self.couplings.errors(self.dofs.values(q))

    def reduce(
        self,
        A: np.ndarray,
        r: np.ndarray,
        q: np.ndarray,
        dq_fixed: np.ndarray,
        dt: float,
        configuration: mink.Configuration,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Inequalities]:
        r"""The step's problem in the free unknowns: ``(known, M, b, (C, l, h))``,
        :math:`x_k`, :math:`M = A Z`, :math:`b = r - A x_k` and the inequalities
        :math:`l \le C y \le h` (``None``s for none; see :class:`~.bounds.Bounds`).
        With nothing fixed or coupled, ``M`` and ``b`` are ``A`` and ``r`` themselves:
        read them, do not write them."""
        if self._identity:
            at = q
        else:  # the values the step's start took of this q, or q's own
            started, at = self._started
            if started is not q:
                at = self.dofs.values(q)
        known = self.couplings.known_change(at, dq_fixed)
        box = self._box
        if self._whole:  # M = A, b = r: read by the solvers, never written
            if box is None:
                return known, A, r, self.bounds.inequalities(at, known, dt, configuration)
            bounded, lower_b, upper_b, C = box
            lower, upper = np.empty(bounded.size), np.empty(bounded.size)
            box_bounds(at, known, bounded, lower_b, upper_b, lower, upper)
            return known, A, r, (C, lower, upper)
        M, b = np.empty((r.size, self._unknowns)), np.empty(r.size)
        if box is not None:
            bounded, lower_b, upper_b, C = box
            lower, upper = np.empty(bounded.size), np.empty(bounded.size)
            reduce_and_bound(A, r, known, self.Z_full, self._selected, at, bounded, lower_b,
                             upper_b, M, b, lower, upper)  # fmt: skip
            return known, M, b, (C, lower, upper)
        reduce_rows(A, r, known, self.Z_full, M, b)
        return known, M, b, self.bounds.inequalities(at, known, dt, configuration)

    def finish(
        self, q: np.ndarray, known: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(Δq, q + Δq)`` from ``Δq = x_k + Z y``, with exact equalities restored and
        solver round-off clipped."""
        # Uncoupled free joints may sit a round-off past a limit; clipping them cannot
        # break an equality.
        clip, lower, upper = self.bounds.clip
        if self._identity:  # q + Δq, in one kernel
            dq, q_next = np.empty(q.size), np.empty(q.size)
            finite = finish_step(
                q, known, self.Z_full, y, self.fixed.locked, clip, lower, upper, dq, q_next
            )
        else:  # on the manifold; the locked joints' coordinates restored exactly
            if self._whole:  # Δq = y
                dq = y.copy()
            else:
                dq = np.empty(self.dofs.nv)
                step_change(known, self.Z_full, y, dq)
            q_next = self.dofs.integrate(q, dq)
            finite = restore_and_clip(
                q, q_next, self._locked_coordinates, self._clip_at, lower, upper
            )
        if self._prescribed:
            for c, at in self._prescribed_at:
                q_next[at] = c.values
            finite = squares_finite(q_next)
        if not finite:
            raise InvalidInputError("the step produced a non-finite configuration")
        return dq, q_next
