r"""Collision avoidance: pairs of collision shapes kept at least a distance apart.

For every pair of shapes within the detection distance :math:`d_i`, with :math:`d`
their distance and :math:`J_d = \partial d/\partial q` its Jacobian from MuJoCo's
witness points (:func:`~chester_qp.model.collision.distance_jacobian`), a step keeps

.. math:: J_d\,\Delta q \;\ge\; -\Delta t\,\lambda\,(d - d_{min}),

the velocity damper :math:`\dot d \ge -\xi\,(d - d_{min})/(d_i - d_{min})` with
:math:`\lambda = \xi/(d_i - d_{min})`: shapes may approach at a rate that falls to 0
as they reach :math:`d_{min}`, so they slow down smoothly instead of stopping dead,
and shapes already closer than :math:`d_{min}` are pushed apart at that rate. Pairs
farther apart than :math:`d_i` (by their bounding spheres, then by their distance)
give no row and cost nothing but the broad phase.

The same object is a hard constraint (give it in ``constraints``: every level keeps
it) or an inequality task (give it in a level: the level keeps what it can and, when
the levels above leave no way, its violation is the least they allow; the levels
below do not make it worse). As a task its rows are the distances,
:math:`v = d \ge d_{min}`, with the task convention of
:class:`~chester_qp.tasks.Task` (gain :math:`\lambda` in 1/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, cast

import mink
import mujoco
import numpy as np

from ..errors import InvalidInputError, TaskDefinitionError, as_number
from ..model.collision import ShapePairs, geom_label, geom_pairs, select_geoms
from ..model.frames import FrameRequests, moving_dofs
from ..model.robot import Robot
from ..tasks.base import Task, TaskRows
from .base import Constraint

__all__ = ["CollisionAvoidance", "CollisionRows"]

Selector = str | Sequence[str]


class CollisionAvoidance(Task, Constraint):
    r"""Keep pairs of collision shapes at least ``min_distance`` apart.

    .. math:: J_d\,\Delta q \ge -\Delta t\,\lambda\,(d - d_{min})
              \quad\text{for every pair with } d < d_i

    (see the module docstring). A hard constraint when given in ``constraints``, an
    inequality task at its level when given in ``levels``.

    Parameters
    ----------
    pairs
        Pairs of shape selections ``(first, second)``: every collision shape of the
        first against every one of the second. A selection is a geom's name, a
        body's name (its collision shapes), ``"prefix*"`` (the shapes of every body
        whose name starts with ``prefix``, as ``"front_left_*"``), ``"*"`` (all the
        model's collision shapes), or a list of those. One pair may be given alone.
    min_distance
        :math:`d_{min}` in m, kept between the shapes of every pair.
    detection_distance
        :math:`d_i` in m (> ``min_distance``); default ``min_distance + 0.03``.
    gain
        :math:`\lambda` in 1/s (> 0): the rate at which the gap to ``min_distance``
        may close.
    cost
        As a task: the weight of its rows within its level (one number).
    exclude_adjacent
        Leave out the pairs of a body and its parent (their shapes usually meet at
        the joint by design); pairs on one body or on bodies no joint moves apart
        are always left out.
    name
        Name used in records and messages.

    Raises
    ------
    InvalidInputError
        A distance or gain that is not a finite number in its range, or pairs that
        are not pairs of selections.
    """

    per_step: ClassVar[bool] = True
    dls_role: ClassVar[str | None] = None

    def __init__(
        self,
        pairs: Sequence[tuple[Selector, Selector]] | tuple[Selector, Selector],
        min_distance: float = 0.02,
        detection_distance: float | None = None,
        gain: float = 20.0,
        cost: float = 1.0,
        exclude_adjacent: bool = True,
        name: str = "collision_avoidance",
    ) -> None:
        self.pair_selections = _pair_selections(pairs)
        self.min_distance = as_number(min_distance, f"{name}: min_distance (m)", minimum=0.0)
        detection = self.min_distance + 0.03 if detection_distance is None else detection_distance
        self.detection_distance = as_number(detection, f"{name}: detection_distance (m)")
        if not self.detection_distance > self.min_distance:
            raise InvalidInputError(
                f"{name}: detection_distance ({self.detection_distance:g} m) must exceed "
                f"min_distance ({self.min_distance:g} m)"
            )
        if not isinstance(exclude_adjacent, bool):
            raise InvalidInputError(f"{name}: exclude_adjacent must be True or False")
        self.exclude_adjacent = exclude_adjacent
        self._cost_value = 1.0
        super().__init__(name, 0, gain, cost)
        if self.gain == 0.0:
            raise InvalidInputError(f"{name}: gain must be > 0 (1/s), the rate of approach")
        self.tracks = False
        self._bound: tuple[mujoco.MjModel, ShapePairs] | None = None
        #: As a hard constraint: the pairs (indices) of the rows of the last step.
        self.step_rows = np.zeros(0, dtype=np.int64)

    # -- a task whose rows are the pairs, bounded below ----------------------------------

    def _checked_cost(self, value: Any) -> np.ndarray:
        # One number for every pair; an array of one repeated value (what :attr:`cost`
        # gives, and what mink's constructor sets back) is that number.
        if isinstance(value, np.ndarray) and value.ndim == 1:
            if value.size == 0:
                return self.cost
            if np.all(value == value[0]):
                value = float(value[0])
        self._cost_value = as_number(value, f"{self.label}: cost (one number)", minimum=0.0)
        return self.cost

    @property
    def cost(self) -> np.ndarray:
        """Weight of every row (one number for every pair)."""
        return np.full(self._dim, self._cost_value)

    @cost.setter
    def cost(self, value: float | Sequence[float] | np.ndarray) -> None:
        self._checked_cost(value)

    @property
    def bounded(self) -> bool:
        """Always: the rows are distances bounded below."""
        return True

    @property
    def lower(self) -> np.ndarray:
        """``min_distance`` on every row."""
        return np.full(self._dim, self.min_distance)

    @property
    def upper(self) -> np.ndarray:
        """No upper bound."""
        return np.full(self._dim, np.inf)

    @property
    def target_velocity(self) -> np.ndarray:
        """None: the task has no target."""
        return np.zeros(self._dim)

    def row_label(self, row: int) -> str:
        """The pair's shapes, ``"a|b"``."""
        model, shapes = self._shapes()
        a, b = shapes.pairs[row]
        return f"{geom_label(model, int(a))}|{geom_label(model, int(b))}"

    # -- the model -------------------------------------------------------------------

    def bind(self, model: mujoco.MjModel) -> ShapePairs:
        """The pairs of shapes on ``model`` (resolved once per model; the task's rows
        are these pairs)."""
        if self._bound is None or self._bound[0] is not model:
            geoms: list[tuple[int, int]] = []
            for first, second in self.pair_selections:
                geoms += geom_pairs(
                    model,
                    select_geoms(model, first),
                    select_geoms(model, second),
                    self.exclude_adjacent,
                )
            unique = sorted(set(geoms))
            if not unique:
                raise TaskDefinitionError(
                    f"{self.label}: the pairs {self.pair_selections} leave no pair of "
                    "shapes that a joint can bring together"
                )
            self._bound = (model, ShapePairs(model, unique))
            self._dim = len(unique)
        return self._bound[1]

    def _shapes(self) -> tuple[mujoco.MjModel, ShapePairs]:
        if self._bound is None:
            raise TaskDefinitionError(f"{self.label}: not checked against a robot yet")
        return self._bound

    def check(self, robot: Robot) -> None:
        """Resolve the pairs on the robot (raises ``ChesterError`` for unknown names or
        selections without shapes)."""
        self.bind(robot.mj_model)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The dofs that move some pair's shapes relative to each other."""
        model = robot.mj_model
        shapes = self.bind(model)
        dofs: set[int] = set()
        for a, b in shapes.pairs:
            dofs.update(moving_dofs(model, int(model.geom_bodyid[a]), int(model.geom_bodyid[b])))
        return np.array(sorted(dofs), dtype=int)

    # -- what a step sees ------------------------------------------------------------

    def distances(
        self, model: mujoco.MjModel, data: mujoco.MjData, cap: float | None = None
    ) -> np.ndarray:
        """Every pair's distance (m) at ``data``'s kinematics, those at least ``cap``
        (default: the detection distance) apart given as ``cap``."""
        return self.bind(model).distances(data, self.detection_distance if cap is None else cap)

    def evaluate_rows(
        self, model: mujoco.MjModel, data: mujoco.MjData
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pairs within the detection distance at ``data``'s kinematics: their
        indices (rows), distances and distance Jacobians ``(k, nv)``."""
        return self.bind(model).rows(data, self.detection_distance)

    def inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        r"""As a hard constraint: :math:`-J_d\,\Delta q \le \Delta t\,\lambda\,(d - d_{min})`
        for the pairs within the detection distance (``None`` when there are none)."""
        near, d, jac = self.evaluate_rows(configuration.model, configuration.data)
        # The pairs of the rows returned, for the step's record (a copy: the pairs'
        # scratch arrays are reused at the next step).
        self.step_rows = near.copy()
        if near.size == 0:
            return None
        return -jac, dt * self.gain * (d - self.min_distance)

    def step_row_labels(self, rows: np.ndarray) -> list[str]:
        """The names (``"a|b"``) of the pairs of a step's rows (:attr:`step_rows`)."""
        return [self.row_label(int(i)) for i in rows]

    def __repr__(self) -> str:
        return (
            f"CollisionAvoidance({self.pair_selections}, min_distance={self.min_distance}, "
            f"detection_distance={self.detection_distance}, gain={self.gain}, "
            f"name={self.name!r})"
        )


def _pair_selections(pairs: object) -> list[tuple[Selector, Selector]]:
    """The pairs as a list of ``(first, second)`` selections (one pair may stand
    alone); anything else is refused with the forms that are taken."""

    def selection(s: object) -> bool:
        return isinstance(s, str) or (
            isinstance(s, Sequence) and bool(s) and all(isinstance(x, str) for x in s)
        )

    if isinstance(pairs, tuple) and len(pairs) == 2 and all(selection(s) for s in pairs):
        return [(pairs[0], pairs[1])]  # type: ignore[list-item]
    ok = (
        isinstance(pairs, Sequence)
        and not isinstance(pairs, str)
        and bool(pairs)
        and all(
            isinstance(p, Sequence)
            and not isinstance(p, str)
            and len(p) == 2
            and all(selection(s) for s in p)
            for p in pairs
        )
    )
    if not ok:
        raise InvalidInputError(
            "CollisionAvoidance: pairs must be (first, second) selections of shapes, or "
            "a list of them; a selection is a geom or body name, 'prefix*', '*', or a "
            f"list of those; got {pairs!r}"
        )
    checked = cast("Sequence[Sequence[Selector]]", pairs)
    return [(p[0], p[1]) for p in checked]


class CollisionRows(TaskRows[CollisionAvoidance]):
    """Every collision avoidance task of a stack: a row per pair of shapes, the
    distance's Jacobian on the pairs within detection and nothing on the others (an
    infinite distance, which leaves the row without a bound this step)."""

    needs_com: ClassVar[bool] = True  # mj_jac reads the bodies' com-based quantities

    def __init__(
        self,
        tasks: Sequence[CollisionAvoidance],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._rows = [slice(s, s + t.bind(model).pairs.shape[0]) for t, s in zip(tasks, starts)]

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The tasks' rows (see :class:`TaskRows`): :math:`c J_d`, :math:`e = d`."""
        model, data = configuration.model, configuration.data
        for task, rows in zip(self.tasks, self._rows):
            E[rows] = np.inf
            r[rows] = 0.0
            near, d, jac = task.evaluate_rows(model, data)
            if near.size:
                at = rows.start + near
                A[at] = jac * task.cost[0] if weighted else jac
                E[at] = d


CollisionAvoidance.rows_type = CollisionRows
