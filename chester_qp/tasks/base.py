r"""The task interface: what every native task gives, and how its rows are evaluated.

A task gives rows :math:`J` and a wanted change :math:`r` per control step,
:math:`J\,\Delta q \approx r`. Native tasks are rate tasks: with an error
:math:`e(q)`, a gain :math:`\lambda` in 1/s and a feedforward velocity :math:`v_d`,

.. math:: r = \Delta t\,\big(v_d - \lambda\, e(q)\big),\qquad J = \partial e/\partial q,

both weighted by the task's cost :math:`W`: the rows are :math:`(WJ,\ Wr)`.

Any task may also bound its value :math:`v = e + o` (:math:`o` the task's
:meth:`~Task.value_offset`, its target where it has one) instead of, or as well as,
tracking its target: per row, :math:`l \le v \le h` is asked of the step with the
same rate convention,

.. math:: \Delta t\,\lambda\,(l - v) \;\le\; J\,\Delta q \;\le\; \Delta t\,\lambda\,(h - v),

both sides weighted by the cost: a value inside its band may approach a bound at the
task's rate, never cross it; one outside is brought back at that rate. The stack
turns these rows into the inequality rows of the task's level
(:meth:`~Task.bound_rows`).

A task type is one file: a :class:`Task` subclass (its parameters, targets and checks)
and a :class:`TaskRows` subclass (the compiled evaluation of :math:`e` and :math:`J`
for every task of that type in a stack, at once). The controller's stack only calls
:class:`TaskRows`; mink's interface of the task (``compute_error``,
``compute_jacobian``, ``compute_qp_objective``) evaluates the same rows on a stack of
the task alone, so the task's maths is written once.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar, Generic, TypeVar

import mink
import mujoco
import numpy as np
from mink.exceptions import IntegrationTimestepNotSet
from numpy.typing import ArrayLike

from ..errors import (
    InvalidInputError,
    TaskDefinitionError,
    UnknownNameError,
    as_number,
    as_numbers,
    holds_bool_or_text,
)
from ..model.frames import FrameRequests
from ..model.robot import Robot

__all__ = ["ModelNames", "Task", "TaskRows", "bound_vector", "finite_vector"]

_NO_RATE = (
    "{}: a bounded task needs a gain > 0, the rate (1/s) at which its value may approach a bound"
)

# The kind of task a TaskRows serves: a chester_qp task type, or any mink.Task.
TaskT = TypeVar("TaskT", bound=mink.Task)


def finite_vector(value: ArrayLike, size: int, what: str) -> np.ndarray:
    """A new float array of ``size`` finite values (a copy: callers may reuse theirs)."""
    if holds_bool_or_text(value):
        raise InvalidInputError(f"{what} must be numbers, not bools or text; got {value!r}")
    try:
        array = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise InvalidInputError(f"{what} must have {size} values, got shape {np.shape(value)}")
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{what} must be finite, got {array}")
    return array


def bound_vector(value: ArrayLike | None, size: int, what: str, infinite: float) -> np.ndarray:
    """Bounds of ``size`` rows: one number or ``size`` numbers, NaN refused; ``None``
    (no bound) gives ``infinite`` (``-inf`` for lower bounds, ``inf`` for upper)."""
    if value is None:
        return np.full(size, infinite)
    if holds_bool_or_text(value):
        raise InvalidInputError(f"{what} must be numbers, not bools or text; got {value!r}")
    try:
        array = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be 1 or {size} numbers, got {value!r}") from None
    if array.size == 1:
        array = np.full(size, array[0])
    if array.shape != (size,) or np.isnan(array).any():
        raise InvalidInputError(
            f"{what} must be 1 or {size} numbers (one per row), not NaN; got {value!r}"
        )
    return array


def checked_bounds(
    lower: ArrayLike | None, upper: ArrayLike | None, size: int, label: str
) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(lower, upper, bounded)``: a task's bounds as ``size`` floats each (``∓inf``
    where none), and whether any is finite.

    Raises
    ------
    InvalidInputError
        Bounds of the wrong size, NaN, a lower bound above an upper one, or a bound
        that can never hold (a lower bound of +inf, an upper one of -inf).
    """
    lo = bound_vector(lower, size, f"{label}: lower", -np.inf)
    hi = bound_vector(upper, size, f"{label}: upper", np.inf)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        raise InvalidInputError(
            f"{label}: lower bound above upper bound on rows {bad.tolist()} "
            f"({lo[bad].tolist()} > {hi[bad].tolist()})"
        )
    if (lo == np.inf).any() or (hi == -np.inf).any():
        raise InvalidInputError(
            f"{label}: a lower bound of +inf or an upper bound of -inf can never hold"
        )
    return lo, hi, bool(np.isfinite(lo).any() or np.isfinite(hi).any())


