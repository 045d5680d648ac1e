"""A loaded scenario: its robot, tasks, constraints and motion, ready to run.

:class:`Scenario` holds what :func:`~chester_qp.load_scenario` read from a file. It
builds controllers for it (:meth:`Scenario.build_controller`), gives the prescribed
joints' values and the point tasks' targets of every step, and runs it
(:meth:`Scenario.run`), returning everything the run recorded as a
:class:`~chester_qp.Rollout`.

Runs and threads
----------------
Each :meth:`Scenario.run` works on a :meth:`Scenario.copy`, with task objects of its
own: one scenario may run in several threads at once, each run giving what it gives
alone. :meth:`Scenario.build_controller`, :meth:`Scenario.task` and
:meth:`Scenario.set_targets` concern the scenario's own task objects, for a script
that steps a controller by hand; such a script in several threads gives each thread
its own :meth:`Scenario.copy`.

A run's length is checked before it starts (:meth:`Scenario.steps`): at most
:data:`MAX_STEPS` steps, and a record that fits in the machine's physical memory.
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...constraints import CollisionAvoidance, Coupling, JointLimits, JointLock, Prescribed
from ...control.controller import Controller
from ...errors import ScenarioError, UnknownNameError
from ...kernels import rows_squares_finite
from ...model.robot import Robot
from ...tasks import Task
from ...tasks.point import PointTargets
from ..clearance import Clearance
from ..rollout import Rollout
from .recorder import Recorder, bytes_per_step
from .step_inputs import AheadMotion, fused_setter
from .task_specs import PointSpec, PostureSpec, TaskSpec
from .trajectories import JointMotion
from .travel import Travel

__all__ = ["MAX_STEPS", "Scenario", "physical_memory"]

#: The most steps one run may have (10⁸: 11½ days of a 100 Hz scenario, about 47 GB
#: of record for the skate). A longer run is refused before it starts, as is one
#: whose record would not fit in the machine's memory.
MAX_STEPS = 100_000_000


def physical_memory() -> int | None:
    """The machine's physical memory in bytes, or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # not POSIX, or the name is unknown
        return None


