"""Inequality tasks and collision avoidance in scenario files: what the keys build,
the errors they give (file, table, key, choices), and the shipped skate_clearance."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.model.resources import tasks_dir

CLEARANCE_TEXT = (tasks_dir() / "skate_clearance.toml").read_text()
SKATE_TEXT = (tasks_dir() / "skate.toml").read_text()
CLEARANCE_MM = 20.0


def write(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_skate_clearance_is_shipped_with_hard_collision_avoidance():
    assert "skate_clearance" in cq.list_scenarios()
    sc = cq.load_scenario("skate_clearance")
    (avoid,) = sc.collision_avoidance
    assert avoid.min_distance == 0.0201  # 20 mm kept, with 0.1 mm for the rows' linearisation
    ctrl, _ = sc.build_controller()
    assert avoid in ctrl.constraints
    assert sc.summary_settings["clearance_every"] == 1


BOUNDED_TOE = """
[tasks.toe_above]
level = 1
type = "point"
frame = "front_right_toe_link"
relative_to = "world_yaw_d"
axes = "z"
gain = 20.0
lower = -0.3
upper = [0.5]
track = false

[tasks.knees]
level = 1
type = "posture"
gain = 10.0
targets = { front_right_leg = 0.0 }
lower = -2.0
upper = 1.0
track = false

[tasks.apart]
level = 1
type = "collision_avoidance"
pairs = [["front_right_*", "rear_right_*"]]
min_distance = 0.015
detection_distance = 0.03
"""


def test_bounds_and_collision_tasks_in_a_file(tmp_path):
    text = SKATE_TEXT.replace("# ---- what the summary", BOUNDED_TOE + "\n# ---- what the summary")
    sc = cq.load_scenario(write(tmp_path, text, "bounded.toml"))
    toe, knees, apart = (sc.task(n) for n in ("toe_above", "knees", "apart"))
    assert not toe.tracks and toe.lower.tolist() == [-0.3] and toe.upper.tolist() == [0.5]
    assert not knees.tracks and knees.lower.tolist() == [-2.0]
    assert isinstance(apart, cq.CollisionAvoidance) and apart.min_distance == 0.015
    roll = sc.run(duration=0.2, mode="hqp")
    assert np.all(np.isfinite(roll.q))
    for name in ("toe_above", "knees", "apart"):  # errors: how far outside the bounds
        assert np.all(roll.task_error[name] == 0.0)
    with pytest.raises(cq.ChesterError, match="dls"):
        sc.run(duration=0.02, mode="dls")


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("min_distance = 0.0201 ", "min_distance = -0.02 ", ["min_distance", ">= 0"]),
        ('["front_right_*", "board"]', '["front_right_*", "bord"]', ["pairs", "bord", "board"]),
        ('["front_right_*", "board"]', '["front_right_*"]', ["pairs", "[first, second]"]),
        ('["front_right_*", "board"]', '["frnt_right_*", "board"]', ["selects no collision shape"]),
        ("detection_distance = 0.03 ", "detection_distance = 0.01 ", ["must exceed"]),
        ('name = "legs_apart"', 'nme = "legs_apart"', ["nme", "valid keys", "min_distance"]),
        ("gain = 20.0                  # 1/s", "gain = 0.0  # 1/s", ["gain", "> 0"]),
    ],
)
def test_bad_collision_avoidance_names_the_file_key_and_choices(tmp_path, old, new, expected):
    assert old in CLEARANCE_TEXT, old
    path = write(tmp_path, CLEARANCE_TEXT.replace(old, new, 1))
    with pytest.raises(cq.ScenarioError) as info:
        cq.load_scenario(path)
    message = str(info.value)
    assert "bad.toml" in message and "constraints.collision_avoidance" in message
    for part in expected:
        assert part in message, (part, message)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("lower = -0.3", 'lower = "low"', ["lower", "a number or a list"]),
        ("upper = [0.5]", "upper = [0.5, 1.0]", ["upper", "1 or 1 numbers"]),
        (
            "track = false\n\n[tasks.knees]",
            'track = "no"\n\n[tasks.knees]',
            ["track", "true or false"],
        ),
        ("lower = -2.0\nupper = 1.0", "lower = 2.0\nupper = 1.0", ["lower bound above upper"]),
    ],
)
def test_bad_bounds_name_the_file_task_and_key(tmp_path, old, new, expected):
    text = SKATE_TEXT.replace("# ---- what the summary", BOUNDED_TOE + "\n# ---- what the summary")
    assert old in text, old
    with pytest.raises(cq.ScenarioError) as info:
        cq.load_scenario(write(tmp_path, text.replace(old, new, 1)))
    message = str(info.value)
    assert "bad.toml" in message
    for part in expected:
        assert part in message, (part, message)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_skate_clearance_keeps_20_mm_at_every_step_and_tracks(mode):
    roll = cq.load_scenario("skate_clearance").run(duration=20.0, mode=mode, solver="daqp")
    assert roll.clearance_steps.tolist() == list(range(roll.steps))  # every step measured
    for key in ("legs", "board"):
        # The damper keeps the linearised distance; the true one is measured here.
        assert roll.clearance[key].min() >= CLEARANCE_MM / 1000 - 1e-6
    summary = roll.summary()
    assert summary["tracking"]["left"]["rms_mm"]["all"] <= 11.5
    assert summary["tracking"]["right"]["rms_mm"]["all"] <= 6.5
    assert summary["joint_limits"]["steps_outside"] == 0
