"""Sweeps on local processes and on a Dask LocalCluster: their rows, failures, reruns."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import chester_qp as cq
from chester_qp.app.sweep.jobs import flatten

SPACE = {
    "tasks.*_toe.gain": [10.0, 1e200],  # 1e200: the step refuses the overflowing wanted change
    "controller.mode": ["hqp", "dls"],
    "controller.dls_damping": [0.1, 0.3],
}
DURATION = 0.3
TIMINGS = ("timing.median_us", "timing.p99_us", "timing.real_time_factor", "wall_s")


@pytest.fixture(scope="module")
def processes(tmp_path_factory):
    out = tmp_path_factory.mktemp("processes")
    return out, cq.sweep("skate", SPACE, duration=DURATION, out=out, workers=2, progress=False)


@pytest.fixture(scope="module")
def dask(tmp_path_factory):
    pytest.importorskip("distributed", reason="the Dask engine needs dask[distributed]")
    out = tmp_path_factory.mktemp("dask")
    frame = cq.sweep(
        "skate", SPACE, duration=DURATION, out=out, engine="dask", workers=2, progress=False
    )
    return out, frame


def _same(a, b):
    """Equal cells, NaN to NaN; numbers exactly (a table holds a column of whole
    numbers with gaps as floats)."""
    if isinstance(b, np.generic):
        b = b.item()
    if a is None:  # a table's column of figures holds a missing one as NaN
        return b is None or (isinstance(b, float) and math.isnan(b))
    if isinstance(a, (int, float)) and not isinstance(a, bool):
        return (math.isnan(a) and math.isnan(b)) if math.isnan(a) else float(a) == float(b)
    return a == b


def test_a_sweep_has_a_row_per_point_with_its_keys_summary_seed_time_and_status(processes):
    out, frame = processes
    assert len(frame) == 8 and frame["id"].is_unique
    assert list(frame.columns[:8]) == [
        "id", *SPACE, "seed", "status", "error", "wall_s",
    ]  # fmt: skip
    assert "tracking.right.rms_mm.all" in frame.columns and "toes.front_right_toe.max_mm" in frame
    assert set(frame["controller.mode"]) == {"hqp", "dls"}
    ok = frame[frame["status"] == "ok"]
    assert len(ok) == 4 and (ok["error"] == "").all() and (ok["wall_s"] > 0).all()
    assert (ok["steps"] == round(DURATION / 0.01)).all()
    saved = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(saved, frame)
    assert sorted(p.stem for p in (out / "rows").glob("*.json")) == sorted(frame["id"])


def test_a_failing_rollout_is_a_row_with_its_error_and_the_sweep_goes_on(processes):
    _, frame = processes
    failed = frame[frame["tasks.*_toe.gain"] == 1e200]
    assert len(failed) == 4 and (failed["status"] == "failed").all()
    assert failed["error"].str.contains("InvalidInputError").all()
    assert failed["error"].str.contains("non-finite or overflowing gain").all()
    assert failed["tracking.right.rms_mm.all"].isna().all()


def test_a_row_is_a_direct_run_with_the_same_overrides(processes):
    out, frame = processes
    row = frame[
        (frame["controller.mode"] == "dls")
        & (frame["controller.dls_damping"] == 0.3)
        & (frame["tasks.*_toe.gain"] == 10.0)
    ].iloc[0]
    overrides = {k: row[k] for k in SPACE}
    direct = flatten(cq.load_scenario("skate", overrides=overrides).run(DURATION).summary())
    compared = [k for k in direct if k not in TIMINGS]
    assert len(compared) > 30
    for key in compared:
        assert _same(direct[key], row[key]), key
    # The row's file holds each figure as the summary gave it.
    stored = json.loads((out / "rows" / f"{row['id']}.json").read_text())
    for key in compared:
        assert _same(direct[key], stored[key]) and type(direct[key]) is type(stored[key]), key


def test_local_processes_and_dask_give_the_same_rows(processes, dask):
    (_, a), (_, b) = processes, dask
    assert list(a.columns) == list(b.columns)
    assert list(a["id"]) == list(b["id"])
    figures = [c for c in a.columns if c not in TIMINGS]
    pd.testing.assert_frame_equal(a[figures], b[figures], check_exact=True)


def test_running_again_runs_only_the_missing_rows(processes, tmp_path):
    out, frame = processes
    again = tmp_path / "again"
    again.mkdir()
    (again / "rows").mkdir()
    rows = sorted((out / "rows").glob("*.json"))
    kept = rows[:5]
    for path in kept:
        (again / "rows" / path.name).write_bytes(path.read_bytes())
    before = {p.name: p.stat().st_mtime_ns for p in (again / "rows").iterdir()}
    # A write cut short by a kill: a hidden temporary file of a writer that is gone,
    # ignored and removed.
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    (again / "rows" / f".x-{gone}-0123abcd.tmp.json").write_text('{"id": "x", "sta')
    redone = cq.sweep("skate", SPACE, duration=DURATION, out=again, workers=1, progress=False)
    after = {p.name: p.stat().st_mtime_ns for p in (again / "rows").iterdir()}
    assert {n: after[n] for n in before} == before  # the rows it had were not run again
    assert sorted(after) == sorted(p.name for p in rows)  # the missing ones were
    figures = [c for c in frame.columns if c not in TIMINGS]
    pd.testing.assert_frame_equal(redone[figures], frame[figures], check_exact=True)


def test_retry_failed_runs_again_the_failed_rows_only(processes, tmp_path):
    out, frame = processes
    again = tmp_path / "retry"
    (again / "rows").mkdir(parents=True)
    for path in (out / "rows").glob("*.json"):
        (again / "rows" / path.name).write_bytes(path.read_bytes())
    ok_ids = set(frame.loc[frame["status"] == "ok", "id"])
    before = {i: (again / "rows" / f"{i}.json").stat().st_mtime_ns for i in ok_ids}
    cq.sweep("skate", SPACE, duration=DURATION, out=again, workers=1, progress=False,
             retry_failed=True)  # fmt: skip
    assert {i: (again / "rows" / f"{i}.json").stat().st_mtime_ns for i in ok_ids} == before
    failed_ids = set(frame["id"]) - ok_ids
    for i in failed_ids:
        assert json.loads((again / "rows" / f"{i}.json").read_text())["status"] == "failed"


@pytest.mark.parametrize(
    ("space", "names"),
    [
        ({"tasks.front_rigth_toe.gain": [1.0]}, ["front_rigth_toe", "front_right_toe"]),
        ({"tasks.*_toe.gain": [10.0, -1.0]}, ["tasks.*_toe.gain = -1.0", "gain"]),
        ({"controller.mode": ["hqp", "fast"]}, ["controller.mode = 'fast'", "dls"]),
        ({"controller.bogus": [1]}, ["controller.bogus", "valid keys"]),
        ({"tasks.*_toe.gain": cq.app.sweep.Uniform(-5.0, 5.0)}, ["-5.0", "gain"]),
    ],
)
def test_bad_keys_and_values_are_refused_before_any_rollout(space, names, tmp_path):
    with pytest.raises(cq.ScenarioError) as error:
        cq.sweep("skate", space, duration=DURATION, out=tmp_path / "bad", samples=2)
    for name in names:
        assert name in str(error.value)
    assert not (tmp_path / "bad").exists()


def test_unknown_engines_and_bad_worker_counts_are_refused(tmp_path):
    with pytest.raises(cq.UnknownNameError, match="dask, processes"):
        cq.sweep("skate", {"tasks.elbow_down.gain": [1.0]}, out=tmp_path, engine="ray")
    with pytest.raises(cq.InvalidInputError, match="workers"):
        cq.sweep("skate", {"tasks.elbow_down.gain": [1.0]}, out=tmp_path, workers=0)
    with pytest.raises(cq.InvalidInputError, match="engine='dask'"):
        cq.sweep("skate", {"tasks.elbow_down.gain": [1.0]}, out=tmp_path, scheduler="tcp://x:1")


def test_a_sweep_on_a_running_scheduler_gives_the_same_rows(processes, tmp_path):
    """What a cluster of other machines is to a sweep: a scheduler's address."""
    distributed = pytest.importorskip("distributed", reason="needs dask[distributed]")
    _, frame = processes
    space = {"tasks.*_toe.gain": [10.0], "controller.mode": ["hqp", "dls"],
             "controller.dls_damping": [0.1]}  # fmt: skip
    env = {"PYTHONPATH": os.pathsep.join(sys.path)}  # its workers import this chester_qp
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, env=env) as cluster:  # fmt: skip
        address = cluster.scheduler_address
        rows = cq.sweep("skate", space, duration=DURATION, out=tmp_path / "remote",
                        engine="dask", scheduler=address, progress=False)  # fmt: skip
    assert len(rows) == 2
    figures = [c for c in rows.columns if c not in TIMINGS]
    expected = frame.set_index("id").loc[list(rows["id"])].reset_index()
    pd.testing.assert_frame_equal(rows[figures], expected[figures], check_exact=True,
                                  check_dtype=False)  # fmt: skip


