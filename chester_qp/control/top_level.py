r"""Gauss–Newton corrections of the top priority level after a QP step.

A QP step is linear: level 0 asks :math:`A_0 \Delta q \approx r_0` with its rows
:math:`A_0` at the step's start :math:`q`, and strict priority gives it that to the
damping's precision. What it does not give is the second order: level 0's value at
:math:`q \oplus \Delta q` differs from the linear prediction by about
:math:`\tfrac12 \Delta q^T \nabla^2 e\, \Delta q`, and a step in which the lower levels
are served in full (the strict hierarchy leaves them all of level 0's null space) is
long, so that curvature error is what is left of level 0's tracking (a few µm on a
humanoid's feet at 10 ms steps).

A correction holds level 0 to the value the step gave it, to second order. With
:math:`W` the rows' costs and :math:`e` a task's error, the step's prediction of the
cost-weighted value is :math:`t = W e(q) + A_0(q)\,\Delta q`; at the new
configuration :math:`q'` the curvature error is

.. math:: d = W e(q') - t

on the rows of curved tasks (point, frame and com tasks; a linear task's rows, posture,
coupling and damping, have none: :math:`d = 0` there), and the correction is the
damped least-norm Gauss–Newton step of level 0 alone, in the free unknowns :math:`y`
of :math:`\delta = x_k + Z y` (:class:`~.reduction.Reduction`: locked and prescribed
joints do not move, couplings hold),

.. math:: \min_y \tfrac12 \|M y + d\|^2 + \tfrac12 \varepsilon_0 \|y\|^2
          \quad\text{s.t.}\quad l \le C y \le h,

with :math:`M = A_0(q') Z` (the rows re-evaluated at :math:`q'`), :math:`\varepsilon_0`
level 0's damping, and the hard inequalities taken at :math:`q'` (joint limits, the
constraints' own rows) except speed limits, which bound the whole step,
:math:`|\Delta q + \delta| \le \dot q_{max} \Delta t`. Its unconstrained minimiser
:math:`y = -(M^T M + \varepsilon_0 I)^{-1} M^T d` (solved as
:math:`-M^T (M M^T + \varepsilon_0 I)^{-1} d` when level 0 has fewer rows than free
unknowns) is taken when it meets every bound; else the QP is solved by the
controller's backends, and a correction no backend solves ends the corrections (the
step stands). :math:`q' \oplus \delta` is then
integrated on the manifold (free and ball joints) with the equalities restored, as
the step itself is (:meth:`~.reduction.Reduction.finish`). One correction leaves an
error of the order of :math:`\|d\|^2`; every further one squares it again.

Level 0's inequality rows (tasks that only bound their value) are not corrected: a
correction moves them by :math:`G\,\delta`, of the size of :math:`d`. Lower levels
move by :math:`M_k \delta`, of the same size.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import NamedTuple

import mink
import mujoco
import numpy as np

from ..errors import SolverError, TaskDefinitionError
from ..jit import kernel
from ..kernels import free_minimiser, meets_rows, normal_equations
from ..solvers import QPBackend
from ..tasks import Task
from .hierarchy import Level, solve_cascade
from .kinematics import KinematicsUpdate
from .reduction import Reduction
from .stack import TaskStack

__all__ = ["MAX_CORRECTIONS", "TopLevelCorrection", "TopLevelCorrector"]

#: The most corrections a step may make: each squares the error left, so beyond two
#: or three they change nothing a float can hold.
MAX_CORRECTIONS = 10

_NO_ROWS = np.zeros((0, 0))  # the bounds of a correction without inequalities
_NO_VALUES = np.zeros(0)


@kernel
def predicted_values(cost, E, A, dq, out):
    r"""Level 0's cost-weighted values as a step of ``dq`` predicts them, from its
    rows' errors ``E``, costs ``cost`` and rows ``A`` at the step's start:
    :math:`t = W e + A \Delta q` (NumPy: ``cost * E + A @ dq``), into ``out``."""
    for i in range(E.size):
        s = cost[i] * E[i]
        for j in range(dq.size):
            s += A[i, j] * dq[j]
        out[i] = s


@kernel
def curvature_error(cost, E, target, curved, out):
    r"""The curvature error :math:`d = W e - t` on the curved rows, 0 on the others
    (NumPy: ``np.where(curved, cost * E - target, 0.0)``), into ``out``; returns
    :math:`\|d\|^2`."""
    total = 0.0
    for i in range(E.size):
        v = cost[i] * E[i] - target[i] if curved[i] else 0.0
        out[i] = v
        total += v * v
    return total


@kernel
def least_norm_correction(M, d, damping, C, lower, upper, G, w, y):
    r"""The damped least-norm correction :math:`y = -M^T (M M^T + \varepsilon I)^{-1} d`
    (which is :math:`-(M^T M + \varepsilon I)^{-1} M^T d`, the minimiser of
    :math:`\tfrac12\|M y + d\|^2 + \tfrac12 \varepsilon \|y\|^2`, solved in the
    rows' space, an m × m system for m rows, which is for fewer rows than unknowns, as
    a legged robot's level 0 has: with more, :math:`M M^T` lacks rank and the normal
    equations are the better conditioned), into ``y``, and whether
    it meets :math:`l \le C y \le h`. ``G`` ``(m, m)`` and ``w`` ``(m,)`` are
    scratch. ``False`` also when :math:`M M^T + \varepsilon I` is not positive
    definite (``y`` is then undefined). NumPy:
    ``y = -M.T @ np.linalg.solve(M @ M.T + eps * np.eye(m), d)``."""
    m, n = M.shape
    for i in range(m):
        for j in range(i, m):
            s = 0.0
            for k in range(n):
                s += M[i, k] * M[j, k]
            G[i, j] = s
            G[j, i] = s
        G[i, i] += damping
    # free_minimiser gives -G⁻¹ d, with no bounds to meet in the rows' space.
    if not free_minimiser(G, d, C[:0, :m], lower[:0], upper[:0], w):
        return False
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += M[i, k] * w[i]
        y[k] = s
    return meets_rows(C, lower, upper, y)


class TopLevelCorrection(NamedTuple):
    """What a step's corrections of level 0 did.

    Attributes
    ----------
    errors
        Per correction, the curvature error ``‖d‖`` it started from (level 0's
        cost-weighted units, as :attr:`~.records.StepInfo.level_residuals`).
    sizes
        Per correction, the size ``‖δ‖`` of its step (tangent space, rad and m).
    bounded
        Whether a correction met a hard bound (it was then solved as a QP, within it).
    unsolved
        Whether a correction's QP was solved by no backend: the corrections stopped
        there, and the step kept what the ones before gave.
    """

    errors: tuple[float, ...]
    sizes: tuple[float, ...]
    bounded: bool = False
    unsolved: bool = False


class TopLevelCorrector:
    r"""The corrections of level 0 after each step of a QP controller.

    Parameters
    ----------
    tasks
        Level 0's tasks (chester_qp's own: a :class:`mink.Task` gives no error to
        correct, only mink's residual).
    model
        The MuJoCo model.
    reduction
        The controller's reduced problem (free unknowns, bounds, finishing a step).
    kinematics
        The controller's forward kinematics.
    backends
        The backends (and fall-backs) of a correction that meets a bound: its own, so
        that a backend keeping a workspace keeps level 0's for level 0.
    damping
        Level 0's damping :math:`\varepsilon_0`.
    corrections
        How many corrections a step makes (at least 1).
    option
        The controller's option that asked for them, for the error a mink task in
        level 0 raises.

    Raises
    ------
    TaskDefinitionError
        A level-0 task that is not one of chester_qp's.
    """

    def __init__(
        self,
        tasks: Sequence[mink.Task],
        model: mujoco.MjModel,
        reduction: Reduction,
        kinematics: KinematicsUpdate,
        backends: Sequence[QPBackend],
        damping: float,
        corrections: int,
        option: str = "top_level_corrections",
    ) -> None:
        foreign = [t for t in tasks if not isinstance(t, Task)]
        if foreign:
            off = "False" if option == "curvature_feedforward" else "0"
            raise TaskDefinitionError(
                f"{option} needs level 0's tasks to give their errors; "
                f"{type(foreign[0]).__name__} (a mink task) gives only mink's residual: "
                "use chester_qp's tasks (cq.PointTask, cq.FrameTask, cq.ComTask, ...) in "
                f"level 0, or {option}={off}"
            )
        self.tasks = list(tasks)
        self.reduction, self.kinematics = reduction, kinematics
        self.backends = list(backends)
        self.damping = float(damping)
        self.corrections = int(corrections)
        self.stack = TaskStack([self.tasks], model)
        rows = self.stack.rows
        # The rows a correction holds (the tracking tasks': a slice when all track),
        # and among them those of curved tasks: a linear task's value changes by
        # exactly A Δq.
        self.rows = self.stack.equality_rows[0]
        curved = np.zeros(rows, dtype=bool)
        for task, block in zip(self.tasks, self.stack.task_slices):
            curved[block] = not getattr(task, "linear", False)
        self.curved = curved
        #: Whether a correction can do anything: without a curved task, level 0's
        #: value is exactly the step's prediction.
        self.active = bool(curved[self.rows].any())
        nv = model.nv
        self._zero = np.zeros(nv)  # the fixed joints' change: they are where the step put them
        # A correction's own arrays, kept from step to step (none reaches the record).
        self._A, self._r, self._E = np.zeros((rows, nv)), np.empty(rows), np.empty(rows)
        self._target, self._d = np.empty(rows), np.empty(rows)
        held = np.arange(rows)[self.rows].size
        self._all_rows = held == rows  # every row held: no row to pick out
        self._G, self._w = np.empty((held, held)), np.empty(held)
        bounds = reduction.bounds
        self._speed = bounds.joints.speed[bounds.bounded] if bounds.speed_bounded else None
        # The rows' costs, and the count of costs set they were made after
        # (Task.costs_set: every cost setter counts, so a retuned task is found by one
        # comparison).
        self._costs: tuple[np.ndarray, int] | None = None
        #: The last corrected step's curvature error :math:`d` on every level-0 row,
        #: before its first correction (cost-weighted units; zeros on linear rows).
        self.first_miss = np.zeros(rows)

    def _row_costs(self) -> np.ndarray:
        """Every row's cost, as the tasks have them now."""
        kept = self._costs
        if kept is not None and kept[1] == Task.costs_set:
            return kept[0]
        made_after = Task.costs_set
        self._costs = (np.concatenate([t.cost for t in self.tasks]), made_after)
        return self._costs[0]

    def __call__(
        self,
        q_next: np.ndarray,
        dq: np.ndarray,
        A0: np.ndarray,
        E0: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, TopLevelCorrection, float]:
        """Correct a step's ``q_next``.

        Parameters
        ----------
        q_next
            The configuration after the QP step (not modified).
        dq
            The step's change (tangent space).
        A0, E0
            Level 0's cost-weighted rows and its tasks' errors at the step's start.
        dt
            The step.

        Returns
        -------
        q, record, seconds
            The corrected configuration, what the corrections did, and how long they
            took.
        """
        start = time.perf_counter()
        cost = self._row_costs()
        target = self._target  # the value the step predicted for level 0
        predicted_values(cost, E0, A0, dq, target)
        moved = dq.copy() if self._speed is not None else dq  # the change so far
        q = q_next
        errors: list[float] = []
        sizes: list[float] = []
        bounded = unsolved = False
        for _ in range(self.corrections):
            self.kinematics(q)
            A, r, E = self._A, self._r, self._E
            A.fill(0.0)  # every task type writes only the entries of its rows it uses
            self.stack.evaluate_into(self.kinematics.configuration, dt, True, A, r, E)
            d, held = self._d, A
            error = math.sqrt(curvature_error(cost, E, target, self.curved, d))
            if not self._all_rows:
                d, held = d[self.rows], A[self.rows]
                error = math.sqrt(d @ d)
            errors.append(error)
            if not sizes:  # the step's own miss, before any correction
                self.first_miss = self._d.copy()
            known, M, b, (C, lower, upper) = self.reduction.reduce(
                held, -d, q, self._zero, dt, self.kinematics.configuration
            )
            if self._speed is not None and lower is not None and upper is not None:
                self._bound_speed(moved, known, dt, lower, upper)
            try:
                y, met = self._solve(M, b, C, lower, upper)
            except SolverError:  # the step stands: a correction is a refinement of it
                unsolved = True
                break
            bounded = bounded or met
            delta, q = self.reduction.finish(q, known, y)
            if self._speed is not None:
                moved += delta
            sizes.append(math.sqrt(delta @ delta))
        record = TopLevelCorrection(tuple(errors), tuple(sizes), bounded, unsolved)
        return q, record, time.perf_counter() - start

    def _bound_speed(
        self,
        moved: np.ndarray,
        known: np.ndarray,
        dt: float,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        r"""Speed limits bound the whole step, not the correction alone: the first
        rows of a step's inequalities are the bounded joints' (``bounds.bounded``),
        tightened here in place to :math:`|\Delta q + \delta| \le \dot q_{max}\Delta t`."""
        assert self._speed is not None
        index = self.reduction.bounds.bounded
        step = self._speed * dt
        shift = moved[index] + known[index]
        n = index.size
        np.maximum(lower[:n], -step - shift, out=lower[:n])
        np.minimum(upper[:n], step - shift, out=upper[:n])

    def _solve(
        self,
        M: np.ndarray,
        b: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> tuple[np.ndarray, bool]:
        """``(y, bounded)``: the damped least-squares correction, or the QP's when
        that one breaks a bound."""
        rows, ny = M.shape
        y = np.empty(ny)
        C_, lower_, upper_ = (
            (_NO_ROWS, _NO_VALUES, _NO_VALUES)
            if C is None or lower is None or upper is None
            else (C, lower, upper)
        )
        if rows <= ny:
            if least_norm_correction(M, -b, self.damping, C_, lower_, upper_, self._G, self._w, y):
                return y, False
        else:
            H, g = np.empty((ny, ny)), np.empty(ny)
            normal_equations(M, b, np.ones(rows), self.damping, H, g)
            if free_minimiser(H, g, C_, lower_, upper_, y):
                return y, False
        result = solve_cascade([Level(M, b)], C, lower, upper, self.backends, [self.damping])
        return result.y, True
