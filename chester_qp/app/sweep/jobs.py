"""One rollout of a sweep: what it runs, its identity, and the row it gives.

A :class:`Job` is small and picklable (a scenario file's path, text and its hash, the
overrides, the duration, the seed), so that any engine can ship it to a worker
process, on this machine or another; :func:`run_job` runs it there and returns its
row. A worker that does not have the file at that path, or has another version of
it, reads the text the job carries. A job's :attr:`Job.id` is
a hash of everything that decides its result, which is what lets a sweep run again
into the same folder run only the rows it does not have.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..files import atomic_path

if TYPE_CHECKING:  # not at unpickling: a worker imports the model when it runs a job
    from ...model.robot import Robot

__all__ = [
    "ROBOT_TABLES", "Job", "failed_row", "flatten", "keeps_robot", "known_robot",
    "remember_robot", "run_job",
]  # fmt: skip

#: The columns every row has besides its swept keys and its summary.
ROW_COLUMNS = ("id", "seed", "status", "error", "wall_s")

#: The tables of a scenario file its robot is read from (``[scenario]`` names the
#: model, ``[render]`` its floor): an override elsewhere leaves the robot as it is.
ROBOT_TABLES = ("scenario", "render")

# The robot of the last scenario this process loaded for a sweep (a rollout, or the
# checks of a sweep's space), and what it was made of (the scenario file's hash and
# its overrides of ROBOT_TABLES): the rollouts of a sweep share their model, which a
# worker then builds once, not once per rollout, and the sweeps of one process check
# their spaces on one. Robots are shared by the runs of a scenario anyway (none
# changes one).
_last_robot: dict[str, tuple[str, Robot, tuple[int, int] | None]] = {}


def keeps_robot(key: str) -> bool:
    """Whether an override of the dotted ``key`` leaves the scenario's robot as it is
    (it is outside :data:`ROBOT_TABLES`, and no pattern could reach them)."""
    top = key.split(".", 1)[0]
    return top.isidentifier() and top not in ROBOT_TABLES


def _robot_key(scenario_sha256: str, overrides: Mapping[str, Any]) -> str:
    """What a scenario's robot is made of: the file's hash and the overrides of
    :data:`ROBOT_TABLES` (as text)."""
    made_of = {k: v for k, v in overrides.items() if not keeps_robot(k)}
    return json.dumps([scenario_sha256, made_of], sort_keys=True)


def known_robot(scenario_sha256: str, overrides: Mapping[str, Any]) -> Robot | None:
    """The robot this process last kept (:func:`remember_robot`) for the scenario file
    of that hash loaded with ``overrides``, if their overrides of
    :data:`ROBOT_TABLES` are the same and the robot's model file is as it was then,
    else None."""
    last = _last_robot.get("last")  # read once: a worker's threads share it
    if last is None or last[0] != _robot_key(scenario_sha256, overrides):
        return None
    robot, stamp = last[1], last[2]
    if _file_stamp(robot) != stamp:  # the model file was edited since: load it anew
        return None
    return robot


def remember_robot(scenario_sha256: str, overrides: Mapping[str, Any], robot: Robot) -> None:
    """Keep ``robot``, loaded from the scenario file of that hash with ``overrides``,
    for the next loads of that scenario in this process (:func:`known_robot`)."""
    _last_robot["last"] = (_robot_key(scenario_sha256, overrides), robot, _file_stamp(robot))


def _file_stamp(robot: Robot) -> tuple[int, int] | None:
    """The size and modification time of the robot's model file (None for a model
    given in memory, or a file no longer there): an edit of the file between two
    sweeps of one process is seen, so that their rollouts never run an older model
    (a file the model includes is not stamped: a new process reads it anew)."""
    path = robot.path
    if path is None:
        return None
    try:
        stat = path.stat()
    except OSError:
        return None
    return stat.st_size, stat.st_mtime_ns


def flatten(summary: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested summary as one level, its keys joined with dots:
    ``{"tracking": {"left": {"rms_mm": {"all": 3.1}}}}`` becomes
    ``{"tracking.left.rms_mm.all": 3.1}``."""
    flat: dict[str, Any] = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


