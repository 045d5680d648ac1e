"""A local sweep's worker process killed outright: its rollout is a failed row saying
so, and the sweep runs every other rollout."""

import json
import os
import signal

import pytest

from chester_qp.app.sweep.engines import DEATHS_ALLOWED, ProcessEngine
from chester_qp.app.sweep.jobs import ROW_COLUMNS, Job, run_job
from chester_qp.app.sweep.space import Space
from chester_qp.app.sweep.store import RowStore
from chester_qp.app.sweep.sweep import plan, run_jobs

KEY = "tasks.*_toe.gain"
GAINS = [10.0, 15.0, 20.0, 25.0, 30.0]
DEADLY = 15.0  # the rollout whose worker dies
DURATION = 0.1


def _die(job: Job, how: int) -> dict:
    if job.overrides[KEY] == DEADLY:
        os.kill(os.getpid(), how)
    return run_job(job)


def kill_one(job: Job) -> dict:
    """In a worker: SIGKILL this process for the deadly gain, else the rollout."""
    return _die(job, signal.SIGKILL)


def terminate_one(job: Job) -> dict:
    """In a worker: SIGTERM this process for the deadly gain (the signal the pool ends
    its other workers with: the dead one cannot be told apart), else the rollout."""
    return _die(job, signal.SIGTERM)


def _sweep(tmp_path, target, workers):
    jobs = plan("skate", Space({KEY: GAINS}), duration=DURATION)
    store = RowStore(tmp_path)
    engine = ProcessEngine(workers, target=target)
    try:
        rows = run_jobs(jobs, store, engine, ["id", KEY, *ROW_COLUMNS[1:]], progress=False)
    finally:
        engine.close()
    return jobs, store, rows


pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="POSIX signals")


@pytest.mark.parametrize("workers", [1, 2])
def test_a_worker_killed_with_sigkill_gives_its_rollout_a_failed_row_and_the_rest_run(
    tmp_path, workers
):
    jobs, _, rows = _sweep(tmp_path, kill_one, workers)
    assert [r["id"] for r in rows] == [j.id for j in jobs]  # every point, in order, once
    by_gain = {r[KEY]: r for r in rows}
    dead = by_gain.pop(DEADLY)
    assert dead["status"] == "failed"
    assert "WorkerDied" in dead["error"] and "SIGKILL" in dead["error"], dead["error"]
    assert "steps" not in dead  # no figures: the rollout gave none
    for row in by_gain.values():
        assert row["status"] == "ok" and row["error"] == "", row["error"]
        assert row["steps"] == round(DURATION / 0.01)
    on_disk = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "rows").glob("*.json")}
    assert sorted(on_disk) == sorted(j.id for j in jobs)
    assert on_disk[dead["id"]]["status"] == "failed"


def test_a_worker_death_that_cannot_be_told_apart_fails_the_rollout_after_it_repeats(tmp_path):
    _, _, rows = _sweep(tmp_path, terminate_one, 2)
    by_gain = {r[KEY]: r for r in rows}
    assert len(by_gain) == len(GAINS)
    dead = by_gain.pop(DEADLY)
    assert dead["status"] == "failed" and "SIGTERM" in dead["error"], dead["error"]
    assert f"{DEATHS_ALLOWED} times" in dead["error"]
    # A rollout running beside it when its worker died is run again, not failed.
    assert all(r["status"] == "ok" for r in by_gain.values()), by_gain


def test_a_pool_found_broken_when_a_job_is_given_to_it_is_replaced(tmp_path):
    # A worker can die between the engine's wait and its next submit: the pool then
    # refuses the job at once (BrokenProcessPool from submit). With no job of its own
    # running, the engine replaces the pool and the job still runs.
    from concurrent.futures.process import BrokenProcessPool

    jobs = plan("skate", Space({KEY: [20.0]}), duration=DURATION)
    engine = ProcessEngine(1)
    broken_pool = engine._pool
    refused = []

    def refuse(*args, **kwargs):
        refused.append(args)
        raise BrokenProcessPool("a child process terminated abruptly")

    broken_pool.submit = refuse
    try:
        rows = run_jobs(
            jobs, RowStore(tmp_path), engine, ["id", KEY, *ROW_COLUMNS[1:]], progress=False
        )
    finally:
        engine.close()
    assert len(refused) == 1 and engine._pool is not broken_pool
    assert [r["status"] for r in rows] == ["ok"], rows
