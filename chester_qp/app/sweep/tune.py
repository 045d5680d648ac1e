"""Tuning: an Optuna study over a sweep's space, its trials run by the sweep's engines.

:func:`tune` asks Optuna (TPE by default) for settings, runs each as a rollout on an
engine (:mod:`~chester_qp.app.sweep.engines`; as many at once as it has workers),
and tells the study the :class:`~chester_qp.app.sweep.objective.Objective` of the
rollout's row. The space is a sweep's: a list of values is a categorical choice, a
:class:`~chester_qp.app.sweep.space.Uniform` or
:class:`~chester_qp.app.sweep.space.LogUniform` a float (log-scaled for the latter).

It resumes
----------
The study lives in ``OUT/study.log`` (Optuna's journal file) and every rollout's row
in ``OUT/rows/`` as for a sweep. Run again with the same arguments, :func:`tune` goes
on until the study has ``trials`` trials that ran; a trial left running by a killed
run is finished from its row if the rollout had finished, and otherwise marked failed
and not counted (another trial takes its place). A failing rollout is a failed trial
(its row holds the error), and is counted.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InvalidInputError, check_name
from ..files import file_sha256
from ..progress import ProgressBar
from ..scenario import Scenario, load_scenario
from ..summary import format_number
from .deps import require
from .engines import make_engine
from .jobs import ROW_COLUMNS, Job
from .objective import Objective
from .space import Choice, LogUniform, Space, Uniform
from .store import RowStore, table
from .sweep import check_space, scenario_file

__all__ = ["SAMPLERS", "TuneResult", "tune"]

#: The Optuna samplers :func:`tune` may use.
SAMPLERS = ("tpe", "random")


@dataclass
class TuneResult:
    """What a study found.

    Attributes
    ----------
    study
        The :class:`optuna.study.Study`.
    rows
        A :class:`pandas.DataFrame` of the trials' rows, with an ``objective`` and a
        ``trial`` column.
    best
        The row of the best trial (a dict), or None when no trial succeeded.
    objective
        The expression minimised.
    """

    study: Any
    rows: Any
    best: dict[str, Any] | None
    objective: str

    def report(self) -> str:
        """The best settings and their figures, as text."""
        finished = len(self.rows)
        if self.best is None:
            return f"{finished} trials, none succeeded (see the rows' errors)"
        keys = [k for k in self.best if k in self.study.user_attrs.get("keys", [])]
        lines = [
            f"{finished} trials; best: trial {self.best['trial']}, "
            f"{self.objective} = {format_number(self.best['objective'])}",
            *(f"  {k} = {self.best[k]}" for k in keys),
        ]
        return "\n".join(lines)


def _distributions(space: Space) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Optuna's distribution of every key, and per categorical key the values its
    choices (JSON text, which Optuna can store) stand for."""
    optuna = require("optuna")
    made: dict[str, Any] = {}
    decode: dict[str, dict[str, Any]] = {}
    options: dict[str, Any] = {**space.grid, **space.distributions}
    for key, value in options.items():
        if isinstance(value, (Uniform, LogUniform)):
            made[key] = optuna.distributions.FloatDistribution(
                float(value.low), float(value.high), log=isinstance(value, LogUniform)
            )
            continue
        values = list(value.values) if isinstance(value, Choice) else list(value)
        texts = [json.dumps(v) for v in values]
        decode[key] = dict(zip(texts, values))
        made[key] = optuna.distributions.CategoricalDistribution(texts)
    return made, decode


def _settings(params: Mapping[str, Any], decode: Mapping[str, Mapping[str, Any]]) -> dict:
    """A trial's parameters as override values."""
    return {k: decode[k][v] if k in decode else float(v) for k, v in params.items()}


def tune(
    scenario: str | Path | Scenario,
    space: Mapping[str, Any],
    objective: str,
    trials: int,
    duration: float | None = None,
    out: str | Path = "sweeps/tune",
    engine: str = "processes",
    workers: int | None = None,
    scheduler: str | None = None,
    sampler: str = "tpe",
    seed: int = 0,
    progress: bool = True,
) -> TuneResult:
    """Search ``space`` for the settings of least ``objective``.

    Parameters
    ----------
    scenario
        A scenario name, path, or loaded :class:`~chester_qp.Scenario` (its file and
        overrides).
    space
        ``{dotted key: list of values | Uniform | LogUniform | Choice}``.
    objective
        An expression of a row's figures to minimise
        (:class:`~chester_qp.app.sweep.objective.Objective`).
    trials
        The finished trials the study should have (counting a resumed study's).
    duration, out, engine, workers, scheduler
        As for :func:`~chester_qp.app.sweep.sweep`.
    sampler
        ``"tpe"`` (Optuna's TPE) or ``"random"``, seeded by ``seed``.
    progress
        Draw a progress bar on stderr.

    Returns
    -------
    TuneResult
        The study, the trials' rows and the best one.

    Raises
    ------
    ScenarioError
        A wrong key, value or distribution of the space.
    InvalidInputError
        A malformed objective, one naming a figure the rows do not have, an unknown
        sampler, or ``trials`` not a whole number >= 1.
    """
    optuna = require("optuna")
    table([], [])
    goal = Objective(objective)
    check_name("sampler", sampler, SAMPLERS, show_all=True)
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise InvalidInputError(f"trials must be a whole number >= 1, got {trials!r}")
    checked = Space(space, samples=1, seed=seed)
    path, base = scenario_file(scenario)
    check_space(path, base, checked)
    load_scenario(path, overrides=base).steps(duration)
    distributions, decode = _distributions(checked)
    digest, text = file_sha256(path), path.read_text("utf-8")
    duration = None if duration is None else float(duration)
    store = RowStore(out)
    name = hashlib.sha256(
        json.dumps(
            [digest, base, {k: repr(v) for k, v in distributions.items()}, goal.text, duration,
             sampler, seed],
            sort_keys=True,
        ).encode()
    ).hexdigest()[:16]  # fmt: skip
    study = _open_study(optuna, store, f"tune-{name}", sampler, seed)
    study.set_user_attr("keys", list(distributions))
    study.set_user_attr("objective", goal.text)

    def job_of(params: Mapping[str, Any]) -> Job:
        overrides = {**base, **_settings(params, decode)}
        return Job(str(path.resolve()), digest, overrides, duration, seed, text)

    run = _TrialRun(optuna, study, store, goal, job_of)
    run.resume()
    runner = make_engine(engine, workers, scheduler)
    bar = ProgressBar(f"tune {Path(out).name}", delay=0.5, enabled=progress, eta=True)
    try:
        run.run(runner, distributions, trials, bar)
    finally:
        runner.close()
        bar.close()
    frame = table([run.rows[n] for n in sorted(run.rows)], ["trial", "objective", "id",
                  *distributions, *ROW_COLUMNS[1:]])  # fmt: skip
    succeeded = [r for r in run.rows.values() if np.isfinite(r["objective"])]
    best = min(succeeded, key=lambda r: r["objective"]) if succeeded else None
    return TuneResult(study, frame, best, goal.text)


