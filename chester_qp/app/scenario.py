"""Scenarios: a whole task stack, its constraints and its motion, from a TOML file.

A scenario file (``tasks/*.toml``) holds every number of a run: the model, the time
step, the start configuration, the controller's settings, the locks and couplings,
the prescribed joint motions, the point and posture tasks with their goals and gains,
and what the run reports. :func:`load_scenario` validates it, naming the file, the
key and the valid choices of anything wrong; :meth:`Scenario.run` runs it.
"""

from __future__ import annotations

import difflib
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..constraints import Coupling, JointLimits, JointLock, Prescribed
from ..control.controller import MODES, Controller
from ..errors import ChesterError, ScenarioError
from ..model.resources import tasks_dir
from ..model.robot import Chester, Robot
from ..tasks import PointTask, PostureTask
from .rollout import Rollout
from .trajectories import (
    JOINT_MOTIONS,
    POINT_GOALS,
    Constant,
    Ellipse,
    Hold,
    JointMotion,
    PointGoal,
    Ramp,
    Relative,
    Rotation,
    Sine,
    SineSquared,
)

__all__ = ["Scenario", "list_scenarios", "load_scenario"]

# The robots a scenario's [scenario] model may name.
_MODELS = {"chester": Chester}


# How a message names the TOML type it wanted.
_KIND_NAMES = {
    float: "a number",
    int: "a whole number",
    str: "a string",
    list: "a list",
    dict: "a table",
    bool: "true or false",
}


class _Table:
    """One table of the file: typed look-ups that name the file and key on error."""

    def __init__(self, data: Mapping[str, Any], where: str, file: str) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{file}: [{where}] must be a table, got {data!r}")
        self.data, self.where, self.file = data, where, file

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.file}: [{self.where}] {key}: {message}")

    def allow(self, *keys: str) -> None:
        """Refuse any key not in ``keys``."""
        for key in self.data:
            if key not in keys:
                raise self.error(key, f"unknown key; valid keys: {', '.join(sorted(keys))}")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise self.error(key, "is required")
            return default
        value = self.data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(_KIND_NAMES.get(k, k.__name__) for k in kinds)
            raise self.error(key, f"must be {names}, got {value!r}")
        return value

    def number(
        self, key: str, default: Any = ..., minimum: float | None = None, positive: bool = False
    ) -> float:
        value = self.get(key, float, default)
        if value is None:
            return value
        if not np.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum:g}, got {value!r}")
        return value

    def vector(self, key: str, size: int = 3, default: Any = ...) -> np.ndarray:
        value = self.get(key, list, default)
        if value is None:
            return value
        if len(value) != size or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            raise self.error(key, f"must be a list of {size} numbers, got {value!r}")
        array = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(array)):
            raise self.error(key, f"must be finite, got {value!r}")
        return array

    def table(self, key: str, default: Any = ...) -> _Table:
        value = self.get(key, dict, default)
        where = key if self.where == "top level" else f"{self.where}.{key}"
        return _Table(value if value is not None else {}, where, self.file)

    def choice(self, key: str, choices: tuple[str, ...] | list[str], default: Any = ...) -> str:
        value = self.get(key, str, default)
        if value not in choices:
            raise self.error(key, f"unknown value {value!r}; valid choices: {', '.join(choices)}")
        return value


@dataclass
class _TaskSpec:
    name: str
    level: int
    task: PointTask | PostureTask
    goal: PointGoal | None = None


@dataclass
class _Travel:
    speed: float
    joints: tuple[int, int, int]
    yaw: int
    pitch: int
    wrap: tuple[int, float, float] | None


