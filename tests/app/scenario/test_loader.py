"""Loading scenarios: bad files are refused when loaded, naming the file, the table or
key, and the valid choices; the values chester_qp's constructors check are checked by
them."""

import textwrap
from pathlib import Path

import pytest

import chester_qp as cq
from chester_qp.model.resources import tasks_dir


def test_shipped_scenarios_are_listed():
    assert {"skate", "crouch", "reach"} <= set(cq.list_scenarios())


SKATE_TEXT = (tasks_dir() / "skate.toml").read_text()


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("gain = 20.0                  # λ, 1/s", "gian = 20.0"), ["gian", "valid keys", "gain"]),
        (('frame = "front_left_toe_link"', 'frame = "front_left_toe"'), ["front_left_toe_link"]),
        (('locked = ["front_left_shoulder"', 'locked = ["front_left_sholder"'), ["sholder"]),
        (('axes = "xz"                  # the', 'axes = "xw"  # the'), ["'xw'", "xyz"]),
        (('kind = "sin2"', 'kind = "cosine"'), ["cosine", "sin2", "ramp"]),
        (("gain = 10.0                  # λs", "gain = -10.0  #"), ["gain", ">= 0"]),
        (
            ('goal = { kind = "hold", at = "zero" }', 'goal = { kind = "spiral" }'),
            ["spiral", "hold"],
        ),
        # The controller checks its mode: its message names the key and every mode.
        (('mode = "hqp"', 'mode = "qp"'), ["[controller]", "mode 'qp'", "hqp", "weighted", "dls"]),
        (("dt = 0.01 ", "dt = -0.01 "), ["dt", "> 0"]),
        (
            (
                'rotate_by = "base_roll", axis = "y" }\n\n[tasks.front_right',
                'rotate_by = "base_roll", axis = "q" }\n\n[tasks.front_right',
            ),
            ["axis", "'q'"],
        ),
    ],
)
def test_bad_scenarios_name_the_file_key_and_choices(tmp_path, change, expected):
    old, new = change
    assert old in SKATE_TEXT, old  # the test edits a line that exists
    path = write(tmp_path, SKATE_TEXT.replace(old, new, 1))
    with pytest.raises(cq.ScenarioError) as info:
        cq.load_scenario(path)
    message = str(info.value)
    assert "bad.toml" in message
    for part in expected:
        assert part in message, (part, message)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (('wrap = { joint = "world_horiz"', 'wrap = { joint = "world_yaw"'), ["wrap", "world_yaw"]),
        (("at = 3.0, to = -3.0", "at = 3.0, to = 4.0"), ["to", "below at"]),
        (("clearance_every = 5 ", "clearance_every = 0 "), ["clearance_every", ">= 1"]),
        (('"rear_left", "rear_right"]  # leg', '"rear_middle"]  #'), ["[summary]", "rear_middle"]),
        (('clearance_board = "board"', 'clearance_board = "bord"'), ["[summary]", "'board'"]),
        (("windows = [[0.0, 10.0]", "windows = [[10.0, 0.0]"), ["windows", "start < stop"]),
        (("width = 640", "width = 0"), ["width", "pixels"]),
        (('camera = { body = "base_link"', 'camera = { body = "base"'), ["body", "base_link"]),
        (('solver = "daqp"', 'solver = "gurobi"'), ["do not make a controller", "gurobi"]),
        (("damping = [2e-4, 1e-6]", "damping = [2e-4]"), ["controller", "one per level (2)"]),
        (
            ("joint_limits = true", 'joint_limits = true\non_infeasible = "stop"'),
            ["do not make a controller", "on_infeasible", "'stop'", "hold", "raise", "relax"],
        ),
        (("level = 1", "level = 2"), ["do not make a controller", "level 1 is empty"]),
        (("level = 1", "level = -1"), ["[tasks.elbow_down] level", ">= 0"]),
        (
            ("gain = 10.0                  # λs, 1/s", "gain = 10.0\ncost = [1.0, -1.0]"),
            ["[tasks.elbow_down]", "cost", ">= 0"],
        ),
        (("amplitude = -0.1", 'amplitude = "big"'), ["amplitude", "a number"]),
    ],
)
def test_bad_scenarios_are_caught_when_loaded_not_when_run(tmp_path, change, expected):
    old, new = change
    assert old in SKATE_TEXT, old
    with pytest.raises(cq.ScenarioError) as info:
        cq.load_scenario(write(tmp_path, SKATE_TEXT.replace(old, new, 1)))
    for part in expected:
        assert part in str(info.value), (part, str(info.value))


def test_a_ramp_whose_min_exceeds_its_max_is_refused(tmp_path):
    text = (
        (tasks_dir() / "reach.toml")
        .read_text()
        .replace("rate = 0.02", "rate = 0.02\nmin = 1.0\nmax = 0.0")
    )
    with pytest.raises(cq.ScenarioError, match="min: must not exceed max"):
        cq.load_scenario(write(tmp_path, text))


def test_malformed_toml_gives_the_line(tmp_path):
    lines = SKATE_TEXT.splitlines()
    lines[10] = "dt = = 0.01"
    with pytest.raises(cq.ScenarioError, match=r"line 11"):
        cq.load_scenario(write(tmp_path, "\n".join(lines)))


def test_truncated_toml_is_refused_with_its_line(tmp_path):
    cut = SKATE_TEXT[: SKATE_TEXT.index("[tasks.front_right_toe]") + 12]
    with pytest.raises(cq.ScenarioError, match=r"not valid TOML.*line"):
        cq.load_scenario(write(tmp_path, cut))


def test_start_outside_limits_is_refused_or_clipped_on_request(tmp_path):
    text = SKATE_TEXT.replace("world_vert = 0.4\n", "world_vert = 0.4\nfront_left_foot = 0.5\n")
    with pytest.raises(cq.ScenarioError, match=r"front_left_foot.*outside the joint limits"):
        cq.load_scenario(write(tmp_path, text))
    clipped = text.replace("joint_limits = true", "joint_limits = true\nclip_start = true")
    scenario = cq.load_scenario(write(tmp_path, clipped, "clipped.toml"))
    assert scenario.q_start[scenario.robot.joint_index("front_left_foot")] == 0.1


def test_a_report_table_is_to_be_renamed_summary(tmp_path):
    text = SKATE_TEXT.replace("\n[summary]\n", "\n[report]\n")
    with pytest.raises(cq.ScenarioError, match=r"bad.toml: .*\[report\].*\[summary\]"):
        cq.load_scenario(write(tmp_path, text))


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(cq.ScenarioError, match="skate"):
        cq.load_scenario("snowboard")


def test_rotation_by_a_joint_without_time_function_is_refused(tmp_path):
    text = SKATE_TEXT.replace(
        'goal = { kind = "relative", to = "front_left_toe", rotate_by = "base_roll"',
        'goal = { kind = "relative", to = "front_left_toe", rotate_by = "front_left_leg"',
    )
    with pytest.raises(cq.ScenarioError, match=r"rotate_by.*front_left_leg"):
        cq.load_scenario(write(tmp_path, text))


def test_a_scenario_naming_no_legs_measures_no_clearance(tmp_path):
    lines = [line for line in SKATE_TEXT.splitlines() if not line.startswith("clearance_")]
    rollout = cq.load_scenario(write(tmp_path, "\n".join(lines))).run(duration=0.1)
    assert rollout.clearance == {} and rollout.summary()["clearance"] == {}
