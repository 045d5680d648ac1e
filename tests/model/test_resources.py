"""The shipped model and scenarios are found in a source checkout and travel inside
the wheel, so an installed (not editable) package finds them too."""

import subprocess
import sys
import zipfile
from pathlib import Path

from chester_qp.model.resources import models_dir, tasks_dir

ROOT = Path(__file__).resolve().parents[2]


def test_the_checkout_finds_models_and_tasks():
    assert (models_dir() / "chester.urdf").is_file()
    assert {"skate.toml", "crouch.toml", "reach.toml"} <= {p.name for p in tasks_dir().iterdir()}


def test_the_wheel_carries_the_model_and_the_scenarios(tmp_path):
    # Builds the wheel as pip would for a user (hatchling in an isolated environment).
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", str(ROOT), "-w", tmp_path],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("chester_qp-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "chester_qp/data/models/chester.urdf" in names
    for scenario in ("skate", "crouch", "reach"):
        assert f"chester_qp/data/scenarios/{scenario}.toml" in names
    # The scenario files never stand where the task types' subpackage is.
    assert not any(n.startswith("chester_qp/tasks/") and n.endswith(".toml") for n in names)