@dataclass(frozen=True)
class Job:
    """One rollout of a sweep.

    Attributes
    ----------
    scenario
        The scenario file's path.
    scenario_sha256
        The SHA-256 of its contents when the sweep started (a changed file is another
        job).
    scenario_text
        Its contents then, for workers that do not have the file (empty: read the
        file at ``scenario``).
    overrides
        ``{dotted key: value}`` of this rollout.
    duration
        Seconds to run, or None for the file's.
    seed
        The seed of the point (see :mod:`~chester_qp.app.sweep.space`).
    """

    scenario: str
    scenario_sha256: str
    overrides: dict[str, Any] = field(default_factory=dict)
    duration: float | None = None
    seed: int = 0
    scenario_text: str = field(default="", repr=False, compare=False)

    @cached_property
    def id(self) -> str:
        """A stable hash of everything that decides the rollout (16 hex digits;
        computed once, as a sweep asks for it many times)."""
        text = json.dumps(
            {
                "scenario": self.scenario_sha256,
                "overrides": self.overrides,
                "duration": self.duration,
                "seed": self.seed,
            },
            sort_keys=True,
            allow_nan=False,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _cell(value: Any) -> Any:
    """A swept value as a table cell: numbers, strings and bools as they are, lists
    and tables as their JSON text (one type per column for the Parquet file)."""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def run_job(job: Job) -> dict[str, Any]:
    """Run ``job`` and return its row; a rollout that raises is a row with its error.

    Returns
    -------
    dict
        ``id``, ``seed``, ``status`` (``"ok"`` or ``"failed"``), ``error`` (the
        exception's type and message, or ``""``), ``wall_s`` (load and run, seconds),
        a column per override (named by its key) and the summary's figures flattened
        with dots (:func:`flatten`).
    """
    from ..scenario import load_scenario  # in the worker: no import at unpickling

    start = time.perf_counter()
    row = _settings_row(job)
    try:
        robot = known_robot(job.scenario_sha256, job.overrides)
        scenario = load_scenario(_scenario_path(job), robot, overrides=job.overrides)
        remember_robot(job.scenario_sha256, job.overrides, scenario.robot)
        rollout = scenario.run(duration=job.duration)
        figures = flatten(rollout.summary())
    except Exception as error:  # a failing rollout is a row; the sweep goes on
        row.update(status="failed", error=_describe(error))
    else:
        row.update(status="ok", error="")
        row.update({k: v for k, v in figures.items() if k not in row})
    row["wall_s"] = time.perf_counter() - start
    return row


def _settings_row(job: Job) -> dict[str, Any]:
    """The cells of a row that say which rollout it is: its id, seed and overrides."""
    row: dict[str, Any] = {"id": job.id, "seed": job.seed}
    row.update({key: _cell(value) for key, value in job.overrides.items()})
    return row


def failed_row(job: Job, error: str, wall: float = float("nan")) -> dict[str, Any]:
    """The row of a rollout that gave none of its own (its worker died while running
    it): status ``"failed"``, ``error`` saying what happened, its settings, no figures.

    Parameters
    ----------
    job
        The rollout.
    error
        What happened, for the row's ``error``.
    wall
        Seconds it ran before it stopped, if known.
    """
    row = _settings_row(job)
    row.update(status="failed", error=error, wall_s=wall)
    return row


def _scenario_path(job: Job) -> Path:
    """The job's scenario file: its own path if that file is the one the job was made
    of, else a copy of the text it carries (a worker on another machine)."""
    path = Path(job.scenario)
    if not job.scenario_text:
        return path
    try:
        if hashlib.sha256(path.read_bytes()).hexdigest() == job.scenario_sha256:
            return path
    except OSError:
        pass
    folder = Path(tempfile.gettempdir()) / f"chester-qp-scenario-{job.scenario_sha256[:16]}"
    copy = folder / path.name
    if not copy.is_file():
        with atomic_path(copy) as tmp:
            tmp.write_text(job.scenario_text, "utf-8")
    return copy


def _describe(error: BaseException) -> str:
    """``Type: message`` of an exception, with the innermost frame for unexpected ones."""
    from ...errors import ChesterError

    text = f"{type(error).__name__}: {error}"
    if not isinstance(error, ChesterError):
        frames = traceback.extract_tb(error.__traceback__)
        if frames:
            text += f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})"
    return text
