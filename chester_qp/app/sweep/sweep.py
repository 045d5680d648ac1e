"""Many rollouts of one scenario over a space of settings, on local cores or a cluster.

:func:`sweep` turns a scenario and a :class:`~chester_qp.app.sweep.space.Space` into
jobs (one per point), runs those its folder does not hold yet on an engine
(:mod:`~chester_qp.app.sweep.engines`), puts every row on disk as it finishes
(:class:`~chester_qp.app.sweep.store.RowStore`) and returns the table of them all.

Nothing is lost
---------------
A row is on disk, whole, as soon as its rollout finishes; a rollout that raises is a
row too, with its error, and the sweep goes on. Killed at any moment, a sweep keeps
every finished row; run again into the same folder, it runs only the points that have
no row (a point is known by the hash of its settings,
:attr:`~chester_qp.app.sweep.jobs.Job.id`), so each point ends with exactly one row.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ...errors import ChesterError, ScenarioError
from ...model.robot import Robot
from ..files import file_sha256, write_json
from ..progress import ProgressBar
from ..scenario import Scenario
from ..scenario.loader import ScenarioSource, resolve_scenario
from .engines import Engine, make_engine
from .jobs import ROW_COLUMNS, Job, keeps_robot, known_robot, remember_robot
from .space import Space
from .store import RowStore, table

__all__ = ["check_space", "plan", "run_jobs", "scenario_file", "sweep"]

# Seconds between rewrites of results.parquet while rows come in, at least; and at
# least this many times the last rewrite took, so that rewriting a growing table
# takes at most a twentieth of the time of the process that hands out the rollouts
# (on a machine whose every core runs a worker, that time is taken from them).
_TABLE_EVERY = 2.0
_TABLE_SHARE = 20.0


def scenario_file(scenario: str | Path | Scenario) -> tuple[Path, dict[str, Any]]:
    """The file of a scenario (name, path or loaded) and the overrides it was loaded with."""
    if isinstance(scenario, Scenario):
        return scenario.path, dict(scenario.overrides)
    return resolve_scenario(scenario), {}


def check_space(
    path: Path | ScenarioSource, base: Mapping[str, Any], space: Space, robot: Robot | None = None
) -> None:
    """Refuse, before any rollout starts, a key or value of ``space`` that the scenario
    does not take, naming it.

    Every value of every key (a distribution's bounds, every grid value and choice)
    is loaded, the file parsed once (:class:`~chester_qp.app.scenario.loader.ScenarioSource`).
    The keys outside the tables the robot is made of
    (:data:`~chester_qp.app.sweep.jobs.ROBOT_TABLES`) are loaded together: load ``j``
    sets the ``j``-th value of each (its last for a key with fewer), on the robot of
    the scenario with ``base`` alone (``robot``, if the caller has it). A grid's
    loads are then points of the grid, loaded as their rollouts load them. Only a
    load that fails is taken apart, each of its values loaded alone with ``base``,
    to name the one refused; a point whose values are each taken alone but not
    together is left to its rollout, whose row then holds the error. Every value of
    a key in the robot's tables is loaded alone, with a robot of its own.

    Raises
    ------
    ScenarioError
        The message names the key and the value.
    """
    source = path if isinstance(path, ScenarioSource) else ScenarioSource(path)
    values = space.values_to_check()
    together = {key: v for key, v in values.items() if keeps_robot(key)}
    if together and robot is None:
        robot = source.load(overrides=dict(base)).robot
    for j in range(max((len(v) for v in together.values()), default=0)):
        point = {key: v[min(j, len(v) - 1)] for key, v in together.items()}
        try:
            source.load(robot, overrides={**base, **point})
        except ScenarioError:
            for key, value in point.items():  # which of them is refused alone
                _check_value(source, base, key, value, robot)
    for key, key_values in values.items():
        if key not in together:
            for value in key_values:
                _check_value(source, base, key, value, None)


def _check_value(
    source: ScenarioSource, base: Mapping[str, Any], key: str, value: Any, robot: Robot | None
) -> None:
    """Load the scenario with ``base`` and ``key = value``; a ScenarioError naming them
    if it is refused."""
    try:
        source.load(robot, overrides={**base, key: value})
    except ScenarioError as error:
        raise ScenarioError(f"space {key} = {value!r}: {error}") from None


def plan(
    scenario: str | Path | Scenario,
    space: Space,
    duration: float | None = None,
) -> list[Job]:
    """The jobs of a sweep, one per distinct point, in the space's order (checked)."""
    path, base = scenario_file(scenario)
    source = ScenarioSource(path)
    digest, text = file_sha256(path), path.read_text("utf-8")
    # The robot of an earlier sweep of the same scenario in this process, if any.
    loaded = source.load(known_robot(digest, base), overrides=base)
    remember_robot(digest, base, loaded.robot)
    check_space(source, base, space, loaded.robot)
    loaded.steps(duration)  # a duration it cannot run
    duration = None if duration is None else float(duration)
    jobs: dict[str, Job] = {}
    for seed, values in space.points():
        job = Job(str(path.resolve()), digest, {**base, **values}, duration, seed, text)
        jobs.setdefault(job.id, job)
    return list(jobs.values())


def run_jobs(
    jobs: Sequence[Job],
    store: RowStore,
    engine: Engine,
    columns: list[str],
    progress: bool = True,
    label: str = "sweep",
    retry_failed: bool = False,
) -> list[dict[str, Any]]:
    """Run the jobs that ``store`` has no row of on ``engine``; every job's row.

    Each row is written to ``store`` as it finishes, and ``results.parquet`` is
    rewritten every few seconds and at the end (also when interrupted).

    Returns
    -------
    list of dict
        The rows of ``jobs``, in their order (those that did not finish left out:
        only a worker that died, or an interrupted run).
    """
    done = store.ids()
    if retry_failed:
        done -= {r["id"] for r in store.read(sorted(done)) if r.get("status") != "ok"}
    pending = [job for job in jobs if job.id not in done]
    rows = {r["id"]: r for r in store.read([j.id for j in jobs if j.id in done])}
    failed = sum(1 for r in rows.values() if r.get("status") != "ok")
    lost: list[str] = []

    def save_table() -> float:
        """Rewrite the table; the seconds it took."""
        start = time.perf_counter()
        store.write_table([rows[j.id] for j in jobs if j.id in rows], columns)
        return time.perf_counter() - start

    bar = ProgressBar(label, delay=0.5, enabled=progress, eta=True)
    total, finished = len(jobs), len(rows)
    bar(finished, total)
    futures = {engine.submit(job): job for job in pending}
    last_table, table_wait = time.perf_counter(), _TABLE_EVERY
    try:
        for future in engine.finished(list(futures)):
            job = futures.pop(future)
            try:
                row = engine.result(future)
            except Exception as error:  # the worker died: not the rollout's row
                lost.append(f"{job.id}: {type(error).__name__}: {error}")
                continue
            store.write(row)
            rows[job.id] = row
            finished += 1
            failed += row.get("status") != "ok"
            bar.note = f"{failed} failed" if failed else ""
            bar(finished, total)
            if time.perf_counter() - last_table > table_wait:
                table_wait = max(_TABLE_EVERY, _TABLE_SHARE * save_table())
                last_table = time.perf_counter()
    finally:
        engine.cancel(list(futures))
        save_table()
        bar.close()
    if lost:
        raise ChesterError(
            f"{len(lost)} rollouts got no row because their worker stopped (run the sweep "
            f"again to run them): {'; '.join(lost[:3])}"
        )
    return [rows[j.id] for j in jobs if j.id in rows]


def sweep(
    scenario: str | Path | Scenario,
    space: Mapping[str, Any] | Space,
    duration: float | None = None,
    out: str | Path = "sweeps/sweep",
    engine: str = "processes",
    workers: int | None = None,
    scheduler: str | None = None,
    samples: int | None = None,
    seed: int = 0,
    progress: bool = True,
    retry_failed: bool = False,
) -> Any:
    """Run a scenario at every point of a space, in parallel, and tabulate the runs.

    Parameters
    ----------
    scenario
        A scenario name, a ``.toml`` path, or a loaded :class:`~chester_qp.Scenario`
        (its file with the overrides it was loaded with).
    space
        ``{dotted key: list of values | distribution}`` (see
        :mod:`~chester_qp.app.sweep.space`), or a :class:`Space`.
    duration
        Seconds per rollout (default: the file's).
    out
        The sweep's folder: ``rows/`` and ``results.parquet`` (and ``sweep.json``,
        what the sweep was).
    engine
        ``"processes"`` (local processes) or ``"dask"``.
    workers
        Local processes (default: every core); for ``"dask"`` without
        ``scheduler``, the processes of the ``LocalCluster`` it starts.
    scheduler
        With ``engine="dask"``, the address of a running Dask scheduler.
    samples, seed
        Draws of the space's distributions per grid point, and their seed.
    progress
        Draw a progress bar on stderr (rollouts done, failed, time left).
    retry_failed
        Run again the points whose row holds an error (by default a failed row is
        kept as the point's result).

    Returns
    -------
    pandas.DataFrame
        One row per point: ``id``, ``seed``, ``status`` (``"ok"``/``"failed"``),
        ``error``, ``wall_s``, a column per overridden key (named by the key) and the
        rollout's :meth:`~chester_qp.Rollout.summary` flattened with dots.

    Raises
    ------
    ScenarioError
        A wrong key, value or distribution of the space (named), before any rollout.
    MissingDependencyError
        pandas, pyarrow or (for ``"dask"``) distributed is not installed.
    """
    table([], [])  # pandas is there before any work
    space = space if isinstance(space, Space) else Space(space, samples, seed)
    jobs = plan(scenario, space, duration)
    store = RowStore(out)
    write_json(
        {
            "scenario": jobs[0].scenario,
            "scenario_sha256": jobs[0].scenario_sha256,
            "duration": duration,
            "space": {k: repr(v) for k, v in {**space.grid, **space.distributions}.items()},
            "samples": space.samples,
            "seed": space.seed,
            "rollouts": len(jobs),
        },
        store.folder / "sweep.json",
    )
    columns = ["id", *dict.fromkeys(k for j in jobs for k in j.overrides), *ROW_COLUMNS[1:]]
    runner = make_engine(engine, workers, scheduler)
    try:
        rows = run_jobs(jobs, store, runner, columns, progress, f"sweep {Path(out).name}",
                        retry_failed)  # fmt: skip
    finally:
        runner.close()
    return table(rows, columns)