@dataclass
class Scenario:
    """A loaded scenario; build it with :func:`load_scenario`.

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
        Keyword arguments of :class:`~chester_qp.Controller` (mode, solver, damping…).
    report, render
        Settings of the summary and of the video.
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
    travel: _Travel | None
    task_specs: list[_TaskSpec]
    report: dict[str, Any] = field(default_factory=dict)
    render: dict[str, Any] = field(default_factory=dict)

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

    def task(self, name: str) -> PointTask | PostureTask:
        """The task object called ``name`` (shared by every controller built)."""
        for spec in self.task_specs:
            if spec.name == name:
                return spec.task
        raise ChesterError(f"scenario {self.name!r} has no task {name!r}: {self.task_names}")

    def build_controller(self, **overrides: Any) -> tuple[Controller, Prescribed | None]:
        """A controller for this scenario and its :class:`Prescribed` constraint.

        ``overrides`` replace entries of :attr:`controller_settings` (``mode``,
        ``solver``, ``damping``, …).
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
        return Controller(self.robot, levels, constraints, **settings), prescribed

    def prescribed_values(self, t: float, q_previous: np.ndarray) -> np.ndarray:
        """Values of :attr:`prescribed_joints` at the end of the step that ends at ``t``."""
        values = {name: motion(t)[0] for name, motion in self.motions.items()}
        if self.travel is not None:
            travel = self.travel
            names = self.robot.joint_names
            yaw = values.get(names[travel.yaw], q_previous[travel.yaw])
            pitch = values.get(names[travel.pitch], q_previous[travel.pitch])
            # d = Rz(yaw) Ry(pitch) [1, 0, 0]
            direction = (
                np.cos(yaw) * np.cos(pitch),
                np.sin(yaw) * np.cos(pitch),
                -np.sin(pitch),
            )
            for j, d in zip(travel.joints, direction):
                values[names[j]] = q_previous[j] + travel.speed * self.dt * d
            if travel.wrap is not None:
                j, at, to = travel.wrap
                if values[names[j]] >= at:
                    values[names[j]] = to
        return np.array([values[name] for name in self.prescribed_joints])

    def set_targets(self, t_previous: float, t: float) -> None:
        """Point goals for the step from ``t_previous`` to ``t``: the goal's position at
        ``t_previous`` (where the configuration is) and its velocity at ``t``."""
        for spec in self.task_specs:
            if spec.goal is not None:
                position, _ = spec.goal(t_previous)
                _, velocity = spec.goal(t)
                spec.task.set_target(position, velocity)

    def goal(self, name: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Full ``(3,)`` position and velocity of a point task's goal at ``t``."""
        for spec in self.task_specs:
            if spec.name == name and spec.goal is not None:
                return spec.goal(t)
        raise ChesterError(f"scenario {self.name!r} has no point task {name!r}")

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
            queries every ``clearance_every`` steps).
        overrides
            Further :class:`~chester_qp.Controller` settings.
        """
        duration = self.duration if duration is None else float(duration)
        if not np.isfinite(duration) or duration <= 0:
            raise ScenarioError(f"duration must be a finite number of seconds > 0, got {duration}")
        controller, prescribed = self.build_controller(mode=mode, solver=solver, **overrides)
        steps = max(1, round(duration / self.dt))
        recorder = _Recorder(self, controller, steps)
        q = self.q_start.copy()
        for k in range(1, steps + 1):
            t_prev, t = (k - 1) * self.dt, k * self.dt
            if prescribed is not None:
                prescribed.set_values(self.prescribed_values(t, q))
            self.set_targets(t_prev, t)
            start = time.perf_counter()
            q_next, info = controller.step(q, self.dt)
            elapsed = time.perf_counter() - start
            recorder.record(k - 1, t, q, q_next, info, elapsed)
            q = q_next
            if progress is not None:
                progress(k, steps)
        return recorder.finish(clearance)


class _Recorder:
    """Fills a :class:`Rollout` step by step."""

    def __init__(self, scenario: Scenario, controller: Controller, steps: int) -> None:
        import mink

        self.scenario, self.controller, self.steps = scenario, controller, steps
        robot = scenario.robot
        n = robot.nq
        self.t = np.zeros(steps)
        self.q = np.zeros((steps, n))
        self.qdot = np.zeros((steps, n))
        self.step_time = np.zeros(steps)
        self.coupling_error = np.zeros(steps)
        self.limit_excess = np.zeros(steps)
        self.infeasible = np.zeros(steps, dtype=bool)
        names = scenario.task_names
        self.task_error = {n_: np.zeros(steps) for n_ in names}
        self.task_residual = {n_: np.zeros(steps) for n_ in names}
        self.out_of_reach = {n_: np.zeros(steps, dtype=bool) for n_ in names}
        self.points = [s for s in scenario.task_specs if isinstance(s.task, PointTask)]
        self.condition = {s.name: np.zeros(steps) for s in self.points}
        self.configuration = mink.Configuration(robot.mj_model)

    def record(self, i: int, t: float, q: np.ndarray, q_next: np.ndarray, info, elapsed: float):
        scenario, robot = self.scenario, self.scenario.robot
        self.t[i] = t
        self.q[i] = q_next
        self.qdot[i] = (q_next - q) / scenario.dt
        self.step_time[i] = elapsed
        if scenario.couplings:
            self.coupling_error[i] = float(np.max(np.abs(self.controller.coupling_errors(q_next))))
        self.limit_excess[i] = float(
            max(np.max(robot.lower - q_next), np.max(q_next - robot.upper), 0.0)
        )
        self.infeasible[i] = info.infeasible is not None
        self.configuration.update(q_next)
        for spec in scenario.task_specs:
            task = spec.task
            if spec.goal is not None:
                goal, _ = spec.goal(t)
                error = (task.position(self.configuration) - goal)[task._rows]
            else:
                error = q_next[task.dofs(robot.mj_model)] - task.target
            self.task_error[spec.name][i] = float(np.linalg.norm(error))
            residual = info.task_residuals.get(spec.name, 0.0)
            self.task_residual[spec.name][i] = residual
            self.out_of_reach[spec.name][i] = spec.name in info.out_of_reach
        for spec in self.points:
            self.condition[spec.name][i] = info.condition.get(spec.name, np.nan)

    def finish(self, clearance: bool) -> Rollout:
        scenario = self.scenario
        rollout = Rollout(
            scenario=scenario.name,
            mode=self.controller.mode,
            solver=self.controller.solver if self.controller.mode != "dls" else "dls",
            dt=scenario.dt,
            joint_names=list(scenario.robot.joint_names),
            t=self.t,
            q=self.q,
            qdot=self.qdot,
            task_error=self.task_error,
            task_residual=self.task_residual,
            out_of_reach=self.out_of_reach,
            condition=self.condition,
            step_time=self.step_time,
            coupling_error=self.coupling_error,
            limit_excess=self.limit_excess,
            infeasible=self.infeasible,
            report=dict(scenario.report),
        )
        if clearance:
            from .clearance import Clearance

            every = int(scenario.report.get("clearance_every", 5))
            steps = np.arange(0, self.steps, max(1, every))
            checker = Clearance(scenario.robot)
            rollout.clearance_steps = steps
            rollout.clearance = checker.over(self.q[steps])
        return rollout


# ---- reading a file ----------------------------------------------------------------


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``tasks/``."""
    return sorted(p.stem for p in tasks_dir().glob("*.toml"))


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {str(path)!r} does not exist")
        return path
    candidate = tasks_dir() / f"{name_or_path}.toml"
    if not candidate.is_file():
        raise ScenarioError(
            f"unknown scenario {str(name_or_path)!r}; shipped scenarios: "
            f"{', '.join(list_scenarios())} (or give a path to a .toml file)"
        )
    return candidate


