"""A run's inputs of each step in one call: the same numbers as the motion's and the
targets' setters each give (exact copies and one addition per joint)."""

import numpy as np
import pytest

from chester_qp.app.scenario.step_inputs import AheadMotion, fused_setter, step_inputs
from chester_qp.tasks import PointTask
from chester_qp.tasks.point import PointTargets


def _motion(rng, steps, wrap_at=-1, at=0.0, to=0.0):
    # 2 motion values, then 3 travelling joints (q indices 4, 0, 2) and their steps.
    ahead = np.ascontiguousarray(rng.normal(size=(steps + 1, 5)))
    return AheadMotion(np.zeros(5), ahead, np.array([4, 0, 2]), wrap_at, at, to)


def test_the_kernel_is_its_numpy_statement(rng):
    # 5 prescribed values (the last 3 moved on from q), then 7 targets.
    ahead = rng.normal(size=(4, 12))
    moved, q = np.array([4, 0, 2]), rng.normal(size=6)
    row, live = np.zeros(5), np.zeros(7)
    step_inputs(2, q, row, ahead, moved, -1, 0.0, 0.0, live)
    expected = ahead[2, :5].copy()
    expected[2:] = q[moved] + ahead[2, 2:5]
    assert row.tobytes() == expected.tobytes()  # exact: copies and one sum each
    assert live.tobytes() == ahead[2, 5:].tobytes()


@pytest.mark.parametrize("wraps", [False, True])
def test_a_wrapped_value_jumps_back_once_it_reaches_at(rng, wraps):
    motion = _motion(rng, 3, wrap_at=3, at=-1e9 if wraps else 1e9, to=-3.0)
    q = rng.normal(size=6)
    motion(1, q)
    expected = q[0] + motion.ahead[1, 3]
    assert motion.row[3] == (-3.0 if wraps else expected)


def test_one_call_sets_what_the_motion_and_the_targets_set_apart(rng):
    steps = 6
    tables = [(rng.normal(size=(steps + 1, 3)), rng.normal(size=(steps + 1, 3))) for _ in "ab"]
    axes = ["xyz", "xz"]
    apart = [PointTask("front_right_toe_link", axes=a) for a in axes]
    fused = [PointTask("front_right_toe_link", axes=a) for a in axes]
    set_points = PointTargets.in_place([t.targets_over(*tb) for t, tb in zip(apart, tables)])
    motion = _motion(rng, steps)
    together = AheadMotion(np.zeros(5), motion.ahead, motion.moved, -1, 0.0, 0.0)
    own = [t.targets_over(*tb) for t, tb in zip(fused, tables)]
    set_inputs = fused_setter(together, own, steps)
    assert set_inputs is not None
    for k in range(1, steps + 1):
        q = rng.normal(size=6)
        motion(k, q)
        set_points(k - 1, k)
        set_inputs(k, q)
        assert together.row.tobytes() == motion.row.tobytes()
        for a, b in zip(apart, fused):
            for x, y in zip(a.live_parameters(), b.live_parameters()):
                assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


def test_tables_shorter_than_the_run_are_left_to_the_setters_that_name_them(rng):
    task = PointTask("front_right_toe_link")
    short = task.targets_over(rng.normal(size=(3, 3)))
    assert fused_setter(_motion(rng, 5), [short], 5) is None


def test_live_gives_every_task_views_of_one_array(rng):
    tasks = [PointTask("front_right_toe_link", axes=a) for a in ("xyz", "y")]
    tables = [t.targets_over(rng.normal(size=(4, 3)), rng.normal(size=(4, 3))) for t in tasks]
    live, positions, velocities = PointTargets.live(tables)
    assert positions.shape == velocities.shape == (4, 4)
    live[:] = np.arange(8.0)
    np.testing.assert_array_equal(tasks[0].target_position, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(tasks[1].target_position, [3.0])
    np.testing.assert_array_equal(tasks[0].target_velocity, [4.0, 5.0, 6.0])
    np.testing.assert_array_equal(tasks[1].target_velocity, [7.0])
