r"""How far a QP step follows a large wanted change: a cap, and damping that grows with it.

A step trusts the tasks' linearisation :math:`A\,\Delta q \approx r` over the whole
step. Two things keep that trust within reason when a task asks for much (a goal far
away, or out of reach):

**A cap on the wanted change.** A task's wanted change :math:`r_t` (its rows'
:math:`\Delta t\,(v_d - \lambda e)`, cost-weighted) is scaled down, its direction kept,
where it is longer than what its rows give for a turn of :math:`c` radians of every joint
that moves it: :math:`\|r_t\| \le c\,\|A_t\|_F`, with :math:`c` = :data:`WANTED_CAP`
(0.2 rad, over which a hinge's linearisation holds) for curved rows and
:data:`LINEAR_WANTED_CAP` (10 rad) for linear ones. A step could not follow more: the
step for the capped change points toward the goal, and every backend sees numbers of a
robot's scale, so a goal 1 m or 1e150 m away is answered alike (for a toe of Chester at
gain 20/s and 10 ms steps, the cap binds beyond about 1 m). A task whose wanted change
is within its cap is left exactly as it is.

**Damping of weak directions that grows with the residual.** A level's least squares
is a Gauss–Newton step: its Hessian :math:`M^T M` leaves out
:math:`\sum_i r_i \nabla^2 e_i`, the rows' curvature times what is still wanted of
them. Where a goal is out of reach at a singularity (a straight leg whose toe is asked
to go further), :math:`M^T M` vanishes along the weak direction while that term does
not: the step along it, :math:`\sigma r / (\sigma^2 + \varepsilon)`, overshoots the
straight leg and comes back, step after step, once :math:`\|r\|` times the curvature
outweighs :math:`\varepsilon`. So along every direction :math:`v_i` its rows move weakly,
a level's Hessian is floored at the size of the term it leaves out,

.. math:: H' = H + \sum_t \sum_{\sigma_{t,i}^2 < c_t} (c_t - \sigma_{t,i}^2)\,
          v_{t,i} v_{t,i}^T,\qquad c_t = \kappa\,\|M_t\|_F\,\|b_t\|

(:func:`floor_weak_directions`), task by task over the level's curved tasks :math:`t`
(tasks whose rows depend on :math:`q`; see :attr:`~chester_qp.tasks.Task.linear`), with
:math:`\sigma_{t,i}, v_{t,i}` the singular values and directions of the task's rows
:math:`M_t` (so that one task's far goal does not damp another's reachable one), and
:math:`\|M_t\|_F` standing for their curvature (for a point moved by hinges, its
second derivatives are lever arms, as its first ones are) and :math:`\kappa` =
:data:`RESIDUAL_DAMPING`: damping that grows as the rows lose rank and as the residual
grows, Levenberg–Marquardt's with the damping proportional to the residual (Fan & Yuan
2005; Sugihara 2011 for inverse kinematics), on the weak directions only. The weighted
mode's one QP is floored the same way over its weighted rows. A step with no direction
that weak is solved exactly as before. For one level, the steps' fixed point (the least-
squares best, :math:`M^T r = 0`) does not depend on the floor, only how it is
approached; in the strict mode a lower level that uses a weak direction handed down to
it (:func:`~.hierarchy.solve_cascade`) meets less resistance, and may end a little
further from level 0's best (on ``reach``, 0.6 mm of a 57 mm RMS miss).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..jit import kernel
from .stack import TaskStack

__all__ = [
    "LINEAR_WANTED_CAP",
    "NOT_FINITE",
    "OVER_CAP",
    "RESIDUAL_DAMPING",
    "WANTED_CAP",
    "WITHIN_CAPS",
    "WantedChange",
    "floor_weak_directions",
    "wanted_state",
]

#: The longest wanted change a task with curved rows keeps per step, as radians of turn
#: of every joint that moves it: over 0.2 rad a hinge's linearisation is good to 2 %
#: (1 − cos 0.2), and a wanted change this long is 20 rad/s of every joint at a 10 ms
#: step, beyond what a scenario asks of a robot on its way to a goal.
WANTED_CAP = 0.2

#: The same for a task whose rows are linear (a posture, a coupling): their linearisation
#: is exact, so the cap only keeps the QP's numbers at a robot's scale; 10 rad is more
#: than the range of any hinge, so a goal within the joint limits is never capped.
LINEAR_WANTED_CAP = 10.0

#: :math:`\kappa` to use where goals go out of reach at a singularity (the floor is off
#: unless a controller is given ``residual_damping``), the residual's share in a task's
#: floor. Measured on one of Chester's legs at its straight-leg singularity, its toe
#: asked 5 to 20 cm past its reach: the steps take turns at 0.1 (from 8 cm on) and settle
#: at 0.25 and 0.5; 0.25 is the least that settles, since the floor also slows a
#: reachable goal's weak directions.
RESIDUAL_DAMPING = 0.25


#: What :func:`wanted_state` finds of a step's wanted change.
WITHIN_CAPS, OVER_CAP, NOT_FINITE = 0, 1, 2


@kernel
def wanted_state(A, r, starts, stops, caps):
    r"""Whether the wanted change is finite and whether some task's share is longer
    than its cap, :math:`\|r_t\| > c_t\,\|A_t\|_F` for a task :math:`t` on rows
    ``starts[t]:stops[t]`` (the tasks' rows in order, covering ``r``); in NumPy, with
    ``task_norms`` the norm of each task's slice,

    .. code-block:: python

        if not np.isfinite(r @ r):
            return NOT_FINITE
        sizes = task_norms(np.sqrt((A * A).sum(axis=1)))
        return OVER_CAP if (task_norms(r) > caps * sizes).any() else WITHIN_CAPS

    with the lengths compared as squares, :math:`\|r_t\|^2 > c_t^2 \|A_t\|_F^2`, in one
    pass over the rows (a step asks this of every task, and on most steps no task is
    over). Finite means :func:`~chester_qp.kernels.squares_finite`: the sum of the
    squares, taken in the same order, is finite."""
    total = 0.0
    over = False
    for t in range(starts.size):
        length = 0.0
        size = 0.0
        for i in range(starts[t], stops[t]):
            square = r[i] * r[i]
            length += square
            total += square
            for j in range(A.shape[1]):
                size += A[i, j] * A[i, j]
        if length > caps[t] * caps[t] * size:
            over = True
    if not np.isfinite(total):
        return NOT_FINITE
    return OVER_CAP if over else WITHIN_CAPS


def _frobenius(M: np.ndarray) -> float:
    return float(np.sqrt(np.einsum("ij,ij->", M, M)))


class WantedChange:
    r"""The cap and the residual damping of one stack's steps.

    Parameters
    ----------
    stack
        The controller's task stack: which rows belong to which task, and which tasks
        have rows that depend on the configuration (``linear`` false, or any task that
        does not say).
    residual_damping
        :math:`\kappa`; 0 (the default) floors nothing and costs nothing.
    """

    def __init__(self, stack: TaskStack, residual_damping: float = 0.0) -> None:
        self.stack = stack
        self.residual_damping = float(residual_damping)
        linear = np.array([getattr(task, "linear", False) for task in stack.tasks], dtype=bool)
        self._curved_task = ~linear
        self._cap = np.where(linear, LINEAR_WANTED_CAP, WANTED_CAP)
        self._starts = np.array([s.start for s in stack.task_slices], dtype=np.int64)
        self._stops = np.array([s.stop for s in stack.task_slices], dtype=np.int64)
        self._positions: dict[object, list[np.ndarray]] = {}

    def capped(self, A: np.ndarray, r: np.ndarray) -> np.ndarray | None:
        r"""``r`` with every task's share scaled down to at most :data:`WANTED_CAP`
        :math:`\|A_t\|_F` (:data:`LINEAR_WANTED_CAP` for linear rows); ``r`` itself
        when no task is over its cap, and ``None`` when ``r`` is not finite or so large
        that its square is not (see :func:`wanted_state`)."""
        state = wanted_state(A, r, self._starts, self._stops, self._cap)
        if state == WITHIN_CAPS:
            return r  # the common step: one compiled pass, nothing copied
        if state == NOT_FINITE:
            return None
        stack = self.stack
        lengths = stack.task_norms(r)
        caps = self._cap * stack.task_norms(np.sqrt(np.einsum("ij,ij->i", A, A)))
        over = np.flatnonzero(lengths > caps)
        if not over.size:
            return r
        out = r.copy()
        for i in over:
            rows = stack.task_slices[i]
            out[rows] *= caps[i] / lengths[i]
        return out

    def level_curvature(
        self, M: np.ndarray, b: np.ndarray, rows: Sequence[slice | np.ndarray]
    ) -> list[list[tuple[np.ndarray, float]]] | None:
        r"""Every level's curved tasks as ``(their rows in the level, c_t)``, with
        :math:`c_t = \kappa\,\|M_t\|_F\,\|b_t\|`; level :math:`k`'s rows are
        ``rows[k]`` of ``M`` and ``b``."""
        if not self.residual_damping:
            return None  # the floor is off: no per-task work at all
        return [self._curvatures(M, b, selection, None) for selection in rows]

    def weighted_curvature(
        self, M: np.ndarray, b: np.ndarray, weights: np.ndarray, rows: np.ndarray | None = None
    ) -> list[tuple[np.ndarray, float]]:
        r"""The weighted mode's curved tasks as ``(their rows in M, c_t)``, each row
        weighted by its level's weight; ``rows`` are the stack's rows ``M`` holds
        (``None``: all, in order)."""
        if not self.residual_damping:
            return []
        return self._curvatures(M, b, slice(None) if rows is None else rows, weights)

    def _curvatures(
        self,
        M: np.ndarray,
        b: np.ndarray,
        selection: slice | np.ndarray,
        weights: np.ndarray | None,
    ) -> list[tuple[np.ndarray, float]]:
        """Each curved task's rows within ``selection`` (positions in the rows it picks
        of ``M`` and ``b``; ``weights`` are those picked rows' weights, ``None`` when
        ``M`` and ``b`` are the level's full rows) and its ``c_t``."""
        out = []
        for positions in self._task_positions(selection):
            if weights is None:
                picked = np.arange(self.stack.rows)[selection][positions]
                Mt, bt = M[picked], b[picked]
            else:
                w = weights[positions]
                Mt, bt = M[positions] * w[:, None], b[positions] * w
            c = self.residual_damping * _frobenius(Mt) * float(np.sqrt(bt @ bt))
            if c > 0.0:
                out.append((positions, c))
        return out

    def _task_positions(self, selection: slice | np.ndarray) -> list[np.ndarray]:
        """Where each curved task's rows lie among the stack rows ``selection`` picks
        (computed once per selection)."""
        key = (
            (selection.start, selection.stop)
            if isinstance(selection, slice)
            else np.asarray(selection).tobytes()
        )
        cached = self._positions.get(key)
        if cached is not None:
            return cached
        picked = np.arange(self.stack.rows)[selection]
        found = []
        for t, rows in enumerate(self.stack.task_slices):
            if not self._curved_task[t]:
                continue
            where = np.flatnonzero((picked >= rows.start) & (picked < rows.stop))
            if where.size:
                found.append(where)
        self._positions[key] = found
        return found


def floor_weak_directions(rows: np.ndarray, H: np.ndarray, curvature: float) -> np.ndarray:
    r"""``H`` with :math:`(c - \sigma_i^2)\,v_i v_i^T` added along every direction
    :math:`v_i` whose singular value in ``rows`` is weak, :math:`0 < \sigma_i^2 < c`:
    the least-squares Hessian's eigenvalues floored at the curvature term :math:`c` it
    leaves out. ``H`` itself when no direction is that weak (directions the rows do
    not move at all, :math:`\sigma = 0` to round-off, have nothing to overshoot)."""
    if curvature <= 0.0 or not rows.size:
        return H
    _, sigma, Vt = np.linalg.svd(rows, full_matrices=False)
    s2 = sigma * sigma
    weak = (s2 < curvature) & (s2 > 1e-13 * s2[0])
    if not weak.any():
        return H
    V = Vt[weak].T
    return H + (V * (curvature - s2[weak])) @ V.T
