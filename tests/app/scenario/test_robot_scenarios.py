"""Scenario files for robots other than Chester: a model file, frame, com and damping
tasks, and the shipped arm scenario."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.scenario.loader import registry_robots
from chester_qp.app.scenario.trajectories import FigureEight
from chester_qp.model.resources import tasks_dir

needs_registry = pytest.mark.skipif(
    registry_robots() is None,
    reason="example-robot-data (in the test extra) is not installed: no Panda to load",
)

ARM_TEXT = (tasks_dir() / "arm_figure_eight.toml").read_text()


def _load(path_or_name, **kwargs):
    # The Panda's COLLADA visuals are left out with a warning (kinematics unchanged).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return cq.load_scenario(path_or_name, **kwargs)


def test_figure_eight_velocity_is_the_derivative_of_its_position():
    goal = FigureEight(np.zeros(3), [0.0, 0.1, 0.0], [0.0, 0.0, 0.05], 1.3)
    t, h = 0.7, 1e-6
    numeric = (goal(t + h)[0] - goal(t - h)[0]) / (2 * h)
    np.testing.assert_allclose(goal(t)[1], numeric, atol=1e-9)
    np.testing.assert_allclose(goal(0.0)[0], np.zeros(3), atol=0.0)


@needs_registry
def test_arm_scenario_loads_and_runs_on_its_figure_eight():
    scenario = _load("arm_figure_eight")
    assert scenario.robot.nv == 9 and scenario.task_names == ["hand", "posture"]
    roll = scenario.run(duration=2)
    assert roll.q.shape == (200, 9) and np.all(np.isfinite(roll.q))
    # The hand tracks the eight (20/s gain, full pose) to well under a millimetre.
    assert float(np.max(roll.task_error["hand"])) < 1e-3
    # Its orientation is held: the last step's hand axes are the start's to 1e-3 rad.
    robot = scenario.robot
    _, r0 = robot.frame_pose(scenario.q_start, "panda_hand_tcp")
    p, r1 = robot.frame_pose(roll.q[-1], "panda_hand_tcp")
    angle = np.arccos(np.clip((np.trace(r0.T @ r1) - 1) / 2, -1.0, 1.0))
    assert angle < 1e-3
    goal = scenario.goal("hand", float(roll.t[-1]))[0]
    assert np.linalg.norm(p - goal) < 1e-3
    within = (roll.q >= robot.lower - 1e-9) & (roll.q <= robot.upper + 1e-9)
    assert within.all()


@needs_registry
def test_com_and_damping_tasks_from_a_file(tmp_path):
    text = ARM_TEXT.replace(
        "[tasks.posture]",
        '[tasks.balance]\nlevel = 1\ntype = "com"\naxes = "xy"\ngain = 5.0\n\n'
        '[tasks.smallest]\nlevel = 2\ntype = "damping"\ncost = 0.1\n\n[tasks.posture]',
    ).replace('level = 1\ntype = "posture"', 'level = 3\ntype = "posture"')
    text = text.replace("damping = [1e-6, 1e-6]", "damping = 1e-6")
    path = tmp_path / "arm_more.toml"
    path.write_text(text.replace('model = "', f'model = "{registry_robots()}/'))
    scenario = _load(path)
    assert [s.kind for s in scenario.task_specs] == ["frame", "com", "damping", "posture"]
    roll = scenario.run(duration=0.3, mode="weighted")
    assert np.all(np.isfinite(roll.q)) and np.all(np.isfinite(roll.task_error["balance"]))


@needs_registry
@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('type = "frame"', 'type = "frames"', "frames.*valid.*frame"),
        ('frame = "panda_hand_tcp"', 'frame = "panda_palm"', "panda_palm"),
        ('orientation = "start"', 'orientation = "up"', "unknown value 'up'.*start, zero"),
        ('orientation = "start"', "orientation = [1.0, 0.0, 0.0, 0.5]", "norm 1"),
        ('orientation_axes = "xyz"', 'orientation_axes = "zx"', "orientation_axes"),
        ("gain = 20.0", "gain = -1.0", "gain"),
        ('kind = "figure_eight"', 'kind = "eight"', "eight.*figure_eight"),
        ("omega = 1.5707963267948966", "speed = 1.0", "speed"),
    ],
)
def test_bad_frame_task_tables_are_refused_naming_the_key(tmp_path, old, new, match):
    assert old in ARM_TEXT
    path = tmp_path / "bad.toml"
    path.write_text(ARM_TEXT.replace(old, new, 1).replace('name = "arm_figure_eight"\n', ""))
    with pytest.raises(cq.ScenarioError, match=match):
        _load(path)


def test_a_model_file_that_is_nowhere_is_refused_with_the_places_tried(tmp_path):
    path = tmp_path / "lost.toml"
    path.write_text(ARM_TEXT.replace("panda_description/urdf/panda.urdf", "nowhere/robot.urdf"))
    with pytest.raises(cq.ScenarioError, match=r"model.*no file 'nowhere/robot.urdf' in"):
        _load(path)


def test_a_model_that_is_no_robot_file_is_refused(tmp_path):
    path = tmp_path / "odd.toml"
    path.write_text(ARM_TEXT.replace("panda_description/urdf/panda.urdf", "robot.stl"))
    with pytest.raises(cq.ScenarioError, match=r"neither a shipped robot \(chester\)"):
        _load(path)