def _size(size: float) -> str:
    """A size in bytes as a few digits of KiB, MiB or GiB."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size / 2**10:.3g} KiB"


@dataclass
class Scenario:
    """A loaded scenario; build it with :func:`~chester_qp.load_scenario`.

    Attributes
    ----------
    name, description, path
        What it is and where it came from.
    robot
        The robot it runs on.
    dt, duration
        Control step and default run length (s).
    q_start
        Start configuration.
    controller_settings
        Keyword arguments of :class:`~chester_qp.Controller` (mode, solver, damping…),
        as the file gives them.
    joint_limits
        Whether controllers keep the joint limits (:class:`~chester_qp.JointLimits`).
    locked, couplings
        The locked joints and the couplings.
    motions
        ``{joint: motion}`` of the joints the scenario moves by a function of time.
    travel
        The translation along the heading, or None.
    task_specs
        The tasks with their levels and goals, in the file's order.
    summary_settings
        What the summary of a run groups and checks (the ``[summary]`` table).
    render
        The video's settings (the ``[render]`` table).
    clearance_checker
        What measures the legs' clearance after a run (as ``[summary]`` names the
        legs and the board), or None.
    overrides
        The ``{dotted key: value}`` the file's values were replaced by when it was
        loaded (:func:`~chester_qp.load_scenario`); empty for the file as written.
    collision_avoidance
        Collision avoidance kept as hard constraints
        (``[[constraints.collision_avoidance]]``).
    """

    name: str
    description: str
    path: Path
    robot: Robot
    dt: float
    duration: float
    q_start: np.ndarray
    controller_settings: dict[str, Any]
    joint_limits: bool
    locked: list[str]
    couplings: list[Coupling]
    motions: dict[str, JointMotion]
    travel: Travel | None
    task_specs: list[TaskSpec]
    summary_settings: dict[str, Any] = field(default_factory=dict)
    render: dict[str, Any] = field(default_factory=dict)
    clearance_checker: Clearance | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    collision_avoidance: list[CollisionAvoidance] = field(default_factory=list)

    # -- building --------------------------------------------------------------------

    @property
    def prescribed_joints(self) -> list[str]:
        """Joints the scenario moves itself (time functions first, then the travel)."""
        names = list(self.motions)
        if self.travel is not None:
            for j in self.travel.joints:
                name = self.robot.joint_names[j]
                if name not in names:
                    names.append(name)
        return names

    @property
    def task_names(self) -> list[str]:
        """Names of the scenario's tasks, in file order."""
        return [spec.name for spec in self.task_specs]

    def task(self, name: str) -> Task | CollisionAvoidance:
        """The task object called ``name``: the one :meth:`build_controller`'s
        controllers hold and :meth:`set_targets` moves (:meth:`run` works on copies
        of its own)."""
        for spec in self.task_specs:
            if spec.name == name:
                return spec.task
        raise UnknownNameError(f"{self.name} task", name, self.task_names, show_all=True)

    def copy(self) -> Scenario:
        """This scenario with task objects of its own.

        Everything else (the robot, goals, motions, constraints) is shared: none of it
        changes while a controller runs. The tasks are copied as they are now (gains
        changed through :meth:`task` included). A script stepping controllers by hand
        in several threads gives each thread its own copy, whose
        :meth:`build_controller`, :meth:`set_targets` and :meth:`task` then concern
        its own tasks only.
        """
        # The MuJoCo model is shared, not copied: the tasks' caches refer to it.
        model = self.robot.mj_model
        memo: dict[int, Any] = {id(self.robot): self.robot, id(model): model}
        return replace(
            self,
            task_specs=[spec.copy(memo) for spec in self.task_specs],
            # Collision avoidance keeps scratch arrays of its own step.
            collision_avoidance=copy.deepcopy(self.collision_avoidance, memo),
        )

    def steps(self, duration: float | None = None) -> int:
        """The number of steps of a run of ``duration`` seconds (default: the file's).

        Raises
        ------
        ScenarioError
            ``duration`` not a finite number > 0, more than :data:`MAX_STEPS` steps,
            or a record larger than the machine's physical memory (the message says
            how much it would need and how much there is).
        """
        duration = self.duration if duration is None else duration
        if isinstance(duration, (bool, str, bytes)):
            raise ScenarioError(f"duration must be a number of seconds, got {duration!r}")
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise ScenarioError(f"duration must be a number of seconds, got {duration!r}") from None
        if not np.isfinite(duration) or duration <= 0:
            raise ScenarioError(f"duration must be a finite number of seconds > 0, got {duration}")
        count = duration / self.dt
        need = bytes_per_step(self) * count
        have = physical_memory()
        memory = f"its record would need {_size(need)} of memory"
        memory += "" if have is None else f" (this machine has {_size(have)})"
        if not count <= MAX_STEPS:
            raise ScenarioError(
                f"scenario {self.name!r}: a run of {duration:g} s at dt = {self.dt:g} s is "
                f"{count:.3g} steps, more than the {MAX_STEPS:,} a run may have; {memory}"
            )
        if have is not None and need > have:
            raise ScenarioError(
                f"scenario {self.name!r}: a run of {duration:g} s at dt = {self.dt:g} s "
                f"({count:,.0f} steps) cannot fit: {memory}"
            )
        return max(1, round(count))

    def build_controller(self, **overrides: Any) -> tuple[Controller, Prescribed | None]:
        """A controller for this scenario and its :class:`~chester_qp.Prescribed`
        constraint.

        The controller holds the scenario's own task objects (:meth:`task`), whose
        targets :meth:`set_targets` sets: a script steps it by hand with
        :meth:`prescribed_values` and :meth:`set_targets`. Controllers built from one
        scenario share those tasks; :meth:`copy` gives tasks of their own.

        Parameters
        ----------
        overrides
            Replace entries of :attr:`controller_settings` (``mode``, ``solver``,
            ``damping``, …); None leaves the file's.

        Returns
        -------
        tuple
            The controller, and the constraint whose values
            :meth:`prescribed_values` gives (None when nothing is prescribed).
        """
        settings = {**self.controller_settings}
        settings.update({k: v for k, v in overrides.items() if v is not None})
        levels: list[list] = [[] for _ in range(1 + max(s.level for s in self.task_specs))]
        for spec in self.task_specs:
            levels[spec.level].append(spec.task)
        constraints: list[object] = []
        if self.joint_limits:
            constraints.append(JointLimits())
        if self.locked:
            constraints.append(JointLock(self.locked))
        prescribed = Prescribed(self.prescribed_joints) if self.prescribed_joints else None
        if prescribed is not None:
            constraints.append(prescribed)
        constraints.extend(self.couplings)
        constraints.extend(self.collision_avoidance)
        return Controller(self.robot, levels, constraints, **settings), prescribed

    # -- the motion ------------------------------------------------------------------

    def prescribed_values(self, t: float, q_previous: np.ndarray) -> np.ndarray:
        """Values of :attr:`prescribed_joints` at the end of the step that ends at ``t``."""
        values = {name: motion(t)[0] for name, motion in self.motions.items()}
        if self.travel is not None:
            self.travel.move(values, q_previous, self.dt, self.robot.joint_names)
        return np.array([values[name] for name in self.prescribed_joints])

    def set_targets(self, t_previous: float, t: float) -> None:
        """Point goals for the step from ``t_previous`` to ``t``: the goal's position at
        ``t_previous`` (where the configuration is) and its velocity at ``t``."""
        for spec in self.task_specs:
            spec.set_target(t_previous, t)

    def goal(self, name: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of a point task's goal at ``t``."""
        for spec in self.task_specs:
            if spec.name == name:
                return spec.goal_at(t)
        points = [spec.name for spec in self.task_specs if spec.kind == "point"]
        raise UnknownNameError(f"{self.name} point task", name, points, show_all=True)

    # -- running ---------------------------------------------------------------------

    def run(
        self,
        duration: float | None = None,
        mode: str | None = None,
        solver: str | None = None,
        progress: Callable[[int, int], None] | None = None,
        clearance: bool = True,
        **overrides: Any,
    ) -> Rollout:
        """Run the scenario and record every step.

        Parameters
        ----------
        duration
            Seconds to run (default: the file's ``duration``).
        mode, solver
            Controller mode (``"hqp"``, ``"weighted"``, ``"dls"``) and QP backend;
            default: the file's.
        progress
            Called as ``progress(step, total)`` after every step.
        clearance
            Measure the distances between legs and to the board (MuJoCo distance
            queries every ``clearance_every`` steps), if the scenario names them.
        overrides
            Further :class:`~chester_qp.Controller` settings.

        Returns
        -------
        Rollout
            Every step's configuration, errors, residuals and timings.

        Raises
        ------
        ScenarioError
            A duration that is not a number > 0 or too long (see :meth:`steps`).

        Notes
        -----
        A run works on a :meth:`copy` of the scenario's tasks: runs of one scenario
        in several threads at once do not disturb each other (each gives what it
        gives alone, bit for bit), nor a controller stepped by hand from
        :meth:`build_controller`.
        """
        steps = self.steps(duration)
        scenario = self.copy()
        controller, prescribed = scenario.build_controller(mode=mode, solver=solver, **overrides)
        # Every step's time, k·dt (k = 0 … steps): the goals and motions are computed
        # over it at once, before the loop (the same numbers as at each step).
        times = np.arange(steps + 1) * self.dt
        tables, targets, goals = _target_setters(scenario, times)
        recorder = Recorder(scenario, controller, steps, goals)
        set_motion = None if prescribed is None else _motion_setter(scenario, times, prescribed)
        set_inputs = _input_setter(set_motion, tables, steps)
        record, step, clock, dt = recorder.record, controller.step, time.perf_counter, self.dt
        q = self.q_start.copy()
        for k in range(1, steps + 1):
            t = k * dt
            if set_inputs is not None:
                set_inputs(k, q)
            for set_target in targets:
                set_target(k)
            start = clock()
            q_next, info = step(q, dt)
            elapsed = clock() - start
            record(k - 1, t, q, q_next, info, elapsed)
            q = q_next
            if progress is not None:
                progress(k, steps)
        rollout = recorder.finish(clearance)
        controller.release()  # its data to this thread's next run
        return rollout


def _motion_setter(
    scenario: Scenario, times: np.ndarray, prescribed: Prescribed
) -> Callable[[int, np.ndarray], None]:
    """What gives ``prescribed`` :meth:`Scenario.prescribed_values` at step ``k`` (the
    time ``times[k]``): ``set_motion(k, q_previous)``. The motions' values over
    ``times`` are computed at once, the travel's step by step (it moves on from the
    configuration).

    Where every value is known ahead but the travel's sum with the configuration
    (motions and a heading of prescribed joints only), the tables are checked once,
    here, and each step's values are written into the constraint's own array
    (:meth:`~chester_qp.Prescribed.values_in_place`): the same numbers as
    :meth:`~chester_qp.Prescribed.set_values` of each step's, without a new array and
    its check per step. Otherwise each step's values are set and checked as given.
    """
    order = scenario.prescribed_joints
    count = len(scenario.motions)
    table = np.empty((len(times), count))
    for j, motion in enumerate(scenario.motions.values()):
        table[:, j] = motion.over(times)[0]
    travel, dt = scenario.travel, scenario.dt
    set_values = prescribed.set_values
    checked = _squares_finite(table)
    if travel is None:
        if not checked:
            return lambda k, q_previous: set_values(table[k])
        set_values(table[0])
        row = prescribed.values_in_place()

        def motion_only(k: int, q_previous: np.ndarray) -> None:
            row[:] = table[k]

        return motion_only
    # Where the travel's heading joints are among the motions (else in q).
    position = {name: j for j, name in enumerate(scenario.motions)}
    names = scenario.robot.joint_names
    yaw_at = position.get(names[travel.yaw], -1)
    pitch_at = position.get(names[travel.pitch], -1)
    if yaw_at >= 0 and pitch_at >= 0:
        # The heading turns with prescribed joints only: known for every step ahead,
        # and so is the travel's displacement of each step, speed·dt·d(t_k) (the same
        # products as Travel.translation's). What is left per step is the sum with
        # the configuration, written into the constraint's array with the motions'.
        moved = np.array(travel.joints)
        steps_ahead = (travel.speed * dt) * travel.directions(table[:, yaw_at], table[:, pitch_at])
        if checked and _squares_finite(steps_ahead):
            wrap = None
            if travel.wrap is not None:  # where the wrapped joint lies among the values
                joint, at, to = travel.wrap
                wrap = (count + travel.joints.index(joint), at, to)
            return _ahead(prescribed, table, moved, steps_ahead, wrap, len(order))

    def values(k: int, q_previous: np.ndarray) -> None:
        out = np.empty(len(order))
        row = table[k]
        out[:count] = row
        yaw = row[yaw_at] if yaw_at >= 0 else q_previous[travel.yaw]
        pitch = row[pitch_at] if pitch_at >= 0 else q_previous[travel.pitch]
        out[count:] = travel.translation(yaw, pitch, q_previous, dt)
        set_values(out)

    return values


def _squares_finite(table: np.ndarray) -> bool:
    """Whether every row passes the check :meth:`~chester_qp.Prescribed.set_values`
    makes of each step's values (:func:`~chester_qp.kernels.squares_finite`), made
    once for the whole table."""
    return bool(rows_squares_finite(np.ascontiguousarray(table, dtype=float)))


def _ahead(
    prescribed: Prescribed,
    table: np.ndarray,
    moved: np.ndarray,
    steps_ahead: np.ndarray,
    wrap: tuple[int, float, float] | None,
    size: int,
) -> AheadMotion:
    """``set_motion(k, q_previous)`` writing step ``k``'s values into ``prescribed``'s
    own array (both tables finite, checked by the caller, and ``q_previous`` a
    controller's, finite). ``size``: how many values."""
    prescribed.set_values(np.zeros(size))
    wrap_at, at, to = (-1, 0.0, 0.0) if wrap is None else wrap
    # Each step's values in one row: the motions', then the travel's displacements.
    ahead = np.ascontiguousarray(np.concatenate([table, steps_ahead], axis=1))
    return AheadMotion(prescribed.values_in_place(), ahead, moved, wrap_at, at, to)


def _target_setters(
    scenario: Scenario, times: np.ndarray
) -> tuple[list[PointTargets], list[Callable[[int], None]], dict[str, np.ndarray]]:
    """What :meth:`Scenario.set_targets` does at step ``k`` (from ``times[k - 1]`` to
    ``times[k]``), and the goals' positions over ``times`` by point task.

    Returns
    -------
    tuple
        ``tables``: every point task with a goal, its goal computed over ``times`` at
        once (set at step ``k`` from its position at ``times[k - 1]`` and velocity at
        ``times[k]``, as :meth:`PointSpec.set_target`: see :func:`_input_setter`);
        ``setters``, each called as ``setter(k)``, one per other task that moves (its
        own ``set_target``); and the goals' positions.
    """
    setters: list[Callable[[int], None]] = []
    goals: dict[str, np.ndarray] = {}
    tables: list[PointTargets] = []
    for spec in scenario.task_specs:
        if isinstance(spec, PointSpec) and spec.goal is not None:
            positions, velocities = spec.goal.over(times)
            goals[spec.name] = positions
            tables.append(spec.task.targets_over(positions, velocities))
        elif not isinstance(spec, PostureSpec):
            setters.append(_spec_setter(spec, times))
    return tables, setters, goals


def _input_setter(
    set_motion: Callable[[int, np.ndarray], None] | None,
    tables: list[PointTargets],
    steps: int,
) -> Callable[[int, np.ndarray], None] | None:
    """``set_inputs(k, q_previous)``: step ``k``'s prescribed values
    (``set_motion``) and point targets (``tables``: sample ``k − 1``'s positions and
    sample ``k``'s velocities), or None for neither. Where the motion is known ahead
    (:class:`~.step_inputs.AheadMotion`), both are one compiled call
    (:func:`~.step_inputs.fused_setter`)."""
    if not tables:
        return set_motion
    if isinstance(set_motion, AheadMotion):
        fused = fused_setter(set_motion, tables, steps)
        if fused is not None:
            return fused
    # The run's own tables and tasks: their targets are written in place at each step.
    points = PointTargets.in_place(tables)
    if set_motion is None:
        return lambda k, q_previous: points(k - 1, k)
    motion = set_motion

    def set_inputs(k: int, q_previous: np.ndarray) -> None:
        motion(k, q_previous)
        points(k - 1, k)

    return set_inputs


def _spec_setter(spec: TaskSpec, times: np.ndarray) -> Callable[[int], None]:
    """``spec.set_target`` for step ``k``, from ``times[k - 1]`` to ``times[k]``."""

    def set_target(k: int) -> None:
        spec.set_target(float(times[k - 1]), float(times[k]))

    return set_target
