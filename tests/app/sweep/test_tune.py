"""Tuning: an Optuna study over a sweep's space, run by the sweep's engines, resumable."""

import json

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.sweep import Uniform
from chester_qp.app.sweep.jobs import flatten
from chester_qp.app.sweep.objective import Objective

pytest.importorskip("optuna", reason="tuning needs optuna (the sweep extra)")

OBJECTIVE = "tracking.left.rms_mm.all + tracking.right.rms_mm.all + 10 * joint_limits.steps_outside"
SPACE = {"tasks.*_toe.gain": Uniform(5.0, 40.0), "controller.mode": ["hqp", "dls"]}
DURATION = 0.2


def test_a_study_finds_its_best_trial_and_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "tune"
    first = cq.tune("skate", SPACE, OBJECTIVE, 3, duration=DURATION, out=out, workers=1,
                    progress=False)  # fmt: skip
    assert len(first.rows) == 3 and len(first.study.trials) == 3
    assert len(list((out / "rows").glob("*.json"))) == 3
    again = cq.tune("skate", SPACE, OBJECTIVE, 5, duration=DURATION, out=out, workers=2,
                    progress=False)  # fmt: skip
    trials = again.study.trials
    assert len(trials) == 5 and all(t.state.name == "COMPLETE" for t in trials)
    assert len({json.dumps(t.params, sort_keys=True) for t in trials}) == 5  # no repeat
    assert len(list((out / "rows").glob("*.json"))) == 5
    # The first three were not run again: their rows are the same files.
    for row in first.rows.itertuples():
        assert (out / "rows" / f"{row.id}.json").is_file()
    best = again.best
    assert best["objective"] == min(t.value for t in trials)
    # The best settings, run directly, give the same objective (tolerance: none).
    overrides = {k: best[k] for k in SPACE}
    direct = flatten(cq.load_scenario("skate", overrides=overrides).run(DURATION).summary())
    assert Objective(OBJECTIVE)(direct) == best["objective"]
    assert "best: trial" in again.report() and "tasks.*_toe.gain" in again.report()


def test_failing_rollouts_are_failed_trials_with_their_rows(tmp_path):
    result = cq.tune("skate", {"tasks.*_toe.gain": [1e200]}, OBJECTIVE, 2, duration=DURATION,
                     out=tmp_path / "fail", workers=1, progress=False)  # fmt: skip
    assert [t.state.name for t in result.study.trials] == ["FAIL", "FAIL"]
    assert result.best is None and "none succeeded" in result.report()
    assert (result.rows["status"] == "failed").all()
    assert np.isnan(result.rows["objective"]).all()


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"objective": "tracking.left.rms_mm.all +"}, cq.InvalidInputError, "expression"),
        ({"trials": 0}, cq.InvalidInputError, "trials"),
        ({"sampler": "cmaes"}, cq.UnknownNameError, "random, tpe"),
        ({"space": {"tasks.*_toe.gain": Uniform(-5.0, 5.0)}}, cq.ScenarioError, "gain"),
    ],
)
def test_bad_arguments_are_refused_before_any_trial(kwargs, error, match, tmp_path):
    arguments = {"space": SPACE, "objective": OBJECTIVE, "trials": 2, **kwargs}
    with pytest.raises(error, match=match):
        cq.tune("skate", arguments.pop("space"), arguments.pop("objective"),
                arguments.pop("trials"), out=tmp_path / "bad", **arguments)  # fmt: skip


def test_trials_a_killed_run_left_running_are_finished_from_their_rows_or_replaced(tmp_path):
    from chester_qp.app.files import file_sha256
    from chester_qp.app.sweep.jobs import Job, run_job
    from chester_qp.app.sweep.store import RowStore

    out = tmp_path / "tune"
    space = {"tasks.*_toe.gain": Uniform(5.0, 40.0)}
    first = cq.tune("skate", space, OBJECTIVE, 2, duration=DURATION, out=out, workers=1,
                    progress=False)  # fmt: skip
    distributions = first.study.trials[0].distributions
    # A killed run: two trials asked, one of whose rollouts had finished (its row is
    # on disk), neither told.
    finished, lost = first.study.ask(distributions), first.study.ask(distributions)
    path = cq.load_scenario("skate").path
    job = Job(str(path.resolve()), file_sha256(path), dict(finished.params), DURATION, 0)
    RowStore(out).write(run_job(job))
    again = cq.tune("skate", space, OBJECTIVE, 4, duration=DURATION, out=out, workers=1,
                    progress=False)  # fmt: skip
    states = {t.number: t.state.name for t in again.study.trials}
    assert states[finished.number] == "COMPLETE"
    assert states[lost.number] == "FAIL"
    assert list(states.values()).count("COMPLETE") == 4  # the lost one was replaced
    assert len(states) == 5
