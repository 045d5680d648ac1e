"""Clearance: MuJoCo distance queries between legs and to the board, checked against
distances worked out by hand from the model's tables at q = 0."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.clearance import Clearance

SKATING_LEGS = ("front_right", "rear_right")


def skate_clearance(robot) -> Clearance:
    """The skate's clearance: between Chester's legs, and from its right legs to the board."""
    return Clearance(robot, cq.Chester.LEGS, "board", SKATING_LEGS)


def test_distances_at_zero_match_the_geometry(robot):
    clearance = skate_clearance(robot).at(np.zeros(20))
    # Closest legs at q = 0: the two front (or rear) shoulder boxes, centred at
    # y = ±0.0395 and 0.038 wide: 2·0.0395 − 0.038 apart.
    assert clearance["legs"] == pytest.approx(2 * 0.0395 - 0.038, abs=1e-9)
    # Closest right-leg part to the board: a right toe sphere (r 0.02, centre 2 cm above
    # the board's top face) and the board's near edge at y = 0.0945 − 0.1.
    dy = (0.0945 - 0.10) - (-0.0945)
    expected = np.hypot(dy, 0.02) - 0.02
    assert clearance["board"] == pytest.approx(expected, abs=1e-9)


def test_pairs_are_between_different_legs_only(robot):
    checker = skate_clearance(robot)
    m = robot.mj_model
    for a, b in checker.leg_pairs:
        leg_a = m.body(m.geom_bodyid[a]).name.rsplit("_", 2)[0]
        leg_b = m.body(m.geom_bodyid[b]).name.rsplit("_", 2)[0]
        assert leg_a != leg_b
    # 4 legs × 4 shapes (shoulder, leg, foot, toe); 6 pairs of legs.
    assert len(checker.leg_pairs) == 6 * 4 * 4
    assert len(checker.board_pairs) == 2 * 4


def test_a_toe_pushed_into_the_board_has_negative_distance(robot):
    q = np.zeros(20)
    # Swing the front right leg inward under the body, toward the board.
    q[robot.joint_index("front_right_shoulder")] = -0.548
    q[robot.joint_index("front_left_shoulder")] = 0.548
    near = skate_clearance(robot).at(q)
    assert near["legs"] < skate_clearance(robot).at(np.zeros(20))["legs"]


def test_without_a_board_only_the_legs_are_measured(robot):
    checker = Clearance(robot, cq.Chester.LEGS)
    assert checker.board_pairs == []
    assert set(checker.at(np.zeros(20))) == {"legs"}


@pytest.mark.parametrize(
    ("legs", "board", "board_legs", "named"),
    [
        ((), "board", (), "legs"),
        (("front_left", "middle"), None, (), "'middle'"),
        (cq.Chester.LEGS, "bord", SKATING_LEGS, "'board'"),
        (cq.Chester.LEGS, "board", ("right",), "'right'"),
        (cq.Chester.LEGS, None, SKATING_LEGS, "no board"),
    ],
)
def test_legs_and_boards_that_are_not_there_are_refused(robot, legs, board, board_legs, named):
    with pytest.raises(cq.ChesterError, match=named):
        Clearance(robot, legs, board, board_legs)
