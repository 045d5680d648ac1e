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

.. math:: H' = H + \sum_{\sigma_i^2 < c_k} (c_k - \sigma_i^2)\, v_i v_i^T,\qquad
          c_k = \kappa\,\|M_k^c\|_F\,\|b_k^c\|

(:func:`floor_weak_directions`) over its curved rows :math:`c` (tasks whose rows depend
on :math:`q`; see :attr:`~chester_qp.tasks.Task.linear`), with :math:`\|M_k^c\|_F`
standing for their curvature (for a point moved by hinges, its second derivatives are
lever arms, as its first ones are) and :math:`\kappa` = :data:`RESIDUAL_DAMPING`: damping
that grows as the rows lose rank and as the residual grows, Levenberg–Marquardt's
with the damping proportional to the residual (Fan & Yuan 2005; Sugihara 2011 for
inverse kinematics), on the weak directions only. The weighted mode's one QP is floored
the same way over its weighted rows. A step with no direction that weak is solved
exactly as before. For one level, the steps' fixed point (the least-squares best,
:math:`M^T r = 0`) does not depend on the floor, only how it is approached; in the
strict mode a lower level that uses a weak direction handed down to it
(:func:`~.hierarchy.solve_cascade`) meets less resistance, and may end a little further
from level 0's best (on ``reach``, 1 mm of a 57 mm RMS miss).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .stack import TaskStack

__all__ = [
    "LINEAR_WANTED_CAP",
    "RESIDUAL_DAMPING",
    "WANTED_CAP",
    "WantedChange",
    "floor_weak_directions",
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

#: :math:`\kappa`, the residual's share in a level's damping. Measured on one of
#: Chester's legs at its straight-leg singularity, its toe asked 5 to 20 cm past its
#: reach: the steps take turns at 0.1 (from 8 cm on) and settle from 0.25 on; twice
#: that is kept as a margin.
RESIDUAL_DAMPING = 0.5


def _frobenius(M: np.ndarray) -> float:
    return float(np.sqrt(np.einsum("ij,ij->", M, M)))


class WantedChange:
    """The cap and the residual damping of one stack's steps.

    Parameters
    ----------
    stack
        The controller's task stack: which rows belong to which task, and which tasks
        have rows that depend on the configuration (``linear`` false, or any task that
        does not say).
    """

    def __init__(self, stack: TaskStack) -> None:
        self.stack = stack
        linear = np.array([getattr(task, "linear", False) for task in stack.tasks], dtype=bool)
        self.curved = np.repeat(~linear, stack.sizes)
        self._cap = np.where(linear, LINEAR_WANTED_CAP, WANTED_CAP)

    def capped(self, A: np.ndarray, r: np.ndarray) -> np.ndarray:
        r"""``r`` with every task's share scaled down to at most :data:`WANTED_CAP`
        :math:`\|A_t\|_F` (:data:`LINEAR_WANTED_CAP` for linear rows); ``r`` itself
        when no task is over its cap."""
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
    ) -> np.ndarray:
        r""":math:`c_k = \kappa\,\|M_k^c\|_F\,\|b_k^c\|` of every level, whose rows of
        ``M`` and ``b`` are ``rows[k]``."""
        return np.array([self._curvature(M[s], b[s], self.curved[s]) for s in rows])

    def weighted_curvature(
        self, M: np.ndarray, b: np.ndarray, weights: np.ndarray, rows: np.ndarray | None = None
    ) -> float:
        r"""The weighted mode's :math:`c` over the rows of ``M`` and ``b``, each weighted
        by its level's weight; ``rows`` are those of the stack they are (``None``: all,
        in order)."""
        curved = self.curved if rows is None else self.curved[rows]
        return self._curvature(M * weights[:, None], b * weights, curved)

    @staticmethod
    def _curvature(M: np.ndarray, b: np.ndarray, curved: np.ndarray) -> float:
        if not curved.any():
            return 0.0
        if not curved.all():
            M, b = M[curved], b[curved]
        return RESIDUAL_DAMPING * _frobenius(M) * float(np.sqrt(b @ b))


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
