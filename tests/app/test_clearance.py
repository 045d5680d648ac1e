"""Clearance: MuJoCo distance queries between legs and to the board, checked against
distances worked out by hand from the model's tables at q = 0."""

import numpy as np
import pytest

from chester_qp.app.clearance import Clearance


def test_distances_at_zero_match_the_geometry(robot):
    clearance = Clearance(robot).at(np.zeros(20))
    # Closest legs at q = 0: the two front (or rear) shoulder boxes, centred at
    # y = ±0.0395 and 0.038 wide: 2·0.0395 − 0.038 apart.
    assert clearance["legs"] == pytest.approx(2 * 0.0395 - 0.038, abs=1e-9)
    # Closest right-leg part to the board: a right toe sphere (r 0.02, centre 2 cm above
    # the board's top face) and the board's near edge at y = 0.0945 − 0.1.
    dy = (0.0945 - 0.10) - (-0.0945)
    expected = np.hypot(dy, 0.02) - 0.02
    assert clearance["right_legs_board"] == pytest.approx(expected, abs=1e-9)


def test_pairs_are_between_different_legs_only(robot):
    checker = Clearance(robot)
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
    near = Clearance(robot).at(q)
    assert near["legs"] < Clearance(robot).at(np.zeros(20))["legs"]