def _open_study(optuna: Any, store: RowStore, study_name: str, sampler: str, seed: int) -> Any:
    """The study of ``OUT/study.log`` (Optuna's journal file): created, or resumed
    with the trials it has."""
    journal = optuna.storages.journal
    storage = journal.JournalStorage(journal.JournalFileBackend(str(store.folder / "study.log")))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    names = {summary.study_name for summary in optuna.get_all_study_summaries(storage)}
    before = (
        len(optuna.load_study(study_name=study_name, storage=storage).trials)
        if study_name in names
        else 0
    )
    # A resumed study's sampler is seeded past the trials it has, so that it does not
    # draw again the settings the first run drew from the same seed.
    kind = optuna.samplers.TPESampler if sampler == "tpe" else optuna.samplers.RandomSampler
    return optuna.create_study(
        study_name=study_name, storage=storage, sampler=kind(seed=seed + before),
        load_if_exists=True,
    )  # fmt: skip


class _TrialRun:
    """A study's trials run through an engine: every finished rollout's row stored and
    its objective told to the study (``rows``: by trial number)."""

    def __init__(
        self,
        optuna: Any,
        study: Any,
        store: RowStore,
        goal: Objective,
        job_of: Callable[[Mapping[str, Any]], Job],
    ) -> None:
        self.optuna, self.study, self.store, self.goal = optuna, study, store, goal
        self.job_of = job_of
        self.rows: dict[int, dict[str, Any]] = {}
        self._checked_names = False

    def tell(self, number: int, row: dict[str, Any]) -> None:
        """Tell the study trial ``number``'s objective from its row (a failed trial
        without one)."""
        if row.get("status") == "ok" and not self._checked_names:
            self.goal.check_columns(row)
            self._checked_names = True
        value = self.goal(row) if row.get("status") == "ok" else float("nan")
        self.rows[number] = {**row, "trial": number, "objective": value}
        if np.isfinite(value):
            self.study.tell(number, value)
        else:
            self.study.tell(number, state=self.optuna.trial.TrialState.FAIL)

    def resume(self) -> None:
        """Take up the trials of an earlier run: their rows, and a trial that a killed
        run left running finished from its row, or marked failed without one."""
        states = self.optuna.trial.TrialState
        done_ids = self.store.ids()
        for trial in self.study.get_trials(deepcopy=False):
            job = self.job_of(trial.params)
            if trial.state == states.RUNNING:  # left running by a killed run
                if job.id in done_ids:
                    self.tell(trial.number, self.store.read([job.id])[0])
                else:
                    self.study.tell(trial.number, state=states.FAIL)
            elif job.id in done_ids:
                row = self.store.read([job.id])[0]
                value = trial.value if trial.value is not None else float("nan")
                self.rows[trial.number] = {**row, "trial": trial.number, "objective": value}

    def finished_count(self) -> int:
        """Trials that ran: complete, or failed with a row (a trial a killed run left
        behind without one was marked failed by :meth:`resume`, and is not counted)."""
        ids = self.store.ids()
        states = self.optuna.trial.TrialState
        return sum(
            1
            for t in self.study.get_trials(deepcopy=False)
            if t.state == states.COMPLETE
            or (t.state == states.FAIL and self.job_of(t.params).id in ids)
        )

    def run(self, runner: Any, distributions: dict[str, Any], trials: int, bar: Any) -> None:
        """Ask for and run trials, as many at once as ``runner`` has workers, until the
        study has ``trials`` that ran; settings that ran before take their row."""
        running: dict[Any, tuple[int, Job]] = {}
        try:
            while True:
                count = self.finished_count()
                bar(min(count, trials), trials)
                while len(running) < runner.workers and count + len(running) < trials:
                    trial = self.study.ask(distributions)
                    job = self.job_of(trial.params)
                    if job.id in self.store.ids():  # these settings ran before: their row
                        self.tell(trial.number, self.store.read([job.id])[0])
                        count += 1
                        continue
                    running[runner.submit(job)] = (trial.number, job)
                if not running:
                    break
                future = next(iter(runner.finished(list(running))))
                number, job = running.pop(future)
                row = runner.result(future)
                self.store.write(row)
                self.tell(number, row)
        finally:
            runner.cancel(list(running))
