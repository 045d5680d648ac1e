r"""The controller: tasks in priority levels, hard constraints, one step at a time.

Per step, from the configuration :math:`q` and the step :math:`\Delta t`:

1. the fixed joints' change is known: locks do not move, prescribed joints go to
   their given values; couplings then fix an affine part of the rest,
   :math:`\Delta q_F = x_0 + Z y` (with :math:`Z` an orthonormal null-space basis of
   the couplings, computed once);
2. every task gives rows :math:`J\,\Delta q \approx r`; the known part of
   :math:`\Delta q` moves to the right-hand side, leaving :math:`M y \approx b`;
3. joint limits (and any other inequalities) become :math:`l \le C y \le h`;
4. ``"hqp"`` solves the levels as a strict hierarchy, ``"weighted"`` as one
   weighted QP, ``"dls"`` runs the report's damped pseudoinverse instead.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence

import mink
import numpy as np

from .constraints import Coupling, JointLimits, JointLock, Prescribed, VelocityLimits
from .dls import ReportDLS
from .errors import (
    ConstraintConflictError,
    InfeasibleStep,
    InvalidInputError,
    TaskDefinitionError,
    check_name,
)
from .hierarchy import Level, solve_cascade, solve_weighted
from .records import StepInfo
from .robot import Robot
from .solvers import make_backend
from .tasks import PointTask, PostureTask, task_name, task_rows, validate_task

__all__ = ["MODES", "ON_INFEASIBLE", "Controller"]

MODES = ("hqp", "weighted", "dls")
ON_INFEASIBLE = ("raise", "hold", "relax")


def condition_number(J: np.ndarray) -> float:
    """``σ_max / σ_min`` of ``J``; ``inf`` when it has fewer columns than rows or no rank."""
    if J.shape[1] < J.shape[0] or J.size == 0:
        return float("inf")
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 1e-14 * s[0] else float("inf")


def _null_space(matrix: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal null-space basis and pseudoinverse of a full-row-rank ``matrix``."""
    if matrix.shape[0] == 0:
        return np.eye(n), np.zeros((n, 0))
    _, s, vt = np.linalg.svd(matrix, full_matrices=True)
    return vt[s.size :].T.copy(), np.linalg.pinv(matrix)


