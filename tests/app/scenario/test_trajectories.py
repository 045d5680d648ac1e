"""Trajectories: values as written and exact derivatives (against central differences)."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.scenario.trajectories import (
    Constant,
    Ellipse,
    FigureEight,
    Hold,
    JointMotion,
    PointGoal,
    Ramp,
    Relative,
    Rotation,
    Sine,
    SineSquared,
)

TIMES = np.linspace(0.0, 7.0, 29)
H = 1e-6
DERIVATIVE_TOL = 1e-7  # central differences with h = 1e-6 on smooth functions of O(1)


def numeric_rate(f, t):
    return (np.asarray(f(t + H)[0]) - np.asarray(f(t - H)[0])) / (2 * H)


@pytest.mark.parametrize(
    "motion",
    [
        Constant(0.3),
        Sine(0.26, 1.0),
        Sine(0.5, 2.0, phase=0.3, offset=-0.1),
        SineSquared(-0.1, 0.4),
    ],
)
def test_joint_motion_rates_are_exact(motion):
    for t in TIMES:
        assert abs(motion(t)[1] - numeric_rate(motion, t)) <= DERIVATIVE_TOL


def test_joint_motions_take_their_formulas():
    assert Sine(2.0, 3.0, 0.5, 1.0)(0.7)[0] == pytest.approx(
        2.0 * np.sin(2.1 + 0.5) + 1.0, abs=1e-15
    )
    assert SineSquared(-0.1, 0.4)(2.0)[0] == pytest.approx(-0.1 * np.sin(0.8) ** 2, abs=1e-15)


def test_ramp_is_clamped_and_still_beyond_its_bounds():
    ramp = Ramp(-0.1, 0.02, maximum=0.05)
    assert ramp(1.0) == pytest.approx((-0.08, 0.02), abs=1e-15)
    assert ramp(100.0) == (0.05, 0.0)


def test_point_goals_have_exact_velocities():
    roll = Rotation(Sine(np.deg2rad(15), 1.0), "y")
    base = Hold([0.107, -0.0945, -0.239])
    ellipse = Ellipse(
        [0.107, -0.0945, -0.239], [-0.06, 0, 0], [0, 0, -0.04], 3.0, [0, 0, 0.02], roll
    )
    for goal in (base, ellipse, Relative(ellipse, [-0.186, 0, 0], roll)):
        for t in TIMES:
            np.testing.assert_allclose(goal(t)[1], numeric_rate(goal, t), atol=DERIVATIVE_TOL)


def test_rotation_about_each_axis_is_a_rotation_with_its_derivative():
    for axis in "xyz":
        rotation = Rotation(Sine(1.0, 1.3), axis)
        for t in TIMES[:5]:
            R, dR = rotation(t)
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
            numeric = (rotation(t + H)[0] - rotation(t - H)[0]) / (2 * H)
            np.testing.assert_allclose(dR, numeric, atol=DERIVATIVE_TOL)


def test_unknown_rotation_axis_is_refused():
    with pytest.raises(cq.ChesterError, match="'w'"):
        Rotation(Constant(0.0), "w")


class _OwnCall(PointGoal):
    """A goal that defines only its call: its ``over`` asks the call at every time."""

    def __call__(self, t):
        return np.array([t, 2 * t, 0.5]), np.array([1.0, 2.0, 0.0])


class _OwnMotion(JointMotion):
    def __call__(self, t):
        return 3 * t * t, 6 * t


def _goals():
    sine = Sine(0.26, 1.0, phase=0.2, offset=0.1)
    ellipse = Ellipse([0.1, 0.0, -0.2], [-0.06, 0, 0], [0, 0, -0.04], 3.0, [0, 0, 0.02],
                      Rotation(sine, "y"))  # fmt: skip
    return [
        Hold([0.1, -0.2, 0.3]),
        ellipse,
        Ellipse([0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], 2.0),
        FigureEight([0, 0.1, 0], [0.05, 0, 0], [0, 0, 0.03], 1.5, Rotation(sine, "z")),
        Relative(ellipse, [0.0, 0.2, 0.0], Rotation(SineSquared(0.3, 0.4), "x")),
        _OwnCall(),
    ]


MOTIONS = [Constant(0.3), Sine(0.5, 2.0, 0.3, -0.1), SineSquared(-0.1, 0.4),
           Ramp(-0.2, 0.5, -0.1, 0.8), Ramp(0.0, -1.0), _OwnMotion()]  # fmt: skip


@pytest.mark.parametrize("goal", _goals(), ids=lambda g: type(g).__name__)
def test_a_goal_over_many_times_is_its_call_at_each_bit_for_bit(goal):
    times = np.arange(501) * 0.01  # a run's grid, k·dt
    positions, velocities = goal.over(times)
    assert positions.shape == velocities.shape == (len(times), 3)
    for k in range(len(times)):
        position, velocity = goal(k * 0.01)
        assert positions[k].tobytes() == np.asarray(position, float).tobytes(), k
        assert velocities[k].tobytes() == np.asarray(velocity, float).tobytes(), k


@pytest.mark.parametrize("motion", MOTIONS, ids=lambda m: type(m).__name__)
def test_a_motion_over_many_times_is_its_call_at_each_bit_for_bit(motion):
    times = np.arange(501) * 0.01
    values, rates = motion.over(times)
    for k in range(len(times)):
        value, rate = motion(k * 0.01)
        assert values[k].tobytes() == np.float64(value).tobytes(), k
        assert rates[k].tobytes() == np.float64(rate).tobytes(), k


@pytest.mark.parametrize("goal", _goals(), ids=lambda g: type(g).__name__)
def test_a_goal_remembers_its_last_grid_and_only_that_one(goal):
    times = np.arange(201) * 0.01
    first = goal.over(times)
    again = goal.over(np.arange(201) * 0.01)  # the same grid, another array
    assert again[0] is first[0] and again[1] is first[1]
    assert not first[0].flags.writeable and not first[1].flags.writeable
    times += 0.005  # the caller's array changed in place: another grid
    shifted = goal.over(times)
    for k in (0, 77, 200):
        position, velocity = goal(float(times[k]))
        assert shifted[0][k].tobytes() == np.asarray(position, float).tobytes(), k
        assert shifted[1][k].tobytes() == np.asarray(velocity, float).tobytes(), k
