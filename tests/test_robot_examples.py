"""The robot examples run on the registry's models (example-robot-data), as a user
would start them, and print their summaries."""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

try:
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip(
        "example-robot-data is not installed (pip install example-robot-data): the robot "
        "examples run on its URDFs by default",
        allow_module_level=True,
    )


def run_example(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if not env.get("DISPLAY"):
        env.setdefault("MUJOCO_GL", "egl")
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )


def figure(stdout: str, key: str) -> float:
    """The number printed after ``key`` in a summary."""
    match = re.search(rf"^\s*{re.escape(key)}\s+(\S+)\s*$", stdout, re.MULTILINE)
    assert match, f"{key!r} not in\n{stdout}"
    return float(match.group(1))


@pytest.mark.parametrize(
    ("script", "keys"),
    [
        ("quadruped_go1.py", ["feet drift (m) max", "trunk error (m) max"]),
        ("humanoid_g1.py", ["feet drift (m) max", "CoM xy error (m) max", "hand error (m) max"]),
        ("arm.py", ["position error (m) max", "orientation error (rad) max"]),
    ],
)
def test_example_runs_on_its_registry_model(script, keys, tmp_path):
    result = run_example(f"examples/{script}", "--duration", "0.5", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert "example-robot-data" in result.stdout  # the default model
    assert figure(result.stdout, "steps") == 50
    assert figure(result.stdout, "steps outside the joint limits") == 0
    assert figure(result.stdout, "µs per step (median)") > 0
    for key in keys:
        assert figure(result.stdout, key) < 0.05
    assert {p.name for p in tmp_path.iterdir()} >= {"log.npz", "summary.json", "errors.png"}


def test_quadruped_feet_held_under_strict_priority():
    # dt = 5 ms: the feet's drift is the second-order remainder of a linear step.
    result = run_example(
        "examples/quadruped_go1.py", "--duration", "0.5", "--dt", "0.005", "--mode", "hqp"
    )
    assert result.returncode == 0, result.stderr
    assert figure(result.stdout, "feet drift (m) max") < 1e-6


@pytest.mark.parametrize("level0", ["feedforward", "linear"])
def test_quadruped_level0_options(level0):
    # --level0 picks how the feet are held. Over 0.5 s (the trunk still in reach, the
    # motion smooth) the linear step leaves its curvature error (about 1e-6 m RMS at
    # dt = 10 ms), the feedforward takes off most of it (about 1e-8 m), and neither
    # is the correction's 1e-12 m (the default, tested above).
    result = run_example("examples/quadruped_go1.py", "--duration", "0.5", "--level0", level0)
    assert result.returncode == 0, result.stderr
    rms = figure(result.stdout, "feet drift (m) RMS")
    assert figure(result.stdout, "feet drift (m) max") < 1e-5
    if level0 == "feedforward":
        assert 1e-10 < rms < 1e-7
    else:
        assert 1e-7 < rms < 1e-5