def rate_bounds(
    value: np.ndarray, lower: np.ndarray, upper: np.ndarray, rate: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`\rho\,(l - v)` and :math:`\rho\,(h - v)` per row (see
    :meth:`Task.bound_rows`), infinite where the bound or the value is."""
    with np.errstate(invalid="ignore"):
        lo = rate * (lower - value)
        hi = rate * (upper - value)
    # ∞ − ∞ (a far row with an upper bound) and 0 · ∞ (no gain or cost) are no bound.
    lo[~np.isfinite(lower) | ~np.isfinite(value)] = -np.inf
    hi[~np.isfinite(upper) | ~np.isfinite(value)] = np.inf
    return lo, hi


class ModelNames:
    """Resolves frame and joint names against a MuJoCo model, once per model.

    A task may be evaluated on any model mink gives it (``mink.solve_ik`` passes its
    own configuration), so names are resolved against the model at hand and cached
    until the model changes.
    """

    def __init__(self) -> None:
        self.model: mujoco.MjModel | None = None
        self._cache: dict[tuple[str, str], int] = {}

    def resolve(self, model: mujoco.MjModel, kind: str, name: str) -> int:
        """Body id of a frame (``kind="frame"``), dof index of a joint (``"joint"``) or
        index in ``q`` of a joint's first coordinate (``"coordinate"``)."""
        if model is not self.model:
            self.model, self._cache = model, {}
        key = (kind, name)
        found = self._cache.get(key)
        if found is None:
            obj = mujoco.mjtObj.mjOBJ_BODY if kind == "frame" else mujoco.mjtObj.mjOBJ_JOINT
            what = "frame" if kind == "frame" else "joint"
            found = mujoco.mj_name2id(model, obj, name)
            if found < 0:
                count = model.nbody if kind == "frame" else model.njnt
                names = [mujoco.mj_id2name(model, obj, i) or "" for i in range(count)]
                raise UnknownNameError(what, name, names)
            if kind == "joint":
                found = int(model.jnt_dofadr[found])
            elif kind == "coordinate":
                found = int(model.jnt_qposadr[found])
            self._cache[key] = found
        return found


class TaskRows(ABC, Generic[TaskT]):
    """The compiled evaluation of every task of one type in a stack.

    Parameters
    ----------
    tasks
        The tasks of this type, in stack order.
    starts
        The first row of each task in the stack.
    model
        The MuJoCo model they run on.
    frames
        Where the tasks ask for the frame kinematics they need (one pass for all
        tasks of the stack); evaluated before :meth:`evaluate` is called.

    Attributes
    ----------
    needs_com
        Whether :meth:`evaluate` reads MuJoCo's own Jacobians, which need
        ``mj_comPos`` after the forward kinematics.
    needs_constraints
        Whether :meth:`evaluate` may read MuJoCo's constraint rows of the model's
        equality constraints (``mj_makeConstraint``; mink's equality task does).
    """

    needs_com: ClassVar[bool] = False
    needs_constraints: ClassVar[bool] = False

    def __init__(
        self,
        tasks: Sequence[TaskT],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        self.tasks: list[TaskT] = list(tasks)
        self.starts = [int(s) for s in starts]

    @abstractmethod
    def evaluate(
        self,
        configuration: mink.Configuration,
        frames: FrameRequests,
        dt: float,
        weighted: bool,
        A: np.ndarray,
        r: np.ndarray,
        E: np.ndarray,
    ) -> None:
        r"""Write every task's rows into the stack.

        ``A`` (zeros on the tasks' rows when called) gets :math:`WJ`, ``r`` gets
        :math:`W\,\Delta t\,(v_d - \lambda e)` and ``E`` the error :math:`e`, with
        :math:`W` the task's cost, or the identity when ``weighted`` is false.
        """


class Task(mink.Task):
    r"""Base of chester_qp's tasks: a rate task with a gain in 1/s and a cost per row.

    Over a step :math:`\Delta t` a task wants :math:`r = \Delta t\,(v_d - \lambda e)`.
    A QP step caps that wanted change at what the task's rows give for a turn of 0.2 rad
    of every joint that moves it (10 rad for a ``linear`` task), direction kept, so
    that a goal however far (targets are accepted within ±1e150) is answered with a
    finite step toward it by every backend; the step's record measures it against the
    full :math:`r` (see :mod:`chester_qp.control.wanted_change`).
    ``gain`` and ``cost`` are checked whenever they are set, also live between steps:
    a gain is one number ≥ 0 (a rate in 1/s, not mink's fraction in [0, 1]), a cost
    one number or ``dim`` numbers ≥ 0 (kept as ``dim`` floats).

    A subclass sets ``name`` and ``rows_type`` (its :class:`TaskRows`), and gives
    ``dim``, ``target_velocity``, :meth:`check` and :meth:`moving_dofs`.

    Attributes
    ----------
    rows_type
        The task type's compiled evaluation.
    dls_role
        How the report's controller (mode ``"dls"``) may use the task: ``"chain"``
        (a level-0 task with a damped pseudoinverse over its own chain of joints),
        ``"posture"`` (a level-1 task whose rows select joints), or ``None`` (not at
        all).
    selects_joints
        Whether each row selects one of :meth:`moving_dofs`, in order (a row on a
        locked or prescribed joint then cannot be served).
    reports_condition
        Whether a step's record gives the condition number of its Jacobian.
    linear
        Whether the task's rows :math:`J` are the same at every configuration (its
        error affine in :math:`q`). A QP step damps the levels' other rows more as
        their wanted change grows (see :mod:`chester_qp.control.wanted_change`);
        linear rows have no curvature for that damping to stand in for.
    tracks
        Whether the task's rows ask for its target (its equality rows). A task with
        bounds and no target only bounds its value.
    """

    rows_type: ClassVar[type[TaskRows[Any]]]
    dls_role: ClassVar[str | None] = None
    selects_joints: ClassVar[bool] = False
    reports_condition: ClassVar[bool] = False
    linear: ClassVar[bool] = False
    #: How many times a cost was given to any task: what was built from the costs
    #: (a step record's layout) is current while this number has not changed.
    costs_set: ClassVar[int] = 0
    name: str
    dt: float | None = None

    def __init__(
        self, name: str, dim: int, gain: float, cost: float | Sequence[float] | np.ndarray
    ) -> None:
        if not isinstance(name, str) or not name:
            raise TaskDefinitionError(
                f"{type(self).__name__}: name must be a non-empty string, got {name!r}"
            )
        self.name = name
        self._dim = dim
        # What the rows read, its targets then (W, λ), once a subclass keeps its target
        # here (see live_parameters and keep_live); None: read afresh from the properties.
        self._live: tuple[Any, ...] | None = None
        super().__init__(cost=self._checked_cost(cost))
        self.gain = gain
        self._own: tuple[mujoco.MjModel, FrameRequests, TaskRows] | None = None
        self._lower: np.ndarray | None = None
        self._upper: np.ndarray | None = None
        self.tracks = True

    # -- bounds ----------------------------------------------------------------------

    def set_bounds(
        self,
        lower: ArrayLike | None = None,
        upper: ArrayLike | None = None,
        track: bool | None = None,
    ) -> None:
        r"""Bound the task's value :math:`v = e + o` per row: :math:`l \le v \le h`.

        Parameters
        ----------
        lower, upper
            One number or one per row; ``None`` (or ``∓inf``) for no bound. Both
            ``None`` removes the bounds.
        track
            Whether the task still tracks its target; default: only when it has no
            bounds (a bounded task without a target only bounds its value).

        Raises
        ------
        InvalidInputError
            Bounds of the wrong size, NaN, or a lower bound above an upper one.
        """
        lo, hi, bounded = checked_bounds(lower, upper, self.dim, self.label)
        if bounded and self.gain == 0.0:
            raise TaskDefinitionError(_NO_RATE.format(self.label))
        if track is not None and not isinstance(track, bool):
            raise InvalidInputError(f"{self.label}: track must be True or False, got {track!r}")
        if track is False and not bounded:
            raise TaskDefinitionError(
                f"{self.label}: a task that does not track its target needs a bound"
            )
        self._lower, self._upper = (lo, hi) if bounded else (None, None)
        self.tracks = (not bounded) if track is None else track

    @property
    def bounded(self) -> bool:
        """Whether the task bounds its value on some row."""
        return self._lower is not None

    @property
    def lower(self) -> np.ndarray:
        """Lower bound of every row's value (``-inf`` where none)."""
        return np.full(self.dim, -np.inf) if self._lower is None else self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper bound of every row's value (``inf`` where none)."""
        return np.full(self.dim, np.inf) if self._upper is None else self._upper

    def value_offset(self) -> np.ndarray:
        r"""What turns the error into the bounded value, :math:`v = e + o`: the target
        on the rows of a task that has one (its value is then the frame's position, the
        joint's angle, ...), zeros otherwise (the error itself is bounded)."""
        return np.zeros(self.dim)

    def row_label(self, row: int) -> str:
        """How records name one of the task's rows."""
        return f"{self.name}[{row}]"

    def bound_rows(
        self, value_error: np.ndarray, dt: float, cost: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""The step's bounds on the task's (cost-weighted) rows :math:`c J \Delta q`,
        from the error :math:`e` of every row:
        :math:`c\,\Delta t\,\lambda\,(l - e - o)` and :math:`c\,\Delta t\,\lambda\,(h - e - o)`.

        An infinite bound, or an infinite error (a row with nothing to bound this
        step), gives an infinite bound on the row.
        """
        value = value_error + self.value_offset()
        return rate_bounds(value, self.lower, self.upper, cost * (dt * self.gain))

    # -- parameters ------------------------------------------------------------------

    @property
    def dim(self) -> int:
        """Number of rows."""
        return self._dim

    @property
    def gain(self) -> float:
        r"""Feedback rate :math:`\lambda` in 1/s."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        gain = as_number(
            value, f"{self.label}: gain (a rate in 1/s)", TaskDefinitionError, minimum=0.0
        )
        if gain == 0.0 and getattr(self, "_lower", None) is not None:
            raise TaskDefinitionError(_NO_RATE.format(self.label))
        self._gain = gain
        live = getattr(self, "_live", None)  # none before Task.__init__ has set it
        if live is not None:
            self._live = (*live[:-1], gain)

    @property
    def cost(self) -> np.ndarray:
        """Weight of every row, ``(dim,)``."""
        return self._cost

    @cost.setter
    def cost(self, value: float | Sequence[float] | np.ndarray) -> None:
        self._cost = self._checked_cost(value)
        # Every layout built from the costs (a step record's) is stale from now on.
        Task.costs_set += 1
        live = getattr(self, "_live", None)  # none before Task.__init__ has set it
        if live is not None:
            self._live = (*live[:-2], self._cost, live[-1])

    def live_parameters(self) -> tuple[Any, ...]:
        r"""What the task's rows read at every step, ``(o, v_d, W, λ)``: its
        :meth:`value_offset`, ``target_velocity``, ``cost`` and ``gain`` (a task type
        whose rows read more of its target, as :class:`~chester_qp.FrameTask`, keeps
        its own targets before ``W`` and ``λ``, see :meth:`keep_live`).

        One call per task and step where a stack's kernel takes them: a task type whose
        setters give every new target to :meth:`keep_live_target` (or :meth:`keep_live`)
        returns the tuple they keep; any other reads the four afresh."""
        live = self._live
        if live is None:
            return (self.value_offset(), self.target_velocity, self.cost, self.gain)
        return live

    def keep_live_target(self, offset: np.ndarray, velocity: np.ndarray) -> None:
        """Keep ``offset`` and ``velocity`` as the task's :meth:`value_offset` and
        ``target_velocity`` in :meth:`live_parameters` (the gain's and the cost's
        setters keep the rest). A task type that calls this must call it whenever
        either changes: from then on its live parameters are the ones kept here."""
        self._live = (offset, velocity, self._cost, self._gain)

    def keep_live(self, *targets: Any) -> None:
        """Keep ``targets`` as what the task's rows read before its cost and gain:
        :meth:`live_parameters` is then ``(*targets, W, λ)`` (the gain's and the cost's
        setters keep the last two). For a task type whose rows read other targets than
        :meth:`keep_live_target`'s two; it must call this whenever one changes."""
        self._live = (*targets, self._cost, self._gain)

    def _checked_cost(self, value: float | Sequence[float] | np.ndarray) -> np.ndarray:
        return as_numbers(value, self._dim, f"{self.label}: cost", TaskDefinitionError, minimum=0.0)

    @property
    def label(self) -> str:
        """How messages name the task: its type and name."""
        return f"{type(self).__name__} {self.name!r}"

    @property
    @abstractmethod
    def target_velocity(self) -> np.ndarray:
        """The target's velocity :math:`v_d` on the task's rows."""

    def missing_target(self) -> str | None:
        """Why the task cannot be evaluated yet (no target set), or ``None``.

        A task that has answered ``None`` must keep answering it (a target, once set,
        is never unset): a controller stops asking once all its tasks have targets."""
        return None

    @abstractmethod
    def check(self, robot: Robot) -> None:
        """Check the task's frames and joints against a robot (raises ``ChesterError``)."""

    @abstractmethod
    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """Dof indices that can change the task's value (its chain of joints)."""

    # -- mink's interface, from the task's own rows ---------------------------------

    def set_dt(self, dt: float) -> None:
        """Time step used when mink's own solver asks this task for its residual."""
        self.dt = float(dt)

    def _evaluate_alone(
        self, configuration: mink.Configuration, dt: float, weighted: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, r, e)`` of this task alone, by its type's own :class:`TaskRows`."""
        reason = self.missing_target()
        if reason is not None:
            raise TaskDefinitionError(f"{self.label}: {reason}")
        model = configuration.model
        if self._own is None or self._own[0] is not model:
            frames = FrameRequests(model)
            rows = self.rows_type([self], [0], model, frames)
            frames.build()
            self._own = (model, frames, rows)
        _, frames, rows = self._own
        A, r, e = np.zeros((self.dim, model.nv)), np.empty(self.dim), np.empty(self.dim)
        frames.evaluate(configuration.data)
        rows.evaluate(configuration, frames, dt, weighted, A, r, e)
        return A, r, e

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """The task error :math:`e` at the configuration (mink's interface)."""
        if self.missing_target() is not None:
            raise mink.TargetNotSet(type(self).__name__)
        return self._evaluate_alone(configuration, 0.0, False)[2]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        r"""The task Jacobian :math:`J = \partial e/\partial q`, ``(dim, nv)``."""
        if self.missing_target() is not None:
            raise mink.TargetNotSet(type(self).__name__)
        return self._evaluate_alone(configuration, 0.0, False)[0]

    def rows(self, configuration: mink.Configuration, dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""Cost-weighted rows and wanted change, :math:`(WJ,\ W r)`, for a step of ``dt``."""
        A, r, _ = self._evaluate_alone(configuration, dt, True)
        return A, r

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's residual ``(W J, W r, 0)``, with the time step given by :meth:`set_dt`.

        A bounded task has no such residual: mink's ``solve_ik`` takes objectives
        only, so its bounds would be lost; a :class:`TaskDefinitionError` says so."""
        if self.bounded:
            raise TaskDefinitionError(
                f"{self.label} bounds its value: mink's solve_ik has no inequality tasks; "
                "step it with a chester_qp Controller"
            )
        if self.dt is None:
            raise IntegrationTimestepNotSet(self.__class__.__name__)
        jac, wanted = self.rows(configuration, self.dt)
        return jac, wanted, 0.0

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        """mink's objective ``(H, c)`` of this task (see :meth:`compute_qp_residual`)."""
        jac, wanted, _ = self.compute_qp_residual(configuration)
        return mink.Objective(jac.T @ jac, -wanted @ jac)
