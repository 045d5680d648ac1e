"""chester_qp.errors: numbers are numbers. Bools and text, which NumPy would read as 1
and 20, are refused by as_number and as_numbers, and so by every constructor that
checks its numbers with them."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.errors import as_number, as_numbers


@pytest.mark.parametrize(
    "value",
    [True, False, np.True_, "20", "0.01", b"1", np.str_("2"), ["1"], np.array([True])],
)
def test_as_number_refuses_bools_and_text_naming_the_input(value):
    with pytest.raises(cq.InvalidInputError, match="gain must be a number, not a bool or text"):
        as_number(value, "gain")


@pytest.mark.parametrize(
    "value", [[1.0, True], ("1", 2.0), np.array(["1", "2"]), np.array([1, True], dtype=object)]
)
def test_as_numbers_refuses_bools_and_text_anywhere_in_the_values(value):
    with pytest.raises(cq.InvalidInputError, match="cost must be a number or 2 numbers, not a"):
        as_numbers(value, 2, "cost")


def test_the_error_class_asked_for_is_raised():
    with pytest.raises(cq.TaskDefinitionError, match="gain"):
        as_number(True, "gain", cq.TaskDefinitionError)


@pytest.mark.parametrize(
    ("value", "expected"),
    [(2, 2.0), (2.5, 2.5), (np.float32(0.5), 0.5), (np.int64(3), 3.0), (np.array([1.5]), 1.5)],
)
def test_numbers_of_every_numeric_type_pass(value, expected):
    assert as_number(value, "x") == expected
    assert type(as_number(value, "x")) is float


def test_as_numbers_repeats_one_number_and_keeps_several():
    np.testing.assert_array_equal(as_numbers(2, 3, "x"), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(as_numbers([1, 2.5, np.float64(3)], 3, "x"), [1.0, 2.5, 3.0])
    np.testing.assert_array_equal(as_numbers(np.arange(3), 3, "x"), [0.0, 1.0, 2.0])


@pytest.mark.parametrize(
    "build",
    [
        lambda: cq.PointTask("front_right_toe_link", "world_yaw_d", gain="20"),
        lambda: cq.PointTask("front_right_toe_link", "world_yaw_d", gain=True),
        lambda: cq.PointTask("front_right_toe_link", "world_yaw_d", gain=1.0, cost="1"),
        lambda: cq.JointLimits(margin=True),
        lambda: cq.Coupling({"attach-board": 1.0, "front_left_leg": "1"}),
        lambda: cq.Coupling({"attach-board": 1.0}, value=True),
    ],
)
def test_constructors_refuse_bools_and_text_as_numbers(build):
    with pytest.raises(cq.ChesterError, match="not a bool or text"):
        build()


def test_controller_settings_refuse_bools_and_text(robot):
    toe = cq.PointTask("front_right_toe_link", "world_yaw_d", gain=1.0)
    for settings in ({"reach_tolerance": "0.001"}, {"dls_damping": True}, {"damping": "1e-6"}):
        with pytest.raises(cq.InvalidInputError):
            cq.Controller(robot, [[toe]], **settings)


@pytest.mark.parametrize(
    ("value", "holds"),
    [(1.0, False), ([1, 2.0], False), (np.zeros(3), False), (True, True), ([[1.0], ["x"]], True)],
)
def test_holds_bool_or_text_looks_inside_sequences_and_arrays(value, holds):
    from chester_qp.errors import holds_bool_or_text

    assert holds_bool_or_text(value) is holds


@pytest.mark.parametrize("value", [10**400, -(10**400), 1 + 2j, np.array([1 + 1j]), [1j, 2.0]])
def test_ints_beyond_floats_and_complex_numbers_are_invalid_inputs(value):
    with pytest.raises(cq.InvalidInputError, match="must be a number"):
        as_numbers(value, 1 if np.ndim(value) == 0 or np.size(value) == 1 else 2, "x")
