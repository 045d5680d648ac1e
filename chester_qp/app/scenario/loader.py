"""Reading a scenario file into a :class:`~chester_qp.Scenario`.

A scenario file (``tasks/*.toml``) holds every number of a run: the model (Chester, or
a URDF or MJCF file, see :func:`_read_model`), the time
step, the start configuration, the controller's settings, the locks and couplings,
the prescribed joint motions, the point and posture tasks with their goals and gains,
and what the summary of a run groups and checks. :func:`load_scenario` reads it, one
table at a time, and refuses anything wrong with a :class:`~chester_qp.ScenarioError`
naming the file, the table or key, and the valid choices. The values chester_qp's
constructors check (tasks, couplings, the controller) are checked by them, once, and
the scenario is refused at once if they do not make a controller.

What a file may not choose
--------------------------
A scenario's name becomes the name of its output folder (``runs/NAME``) and video
(``NAME.mp4``), so ``[scenario] name`` (by default the file's name without
``.toml``) must be a plain name: letters, digits, ``_``, ``-`` and ``.``, starting
with a letter or digit, at most 64 characters (:data:`chester_qp.app.files.PLAIN_NAME`);
anything else, a path in particular, is refused rather than changed. A task's name
(its table's) must be non-empty. ``duration / dt`` may be at most
:data:`~chester_qp.app.scenario.scenario.MAX_STEPS` steps, and a video's ``fps`` within
:data:`~chester_qp.app.camera.FPS_RANGE`.
"""

from __future__ import annotations

import copy
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ...constraints import CollisionAvoidance, Coupling
from ...errors import ChesterError, ScenarioError, check_name
from ...model.resources import registry_robots, tasks_dir
from ...model.robot import Chester, Robot
from ..camera import FLOORS, CameraSettings, check_fps
from ..clearance import Clearance
from ..files import PLAIN_NAME_RULE, is_plain_name
from ..rollout import TASK_GROUPS
from .motions import read_prescribed
from .overrides import apply_overrides
from .scenario import MAX_STEPS, Scenario
from .tables import Table
from .task_specs import TaskSpec, read_collision_constraints, read_tasks
from .travel import read_travel

__all__ = ["ScenarioSource", "list_scenarios", "load_scenario", "resolve_scenario"]

# The robots a scenario's [scenario] model may name (besides a model file).
_MODELS = {"chester": Chester}

# The [controller] keys that are Controller's own keyword arguments: passed on as
# written, for the controller to check.
_CONTROLLER_KEYS = (
    "mode", "solver", "damping", "level_weights", "dls_damping", "reach_tolerance",
    "singular_threshold", "on_infeasible", "fallback_solvers", "residual_damping",
    "top_level_corrections", "curvature_feedforward",
)  # fmt: skip

