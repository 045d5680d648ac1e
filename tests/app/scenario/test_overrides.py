"""Overrides of a scenario file's values by dotted key, and ``--set`` on the command line."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.cli import main
from chester_qp.app.scenario.overrides import parse_assignment, split_key


def test_overrides_change_the_values_they_name_and_nothing_else():
    plain = cq.load_scenario("skate")
    changed = cq.load_scenario(
        "skate",
        overrides={
            "tasks.front_right_toe.gain": 30.0,
            "controller.damping": [1e-4, 1e-6],
            "constraints.coupling.0.value": 0.05,
        },
    )
    assert changed.task("front_right_toe").gain == 30.0
    assert plain.task("front_right_toe").gain == 20.0
    assert changed.task("rear_right_toe").gain == plain.task("rear_right_toe").gain
    assert changed.controller_settings["damping"] == [1e-4, 1e-6]
    assert changed.couplings[0].value == 0.05
    assert changed.overrides["tasks.front_right_toe.gain"] == 30.0
    assert plain.overrides == {}


def test_an_override_is_the_same_as_the_value_written_in_the_file(tmp_path):
    text = cq.load_scenario("skate").path.read_text()
    assert "dls_damping = 0.1" in text
    path = tmp_path / "skate.toml"
    path.write_text(text.replace("dls_damping = 0.1", "dls_damping = 0.3", 1))
    written = cq.load_scenario(path).run(duration=0.3, mode="dls", clearance=False)
    overridden = cq.load_scenario("skate", overrides={"controller.dls_damping": 0.3}).run(
        duration=0.3, mode="dls", clearance=False
    )
    np.testing.assert_array_equal(written.q, overridden.q)  # bit for bit


def test_the_curvature_feedforward_from_a_file():
    """``[controller] curvature_feedforward`` reaches the controller: the skate's toes
    then take the last step's miss off (one correction, at the first step), and the run
    differs from the plain one; a value that is not a flag is refused by name."""
    fed = cq.load_scenario("skate", overrides={"controller.curvature_feedforward": True})
    assert fed.controller_settings["curvature_feedforward"] is True
    rollout = fed.run(duration=0.1, clearance=False)
    plain = cq.load_scenario("skate").run(duration=0.1, clearance=False)
    assert rollout.q.shape == plain.q.shape
    assert not np.array_equal(rollout.q, plain.q)
    with pytest.raises(cq.ScenarioError, match="curvature_feedforward"):
        cq.load_scenario("skate", overrides={"controller.curvature_feedforward": 2})


def test_numpy_scalars_are_taken_as_the_numbers_they_hold():
    scenario = cq.load_scenario("skate", overrides={"tasks.elbow_down.gain": np.float64(5.0)})
    assert scenario.task("elbow_down").gain == 5.0


@pytest.mark.parametrize(
    ("overrides", "names"),
    [
        ({"tasks.front_rigth_toe.gain": 3.0}, ["front_rigth_toe", "front_right_toe"]),
        ({"tasks.front_right_toe.gain": -3.0}, ["tasks.front_right_toe", "gain"]),
        ({"tasks.front_right_toe.gian": 3.0}, ["gian", "valid keys"]),
        ({"controller.mode": "fast"}, ["fast", "hqp"]),
        ({"controller.bogus": 1}, ["bogus", "reach_tolerance"]),
        ({"scenario.dt.x": 1}, ["scenario.dt", "not a table"]),
        ({"constraints.coupling.3.value": 1.0}, ["constraints.coupling", "0..0"]),
        ({"bogus.x": 1}, ["bogus", "controller"]),
        ({"a..b": 1}, ["a..b"]),
        ({"controller.damping": object()}, ["controller.damping", "not a TOML value"]),
        ({"controller.dls_damping": float("nan")}, ["controller.dls_damping", "NaN"]),
        ({"scenario.dt": "fast"}, ["[scenario] dt", "a number"]),
    ],
)
def test_bad_overrides_are_scenario_errors_naming_them(overrides, names):
    with pytest.raises(cq.ScenarioError) as error:
        cq.load_scenario("skate", overrides=overrides)
    for name in names:
        assert name in str(error.value)


def test_keys_split_as_toml_paths():
    assert split_key('constraints.coupling.0.coefficients."attach-board"') == [
        "constraints", "coupling", "0", "coefficients", "attach-board",
    ]  # fmt: skip
    assert split_key('tasks."a.b".gain') == ["tasks", "a.b", "gain"]
    for bad in ("", "a.", ".a", "a b", 3):
        with pytest.raises(cq.ScenarioError):
            split_key(bad)


def test_assignments_read_toml_values_and_plain_words():
    assert parse_assignment("tasks.x.gain=30") == ("tasks.x.gain", 30)
    assert parse_assignment("controller.damping=[1e-4, 1e-6]") == (
        "controller.damping", [1e-4, 1e-6],
    )  # fmt: skip
    assert parse_assignment("controller.mode=dls") == ("controller.mode", "dls")
    assert parse_assignment('controller.mode="dls"') == ("controller.mode", "dls")
    assert parse_assignment("controller.joint_limits=false") == ("controller.joint_limits", False)
    with pytest.raises(cq.ScenarioError, match="KEY=VALUE"):
        parse_assignment("controller.mode")


def test_run_takes_set_options(tmp_path, capsys):
    out = tmp_path / "run"
    code = main([
        "run", "--duration", "0.2", "--no-plots", "--out", str(out),
        "--set", "controller.mode=dls", "--set", "tasks.front_right_toe.gain=30",
    ])  # fmt: skip
    assert code == 0
    assert '"mode": "dls"' in (out / "summary.json").read_text()
    assert main(["run", "--set", "tasks.nope.gain=3", "--out", str(out)]) == 2
    assert "nope" in capsys.readouterr().err


def test_loads_of_one_parsed_source_are_the_files_loads_on_copies_of_it():
    """A ScenarioSource parses its file once; each load reads a copy of the parsed
    table, so what one load's scenario changes in place is not seen by the next, and
    a load with overrides is load_scenario's."""
    from chester_qp.app.scenario.loader import ScenarioSource

    source = ScenarioSource("skate")
    first = source.load()
    first.summary_settings["clearance_legs"].append("tail")
    second = source.load(first.robot)
    assert "tail" not in second.summary_settings["clearance_legs"]
    overrides = {"tasks.elbow_down.gain": 3.0}
    loaded = source.load(first.robot, overrides)
    direct = cq.load_scenario("skate", first.robot, overrides)
    assert loaded.task("elbow_down").gain == direct.task("elbow_down").gain == 3.0
    with pytest.raises(cq.ScenarioError, match=r"elbow_down\.gain = -3\.0"):
        source.load(first.robot, {"tasks.elbow_down.gain": -3.0})
