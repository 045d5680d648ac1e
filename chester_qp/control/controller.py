r"""The controller: tasks in priority levels, hard constraints, one step at a time.

The front of the control step. It checks what it is given, builds the parts once and
applies the policy on infeasible steps; the parts do the work:

- :class:`~.reduction.Reduction`: the constraints reduced to the free unknowns
  (fixed joints, the couplings' :math:`\Delta q_F = x_0 + Z y`, the inequalities);
- :class:`~.stack.TaskStack`: every task's rows, by type, after one pass of frame
  kinematics;
- a stepper on both, :class:`~.qp_stepper.QPStepper` (``"hqp"``, ``"weighted"``) or
  :class:`~.dls_stepper.DLSStepper` (``"dls"``, the report's controller), each with
  ``step(q, dq_fixed, dt) -> (q_next, StepInfo)``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence

import mink
import numpy as np

from ..constraints import Constraint
from ..errors import (
    ConcurrentUseError,
    InfeasibleStep,
    InvalidInputError,
    TaskDefinitionError,
    as_number,
    as_numbers,
    check_name,
)
from ..model.robot import Robot
from ..solvers import QPBackend, make_backend
from ..tasks import Task
from .configurations import configuration_for, release
from .dls_stepper import DLSStepper
from .kinematics import KinematicsUpdate
from .levels import check_levels, check_tasks_can_move
from .qp_stepper import QPSettings, QPStepper, TaskReport
from .records import StepDetails, StepInfo
from .reduction import Reduction
from .stack import TaskStack
from .step_input import StepInput
from .top_level import MAX_CORRECTIONS, TopLevelCorrector

__all__ = ["MODES", "ON_INFEASIBLE", "Controller"]

MODES = ("hqp", "weighted", "dls")
ON_INFEASIBLE = ("raise", "hold", "relax")
OUTSIDE_LIMITS = ("raise", "clip")


class Controller:
    r"""Differential inverse kinematics with strict priorities and hard constraints.

    Parameters
    ----------
    robot
        The robot.
    levels
        Tasks grouped by priority, highest first: ``[[toe tasks], [posture]]``. Each
        task is one of chester_qp's (:class:`~chester_qp.PointTask`,
        :class:`~chester_qp.PostureTask`, any :class:`~chester_qp.tasks.Task`) or any
        :class:`mink.Task`. The two kinds take their gains differently: chester_qp's
        gain is a rate :math:`\lambda` in 1/s (the step wants
        :math:`\Delta t\,(v_d - \lambda e)`); mink's is the fraction :math:`\alpha`
        of the error corrected in one step, in [0, 1] (the step wants :math:`-\alpha
        e`, whatever :math:`\Delta t`), checked in that range here. A mink task's
        ``lm_damping`` adds its Levenberg–Marquardt rows to its level. A chester_qp
        task may bound its value (``lower``/``upper``, see
        :meth:`~chester_qp.tasks.Task.set_bounds`), and a
        :class:`~chester_qp.CollisionAvoidance` may stand in a level: their
        inequalities are kept at that level (``hqp``) or penalised at its weight
        (``weighted``).
    constraints
        :class:`JointLimits`, :class:`VelocityLimits`, :class:`JointLock`,
        :class:`Prescribed`, :class:`Coupling`, :class:`CollisionAvoidance`, any other
        :class:`~chester_qp.constraints.Constraint`, or any :class:`mink.Limit`.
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
        :func:`~chester_qp.control.hierarchy.solve_cascade`).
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
    residual_damping
        ``κ`` of the QP modes' damping that grows with a task's residual along the
        directions its rows move weakly (see :mod:`~chester_qp.control.wanted_change`):
        it keeps a goal out of reach at a singularity (a straight leg whose toe is
        asked further) from making the joints chatter. 0, the default, leaves it off
        (and ``weighted`` is then exactly mink's problem); 0.25
        (:data:`~chester_qp.control.wanted_change.RESIDUAL_DAMPING`) is the least that
        settles such a leg. It costs a small SVD per curved task and level at every
        step (on the skate, about 1.5–2 × the hqp step), so turn it on where goals go
        out of reach at a singularity, as the ``reach`` scenario does.
    top_level_corrections
        How many Gauss–Newton corrections of level 0 alone follow every QP step
        (:mod:`~chester_qp.control.top_level`, where the maths and the costs are): a
        step is linear, so level 0's curved tasks (points, frames, the centre of mass)
        end it off their linear prediction by its second-order term, which in ``hqp``
        (the lower levels served in full, the step long) is what is left of level 0's
        tracking: a few µm on a humanoid's feet at 10 ms steps, 1e-11 m after one
        correction. A correction costs one more kinematics pass, level 0's rows, a
        small solve and the integration (30–45 % of an hqp step on G1 and Go1)
        and moves the lower levels by about its own size. An integer from 0 (the
        default: none) to :data:`~chester_qp.control.top_level.MAX_CORRECTIONS`, with
        chester_qp's own tasks in level 0; ``dls`` makes none.
    solver_settings
        Extra keyword arguments for the backend.
    outside_limits
        What a step does with a ``q`` outside the joint limits (by more than 1e-9,
        with :class:`JointLimits` and a QP mode): ``"raise"``
        :class:`~chester_qp.InvalidInputError` naming the joints, or ``"clip"`` it
        into the limits first.
    curvature_feedforward
        Level 0 takes the last step's second-order miss off the next step's position
        rows (:mod:`~chester_qp.control.feedforward`): ``hqp``'s tracking of a floating
        base's feet from about 1e-6 to 1e-8 m for a few vector operations a step. Off by
        default; ignored with ``top_level_corrections``.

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
        solver: str | QPBackend = "daqp",
        damping: float | Sequence[float] = 1e-6,
        level_weights: Sequence[float] | None = None,
        dls_damping: float = 0.1,
        fallback_solvers: Sequence[str | QPBackend] = (),
        on_infeasible: str = "raise",
        reach_tolerance: float = 5e-4,
        sv_tolerance: float = 1e-9,
        singular_threshold: float | Sequence[float] | None = None,
        residual_damping: float = 0.0,
        top_level_corrections: int = 0,
        solver_settings: Mapping[str, object] | None = None,
        outside_limits: str = "raise",
        curvature_feedforward: bool = False,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInputError(
                f"robot must be a chester_qp.Robot (e.g. cq.Chester()), got {robot!r}"
            )
        self.robot = robot
        self.mode = check_name("mode", mode, MODES, show_all=True)
        self.on_infeasible = check_name(
            "on_infeasible policy", on_infeasible, ON_INFEASIBLE, show_all=True
        )
        self.outside_limits = check_name(
            "outside_limits policy", outside_limits, OUTSIDE_LIMITS, show_all=True
        )
        if isinstance(fallback_solvers, (str, QPBackend)):
            fallback_solvers = [fallback_solvers]
        settings = dict(solver_settings or {})

        def backends() -> list[QPBackend]:
            return [make_backend(solver, **settings)] + [make_backend(f) for f in fallback_solvers]

        first = backends()
        self.solver = first[0].name
        self.levels, self.task_names = check_levels(levels, robot)
        self.tasks = [task for level in self.levels for task in level]
        self.damping = _per_level(len(self.levels), damping, "damping")
        self.singular_threshold = (
            np.sqrt(self.damping)
            if singular_threshold is None
            else _per_level(len(self.levels), singular_threshold, "singular_threshold")
        )
        default_weights = [1e-2**k for k in range(len(self.levels))]
        self.level_weights = _per_level(
            len(self.levels),
            default_weights if level_weights is None else level_weights,
            "level_weights",
        )
        self.reach_tolerance = as_number(reach_tolerance, "reach_tolerance", minimum=0.0)
        self.sv_tolerance = as_number(sv_tolerance, "sv_tolerance", minimum=0.0)
        self.residual_damping = as_number(residual_damping, "residual_damping", minimum=0.0)
        self.top_level_corrections = _corrections(top_level_corrections)
        self.curvature_feedforward = _flag(curvature_feedforward, "curvature_feedforward")
        gamma = as_number(dls_damping, "dls_damping", minimum=0.0)
        self.reduction = Reduction(robot, constraints, enforce_limits=self.mode != "dls")
        check_tasks_can_move(self.tasks, self.task_names, robot, self.reduction)
        self.configuration = configuration_for(robot.mj_model)
        self._stack = TaskStack(self.levels, robot.mj_model)
        # mink's own tasks and per-step limits read what mink's update makes.
        foreign = bool(self.reduction.per_step)
        kinematics = KinematicsUpdate(
            self.configuration,
            self._stack.needs_com or foreign,
            self._stack.needs_constraints or foreign,
        )
        report = self._task_report()
        if self.mode == "dls":
            self._stepper: QPStepper | DLSStepper = DLSStepper(
                robot, self.levels, self.reduction, self._stack, kinematics, report, gamma
            )
        else:
            self._stepper = _qp_stepper(self, self._stack, kinematics, report, backends, first)
        self._input = StepInput(robot, self.tasks)
        self._stepping = threading.Lock()
        self._released = False  # its MuJoCo data left to another controller (release)
        # The policies, as the step reads them.
        self._clip = self.outside_limits == "clip"
        self._relax = self.on_infeasible == "relax"
        self._hold = self.on_infeasible == "hold"
        self._couplings_checked = self.mode != "dls"  # the report's controller has none
        # chester_qp's tasks say when they cannot be evaluated yet (no target); those
        # whose type never lacks one are not asked.
        self._targeted = [
            (name, t)
            for name, t in zip(self.task_names, self.tasks)
            if isinstance(t, Task) and type(t).missing_target is not Task.missing_target
        ]

    def _task_report(self) -> TaskReport:
        """What every step's record says of the tasks."""
        own = {i: t for i, t in enumerate(self.tasks) if isinstance(t, Task)}
        conditioned = [i for i, t in own.items() if t.reports_condition]
        columns = [self.reduction.task_columns(own[i].moving_dofs(self.robot)) for i in conditioned]
        return TaskReport(self.task_names, self.reach_tolerance, conditioned, columns)

    # -- what it holds ---------------------------------------------------------------

    @property
    def free_joints(self) -> list[str]:
        """Joints the controller moves (not locked, not prescribed)."""
        return [self.reduction.dofs.names[j] for j in self.reduction.free]

    @property
    def constraints(self) -> list[Constraint]:
        """The hard constraints (a :class:`mink.Limit` as a
        :class:`~chester_qp.constraints.MinkLimit`)."""
        return self.reduction.constraints

    def coupling_errors(self, q: np.ndarray) -> np.ndarray:
        """``C q − v`` of every coupling at ``q``."""
        return self.reduction.coupling_errors(q)

    def describe(self) -> str:
        """The stack and constraints in a few lines."""
        return _description(self)

    # -- one step --------------------------------------------------------------------

    def release(self) -> None:
        """Leave this controller's MuJoCo data to the next controller built in this
        thread for the same model (which spares allocating one), once done with it (a
        run, at its end). It steps no more: a step after this raises
        :class:`~chester_qp.errors.ConcurrentUseError`."""
        if not self._stepping.acquire(blocking=False):  # a step's data until it ends
            raise ConcurrentUseError(_RELEASED_WHILE_STEPPING)
        try:
            if not self._released:
                self._released = True
                release(self.configuration)
        finally:
            self._stepping.release()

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
        # One step at a time: the task targets, the backends' workspaces and the
        # kinematics scratch belong to the step under way.
        if not self._stepping.acquire(blocking=False):
            raise ConcurrentUseError(_STEPPING_ELSEWHERE)
        try:
            if self._released:  # its data handed on (release)
                raise ConcurrentUseError(_STEPPED_AFTER_RELEASE)
            return self._step(q, dt)
        finally:
            self._stepping.release()

    def _step(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, StepInfo]:
        start = time.perf_counter()
        q, dt = self._input(q, dt)
        q, dq_fixed, problem = self.reduction.start(
            q, dt, self._clip, self._relax, self._couplings_checked
        )
        if problem is not None:
            message, involved = problem
            if self._hold:
                return q.copy(), _held_info(
                    len(self.levels), self.mode, self.solver, message, start
                )
            raise InfeasibleStep(message, involved)
        if self._targeted:
            self._targeted = _still_untargeted(self._targeted)
        q_next, info = self._stepper.step(q, dq_fixed, dt)
        info.timings["total"] = time.perf_counter() - start
        return q_next, info


_STEPPING_ELSEWHERE = (
    "Controller.step was called from a second thread while a step was running; a "
    "controller steps in one thread at a time: build one controller per thread (with "
    "its own tasks and constraints), or use processes"
)
_STEPPED_AFTER_RELEASE = (
    "Controller.step was called after Controller.release: its MuJoCo data may be "
    "another controller's now; build a new controller"
)
_RELEASED_WHILE_STEPPING = (
    "Controller.release was called while a step was running in another thread: "
    "release a controller once its steps are done"
)


def _held_info(levels: int, mode: str, solver: str, problem: str, start: float) -> StepInfo:
    """The record of a step held where it started (``on_infeasible="hold"``)."""
    held = StepDetails(level_residuals=np.full(levels, np.nan))
    return StepInfo(
        mode=mode,
        solver=solver,
        timings={"total": time.perf_counter() - start},
        infeasible=problem,
        details=lambda: held,
    )


def _description(controller: Controller) -> str:
    """:meth:`Controller.describe`."""
    lines = [f"mode {controller.mode}, solver {controller.solver}"]
    for k, level in enumerate(controller.levels):
        lines.append(f"  level {k}: " + ", ".join(repr(t) for t in level))
    lines.append(f"  free joints: {controller.free_joints}")
    if controller.top_level_corrections and controller.mode != "dls":
        lines.append(f"  level 0 corrected {controller.top_level_corrections}× after each step")
    return "\n".join(lines)


def _still_untargeted(targeted: list[tuple[str, Task]]) -> list[tuple[str, Task]]:
    """The tasks still to be asked for a target at the next step: none, since a target
    once set stays set (:meth:`~chester_qp.tasks.Task.missing_target`); raises for the
    first task without one."""
    for name, task in targeted:
        reason = task.missing_target()
        if reason is not None:
            raise TaskDefinitionError(f"task {name!r}: {reason}")
    return []


def _per_level(count: int, value: float | Sequence[float], what: str) -> np.ndarray:
    """A setting given once or per level, as one number ≥ 0 per level (``count``)."""
    try:
        return as_numbers(value, count, what, minimum=0.0)
    except InvalidInputError:
        raise InvalidInputError(
            f"{what} must be one number or one per level ({count}), finite and >= 0; got {value!r}"
        ) from None


def _flag(value: object, what: str) -> bool:
    """A setting that is True or False (not a number or a text that reads as one)."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{what} must be True or False, got {value!r}")
    return bool(value)


def _corrections(value: object) -> int:
    """``top_level_corrections`` checked: an integer from 0 to
    :data:`~.top_level.MAX_CORRECTIONS`."""
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, np.integer))
        or not 0 <= int(value) <= MAX_CORRECTIONS
    ):
        raise InvalidInputError(
            f"top_level_corrections must be an integer from 0 to {MAX_CORRECTIONS} (0: none, "
            f"1: one Gauss–Newton correction of level 0 per step); got {value!r}"
        )
    return int(value)


def _qp_stepper(
    controller: Controller,
    stack: TaskStack,
    kinematics: KinematicsUpdate,
    report: TaskReport,
    backends: Callable[[], list[QPBackend]],
    first: list[QPBackend],
) -> QPStepper:
    """The stepper of the QP modes for a controller's settings: every level its own
    backends (those that keep a workspace, OSQP and ProxQP, then reuse at every step
    the one of their level's last problem), and level 0's corrector if it makes any."""
    c = controller
    qp = QPSettings(
        c.mode,
        c.solver,
        first,
        [first] + [backends() for _ in c.levels[1:]],
        c.damping,
        c.singular_threshold,
        c.sv_tolerance,
        c.level_weights,
        c.residual_damping,
        c.curvature_feedforward and not c.top_level_corrections,
    )
    # The feedforward corrects level 0 once after a step with no last miss to use
    # (the first, or one from a configuration set from outside).
    corrections = c.top_level_corrections or int(c.curvature_feedforward)
    corrector = None
    if corrections:
        corrector = TopLevelCorrector(
            c.levels[0],
            c.robot.mj_model,
            c.reduction,
            kinematics,
            backends(),  # its own: a backend's workspace stays level 0's
            float(c.damping[0]),
            corrections,
            "top_level_corrections" if c.top_level_corrections else "curvature_feedforward",
        )
    return QPStepper(c.reduction, stack, kinematics, qp, report, corrector)