_TABLES = (
    "scenario", "start", "controller", "constraints", "prescribed", "travel", "tasks",
    "summary", "render",
)  # fmt: skip


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``tasks/``."""
    return sorted(p.stem for p in tasks_dir().glob("*.toml"))


def load_scenario(
    name_or_path: str | Path,
    robot: Robot | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Scenario:
    """Read and validate a scenario.

    Parameters
    ----------
    name_or_path
        A name in ``tasks/`` (``"skate"``) or the path of a ``.toml`` file.
    robot
        The robot to run on; by default the file's model is loaded.
    overrides
        ``{dotted key: value}`` replacing values of the file before it is validated
        (``{"tasks.front_right_toe.gain": 30.0, "controller.damping": [1e-4, 1e-6]}``;
        see :mod:`~chester_qp.app.scenario.overrides`): each is checked exactly as the
        same value written in the file. The scenario keeps them as
        :attr:`~chester_qp.Scenario.overrides`.

    Returns
    -------
    Scenario
        The scenario, whose controller has been built once to check it.

    Raises
    ------
    ScenarioError
        Malformed TOML (with its line), an unknown key, frame, joint, axis string,
        trajectory kind, or a negative gain: the message names the file and the table
        or key. With ``overrides``, also a key that is no dotted path or leads through
        a table the file does not have; the message then lists the overrides.
    """
    path = resolve_scenario(name_or_path)
    return _load(path, _parse(path), robot, overrides)


class ScenarioSource:
    """A scenario file, read and parsed once, for any number of loads of it.

    Many loads of one file with different overrides (a sweep checking the values of
    its space) parse it once: each load reads its own copy of the parsed table, as
    :func:`load_scenario` reads the file's, so it validates exactly what a load of
    the file does.

    Parameters
    ----------
    name_or_path
        A name in ``tasks/`` (``"skate"``) or the path of a ``.toml`` file.

    Raises
    ------
    ScenarioError
        No such scenario, or malformed TOML (with its line).
    """

    def __init__(self, name_or_path: str | Path) -> None:
        #: The scenario's file.
        self.path = resolve_scenario(name_or_path)
        self._data = _parse(self.path)

    def load(
        self, robot: Robot | None = None, overrides: Mapping[str, Any] | None = None
    ) -> Scenario:
        """The scenario, as :func:`load_scenario` gives it (the same parameters, the
        same errors)."""
        # With overrides, the load reads the overridden copy apply_overrides makes.
        data = self._data if overrides else copy.deepcopy(self._data)
        return _load(self.path, data, robot, overrides)


def _load(
    path: Path, data: dict[str, Any], robot: Robot | None, overrides: Mapping[str, Any] | None
) -> Scenario:
    """The scenario of a parsed file (read as it is without ``overrides``, else a
    copy with them applied)."""
    if not overrides:
        return _read(path, data, robot, {})
    given = dict(overrides)
    data = apply_overrides(data, given, path.name, _TABLES)
    try:
        return _read(path, data, robot, given)
    except ScenarioError as error:
        listed = ", ".join(f"{k} = {v!r}" for k, v in given.items())
        raise ScenarioError(f"{error} (overrides: {listed})") from None


def _read(
    path: Path, data: dict[str, Any], robot: Robot | None, overrides: dict[str, Any]
) -> Scenario:
    """The scenario of a parsed (and overridden) file."""
    top = Table(data, "top level", path.name)
    if top.has("report"):  # its former name
        raise top.error(None, "the [report] table is now called [summary]: rename it")
    top.allow(*_TABLES)
    head = top.table("scenario")
    head.allow("name", "description", "model", "floating_base", "dt", "duration")
    name = _read_name(head, path)
    dt = head.number("dt", positive=True)
    duration = head.number("duration", 10.0, positive=True)
    if not duration / dt <= MAX_STEPS:
        raise head.error(
            "dt",
            f"duration / dt = {duration:g} / {dt:g} = {duration / dt:.3g} steps, more than "
            f"the {MAX_STEPS:,} a run may have",
        )
    render = top.table("render", {})
    if robot is None:
        robot = _read_model(head, path, render.number("floor_height", 0.0))
    settings, joint_limits, clip_start = _read_controller(top.table("controller", {}))
    q_start = _read_start(top.table("start", {}), robot, clip_start)
    constraints = top.table("constraints", {})
    locked, couplings = _read_constraints(constraints, robot)
    collisions = read_collision_constraints(constraints.tables("collision_avoidance"), robot)
    motions = read_prescribed(top.table("prescribed", {}), robot)
    travel = read_travel(top.table("travel"), robot, motions) if top.has("travel") else None
    specs = read_tasks(top.table("tasks"), robot, q_start, motions)
    guards = collisions + [s.task for s in specs if isinstance(s.task, CollisionAvoidance)]
    summary, clearance = _read_summary(top.table("summary", {}), robot, specs, guards)
    _read_render(render, robot)
    scenario = Scenario(
        name=name,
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
        summary_settings=summary,
        clearance_checker=clearance,
        render=dict(render.data),
        overrides=overrides,
        collision_avoidance=collisions,
    )
    try:  # the controller checks its settings, the constraints and the stack itself
        scenario.build_controller()
    except ChesterError as error:
        raise ScenarioError(
            f"{path.name}: [controller], [constraints] and [tasks] do not make a "
            f"controller: {error}"
        ) from None
    return scenario


def _read_model(head: Table, path: Path, floor_height: float) -> Robot:
    """``[scenario] model``: ``"chester"`` (the default), or a URDF or MJCF file,
    relative to the scenario's folder or, failing that, to ``example-robot-data``'s
    robots (``"panda_description/urdf/panda.urdf"``); ``floating_base = true`` gives a
    URDF robot a free joint."""
    model = head.get("model", str, "chester")
    floating = head.get("floating_base", bool, False)
    if model in _MODELS:
        if head.has("floating_base"):
            raise head.error("floating_base", f"goes with a model file, not {model!r}")
        return _MODELS[model](floor_height=floor_height)
    if Path(model).suffix.lower() not in (".urdf", ".xml"):
        raise head.error(
            "model",
            f"{model!r} is neither a shipped robot ({', '.join(_MODELS)}) nor a .urdf or .xml file",
        )
    registry = registry_robots()
    places = [path.parent] + ([registry] if registry is not None else [])
    for folder in places:
        candidate = folder / model
        if candidate.is_file():
            with head.checking("model"):
                return Robot(candidate, floor_height=floor_height, floating_base=floating)
    where = " or ".join(str(p) for p in places)
    missing = "" if registry is not None else " (example-robot-data is not installed)"
    raise head.error("model", f"no file {model!r} in {where}{missing}")


def resolve_scenario(name_or_path: str | Path) -> Path:
    """The file of a scenario name (one in ``tasks/``) or path; a ScenarioError for
    neither."""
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


def _parse(path: Path) -> dict[str, Any]:
    """The file's TOML; a ScenarioError with the line for malformed TOML."""
    try:
        text = path.read_text(encoding="utf-8")
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        message = str(error)
        if "end of document" in message:  # a truncated file: name its last line
            message += f" (line {text.count(chr(10)) + 1}, the last: the file ends too early)"
        raise ScenarioError(f"{path.name}: not valid TOML: {message}") from None
    except RecursionError:  # tomllib reads nested arrays and tables recursively
        raise ScenarioError(
            f"{path.name}: not a scenario: arrays or tables nested too deep to read"
        ) from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"{path.name}: cannot be read: {error}") from None