def load_scenario(name_or_path: str | Path, robot: Robot | None = None) -> Scenario:
    """Read and validate a scenario.

    Parameters
    ----------
    name_or_path
        A name in ``tasks/`` (``"skate"``) or the path of a ``.toml`` file.
    robot
        The robot to run on; by default the file's model is loaded.

    Raises
    ------
    ScenarioError
        Malformed TOML (with its line), an unknown key, frame, joint, axis string,
        trajectory kind, or a negative gain: the message names the file and the key.
    """
    path = _resolve(name_or_path)
    file = path.name
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        message = str(error)
        if "end of document" in message:  # a truncated file: name its last line
            message += f" (line {text.count(chr(10)) + 1}, the last: the file ends too early)"
        raise ScenarioError(f"{file}: not valid TOML: {message}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"{file}: cannot be read: {error}") from None
    top = _Table(raw, "top level", file)
    top.allow(
        "scenario", "start", "controller", "constraints", "prescribed", "travel", "tasks",
        "report", "render",
    )  # fmt: skip
    head = top.table("scenario")
    head.allow("name", "description", "model", "dt", "duration")
    render = top.table("render", {})
    render.allow("floor_height", "floor", "fps", "width", "height", "camera")
    render.choice("floor", ["fixed", "follow"], "fixed")
    model = head.choice("model", list(_MODELS), "chester")
    if robot is None:
        robot = _MODELS[model](floor_height=render.number("floor_height", 0.0))
    joints = robot.joint_names
    frames = robot.frame_names

    def joint_name(table: _Table, key: str, value: object) -> str:
        return _known(table, key, value, "joint", joints)

    def frame_name(table: _Table, key: str, value: object) -> str:
        return _known(table, key, value, "frame", frames)

    dt = head.number("dt", positive=True)
    duration = head.number("duration", 10.0, positive=True)

    # Start configuration.
    start = top.table("start", {})
    q_start = robot.q_neutral()
    for key in start.data:
        joint_name(start, key, key)
        q_start[robot.joint_index(key)] = start.number(key)
    outside = [
        f"{j} = {q_start[i]:g} not in [{robot.lower[i]:g}, {robot.upper[i]:g}]"
        for i, j in enumerate(joints)
        if not robot.lower[i] <= q_start[i] <= robot.upper[i]
    ]

    # Controller settings.
    ctrl = top.table("controller", {})
    ctrl.allow(
        "mode", "solver", "damping", "level_weights", "dls_damping", "joint_limits",
        "reach_tolerance", "singular_threshold", "on_infeasible", "fallback_solvers",
        "clip_start",
    )  # fmt: skip
    settings: dict[str, Any] = {"mode": ctrl.choice("mode", list(MODES), "hqp")}
    if ctrl.has("solver"):
        settings["solver"] = ctrl.get("solver", str)
    for key in ("damping", "level_weights", "singular_threshold"):
        if ctrl.has(key):
            value = ctrl.get(key, (list, float))
            values = value if isinstance(value, list) else [value]
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                raise ctrl.error(key, f"must be a number or a list of numbers, got {value!r}")
            if any(not np.isfinite(v) or v < 0 for v in values):
                raise ctrl.error(key, f"must be finite and >= 0, got {value!r}")
            settings[key] = value
    for key in ("dls_damping", "reach_tolerance"):
        if ctrl.has(key):
            settings[key] = ctrl.number(key, minimum=0.0)
    if ctrl.has("on_infeasible"):
        settings["on_infeasible"] = ctrl.choice("on_infeasible", ["raise", "hold", "relax"])
    if ctrl.has("fallback_solvers"):
        settings["fallback_solvers"] = ctrl.get("fallback_solvers", list)
    joint_limits = ctrl.get("joint_limits", bool, True)
    if outside:
        if ctrl.get("clip_start", bool, False):
            q_start = np.clip(q_start, robot.lower, robot.upper)
        else:
            raise start.error(
                ", ".join(o.split(" ")[0] for o in outside),
                "the start configuration is outside the joint limits: "
                + "; ".join(outside)
                + " (set [controller] clip_start = true to clip it)",
            )

    # Constraints.
    cons = top.table("constraints", {})
    cons.allow("locked", "coupling")
    locked = [joint_name(cons, "locked", j) for j in cons.get("locked", list, [])]
    couplings = []
    for i, raw_coupling in enumerate(cons.get("coupling", list, [])):
        c = _Table(raw_coupling, f"constraints.coupling[{i}]", file)
        c.allow("name", "coefficients", "value")
        coefficients = c.table("coefficients")
        coeffs = {}
        for joint in coefficients.data:
            joint_name(coefficients, joint, joint)
            coeffs[joint] = coefficients.number(joint)
        couplings.append(
            Coupling(coeffs, c.number("value", 0.0), name=c.get("name", str, f"coupling_{i}"))
        )

    # Prescribed motions.
    motions: dict[str, JointMotion] = {}
    prescribed = top.table("prescribed", {})
    for joint in prescribed.data:
        joint_name(prescribed, joint, joint)
        motions[joint] = _joint_motion(prescribed.table(joint))

    travel = None
    if top.has("travel"):
        tr = top.table("travel")
        tr.allow("speed", "x", "y", "z", "yaw", "pitch", "wrap")
        idx = {k: robot.joint_index(joint_name(tr, k, tr.get(k, str))) for k in "xyz"}
        yaw = robot.joint_index(joint_name(tr, "yaw", tr.get("yaw", str)))
        pitch = robot.joint_index(joint_name(tr, "pitch", tr.get("pitch", str)))
        wrap = None
        if tr.has("wrap"):
            w = tr.table("wrap")
            w.allow("joint", "at", "to")
            wrap_joint = joint_name(w, "joint", w.get("joint", str))
            travelling = [tr.get(k, str) for k in "xyz"]
            if wrap_joint not in travelling:
                raise w.error("joint", f"{wrap_joint!r} is not moved by the travel: {travelling}")
            at, to = w.number("at"), w.number("to")
            if not to < at:
                raise w.error("to", f"must be below at ({at:g}) to jump back, got {to:g}")
            wrap = (robot.joint_index(wrap_joint), at, to)
        travel = _Travel(tr.number("speed"), (idx["x"], idx["y"], idx["z"]), yaw, pitch, wrap)
        for k in "xyz":
            if joints[idx[k]] in motions:
                raise tr.error(k, f"{joints[idx[k]]!r} is prescribed twice (also in [prescribed])")

    # Tasks.
    task_table = top.table("tasks")
    if not task_table.data:
        raise task_table.error("tasks", "a scenario needs at least one task")
    specs: list[_TaskSpec] = []
    goals_raw: dict[str, _Table] = {}
    for name in task_table.data:
        spec, goal = _task(task_table.table(name), name, joint_name, frame_name)
        specs.append(spec)
        if goal is not None:
            goals_raw[name] = goal
    levels = sorted({s.level for s in specs})
    if levels != list(range(len(levels))):
        raise task_table.error("level", f"levels must be 0, 1, … without gaps; got {levels}")
    q_zero = np.zeros(robot.nq)
    by_name = {s.name: s for s in specs}
    resolving: set[str] = set()

    def resolve_goal(name: str) -> PointGoal:
        spec = by_name[name]
        if spec.goal is not None:
            return spec.goal
        if name in resolving:
            raise goals_raw[name].error("to", f"goals refer to each other in a cycle at {name!r}")
        resolving.add(name)
        spec.goal = _point_goal(
            goals_raw[name], spec.task, robot, q_zero, q_start, motions, by_name, resolve_goal
        )
        return spec.goal

    for name in goals_raw:
        resolve_goal(name)

    report = top.table("report", {})
    report.allow(
        "left_toes", "right_toes", "elbow_joints", "elbow_after", "clearance_every", "windows"
    )
    for key in ("left_toes", "right_toes"):
        for task in report.get(key, list, []):
            if task not in by_name:
                raise report.error(key, f"unknown task {task!r}; tasks: {list(by_name)}")
    for joint in report.get("elbow_joints", list, []):
        joint_name(report, "elbow_joints", joint)
    report.number("elbow_after", 0.0, minimum=0.0)
    every = report.get("clearance_every", int, 5)
    if every < 1:
        raise report.error("clearance_every", f"must be a whole number >= 1, got {every}")
    for window in report.get("windows", list, []):
        if (
            not isinstance(window, list)
            or len(window) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in window)
            or not window[0] < window[1]
        ):
            raise report.error(
                "windows", f"each window is [start, stop] in s, start < stop; got {window!r}"
            )
    _check_render(render, frame_name)
    scenario = Scenario(
        name=head.get("name", str, path.stem),
        description=head.get("description", str, ""),
        path=path,
        robot=robot,
        dt=dt,
        duration=duration,
        q_start=q_start,
        controller_settings=settings,
        joint_limits=joint_limits,
        locked=locked,
        couplings=couplings,
        motions=motions,
        travel=travel,
        task_specs=specs,
        report=dict(report.data),
        render=dict(render.data),
    )
    try:  # what the controller itself checks: the solver, the per-level numbers, …
        scenario.build_controller()
    except ChesterError as error:
        raise ScenarioError(
            f"{file}: [controller], [constraints] and [tasks] do not make a controller: {error}"
        ) from None
    return scenario