class Controller:
    """Differential inverse kinematics with strict priorities and hard constraints.

    Parameters
    ----------
    robot
        The robot.
    levels
        Tasks grouped by priority, highest first: ``[[toe tasks], [posture]]``. Each
        task is a :class:`~chester_qp.PointTask`, a :class:`~chester_qp.PostureTask`
        or any :class:`mink.Task`.
    constraints
        :class:`JointLimits`, :class:`VelocityLimits`, :class:`JointLock`,
        :class:`Prescribed`, :class:`Coupling`, or any :class:`mink.Limit`.
    mode
        ``"hqp"`` (strict priority), ``"weighted"`` (one QP, levels as weights, as
        mink and pink do) or ``"dls"`` (the report's damped pseudoinverse, which
        ignores joint limits).
    solver
        Any installed :mod:`qpsolvers` backend; ``"daqp"`` is called directly.
    damping
        ``ε`` of every level (a number, or one per level): the weight of
        ``½‖Δy‖²`` that picks the smallest among equally good steps.
    level_weights
        ``weighted`` mode: the factor on every level's rows (like mink's cost);
        default ``1, 1e-2, 1e-4, …``.
    dls_damping
        ``dls`` mode: γ of ``Jᵀ(JJᵀ + γ²I)⁻¹`` (the report's 0.1).
    fallback_solvers
        Backends tried in order when ``solver`` fails on a level.
    on_infeasible
        What to do when the hard constraints cannot hold together (a prescription
        beyond a limit, a coupling that no joint values within limits satisfy):
        ``"raise"`` :class:`~chester_qp.InfeasibleStep`; ``"hold"`` return ``q``
        unchanged and say why in the record; ``"relax"`` let a prescription pass its
        limit (couplings still raise).
    reach_tolerance
        A task whose step residual ``‖J Δq − r‖`` exceeds it (m or rad per step, after
        the task's cost) is reported out of reach. The default, 0.5 mm per step, is
        above what the damping alone leaves undone on a reachable goal.
    sv_tolerance
        Relative singular-value threshold of the strict hierarchy's null spaces.
    solver_settings
        Extra keyword arguments for the backend.
    """

    def __init__(
        self,
        robot: Robot,
        levels: Sequence[Sequence[mink.Task]],
        constraints: Sequence[object] = (),
        mode: str = "hqp",
        solver: str = "daqp",
        damping: float | Sequence[float] = 1e-6,
        level_weights: Sequence[float] | None = None,
        dls_damping: float = 0.1,
        fallback_solvers: Sequence[str] = (),
        on_infeasible: str = "raise",
        reach_tolerance: float = 5e-4,
        sv_tolerance: float = 1e-9,
        singular_threshold: float | Sequence[float] | None = None,
        solver_settings: Mapping[str, object] | None = None,
    ) -> None:
        self.robot = robot
        self.mode = check_name("mode", mode, MODES, show_all=True)
        self.on_infeasible = check_name(
            "on_infeasible policy", on_infeasible, ON_INFEASIBLE, show_all=True
        )
        self.solver = solver
        self._backends = [make_backend(solver, **dict(solver_settings or {}))]
        self._backends += [make_backend(name) for name in fallback_solvers]
        self.levels = self._check_levels(levels)
        self.tasks = [task for level in self.levels for task in level]
        self.task_names = [task_name(t, i) for i, t in enumerate(self.tasks)]
        if len(set(self.task_names)) != len(self.task_names):
            dupes = sorted({n for n in self.task_names if self.task_names.count(n) > 1})
            raise TaskDefinitionError(f"task names must be unique; repeated: {dupes}")
        self.damping = self._per_level(damping, "damping")
        self.singular_threshold = (
            np.sqrt(self.damping)
            if singular_threshold is None
            else self._per_level(singular_threshold, "singular_threshold")
        )
        self.level_weights = self._per_level(
            level_weights if level_weights is not None else [1e-2**k for k in range(len(levels))],
            "level_weights",
        )
        for name, value in (("reach_tolerance", reach_tolerance), ("sv_tolerance", sv_tolerance)):
            if not np.isfinite(value) or value < 0:
                raise InvalidInputError(f"{name} must be finite and >= 0, got {value!r}")
        if not np.isfinite(dls_damping) or dls_damping < 0:
            raise InvalidInputError(f"dls_damping must be finite and >= 0, got {dls_damping!r}")
        self.reach_tolerance = float(reach_tolerance)
        self.sv_tolerance = float(sv_tolerance)
        self._classify_constraints(constraints)
        self._check_tasks_can_move()
        self.configuration = mink.Configuration(robot.mj_model)
        # (name, task, free columns that move it, index in self.tasks)
        self._point_tasks = [
            (name, t, self._task_columns(t), i)
            for i, (name, t) in enumerate(zip(self.task_names, self.tasks))
            if isinstance(t, PointTask)
        ]
        self._dls = ReportDLS(self, dls_damping) if self.mode == "dls" else None

    # -- construction ----------------------------------------------------------------

    def _check_levels(self, levels: Sequence[Sequence[mink.Task]]) -> list[list[mink.Task]]:
        if isinstance(levels, (str, bytes)) or not isinstance(levels, Sequence) or not levels:
            raise TaskDefinitionError("levels must be a non-empty list of lists of tasks")
        checked = []
        for k, level in enumerate(levels):
            if isinstance(level, mink.Task) or not isinstance(level, Sequence):
                raise TaskDefinitionError(
                    f"level {k} must be a list of tasks, got {type(level).__name__}: "
                    "write levels=[[task_a, task_b], [task_c]]"
                )
            if not level:
                raise TaskDefinitionError(f"level {k} is empty: every level needs a task")
            for task in level:
                validate_task(task, self.robot)
            checked.append(list(level))
        seen: set[int] = set()
        for task in (t for level in checked for t in level):
            if id(task) in seen:
                raise TaskDefinitionError(f"{task!r} stands in the stack twice")
            seen.add(id(task))
        return checked

    def _per_level(self, value: float | Sequence[float], what: str) -> np.ndarray:
        array = (
            np.broadcast_to(np.asarray(value, dtype=float), (len(self.levels),)).copy()
            if (np.ndim(value) == 0)
            else np.asarray(value, dtype=float)
        )
        if (
            array.shape != (len(self.levels),)
            or not np.all(np.isfinite(array))
            or np.any(array < 0)
        ):
            raise InvalidInputError(
                f"{what} must be one number or one per level ({len(self.levels)}), "
                f"finite and >= 0; got {value!r}"
            )
        return array

    def _classify_constraints(self, constraints: Sequence[object]) -> None:
        robot = self.robot
        self.joint_limits: JointLimits | None = None
        self.velocity_limits: list[VelocityLimits] = []
        self.locks: list[JointLock] = []
        self.prescribed: list[Prescribed] = []
        self.couplings: list[Coupling] = []
        self.mink_limits: list[mink.Limit] = []
        owner: dict[int, str] = {}
        for c in constraints:
            if isinstance(c, JointLimits):
                if self.joint_limits is not None:
                    raise ConstraintConflictError("JointLimits is given twice")
                self.joint_limits = c
            elif isinstance(c, VelocityLimits):
                c.speeds(robot)  # checks the names
                self.velocity_limits.append(c)
            elif isinstance(c, (JointLock, Prescribed)):
                for j, joint in zip(c.indices(robot), c.joints):
                    if j in owner:
                        raise ConstraintConflictError(
                            f"joint {joint!r} is fixed twice: by {owner[j]} and by "
                            f"{type(c).__name__}({c.joints}); a joint is either locked or "
                            "prescribed, once"
                        )
                    owner[j] = f"{type(c).__name__}({c.joints})"
                (self.locks if isinstance(c, JointLock) else self.prescribed).append(c)
            elif isinstance(c, Coupling):
                c.row(robot)  # checks the names
                self.couplings.append(c)
            elif isinstance(c, mink.Limit):
                self.mink_limits.append(c)
            else:
                raise ConstraintConflictError(
                    f"{c!r} is not a constraint: use JointLimits, VelocityLimits, JointLock, "
                    "Prescribed, Coupling or a mink.Limit"
                )
        n = robot.nq
        self._locked = np.array(sorted(j for c in self.locks for j in c.indices(robot)), dtype=int)
        self._prescribed_idx = [c.indices(robot) for c in self.prescribed]
        fixed = np.zeros(n, dtype=bool)
        fixed[list(owner)] = True
        self._fixed = np.flatnonzero(fixed)
        self._free = np.flatnonzero(~fixed)
        self._is_fixed = fixed
        # Couplings: C_F Δq_F = v − C q − C_X Δq_X.
        C = np.array([c.row(robot) for c in self.couplings]).reshape(len(self.couplings), n)
        self._C, self._C_value = C, np.array([c.value for c in self.couplings])
        C_F = C[:, self._free]
        for c, row in zip(self.couplings, C_F):
            if not np.any(row):
                raise ConstraintConflictError(
                    f"{c.name} {c.coefficients} relates only fixed joints "
                    "(locked or prescribed): it cannot be held by the controller"
                )
        if C_F.shape[0] and np.linalg.matrix_rank(C_F) < C_F.shape[0]:
            raise ConstraintConflictError(
                "the couplings "
                + ", ".join(f"{c.name} {c.coefficients}" for c in self.couplings)
                + " are linearly dependent on the free joints: remove the redundant one"
            )
        self._Z, self._C_pinv = _null_space(C_F, self._free.size)
        self._has_couplings = bool(self.couplings)
        self._coupled_free = np.zeros(n, dtype=bool)
        if self.couplings:
            self._coupled_free[self._free[np.any(C_F != 0, axis=0)]] = True
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        if self.joint_limits is not None:
            lo, hi = self.joint_limits.bounds(robot)
        self._q_lower, self._q_upper = lo, hi
        speed = np.full(n, np.inf)
        for v in self.velocity_limits:
            speed = np.minimum(speed, v.speeds(robot))
        self._speed = speed

    def _task_columns(self, task: PointTask) -> np.ndarray:
        """Free joints that move a point task's frame relative to its reference."""
        moving = self.robot.moving_joints(task.frame, task.relative_to)
        return np.array([j for j in moving if not self._is_fixed[j]], dtype=int)

    def _check_tasks_can_move(self) -> None:
        """Refuse tasks whose every joint is fixed (they could never move); warn when a
        posture names some fixed joints (those rows are dropped from its use)."""
        for name, task in zip(self.task_names, self.tasks):
            if isinstance(task, PointTask):
                if self._task_columns(task).size == 0:
                    raise TaskDefinitionError(
                        f"task {name!r}: every joint that moves {task.frame!r} relative to "
                        f"{task.relative_to!r} is locked or prescribed; it can never move"
                    )
            elif isinstance(task, PostureTask):
                fixed = [j for j in task.joints if self._is_fixed[self.robot.joint_index(j)]]
                if len(fixed) == len(task.joints):
                    raise TaskDefinitionError(
                        f"task {name!r}: all its joints {fixed} are locked or prescribed; "
                        "it can never move"
                    )
                if fixed:
                    warnings.warn(
                        f"task {name!r}: joints {fixed} are locked or prescribed; their rows "
                        "cannot be served",
                        stacklevel=3,
                    )

    # -- one step --------------------------------------------------------------------

    @property
    def free_joints(self) -> list[str]:
        """Joints the controller moves (not locked, not prescribed)."""
        return [self.robot.joint_names[j] for j in self._free]

    def _fixed_change(self, q: np.ndarray) -> tuple[np.ndarray, str | None]:
        """``Δq`` of the fixed joints (zero elsewhere), and why it is infeasible, if so."""
        dq = np.zeros(self.robot.nq)
        problem = None
        for c, idx in zip(self.prescribed, self._prescribed_idx):
            if c.values is None:
                raise InvalidInputError(
                    f"Prescribed({c.joints}): call set_values() before the step"
                )
            dq[idx] = c.values - q[idx]
            beyond = (c.values < self._q_lower[idx]) | (c.values > self._q_upper[idx])
            if np.any(beyond) and problem is None:
                bad = [
                    f"{c.joints[i]} = {c.values[i]:.6g} outside "
                    f"[{self._q_lower[idx][i]:.6g}, {self._q_upper[idx][i]:.6g}]"
                    for i in np.flatnonzero(beyond)
                ]
                problem = f"Prescribed and JointLimits cannot both hold: {'; '.join(bad)}"
        return dq, problem

    def _coupling_problem(self, q: np.ndarray, dq_fixed: np.ndarray) -> str | None:
        """A coupling that no free joint values within their limits can satisfy."""
        q_next_fixed = q + dq_fixed
        for c, row in zip(self.couplings, self._C):
            free = (row != 0) & ~self._is_fixed
            fixed = (row != 0) & self._is_fixed
            target = c.value - row[fixed] @ q_next_fixed[fixed]
            ends = np.stack([row[free] * self._q_lower[free], row[free] * self._q_upper[free]])
            low, high = np.min(ends, axis=0).sum(), np.max(ends, axis=0).sum()
            if not low - 1e-12 <= target <= high + 1e-12:
                return (
                    f"{c.name} {c.coefficients} = {c.value} and JointLimits cannot both hold: "
                    f"the free joints reach [{low:.6g}, {high:.6g}], need {target:.6g}"
                )
        return None

    def _check_step_input(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
        q = self.robot.check_configuration(q)
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise InvalidInputError(f"dt must be a number of seconds > 0, got {dt!r}") from None
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidInputError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        for name, task in zip(self.task_names, self.tasks):
            if isinstance(task, PointTask) and task.target_position is None:
                raise TaskDefinitionError(f"task {name!r}: set_target() was never called")
            if hasattr(task, "set_dt"):
                task.set_dt(dt)
        return q, dt

    def step(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        """Advance one control step.

        Parameters
        ----------
        q
            Current configuration, one value per joint.
        dt
            Step duration in seconds.

        Returns
        -------
        q_next, info
            The configuration after the step, and its :class:`StepInfo`.
        """
        start = time.perf_counter()
        q, dt = self._check_step_input(q, dt)
        dq_fixed, problem = self._fixed_change(q)
        if problem is None or self.on_infeasible == "relax":
            problem = self._coupling_problem(q, dq_fixed) if self.joint_limits else None
            relax_failed = problem is not None
        else:
            relax_failed = False
        if problem is not None:
            if self.on_infeasible == "hold" or (self.on_infeasible == "relax" and not relax_failed):
                return q.copy(), self._held_info(problem, start)
            raise InfeasibleStep(
                problem, [w for w in ("Prescribed", "Coupling", "JointLimits") if w in problem]
            )
        if self._dls is not None:
            q_next, info = self._dls.step(q, dq_fixed, dt)
        else:
            q_next, info = self._step_qp(q, dq_fixed, dt)
        info.timings["total"] = time.perf_counter() - start
        return q_next, info

    def _held_info(self, problem: str, start: float) -> StepInfo:
        n = len(self.levels)
        return StepInfo(
            mode=self.mode,
            solver=self.solver,
            level_residuals=np.full(n, np.nan),
            task_residuals={},
            out_of_reach={},
            condition={},
            timings={"total": time.perf_counter() - start},
            infeasible=problem,
        )

    def _condition_numbers(self, jacobians: dict[str, np.ndarray]) -> dict[str, float]:
        return {
            name: condition_number(jacobians[name][:, columns])
            for name, _, columns, _ in self._point_tasks
        }

    def _step_qp(
        self, q: np.ndarray, dq_fixed: np.ndarray, dt: float
    ) -> tuple[np.ndarray, StepInfo]:
        t0 = time.perf_counter()
        self.configuration.update(q)
        rows = [task_rows(task, self.configuration, dt) for task in self.tasks]
        t1 = time.perf_counter()
        free, fixed = self._free, self._fixed
        # Affine part of Δq_F forced by the couplings.
        if self._has_couplings:
            rhs = self._C_value - self._C @ q - self._C[:, fixed] @ dq_fixed[fixed]
            x0 = self._C_pinv @ rhs
        else:
            x0 = np.zeros(free.size)
        Z = self._Z
        known = dq_fixed.copy()
        known[free] = x0
        levels = []
        jacobians = {}
        i = 0
        for level in self.levels:
            A = np.vstack([rows[i + j][0] for j in range(len(level))])
            r = np.concatenate([rows[i + j][1] for j in range(len(level))])
            i += len(level)
            M = A[:, free] @ Z if self._has_couplings else A[:, free]
            levels.append(Level(M, r - A @ known))
        for name, task, _, index in self._point_tasks:
            # Condition numbers are of the task's own Jacobian, before its cost.
            jacobians[name] = rows[index][0] / np.where(task.cost > 0, task.cost, 1.0)[:, None]
        C, lower, upper = self._inequalities(q, x0, dq_fixed, dt)
        t2 = time.perf_counter()
        if self.mode == "hqp":
            result = solve_cascade(
                levels,
                C,
                lower,
                upper,
                self._backends,
                self.damping,
                self.sv_tolerance,
                self.singular_threshold,
            )
        else:
            result = solve_weighted(
                levels, self.level_weights, C, lower, upper, self._backends, float(self.damping[0])
            )
        t3 = time.perf_counter()
        dq = known
        dq[free] = x0 + (Z @ result.y if self._has_couplings else result.y)
        q_next = self._finish(q, dq)
        task_res = {}
        for name, (J, r) in zip(self.task_names, rows):
            task_res[name] = float(np.linalg.norm(J @ dq - r))
        info = StepInfo(
            mode=self.mode,
            solver=self.solver,
            level_residuals=result.residuals,
            task_residuals=task_res,
            out_of_reach={n: v for n, v in task_res.items() if v > self.reach_tolerance},
            condition=self._condition_numbers(jacobians),
            active=self._active(q_next),
            freedom=result.freedom,
            timings={
                "kinematics": t1 - t0,
                "assembly": t2 - t1,
                "solve": t3 - t2,
                "qp": float(sum(result.solve_times)),
            },
            fallback_solver=result.fallback_used,
        )
        return q_next, info

    def _inequalities(
        self, q: np.ndarray, x0: np.ndarray, dq_fixed: np.ndarray, dt: float
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        free = self._free
        lo = np.maximum(self._q_lower[free] - q[free], -self._speed[free] * dt) - x0
        hi = np.minimum(self._q_upper[free] - q[free], self._speed[free] * dt) - x0
        bounded = np.isfinite(lo) | np.isfinite(hi)
        Z = self._Z
        C = Z[bounded]
        lower, upper = lo[bounded], hi[bounded]
        if self.mink_limits:
            Cs, ls, us = [C], [lower], [upper]
            known = dq_fixed.copy()
            known[free] = x0
            for limit in self.mink_limits:
                ineq = limit.compute_qp_inequalities(self.configuration, dt)
                if ineq.inactive:
                    continue
                Cs.append(ineq.G[:, free] @ Z)
                us.append(ineq.h - ineq.G @ known)
                ls.append(np.full(ineq.h.shape, -np.inf))
            C, lower, upper = np.vstack(Cs), np.concatenate(ls), np.concatenate(us)
        if C.shape[0] == 0:
            return None, None, None
        return C, lower, upper

    def _finish(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q + Δq`` with exact equalities restored and solver round-off clipped."""
        q_next = q + dq
        q_next[self._locked] = q[self._locked]
        for c, idx in zip(self.prescribed, self._prescribed_idx):
            q_next[idx] = c.values
        if self.joint_limits is not None:
            # Uncoupled free joints may sit a round-off past a limit; clipping them
            # cannot break an equality.
            clip = ~self._is_fixed & ~self._coupled_free
            q_next[clip] = np.clip(q_next[clip], self._q_lower[clip], self._q_upper[clip])
        if not np.all(np.isfinite(q_next)):
            raise InvalidInputError("the step produced a non-finite configuration")
        return q_next

    def _active(self, q_next: np.ndarray, tol: float = 1e-9) -> list[str]:
        names = self.robot.joint_names
        active = []
        for j in self._free:
            if q_next[j] <= self._q_lower[j] + tol:
                active.append(f"{names[j]}>=lower")
            elif q_next[j] >= self._q_upper[j] - tol:
                active.append(f"{names[j]}<=upper")
        return active

    def coupling_errors(self, q: np.ndarray) -> np.ndarray:
        """``C q − v`` of every coupling at ``q``."""
        return self._C @ q - self._C_value

    def describe(self) -> str:
        """The stack and constraints in a few lines."""
        lines = [f"mode {self.mode}, solver {self.solver}"]
        for k, level in enumerate(self.levels):
            lines.append(f"  level {k}: " + ", ".join(repr(t) for t in level))
        lines.append(f"  free joints: {self.free_joints}")
        return "\n".join(lines)