def _read_name(head: Table, path: Path) -> str:
    """``[scenario] name`` (default: the file's name without ``.toml``), a plain name:
    it names the run's output folder and video, so it never holds a path."""
    name = head.get("name", str, path.stem)
    if not is_plain_name(name):
        given = "" if head.has("name") else " (the file's name; set [scenario] name)"
        raise head.error(
            "name",
            f"{name!r}{given} is not a plain name: it names the run's output files, so it "
            f"may only have {PLAIN_NAME_RULE}",
        )
    return name


def _read_controller(table: Table) -> tuple[dict[str, Any], bool, bool]:
    """``[controller]``: the Controller's settings, whether the joint limits hold, and
    whether a start outside them is clipped."""
    table.allow(*_CONTROLLER_KEYS, "joint_limits", "clip_start")
    settings = {key: table.value(key) for key in _CONTROLLER_KEYS if table.has(key)}
    return settings, table.get("joint_limits", bool, True), table.get("clip_start", bool, False)


def _read_start(table: Table, robot: Robot, clip: bool) -> np.ndarray:
    """``[start]``: the start configuration (joints not named at their neutral value)."""
    q_start = robot.q_neutral()
    for joint in table.data:
        q_start[table.resolve(joint, robot.joint_index, joint)] = table.number(joint)
    outside = [
        f"{j} = {q_start[i]:g} not in [{robot.lower[i]:g}, {robot.upper[i]:g}]"
        for i, j in enumerate(robot.joint_names)
        if not robot.lower[i] <= q_start[i] <= robot.upper[i]
    ]
    if not outside:
        return q_start
    if clip:
        return np.clip(q_start, robot.lower, robot.upper)
    raise table.error(
        ", ".join(o.split(" ")[0] for o in outside),
        "the start configuration is outside the joint limits: "
        + "; ".join(outside)
        + " (set [controller] clip_start = true to clip it)",
    )