def _check_render(render: _Table, frame_name: Callable[[_Table, str, object], str]) -> None:
    """The video's settings: sizes, rate and camera."""
    render.number("fps", 30.0, positive=True)
    for key in ("width", "height"):
        size = render.get(key, int, 640)
        if not 16 <= size <= 4096:
            raise render.error(key, f"must be a whole number of pixels in 16..4096, got {size}")
    if render.has("camera"):
        camera = render.table("camera")
        camera.allow("body", "distance", "azimuth", "elevation")
        if camera.has("body"):
            frame_name(camera, "body", camera.get("body", str))
        camera.number("distance", 1.0, positive=True)
        camera.number("azimuth", 0.0)
        camera.number("elevation", 0.0)


def _known(table: _Table, key: str, value: object, kind: str, names: list[str]) -> str:
    """``value`` if it is one of ``names``, else an error with the close matches."""
    if isinstance(value, str) and value in names:
        return value
    close = difflib.get_close_matches(str(value), names, n=3)
    hint = f"did you mean {' or '.join(map(repr, close))}?" if close else f"{kind}s: {names}"
    raise table.error(key, f"unknown {kind} {value!r}; {hint}")


def _angle(table: _Table, key: str, default: Any = ...) -> float:
    """A number given in SI units as ``key`` or in degrees as ``key_deg``."""
    if table.has(f"{key}_deg"):
        if table.has(key):
            raise table.error(key, f"give {key} or {key}_deg, not both")
        return float(np.deg2rad(table.number(f"{key}_deg")))
    return table.number(key, default)


