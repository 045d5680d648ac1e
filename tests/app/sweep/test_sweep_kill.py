"""A sweep killed with SIGKILL partway, then run again: every row exactly once."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

ARGS = [
    "sweep", "skate", "--duration", "0.5", "--workers", "1",
    "--grid", "tasks.*_toe.gain=[10.0, 15.0, 20.0, 25.0, 30.0]",
    "--grid", 'controller.mode=["hqp", "dls"]',
]  # fmt: skip
POINTS = 10


def _command(out):
    # The worktree's (or CI's) chester_qp, in the command and in its workers.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    code = "import sys; from chester_qp.app.cli import main; sys.exit(main(sys.argv[1:]))"
    return [sys.executable, "-c", code, *ARGS, "--out", str(out)], env


def _finished(rows):
    """``{name: contents}`` of the finished rows: a row being written when the sweep was
    killed is a hidden temporary (``.ID-….tmp.json``), not a row."""
    return {p.name: p.read_bytes() for p in rows.glob("*.json") if not p.name.startswith(".")}


@pytest.mark.skipif(not hasattr(os, "killpg"), reason="SIGKILL of a process group is POSIX")
def test_a_sweep_killed_with_sigkill_then_run_again_has_every_row_exactly_once(tmp_path):
    out = tmp_path / "killed"
    command, env = _command(out)
    process = subprocess.Popen(
        command, env=env, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    rows = out / "rows"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if rows.is_dir() and len(_finished(rows)) >= 3:
                break
            time.sleep(0.05)
        assert process.poll() is None, process.stderr.read().decode()
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the command and its workers, at once
        process.wait()
    before = _finished(rows)
    assert 3 <= len(before) < POINTS, "killed after some rows and before the last"
    for text in before.values():
        assert json.loads(text)["status"] == "ok"  # every file on disk is whole

    command, env = _command(out)
    finished = subprocess.run(command, env=env, capture_output=True, timeout=600)
    assert finished.returncode == 0, finished.stderr.decode()
    after = _finished(rows)
    assert not [p for p in rows.iterdir() if p.name.startswith(".")]  # no temporary left
    assert len(after) == POINTS
    assert {n: after[n] for n in before} == before  # finished work was not done again
    frame = pd.read_parquet(out / "results.parquet")
    assert len(frame) == POINTS and frame["id"].is_unique
    assert sorted(frame["id"] + ".json") == sorted(after)
    assert (frame["status"] == "ok").all()
    grid = set(zip(frame["tasks.*_toe.gain"], frame["controller.mode"]))
    assert len(grid) == POINTS