def _read_constraints(table: Table, robot: Robot) -> tuple[list[str], list[Coupling]]:
    """``[constraints]``: the locked joints and the couplings."""
    table.allow("locked", "coupling", "collision_avoidance")
    locked = table.get("locked", list, [])
    for joint in locked:
        table.resolve("locked", robot.joint_index, joint)
    couplings = []
    for i, coupling in enumerate(table.tables("coupling")):
        coupling.allow("name", "coefficients", "value")
        coefficients = coupling.table("coefficients")
        for joint in coefficients.data:
            coefficients.resolve(joint, robot.joint_index, joint)
            coefficients.number(joint)
        if not any(coefficients.data.values()):
            raise coupling.error(
                "coefficients",
                f"a coupling needs a non-zero coefficient of one joint at least, got "
                f"{dict(coefficients.data)}",
            )
        with coupling.checking():
            couplings.append(
                Coupling(
                    dict(coefficients.data),
                    coupling.value("value", 0.0),
                    name=coupling.get("name", str, f"coupling_{i}"),
                )
            )
    return list(locked), couplings


def _read_summary(
    table: Table, robot: Robot, specs: list[TaskSpec], guards: list[CollisionAvoidance]
) -> tuple[dict[str, Any], Clearance | None]:
    """``[summary]``: what the summary of a run groups and checks, and the clearance
    measurement it asks for (None when it names no legs and the run has no collision
    avoidance ``guards``; with guards, their pairs are measured too, and the summary
    settings get their ``min_distance`` as ``"guards"``)."""
    clearance_keys = (
        "clearance_every",
        "clearance_legs",
        "clearance_board",
        "clearance_board_legs",
    )
    table.allow(*TASK_GROUPS.values(), "elbow_joints", "elbow_after", "windows", *clearance_keys)
    points = [spec.name for spec in specs if spec.kind == "point"]
    for key in TASK_GROUPS.values():
        for task in table.names(key):
            with table.checking(key):
                check_name("point task", task, points, show_all=True)
    for joint in table.names("elbow_joints"):
        table.resolve("elbow_joints", robot.joint_index, joint)
    for key in ("clearance_legs", "clearance_board_legs"):
        table.names(key)
    table.number("elbow_after", 0.0, minimum=0.0)
    for window in table.get("windows", list, []):
        if (
            not isinstance(window, list)
            or len(window) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in window)
            or not window[0] < window[1]
        ):
            raise table.error(
                "windows", f"each window is [start, stop] in s, start < stop; got {window!r}"
            )
    every = table.get("clearance_every", int, 5)
    if every < 1:
        raise table.error("clearance_every", f"must be a whole number >= 1, got {every}")
    clearance = None
    if table.has("clearance_board"):
        table.resolve("clearance_board", robot.body_id)
    if guards or any(table.has(key) for key in clearance_keys[1:]):
        with table.checking():
            clearance = Clearance(
                robot,
                table.get("clearance_legs", list, []),
                table.get("clearance_board", str, None),
                table.get("clearance_board_legs", list, []),
                guards=guards,
            )
    settings = dict(table.data)
    if clearance is not None and clearance.min_distances:
        settings["guards"] = dict(clearance.min_distances)
    return settings, clearance


def _read_render(table: Table, robot: Robot) -> None:
    """``[render]``: the video's floor, size, rate and camera."""
    table.allow("floor_height", "floor", "fps", "width", "height", "camera")
    table.choice("floor", FLOORS, "fixed")
    fps = table.number("fps", 30.0)
    with table.checking("fps"):
        check_fps(fps, "the video's frame rate")
    for key in ("width", "height"):
        size = table.get(key, int, 640)
        if not 16 <= size <= 4096:
            raise table.error(key, f"must be a whole number of pixels in 16..4096, got {size}")
    if table.has("camera"):
        camera = table.table("camera")
        if camera.has("body"):
            camera.resolve("body", robot.body_id)
        with camera.checking():
            CameraSettings.from_mapping(camera.data)
