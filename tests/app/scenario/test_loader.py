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


# ---- names, sizes and shapes a file may not choose ---------------------------------


@pytest.mark.parametrize("name", ["/tmp/elsewhere", "../../elsewhere", "a/b", "..", "", "a b"])
def test_a_scenario_name_that_is_not_a_plain_name_is_refused(tmp_path, name):
    text = SKATE_TEXT.replace('name = "skate"', f"name = {name!r}".replace("'", '"'))
    with pytest.raises(cq.ScenarioError) as info:
        cq.load_scenario(write(tmp_path, text))
    message = str(info.value)
    assert "bad.toml: [scenario] name:" in message and "not a plain name" in message
    assert "letters, digits, '_', '-' and '.'" in message


def test_a_file_name_that_is_not_a_plain_name_needs_a_name_in_the_file(tmp_path):
    text = SKATE_TEXT.replace('name = "skate"\n', "")
    with pytest.raises(cq.ScenarioError, match=r"'my skate' \(the file's name; set \[scenario\]"):
        cq.load_scenario(write(tmp_path, text, "my skate.toml"))
    assert cq.load_scenario(write(tmp_path, text, "my-skate.toml")).name == "my-skate"


# A point task given the name "" would take its frame's name instead, and the run's
# records of "" would be silently empty.
POINT_WITHOUT_NAME = SKATE_TEXT.replace("[tasks.rear_right_toe]", '[tasks.""]').replace(
    'right_toes = ["front_right_toe", "rear_right_toe"]', 'right_toes = ["front_right_toe"]'
)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        (POINT_WITHOUT_NAME, "''"),
        (SKATE_TEXT.replace("[tasks.elbow_down]", '[tasks.""]'), "''"),
        (SKATE_TEXT.replace("[tasks.elbow_down]", '[tasks." elbow"]'), "' elbow'"),
    ],
    ids=["point", "posture", "spaces"],
)
def test_a_task_needs_a_name(tmp_path, text, named):
    with pytest.raises(cq.ScenarioError, match=rf"bad.toml: \[tasks\] {named}: .*non-empty"):
        cq.load_scenario(write(tmp_path, text))


@pytest.mark.parametrize(
    "key", ["left_toes", "right_toes", "elbow_joints", "clearance_legs", "clearance_board_legs"]
)
def test_summary_lists_of_names_refuse_other_values(tmp_path, key):
    lines = [
        f"{key} = [[]]" if line.startswith(f"{key} =") else line for line in SKATE_TEXT.splitlines()
    ]
    with pytest.raises(cq.ScenarioError, match=rf"bad.toml: \[summary\] {key}: must be a list of"):
        cq.load_scenario(write(tmp_path, "\n".join(lines)))


def test_tables_nested_too_deep_are_a_scenario_error_naming_the_file(tmp_path):
    text = "[scenario]\nx = " + "[" * 5000 + "]" * 5000 + "\n"
    with pytest.raises(cq.ScenarioError, match=r"bad\.toml: .*nested too deep"):
        cq.load_scenario(write(tmp_path, text))


@pytest.mark.parametrize("coefficients", ["{}", '{ "attach-board" = 0.0, front_left_leg = 0 }'])
def test_a_coupling_without_a_non_zero_coefficient_is_refused_at_its_key(tmp_path, coefficients):
    old = 'coefficients = { "attach-board" = 1.0, front_left_leg = 1.0, front_left_foot = 1.0 }'
    text = SKATE_TEXT.replace(old, f"coefficients = {coefficients}")
    with pytest.raises(
        cq.ScenarioError, match=r"bad.toml: \[constraints.coupling\[0\]\] coefficients: .*non-zero"
    ):
        cq.load_scenario(write(tmp_path, text))


def test_a_coupling_coefficient_must_be_a_number(tmp_path):
    text = SKATE_TEXT.replace("front_left_leg = 1.0, front_left_foot", 'front_left_leg = "1", x')
    text = text.replace(" = 1.0 }\nvalue = 0.0", " }\nvalue = 0.0")
    text = SKATE_TEXT.replace("front_left_leg = 1.0,", 'front_left_leg = "1",')
    with pytest.raises(cq.ScenarioError, match=r"coefficients\] front_left_leg: must be a number"):
        cq.load_scenario(write(tmp_path, text))


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (('y = "world_y"', 'y = "world_horiz"'), "y"),
        (('z = "world_vert"', 'z = "world_y"'), "z"),
        (('pitch = "base_roll"', 'pitch = "world_yaw"'), "pitch"),
        (('yaw = "world_yaw"', 'yaw = "world_vert"'), "yaw"),
    ],
)
def test_travel_joints_must_be_five_different_joints(tmp_path, change, key):
    text = SKATE_TEXT.replace(*change)
    with pytest.raises(cq.ScenarioError, match=rf"\[travel\] {key}: .* five different joints"):
        cq.load_scenario(write(tmp_path, text))


def test_a_time_step_too_small_for_the_duration_is_refused(tmp_path):
    text = SKATE_TEXT.replace("dt = 0.01 ", "dt = 1e-300 ")
    with pytest.raises(cq.ScenarioError, match=r"\[scenario\] dt: .* 2e\+301 steps.*100,000,000"):
        cq.load_scenario(write(tmp_path, text))


@pytest.mark.parametrize("value", ['"20"', "true"])
def test_a_gain_given_as_text_or_bool_is_refused(tmp_path, value):
    text = SKATE_TEXT.replace("gain = 20.0                  # λ, 1/s", f"gain = {value}")
    with pytest.raises(cq.ScenarioError, match=r"gain .* must be a number, not a bool or text"):
        cq.load_scenario(write(tmp_path, text))


@pytest.mark.parametrize("fps", ["0.5", "1e-9", "1000"])
def test_a_video_frame_rate_outside_1_to_240_is_refused(tmp_path, fps):
    text = SKATE_TEXT.replace("fps = 30", f"fps = {fps}")
    assert text != SKATE_TEXT
    with pytest.raises(cq.ScenarioError, match=r"\[render\] fps: .* between 1 and 240"):
        cq.load_scenario(write(tmp_path, text))