def _joint_motion(table: _Table) -> JointMotion:
    kind = table.choice("kind", list(JOINT_MOTIONS))
    if kind == "constant":
        table.allow("kind", "value", "value_deg")
        return Constant(_angle(table, "value"))
    if kind == "sin":
        table.allow("kind", "amplitude", "amplitude_deg", "omega", "phase", "offset", "offset_deg")
        return Sine(
            _angle(table, "amplitude"),
            table.number("omega"),
            table.number("phase", 0.0),
            _angle(table, "offset", 0.0),
        )
    if kind == "sin2":
        table.allow("kind", "amplitude", "amplitude_deg", "omega", "offset", "offset_deg")
        return SineSquared(
            _angle(table, "amplitude"), table.number("omega"), _angle(table, "offset", 0.0)
        )
    table.allow("kind", "start", "rate", "min", "max")
    low = table.number("min") if table.has("min") else -np.inf
    high = table.number("max") if table.has("max") else np.inf
    if not low <= high:
        raise table.error("min", f"must not exceed max ({high:g}), got {low:g}")
    return Ramp(table.number("start"), table.number("rate"), low, high)


def _task(table: _Table, name: str, joint_name, frame_name) -> tuple[_TaskSpec, _Table | None]:
    kind = table.choice("type", ["point", "posture"])
    if kind == "point":
        table.allow("type", "level", "frame", "relative_to", "axes", "gain", "cost", "goal")
    else:
        table.allow("type", "level", "gain", "cost", "targets")
    level = table.get("level", int)
    if level < 0:
        raise table.error("level", f"must be >= 0, got {level}")
    gain = table.number("gain")
    if gain < 0:
        raise table.error("gain", f"must be >= 0 (a rate in 1/s), got {gain:g}")
    if kind == "point":
        frame = frame_name(table, "frame", table.get("frame", str))
        relative_to = table.get("relative_to", str, None)
        if relative_to is not None:
            frame_name(table, "relative_to", relative_to)
        axes = table.get("axes", str, "xyz")
        valid_axes = ["x", "y", "z", "xy", "xz", "yz", "xyz"]
        if axes not in valid_axes:
            raise table.error("axes", f"unknown axes {axes!r}; valid: {', '.join(valid_axes)}")
        cost = table.number("cost", 1.0, minimum=0.0)
        task = PointTask(frame, relative_to, axes=axes, gain=gain, cost=cost, name=name)
        return _TaskSpec(name, level, task), table.table("goal")
    targets = table.table("targets")
    if not targets.data:
        raise targets.error("targets", "give at least one {joint = value}")
    values = {}
    for joint in targets.data:
        joint_name(targets, joint, joint)
        values[joint] = targets.number(joint)
    cost = table.number("cost", 1.0, minimum=0.0)
    return _TaskSpec(name, level, PostureTask(values, gain=gain, cost=cost, name=name)), None


