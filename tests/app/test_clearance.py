"""Clearance: MuJoCo distance queries between legs and to the board, checked against
distances worked out by hand from the model's tables at q = 0; the pairs a collision
avoidance guards, and the steps they spend under its minimum distance."""

import json

import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.clearance import Clearance, guard_figures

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


# -- the pairs a collision avoidance guards -----------------------------------------------


def test_a_guard_measures_the_smallest_distance_of_its_own_pairs(robot):
    avoid = cq.CollisionAvoidance([("front_left_*", "front_right_*")], min_distance=0.02)
    checker = Clearance(robot, (), guards=[avoid])
    assert checker.keys == ("guarded:collision_avoidance",)
    assert checker.min_distances == {"guarded:collision_avoidance": 0.02}
    q = np.zeros(20)
    q[robot.joint_index("front_right_shoulder")] = -0.3
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.mj_model, data)
    expected = avoid.distances(robot.mj_model, data, 1.0).min()
    # The front shoulders are the closest front shapes: 41 mm apart at q = 0.
    assert checker.at(q)["guarded:collision_avoidance"] == pytest.approx(expected, abs=1e-12)
    assert checker.at(np.zeros(20))["guarded:collision_avoidance"] == pytest.approx(
        2 * 0.0395 - 0.038, abs=1e-9
    )


def test_guards_of_one_name_are_refused(robot):
    guards = [cq.CollisionAvoidance([("front_left_*", "front_right_*")]) for _ in range(2)]
    with pytest.raises(cq.InvalidInputError, match="share a name"):
        Clearance(robot, (), guards=guards)


def test_guard_figures_count_the_steps_under_the_minimum():
    distances = np.array([0.030, 0.0200, 0.0199995, 0.0195, 0.012, 0.025])
    figures = guard_figures(
        {"guarded:apart": distances, "legs": distances}, {"guarded:apart": 0.02}
    )
    # 19.5 and 12 mm are under; 20 mm, and 0.5 µm under it (round-off at the bound), are not.
    assert figures == {
        "apart": {
            "min_distance_m": 0.02,
            "smallest_m": 0.012,
            "steps_under": 2,
            "steps_measured": 6,
        }
    }
    assert guard_figures({}, {"guarded:apart": 0.02}) == {}  # not measured: no figures


def test_the_cli_prints_the_steps_a_guarded_pair_spent_under_its_minimum(tmp_path, capsys):
    # The skate with avoidance, its minimum raised to 50 mm: the front shoulders start
    # 41 mm apart, and the damper opens the gap only at gain · (50 mm − d) per second,
    # so every measured step of a short run is under the minimum.
    from chester_qp.app.cli import main
    from chester_qp.model.resources import tasks_dir

    text = (tasks_dir() / "skate_clearance.toml").read_text("utf-8")
    text = text.replace("min_distance = 0.0201 ", "min_distance = 0.05 ")
    text = text.replace("detection_distance = 0.03 ", "detection_distance = 0.06 ")
    assert "min_distance = 0.05" in text and "detection_distance = 0.06" in text
    path = tmp_path / "wide.toml"
    path.write_text(text, "utf-8")
    out = tmp_path / "run"
    assert main(["run", str(path), "--duration", "0.2", "--no-plots", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    log = cq.Rollout.load(out / "log.npz")
    distances = log.clearance["guarded:legs_apart"]
    under = int(np.count_nonzero(distances < 0.05 - 1e-6))
    assert under == log.steps == 20  # every step measured, every one under
    summary = json.loads((out / "summary.json").read_text())
    guard = summary["guarded"]["legs_apart"]
    assert guard["steps_under"] == under and guard["steps_measured"] == 20
    assert guard["smallest_m"] == pytest.approx(distances.min(), abs=1e-12)
    assert guard["smallest_m"] < 0.05
    assert "legs_apart (min 50.0 mm)" in printed
    assert f"[{under} of 20]" in printed
    # The guard is not a clearance row of its own (the legs and board are).
    assert set(summary["clearance"]) == {"legs", "board"}


def test_the_pairs_left_out_by_their_bounds_change_no_distance(robot):
    """The checker measures the pairs nearest bound first and stops where no bound can
    beat the smallest distance found: the same numbers as measuring every pair."""
    checker = skate_clearance(robot)
    m = robot.mj_model
    d = mujoco.MjData(m)
    groups = {"legs": checker.leg_pairs, "board": checker.board_pairs}
    rng = np.random.default_rng(3)
    low, high = np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0)
    for q in [np.zeros(20), *rng.uniform(low, high, size=(40, 20))]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        every = {
            key: min(
                [checker.max_distance]
                + [mujoco.mj_geomDistance(m, d, a, b, checker.max_distance, None) for a, b in pairs]
            )
            for key, pairs in groups.items()
        }
        assert checker.at(q) == every  # exactly


def test_many_rows_at_once_are_each_row_measured_alone(robot):
    """``over`` poses every row once and measures it from the shapes' poses it kept,
    in a data of its own or the caller's: the numbers of each row posed by its own
    kinematics and measured on every pair, exactly."""
    checker = skate_clearance(robot)
    m = robot.mj_model
    d = mujoco.MjData(m)
    groups = {"legs": checker.leg_pairs, "board": checker.board_pairs}
    rng = np.random.default_rng(5)
    low, high = np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0)
    qs = rng.uniform(low, high, size=(30, 20))
    expected = {key: np.empty(len(qs)) for key in groups}
    for k, q in enumerate(qs):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for key, pairs in groups.items():
            expected[key][k] = min(
                [checker.max_distance]
                + [mujoco.mj_geomDistance(m, d, a, b, checker.max_distance, None) for a, b in pairs]
            )
    for given in (None, mujoco.MjData(m)):
        measured = checker.over(qs, given)
        for key, values in expected.items():
            np.testing.assert_array_equal(measured[key], values, err_msg=key)


