"""What a process keeps between the rollouts and sweeps of one scenario: the robot,
reused only while what it was made of is unchanged."""

import os
import shutil
from pathlib import Path

import chester_qp as cq
from chester_qp.app.sweep.jobs import known_robot, remember_robot

MODEL = Path(__file__).parents[2] / "control" / "models" / "floating_quadruped.xml"


def test_the_kept_robot_is_reused_only_for_the_same_scenario_and_robot_tables(tmp_path):
    path = tmp_path / "quadruped.xml"
    shutil.copy(MODEL, path)
    robot = cq.Robot(path)
    remember_robot("abc", {"tasks.x.gain": 2.0}, robot)
    # Overrides outside the robot's tables leave it as it is.
    assert known_robot("abc", {"tasks.x.gain": 5.0}) is robot
    assert known_robot("abd", {}) is None  # another scenario file
    assert known_robot("abc", {"scenario.floor_height": 0.1}) is None


def test_an_edited_model_file_is_loaded_anew(tmp_path):
    path = tmp_path / "quadruped.xml"
    shutil.copy(MODEL, path)
    robot = cq.Robot(path)
    remember_robot("abc", {}, robot)
    assert known_robot("abc", {}) is robot
    # The same file edited in place (a user's change between two sweeps of one
    # process): the next rollout must not run the model it replaced.
    path.write_text(path.read_text() + "\n<!-- edited -->\n")
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert known_robot("abc", {}) is None
