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
import mujoco
import numpy as np

from ..constraints import Coupling, JointLimits, JointLock, Prescribed, VelocityLimits
from ..errors import (
    ConstraintConflictError,
    InfeasibleStep,
    InvalidInputError,
    TaskDefinitionError,
    as_number,
    as_numbers,
    check_name,
)
from ..kernels import (
    all_within,
    box_bounds,
    coupled_change,
    finish_step,
    prescribe,
    reduce_rows,
    squares_finite,
)
from ..model.robot import Robot
from ..solvers import QPBackend, make_backend
from ..tasks import PointTask, PostureTask, task_name, validate_task
from .dls import ReportDLS
from .hierarchy import HierarchyResult, Level, solve_cascade, solve_weighted_rows
from .records import StepDetails, StepInfo
from .stack import TaskStack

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
        Any installed :mod:`qpsolvers` backend (:func:`~chester_qp.installed_solvers`);
        ``"daqp"`` is called directly.
    damping
        ``ε`` of every level (a number, or one per level): the weight of
        ``½‖Δy‖²`` that picks the smallest among equally good steps and bounds the
        step near singular rows. ``weighted`` mode solves one QP with level 0's.
    singular_threshold
        ``σ₀`` of every level (default ``√ε``): a level's directions whose singular
        value is below it are handed, smoothly, to the levels below (see
        :func:`~chester_qp.hierarchy.solve_cascade`).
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
        Relative floor of the singular threshold (at least 1e-8 is used).
    solver_settings
        Extra keyword arguments for the backend.
    outside_limits
        What a step does with a ``q`` outside the joint limits (by more than 1e-9,
        with :class:`JointLimits` and a QP mode): ``"raise"``
        :class:`~chester_qp.InvalidInputError` naming the joints, or ``"clip"`` it
        into the limits first.

    Notes
    -----
    A task that can never move is refused when the controller is built: a point
    task whose every moving joint is locked or prescribed, a posture whose every
    joint is. A posture with only some of its joints fixed is accepted with a
    warning (those rows stay as they are). ``solver`` and ``fallback_solvers`` may
    also be :class:`~chester_qp.solvers.QPBackend` instances.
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
        outside_limits: str = "raise",
    ) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInputError(
                f"robot must be a chester_qp.Robot (e.g. cq.Chester()), got {robot!r}"
            )
        if isinstance(fallback_solvers, (str, QPBackend)):
            fallback_solvers = [fallback_solvers]
        if not isinstance(constraints, Sequence) or isinstance(constraints, str):
            raise ConstraintConflictError(
                f"constraints must be a list, e.g. [cq.JointLimits()]; got {constraints!r}"
            )
        self.robot = robot
        self.mode = check_name("mode", mode, MODES, show_all=True)
        self.on_infeasible = check_name(
            "on_infeasible policy", on_infeasible, ON_INFEASIBLE, show_all=True
        )

        def backends() -> list:
            return [make_backend(solver, **dict(solver_settings or {}))] + [
                make_backend(name) for name in fallback_solvers
            ]

        self._backends = backends()
        self.solver = self._backends[0].name
        self.outside_limits = check_name(
            "outside_limits policy", outside_limits, ("raise", "clip"), show_all=True
        )
        self.levels = self._check_levels(levels)
        # Every level its own backends: those that keep a workspace (OSQP, ProxQP)
        # then reuse, at every step, the one of their level's last problem.
        self._level_backends = [self._backends] + [backends() for _ in self.levels[1:]]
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
        self.reach_tolerance = as_number(reach_tolerance, "reach_tolerance", minimum=0.0)
        self.sv_tolerance = as_number(sv_tolerance, "sv_tolerance", minimum=0.0)
        dls_damping = as_number(dls_damping, "dls_damping", minimum=0.0)
        self._classify_constraints(constraints)
        self._check_tasks_can_move()
        self.configuration = mink.Configuration(robot.mj_model)
        self._plain_model = robot.mj_model.neq == 0
        # (name, task, free columns that move it, index in self.tasks)
        self._point_tasks = [
            (name, t, self._task_columns(t), i)
            for i, (name, t) in enumerate(zip(self.task_names, self.tasks))
            if isinstance(t, PointTask)
        ]
        self._point_names = [name for name, *_ in self._point_tasks]
        self._targeted = [t for _, t, *_ in self._point_tasks]  # their targets must be set
        self._stack = TaskStack(
            self.levels, robot.mj_model, [cols for _, _, cols, _ in self._point_tasks]
        )
        batch = self._stack.batch
        self._needs_com = bool(
            self._stack.others or self.mink_limits or (batch is not None and not batch.compiled)
        )
        self._dls = ReportDLS(self, dls_damping) if self.mode == "dls" else None
        self._weighted_damping = float(self.damping[0])
        self._q_shape = (robot.nq,)
        self._row_weights = np.repeat(
            self.level_weights, [s.stop - s.start for s in self._stack.level_slices]
        )
        self._dt: float | None = None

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
        try:
            return as_numbers(value, len(self.levels), what, minimum=0.0)
        except InvalidInputError:
            raise InvalidInputError(
                f"{what} must be one number or one per level ({len(self.levels)}), finite "
                f"and >= 0; got {value!r}"
            ) from None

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
        self._C_fixed = C[:, self._fixed]
        self._coupled_free = np.zeros(n, dtype=bool)
        if self.couplings:
            self._coupled_free[self._free[np.any(C_F != 0, axis=0)]] = True
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        if self.joint_limits is not None:
            lo, hi = self.joint_limits.bounds(robot)
            shut = [robot.joint_names[j] for j in np.flatnonzero(lo > hi)]
            if shut:
                raise ConstraintConflictError(
                    f"JointLimits(margin={self.joint_limits.margin:g}) leaves no range to "
                    f"{shut}: the margin must be below half of every joint's range"
                )
        self._q_lower, self._q_upper = lo, hi
        # The range each coupling's free joints can sum to within their limits.
        self._C_F = C_F
        self._C_reach = self._coupling_reach(lo[self._free], hi[self._free])
        over_fixed = np.any(self._C_fixed != 0, axis=1)
        self._moving_couplings = np.flatnonzero(over_fixed)
        if self.joint_limits is not None:
            still = np.flatnonzero(~over_fixed)
            problem = self._reach_problem(still, self._C_value[still])
            if problem is not None:
                raise ConstraintConflictError(problem[0])
        # dls ignores the limits: its prescriptions are bounded by ±inf.
        p_lo, p_hi = (lo, hi) if self.mode != "dls" else (np.full(n, -np.inf), np.full(n, np.inf))
        self._prescriptions = [
            (c, idx, p_lo[idx], p_hi[idx]) for c, idx in zip(self.prescribed, self._prescribed_idx)
        ]
        speed = np.full(n, np.inf)
        for v in self.velocity_limits:
            speed = np.minimum(speed, v.speeds(robot))
        self._speed = speed
        # Z as a map from y to the whole Δq (zero rows for fixed joints), and the rows
        # of the free joints that have a position or speed bound.
        self._Z_full = np.zeros((n, self._Z.shape[1]))
        self._Z_full[self._free] = self._Z
        bounded = ~fixed & (np.isfinite(lo) | np.isfinite(hi) | np.isfinite(speed))
        self._bounded = np.flatnonzero(bounded)
        self._C_bounds = self._Z_full[self._bounded]
        self._speed_bounded = bool(np.isfinite(speed).any())
        self._lower_b, self._upper_b = lo[self._bounded], hi[self._bounded]
        # q's free joints must start within their limits (a QP mode keeps them there).
        check = np.flatnonzero(~fixed & np.isfinite(lo) & np.isfinite(hi))
        self._limit_check = (
            (check, lo[check] - 1e-9, hi[check] + 1e-9)
            if self.joint_limits is not None and self.mode != "dls"
            else None
        )
        clip = np.flatnonzero(~fixed & ~self._coupled_free)
        if self.joint_limits is None:
            clip = np.zeros(0, dtype=int)
        self._clip = (clip, lo[clip], hi[clip])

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

    def _fixed_change(self, q: np.ndarray) -> tuple[np.ndarray, tuple[str, list[str]] | None]:
        """``Δq`` of the fixed joints (zero elsewhere), and why it is infeasible, if so:
        ``(message, constraints involved)``."""
        dq = np.zeros(self.robot.nq)
        problem = None
        for c, idx, lower, upper in self._prescriptions:
            values = c.values
            if values is None:
                raise InvalidInputError(
                    f"Prescribed({c.joints}): call set_values() before the step"
                )
            inside = prescribe(q, idx, values, lower, upper, dq)
            if problem is not None:
                continue
            if not inside:
                bad = [
                    f"{c.joints[i]} = {values[i]:.6g} outside [{lower[i]:.6g}, {upper[i]:.6g}]"
                    for i in np.flatnonzero((values < lower) | (values > upper))
                ]
                problem = (
                    f"Prescribed and JointLimits cannot both hold: {'; '.join(bad)}",
                    ["Prescribed", "JointLimits"],
                )
            elif self._speed_bounded:
                step = self._speed[idx] * self._dt
                fast = np.flatnonzero(np.abs(dq[idx]) > step)
                if fast.size:
                    bad = [
                        f"{c.joints[i]} moves {dq[idx][i]:.6g} in one step, at most {step[i]:.6g}"
                        for i in fast
                    ]
                    problem = (
                        f"Prescribed and VelocityLimits cannot both hold: {'; '.join(bad)}",
                        ["Prescribed", "VelocityLimits"],
                    )
        return dq, problem

    def _coupling_problem(
        self, q: np.ndarray, dq_fixed: np.ndarray
    ) -> tuple[str, list[str]] | None:
        """A coupling that no free joint values within their limits (and within their
        speed, with VelocityLimits) can satisfy at the end of this step. Couplings over
        free joints only with position limits alone are checked once, when the
        controller is built."""
        if self._speed_bounded and self.couplings:
            # Speed limits bound how far the free joints get in this step.
            free = self._free
            step = self._speed[free] * self._dt
            reach = self._coupling_reach(
                np.maximum(self._q_lower[free], q[free] - step),
                np.minimum(self._q_upper[free], q[free] + step),
            )
            rows = np.arange(len(self.couplings))
            need = self._C_value - self._C_fixed @ (q + dq_fixed)[self._fixed]
            return self._reach_problem(rows, need, reach)
        if not self._moving_couplings.size or self.joint_limits is None:
            return None
        # What the free joints of each coupling must sum to, against what they can.
        rows = self._moving_couplings
        need = self._C_value[rows] - self._C_fixed[rows] @ (q + dq_fixed)[self._fixed]
        return self._reach_problem(rows, need)

    def _coupling_reach(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """``(2, couplings)``: the least and greatest sum each coupling's free joints
        reach with values in ``[lower, upper]`` (±inf for unbounded joints)."""
        C = self._C_F
        with np.errstate(invalid="ignore", over="ignore"):
            ends = np.stack([C * lower, C * upper])
            ends = np.where(C != 0, ends, 0.0)  # 0 · inf: a joint outside the coupling
            return np.stack([ends.min(axis=0).sum(axis=1), ends.max(axis=0).sum(axis=1)])

    def _reach_problem(
        self, rows: np.ndarray, need: np.ndarray, reach: np.ndarray | None = None
    ) -> tuple[str, list[str]] | None:
        """The first of ``rows`` whose needed sum lies outside its reach, if any."""
        speed = reach is not None
        reach = self._C_reach if reach is None else reach
        low, high = reach[0, rows], reach[1, rows]
        bad = np.flatnonzero((need < low - 1e-12) | (need > high + 1e-12))
        if bad.size == 0:
            return None
        i = int(bad[0])
        c = self.couplings[rows[i]]
        limits = [
            name
            for name, on in (("JointLimits", self.joint_limits), ("VelocityLimits", speed))
            if on
        ]
        return (
            f"Coupling {c.name!r} {c.coefficients} = {c.value} and {' and '.join(limits)} "
            f"cannot all hold: its free joints reach [{low[i]:.6g}, {high[i]:.6g}]"
            f"{' in this step' if speed else ''}, need {need[i]:.6g}",
            ["Coupling", *limits],
        )

    def _check_step_input(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
        if type(q) is not np.ndarray or q.dtype != np.float64:
            if np.iscomplexobj(q):
                raise InvalidInputError(f"q must be real numbers, got complex values {q!r}")
            try:
                q = np.asarray(q, dtype=float)
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"q must be {self.robot.nq} numbers (one per joint), got {q!r}"
                ) from None
        # q·q is finite exactly when every value is (short of values beyond 1e154,
        # which the detailed check then reports as the limits' business).
        if q.shape != self._q_shape or not squares_finite(q):
            self.robot.check_configuration(q)  # raises with the joints named
        if not isinstance(dt, float):
            try:
                dt = float(dt)
            except (TypeError, ValueError):
                raise InvalidInputError(f"dt must be a number of seconds > 0, got {dt!r}") from None
        if not dt > 0 or dt == float("inf"):
            raise InvalidInputError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        if dt != self._dt:
            for task in self.tasks:
                if hasattr(task, "set_dt"):
                    task.set_dt(dt)
            self._dt = dt
        return q, dt

    def update_kinematics(self, q: np.ndarray) -> None:
        """Run forward kinematics at ``q`` on the controller's mink configuration (what
        ``Configuration.update`` does, without its wrapper when the model has no
        equality constraints).

        A step runs only the kinematics its own tasks read (without ``mj_comPos``
        when every task is a point or posture task on hinge and slide joints): call
        this before reading MuJoCo Jacobians from :attr:`configuration` yourself.
        """
        self._update_kinematics(q, everything=True)

    def _update_kinematics(self, q: np.ndarray, everything: bool = False) -> None:
        """Forward kinematics at ``q``: only what the step reads unless ``everything``."""
        if not self._plain_model:
            self.configuration.update(q)
            return
        data = self.configuration.data
        data.qpos[:] = q
        mujoco.mj_kinematics(self.robot.mj_model, data)
        if everything or self._needs_com:
            # MuJoCo's Jacobians (mink's tasks and limits) need it; the compiled frame
            # kinematics read the joints' axes and anchors only.
            mujoco.mj_comPos(self.robot.mj_model, data)

    def _within_limits(self, q: np.ndarray) -> np.ndarray:
        index, lower, upper = self._limit_check
        if all_within(q, index, lower, upper):
            return q
        values = q[index]
        if self.outside_limits == "clip":
            q = q.copy()
            q[index] = np.clip(values, self._q_lower[index], self._q_upper[index])
            return q
        names = self.robot.joint_names
        bad = [
            f"{names[j]} = {q[j]:.6g} not in [{self._q_lower[j]:.6g}, {self._q_upper[j]:.6g}]"
            for j, v, lo, hi in zip(index, values, lower, upper)
            if not lo <= v <= hi
        ]
        raise InvalidInputError(
            "q is outside the joint limits: "
            + "; ".join(bad)
            + " (pass outside_limits='clip' to clip it into them)"
        )

    def _missing_target(self) -> TaskDefinitionError:
        for name, task in zip(self.task_names, self.tasks):
            if isinstance(task, PointTask) and task.target_position is None:
                return TaskDefinitionError(f"task {name!r}: set_target() was never called")
        return TaskDefinitionError("a task's target is missing")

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

        Raises
        ------
        InvalidInputError
            ``q`` of the wrong length or not finite, ``dt`` not a finite number > 0, a
            prescription without values.
        InfeasibleStep
            The hard constraints cannot all hold (unless ``on_infeasible`` says
            otherwise).
        SolverError
            Every backend failed on a level.
        """
        start = time.perf_counter()
        q, dt = self._check_step_input(q, dt)
        if self._limit_check is not None:
            q = self._within_limits(q)
        dq_fixed, problem = self._fixed_change(q)
        if self.on_infeasible == "relax":
            problem = None  # the prescription wins over the joint's limits
        if problem is None and self._dls is None:
            problem = self._coupling_problem(q, dq_fixed)
        if problem is not None:
            message, involved = problem
            if self.on_infeasible == "hold":
                return q.copy(), self._held_info(message, start)
            raise InfeasibleStep(message, involved)
        for task in self._targeted:
            if task._target_position is None:
                raise self._missing_target()
        if self._dls is not None:
            q_next, info = self._dls.step(q, dq_fixed, dt)
        else:
            q_next, info = self._step_qp(q, dq_fixed, dt)
        info.timings["total"] = time.perf_counter() - start
        return q_next, info

    def _non_finite_task(self, r: np.ndarray) -> InvalidInputError:
        """The error for tasks whose wanted change is not finite, or so large that its
        square is not (a gain, cost or target beyond any robot's scale)."""
        bad = [
            name
            for name, rows in zip(self.task_names, self._stack.task_slices)
            if not squares_finite(r[rows])
        ]
        return InvalidInputError(
            f"tasks {bad} have a non-finite or overflowing gain, cost or target (their "
            "wanted change squared is not finite): set ones of a robot's scale"
        )

    def _held_info(self, problem: str, start: float) -> StepInfo:
        held = StepDetails(level_residuals=np.full(len(self.levels), np.nan))
        return StepInfo(
            mode=self.mode,
            solver=self.solver,
            timings={"total": time.perf_counter() - start},
            infeasible=problem,
            details=lambda: held,
        )

    def _details(
        self,
        result: HierarchyResult,
        A: np.ndarray,
        r: np.ndarray,
        dq: np.ndarray,
        q_next: np.ndarray,
        jacobians: np.ndarray | None,
    ) -> StepDetails:
        """Per-task figures of a step, from copies of its matrices (computed on demand)."""
        norms = self._stack.task_norms(A @ dq - r)
        cond = self._stack.condition_numbers(jacobians)
        return StepDetails(
            level_residuals=result.residuals,
            task_residuals=dict(zip(self.task_names, norms.tolist())),
            out_of_reach={
                self.task_names[i]: float(norms[i])
                for i in np.flatnonzero(norms > self.reach_tolerance)
            },
            condition=dict(zip(self._point_names, cond.tolist())),
            active=self._active(q_next),
        )

    def _step_qp(
        self, q: np.ndarray, dq_fixed: np.ndarray, dt: float
    ) -> tuple[np.ndarray, StepInfo]:
        t0 = time.perf_counter()
        self._update_kinematics(q)
        A, r = self._stack.evaluate(self.configuration, dt)
        if not squares_finite(r):
            raise self._non_finite_task(r)
        t1 = time.perf_counter()
        # The known part of Δq: fixed joints, and the share of the free ones that the
        # couplings force (x₀); the free rest is Δq_F = x₀ + Z y.
        known = dq_fixed
        if self._has_couplings:
            known = np.empty(q.size)
            coupled_change(q, dq_fixed, self._C, self._C_value, self._C_pinv, self._free, known)
        M = np.empty((r.size, self._Z_full.shape[1]))
        b = np.empty(r.size)
        reduce_rows(A, r, known, self._Z_full, M, b)
        C, lower, upper = self._inequalities(q, known, dt)
        t2 = time.perf_counter()
        if self.mode == "hqp":
            result = solve_cascade(
                [Level(M[s], b[s]) for s in self._stack.level_slices],
                C,
                lower,
                upper,
                self._backends,
                self.damping,
                self.sv_tolerance,
                self.singular_threshold,
                self._level_backends,
            )
        else:
            result = solve_weighted_rows(
                M,
                b,
                self._row_weights,
                self._stack.level_slices,
                C,
                lower,
                upper,
                self._backends,
                self._weighted_damping,
            )
        t3 = time.perf_counter()
        dq, q_next = self._finish(q, known, result.y)
        # The frame Jacobians are reused by the next step, and q_next is the caller's:
        # the details keep copies.
        jac, q_seen = self._stack.snapshot(), q_next.copy()
        info = StepInfo(
            mode=self.mode,
            solver=self.solver,
            timings={
                "kinematics": t1 - t0,
                "assembly": t2 - t1,
                "solve": t3 - t2,
                "qp": sum(result.solve_times),
            },
            freedom=result.freedom,
            fallback_solver=result.fallback_used,
            unsolved_levels=result.unsolved,
            details=lambda: self._details(result, A, r, dq, q_seen, jac),
        )
        return q_next, info

    def _inequalities(
        self, q: np.ndarray, known: np.ndarray, dt: float
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """``l ≤ C y ≤ h`` from the joint and speed limits of the free joints, and any
        mink limits."""
        b = self._bounded
        if self._speed_bounded:
            step = self._speed[b] * dt
            lower = np.maximum(self._q_lower[b] - q[b], -step) - known[b]
            upper = np.minimum(self._q_upper[b] - q[b], step) - known[b]
        else:
            lower, upper = np.empty(b.size), np.empty(b.size)
            box_bounds(q, known, b, self._lower_b, self._upper_b, lower, upper)
        C = self._C_bounds
        if self.mink_limits:
            Cs, ls, us = [C], [lower], [upper]
            for limit in self.mink_limits:
                ineq = limit.compute_qp_inequalities(self.configuration, dt)
                if ineq.inactive:
                    continue
                Cs.append(ineq.G @ self._Z_full)
                us.append(ineq.h - ineq.G @ known)
                ls.append(np.full(ineq.h.shape, -np.inf))
            C, lower, upper = np.vstack(Cs), np.concatenate(ls), np.concatenate(us)
        if C.shape[0] == 0:
            return None, None, None
        return C, lower, upper

    def _finish(
        self, q: np.ndarray, known: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(Δq, q + Δq)`` from ``Δq = x_k + Z y``, with exact equalities restored and
        solver round-off clipped."""
        dq, q_next = np.empty(q.size), np.empty(q.size)
        # Uncoupled free joints may sit a round-off past a limit; clipping them cannot
        # break an equality.
        clip, lower, upper = self._clip
        finish_step(q, known, self._Z_full, y, self._locked, clip, lower, upper, dq, q_next)
        for c, idx in zip(self.prescribed, self._prescribed_idx):
            q_next[idx] = c.values
        if not squares_finite(q_next):
            raise InvalidInputError("the step produced a non-finite configuration")
        return dq, q_next

    def _active(self, q_next: np.ndarray, tol: float = 1e-9) -> list[str]:
        free = self._free
        names = self.robot.joint_names
        at_lower = free[q_next[free] <= self._q_lower[free] + tol]
        at_upper = free[q_next[free] >= self._q_upper[free] - tol]
        return [f"{names[j]}>=lower" for j in at_lower] + [f"{names[j]}<=upper" for j in at_upper]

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