def test_shapes_posed_by_the_caller_give_the_same_distances(robot):
    """Rows whose shapes' poses the caller gives are not posed again; the others are
    posed and filled in: the distances are those of the checker posing every row."""
    checker = skate_clearance(robot)
    rng = np.random.default_rng(3)
    qs = np.clip(rng.normal(scale=0.3, size=(6, 20)), robot.lower, robot.upper)
    alone = checker.over(qs)
    m = robot.mj_model
    d = mujoco.MjData(m)
    centres, axes = np.zeros((6, m.ngeom, 3)), np.zeros((6, m.ngeom, 9))
    done = np.array([True, False, True, False, False, True])
    for k in np.flatnonzero(done):
        d.qpos[:] = qs[k]
        mujoco.mj_kinematics(m, d)
        centres[k], axes[k] = d.geom_xpos, d.geom_xmat
    kept = centres[done].copy()
    posed = checker.over(qs, posed=(centres, axes, done))
    for key, values in alone.items():
        np.testing.assert_array_equal(posed[key], values, err_msg=key)
    np.testing.assert_array_equal(centres[done], kept)  # the given rows untouched
    assert np.any(centres[~done] != 0.0, axis=(1, 2)).all()  # the others filled in


def test_pair_bounds_are_lower_bounds_and_the_smallest_distances_those_of_all_pairs(robot):
    """pair_bounds never exceeds a pair's distance (beyond round-off), so that the
    pairs it leaves out change nothing: every row's smallest distance is the least
    of all its pairs' distances, measured one by one."""
    from chester_qp.app.clearance import BOX, SPHERE, pair_bounds

    checker = skate_clearance(robot)
    m = robot.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    qs = np.clip(rng.normal(scale=0.6, size=(40, 20)), robot.lower, robot.upper)
    kinds = np.where(m.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE, SPHERE, 0)
    kinds = np.where(m.geom_type == mujoco.mjtGeom.mjGEOM_BOX, BOX, kinds).astype(np.int64)
    inner = np.where(kinds == SPHERE, m.geom_size[:, 0], 0.0)
    inner = np.where(kinds == BOX, m.geom_size.min(axis=1), inner)
    measured = checker.over(qs)
    raised = 0
    for key, pairs in (("legs", checker.leg_pairs), ("board", checker.board_pairs)):
        a = np.array([p[0] for p in pairs], dtype=np.int64)
        b = np.array([p[1] for p in pairs], dtype=np.int64)
        for k, q in enumerate(qs):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            bound = np.empty((1, a.size))
            pair_bounds(
                d.geom_xpos[None].copy(), d.geom_xmat[None].copy(), a, b, kinds,
                m.geom_size.copy(), m.geom_rbound.copy(), inner, bound,
            )  # fmt: skip
            distances = np.array(
                [mujoco.mj_geomDistance(m, d, int(i), int(j), 1.0, None) for i, j in pairs]
            )
            near = distances < 1.0  # beyond max_distance MuJoCo stops looking
            assert np.all(bound[0][near] <= distances[near] + 1e-12), (key, k)
            assert measured[key][k] == min(1.0, distances.min()), (key, k)  # exactly
            gap = np.linalg.norm(d.geom_xpos[b] - d.geom_xpos[a], axis=1)
            raised += int(np.sum(bound[0] > gap - m.geom_rbound[a] - m.geom_rbound[b] + 1e-6))
    assert raised > 40  # the shadows raise many a bound above the spheres' (fewer queries)


def test_the_compiled_queries_give_what_the_bindings_queries_give(robot, monkeypatch):
    """Each key's rows are measured in one compiled call of MuJoCo's own distance
    query where it can be had: the same queries in the same order as the Python
    loop, so the same distances, bit for bit (guards included)."""
    from chester_qp.app import clearance as module

    guard = cq.CollisionAvoidance([("front_right_*", "rear_right_*")], min_distance=0.01)
    checker = Clearance(robot, cq.Chester.LEGS, "board", SKATING_LEGS, guards=[guard])
    rng = np.random.default_rng(11)
    low, high = np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0)
    qs = rng.uniform(low, high, size=(40, 20))
    assert module.distance_function() is not None
    compiled = checker.over(qs)
    monkeypatch.setattr(module, "distance_function", lambda: None)
    alone = checker.over(qs)
    assert set(compiled) == set(alone) == {"legs", "board", "guarded:" + guard.name}
    for key, values in alone.items():
        assert compiled[key].tobytes() == values.tobytes(), key
