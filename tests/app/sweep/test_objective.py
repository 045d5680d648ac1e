"""Objectives: expressions of a row's figures, on one row or a whole table."""

import math

import numpy as np
import pandas as pd
import pytest

import chester_qp as cq
from chester_qp.app.sweep.objective import Objective

ROW = {
    "tracking.left.rms_mm.all": 3.0,
    "tracking.right.rms_mm.all": 4.0,
    "joint_limits.steps_outside": 2,
    "tracking.left.rms_mm.0-10s": 1.5,
    "tasks.*_toe.gain": 20.0,
    "elbow_down.held": None,
}


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("tracking.left.rms_mm.all + tracking.right.rms_mm.all", 7.0),
        ("tracking.left.rms_mm.all + 10 * joint_limits.steps_outside", 23.0),
        ('f["tracking.left.rms_mm.0-10s"] * 2', 3.0),
        ('f["tasks.*_toe.gain"] / 4 - 1', 4.0),
        ("(joint_limits.steps_outside > 0) * 100", 100.0),
        ("(joint_limits.steps_outside <= 0) * 100", 0.0),
        ("max(tracking.left.rms_mm.all, tracking.right.rms_mm.all)", 4.0),
        ("min(tracking.left.rms_mm.all, tracking.right.rms_mm.all) ** 2", 9.0),
        ("sqrt(tracking.right.rms_mm.all) + abs(-1) + log(1)", 3.0),
        ("-tracking.left.rms_mm.all", -3.0),
    ],
)
def test_expressions_of_figures(text, value):
    assert Objective(text)(ROW) == pytest.approx(value, abs=1e-12)


def test_a_missing_figure_is_nan():
    assert math.isnan(Objective("elbow_down.held + 1")(ROW))
    assert math.isnan(Objective("clearance.legs")(ROW))


def test_a_table_is_evaluated_column_by_column():
    frame = pd.DataFrame([ROW, {**ROW, "tracking.left.rms_mm.all": 5.0}])
    values = Objective("tracking.left.rms_mm.all + 1")(frame)
    np.testing.assert_array_equal(values, [4.0, 6.0])


@pytest.mark.parametrize(
    "text",
    ["", "__import__('os').system('true')", "tracking.left.rms_mm.all if 1 else 2",
     "[1, 2]", "x.y(3)", "f[0]", "lambda: 1", "1 < x < 2", "max(a)", "'text'"],
)  # fmt: skip
def test_anything_but_arithmetic_of_figures_is_refused(text):
    with pytest.raises(cq.InvalidInputError, match=r"objective|expression"):
        Objective(text)


def test_unknown_figures_are_refused_with_close_matches():
    goal = Objective("tracking.left.rms_mm.al + 1")
    with pytest.raises(cq.InvalidInputError, match=r"tracking\.left\.rms_mm\.all"):
        goal.check_columns(ROW)