def _point_goal(
    table: _Table,
    task: PointTask,
    robot: Robot,
    q_zero: np.ndarray,
    q_start: np.ndarray,
    motions: Mapping[str, JointMotion],
    specs: Mapping[str, _TaskSpec],
    resolve: Callable[[str], PointGoal],
) -> PointGoal:
    kind = table.choice("kind", list(POINT_GOALS))
    common = ("kind", "at", "rotate_by", "axis")
    extra = {"hold": (), "ellipse": ("omega", "sin", "cos", "offset"), "relative": ("to",)}
    table.allow(*common, *extra[kind])
    at = table.get("at", (str, list), "zero")

    def position_at(t: PointTask) -> np.ndarray:
        if isinstance(at, list):
            return table.vector("at")
        if at not in ("zero", "start"):
            raise table.error("at", f"unknown value {at!r}; valid: zero, start, or [x, y, z]")
        q = q_zero if at == "zero" else q_start
        return robot.frame_position(q, t.frame, t.relative_to)

    rotation = None
    if table.has("rotate_by"):
        joint = table.get("rotate_by", str)
        if joint not in motions:
            raise table.error(
                "rotate_by",
                f"{joint!r} is not a prescribed joint with a time function; "
                f"valid: {', '.join(motions) or 'none'}",
            )
        rotation = Rotation(motions[joint], table.choice("axis", ["x", "y", "z"]))
    elif table.has("axis"):
        raise table.error("axis", "goes with rotate_by")
    if kind == "hold":
        if rotation is not None:
            raise table.error("rotate_by", "a hold goal has nothing to rotate")
        return Hold(position_at(task))
    if kind == "ellipse":
        return Ellipse(
            position_at(task),
            table.vector("sin"),
            table.vector("cos"),
            table.number("omega"),
            table.vector("offset", default=None),
            rotation,
        )
    other = table.get("to", str)
    if other not in specs or not isinstance(specs[other].task, PointTask):
        points = [n for n, s in specs.items() if isinstance(s.task, PointTask)]
        raise table.error("to", f"unknown point task {other!r}; point tasks: {', '.join(points)}")
    vector = position_at(task) - position_at(specs[other].task)
    return Relative(resolve(other), vector, rotation)