def test_a_worker_without_the_scenario_file_runs_the_text_the_job_carries(tmp_path):
    """A worker on another machine: the file is not at the job's path."""
    from chester_qp.app.files import file_sha256
    from chester_qp.app.sweep.jobs import Job, run_job

    path = tmp_path / "mine.toml"
    path.write_text(cq.load_scenario("skate").path.read_text())
    job = Job(str(path), file_sha256(path), {"controller.mode": "dls"}, 0.1, 0, path.read_text())
    here = run_job(job)
    path.write_text("not the file any more")  # another machine: another file, or none
    elsewhere = run_job(job)
    path.unlink()
    missing = run_job(job)
    assert here["status"] == elsewhere["status"] == missing["status"] == "ok"
    for key in ("tracking.right.rms_mm.all", "toes.front_left_toe.max_mm"):
        assert here[key] == elsewhere[key] == missing[key]


def test_a_workers_rollouts_of_one_model_share_its_robot_and_give_their_own_rows(monkeypatch):
    """A worker keeps the robot of its last rollout for the next one made of the same
    file and robot tables; an override of those tables builds its own robot; either
    way a row is the direct run's."""
    from chester_qp.app.sweep import Space
    from chester_qp.app.sweep.jobs import run_job
    from chester_qp.app.sweep.sweep import plan

    made = []
    init = cq.Robot.__init__

    def counted(self, *args, **kwargs):
        made.append(1)
        init(self, *args, **kwargs)

    space = Space({"tasks.*_toe.gain": [12.0, 24.0], "render.floor_height": [-0.2, -0.1]})
    jobs = plan("skate", space, duration=0.05)
    monkeypatch.setattr(cq.Robot, "__init__", counted)
    built = []
    for job in jobs:  # gains 12 (floors -0.2, -0.1), then 24 (floors -0.2, -0.1)
        before = len(made)
        row = run_job(job)
        built.append(len(made) - before)
        monkeypatch.setattr(cq.Robot, "__init__", init)
        direct = flatten(cq.load_scenario("skate", overrides=job.overrides).run(0.05).summary())
        monkeypatch.setattr(cq.Robot, "__init__", counted)
        assert row["status"] == "ok", row["error"]
        for key in (k for k in direct if k not in TIMINGS):
            assert _same(direct[key], row[key]), (job.overrides, key)
    # Each job's floor differs from the one before it (the grid's order: gain 12 on
    # both floors, then gain 24 on both): each builds its own robot.
    assert built[1:] == [1, 1, 1]
    same_floor = [j for j in jobs if j.overrides["render.floor_height"] == -0.2]
    made.clear()
    for job in same_floor:
        run_job(job)
    assert len(made) == 1  # the first of them builds it, the second keeps it
