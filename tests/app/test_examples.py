"""The examples run from the repository's root, as a user would start them."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import chester_qp as cq
from chester_qp.app.files import check_outputs

ROOT = Path(__file__).resolve().parents[2]


def run_example(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if not env.get("DISPLAY"):
        env.setdefault("MUJOCO_GL", "egl")
    return subprocess.run(
        [sys.executable, *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_skate_writes_summary_figures_and_log(tmp_path):
    out = tmp_path / "skate"
    result = run_example("examples/skate.py", "--duration", "0.5", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "Toe error, RMS / max mm" in result.stdout
    assert "hqp (daqp)" in result.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [
            "clearance.png",  # every run of the skate measures its clearance
            "condition_left.png",
            "condition_right.png",
            "joints.png",
            "log.npz",
            "summary.json",
            "tracking.png",
        ]
    )
    assert json.loads((out / "summary.json").read_text())["steps"] == 50
    assert sorted(check_outputs(out)) == sorted(n for n in names if n != "summary.json")
    assert cq.Rollout.load(out / "log.npz").mode == "hqp"


def test_skate_compare(tmp_path):
    out = tmp_path / "compare"
    result = run_example("examples/skate.py", "--compare", "--duration", "0.3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].split()[-2:] == ["hqp", "dls"]
    assert cq.Rollout.load(out / "log_dls.npz").mode == "dls"
    summaries = json.loads((out / "summary.json").read_text())
    assert [s["mode"] for s in summaries.values()] == ["hqp", "dls"]
    # Written as one run: summary.json records every file beside it, with its SHA-256.
    assert sorted(check_outputs(out)) == sorted(
        p.name for p in out.iterdir() if p.suffix != ".json"
    )


def test_skate_unknown_mode_exits_2(tmp_path):
    result = run_example("examples/skate.py", "--mode", "fast", "--out", str(tmp_path))
    assert result.returncode == 2
    assert "unknown mode 'fast'" in result.stderr


def test_compose_tasks_tracks_the_circle():
    result = run_example("examples/compose_tasks.py", timeout=60.0)
    assert result.returncode == 0, result.stderr
    match = re.search(r"toe error: RMS ([0-9.]+) mm", result.stdout)
    assert match, result.stdout
    # The toe follows its 2 cm circle to well under a millimetre.
    assert float(match.group(1)) < 1.0
    assert "freedom          [4, 1, 0]" in result.stdout
