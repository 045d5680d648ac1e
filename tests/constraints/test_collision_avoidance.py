"""Collision avoidance: the shapes' selection, the distances' Jacobians against
central finite differences of MuJoCo's distances, the broad phase against every
pair measured, and the constraint and task forms on the skating robot."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.model.collision import (
    box_gap,
    capsule_gap,
    distance_jacobian,
    geom_pairs,
    select_geoms,
)

LEGS = ["front_left", "front_right", "rear_left", "rear_right"]
PAIRS = [(f"{a}_*", f"{b}_*") for i, a in enumerate(LEGS) for b in LEGS[i + 1 :]] + [
    ("front_right_*", "board"),
    ("rear_right_*", "board"),
]
FD_STEP = 1e-6  # rad or m: central differences, error ~h² · curvature ≪ the tolerance
# Central differences of distances between boxes and spheres: round-off of MuJoCo's
# convex distance (~1e-10 m) over 2h, and the h² term; measured below 2e-6.
FD_TOL = 2e-5


@pytest.fixture(scope="module")
def chester():
    return cq.Chester()


def random_configurations(robot, count, seed):
    rng = np.random.default_rng(seed)
    m = robot.mj_model
    lo, hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
    # The world's slides: a few cm; every hinge across its range.
    slide = m.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    lo[slide], hi[slide] = -0.05, 0.05
    return [rng.uniform(lo, hi) for _ in range(count)]


def distance_at(model, data, q, a, b):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return mujoco.mj_geomDistance(model, data, a, b, 10.0, None)


def shape_kind(model, g):
    return mujoco.mjtGeom(model.geom_type[g]).name


def test_the_skate_pairs_are_boxes_and_spheres_of_different_legs_and_the_board(chester):
    m = chester.mj_model
    ca = cq.CollisionAvoidance(PAIRS, min_distance=0.02)
    ca.check(chester)
    shapes = ca.bind(m)
    kinds = {tuple(sorted((shape_kind(m, a), shape_kind(m, b)))) for a, b in shapes.pairs}
    assert kinds == {
        ("mjGEOM_BOX", "mjGEOM_BOX"),
        ("mjGEOM_BOX", "mjGEOM_SPHERE"),
        ("mjGEOM_SPHERE", "mjGEOM_SPHERE"),
    }
    legs = {m.body(m.geom_bodyid[g]).name.rsplit("_", 2)[0] for g in shapes.pairs.ravel()}
    assert legs <= {*LEGS, "board"}
    for a, b in shapes.pairs:  # never two shapes of one leg
        la, lb = (m.body(m.geom_bodyid[g]).name for g in (a, b))
        assert la.split("_")[:2] != lb.split("_")[:2]
    # 6 pairs of legs × 4 × 4 shapes, and 2 legs × 4 shapes against the board.
    assert len(shapes) == 6 * 16 + 2 * 4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_distance_jacobians_match_central_differences(chester, seed):
    """Every skate pair type, at random configurations: the compiled rows and the
    mj_jac rows against central differences of mj_geomDistance."""
    m = chester.mj_model
    d = mujoco.MjData(m)
    ca = cq.CollisionAvoidance(PAIRS, min_distance=0.02)
    shapes = ca.bind(m)
    checked = set()
    for q in random_configurations(chester, 4, seed):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        found, dist_found, jac_found = shapes.rows(d, 10.0)
        assert found.tolist() == list(range(len(shapes)))  # all within 10 m
        jac, values = jac_found, dist_found
        for i in range(0, len(shapes), 3):
            a, b = (int(g) for g in shapes.pairs[i])
            dist, reference = distance_jacobian(m, d, a, b, 10.0)
            assert values[i] == pytest.approx(dist, abs=1e-12)
            fd = np.empty(m.nv)
            for j in range(m.nv):
                step = np.zeros(m.nq)
                step[j] = FD_STEP
                fd[j] = (distance_at(m, d, q + step, a, b) - distance_at(m, d, q - step, a, b)) / (
                    2 * FD_STEP
                )
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            np.testing.assert_allclose(jac[i], fd, atol=FD_TOL)
            np.testing.assert_allclose(reference, fd, atol=FD_TOL)
            checked.add(tuple(sorted((shape_kind(m, a), shape_kind(m, b)))))
    assert len(checked) == 3


def test_broad_phase_drops_only_far_pairs(chester):
    m = chester.mj_model
    d = mujoco.MjData(m)
    ca = cq.CollisionAvoidance(PAIRS, min_distance=0.02)
    shapes = ca.bind(m)
    for q in random_configurations(chester, 20, 5):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for detection in (0.01, 0.05, 0.2):
            near = set(shapes.near(d, detection).tolist())
            for i, (a, b) in enumerate(shapes.pairs):
                dist = mujoco.mj_geomDistance(m, d, int(a), int(b), 10.0, None)
                if dist < detection:
                    assert i in near, (i, dist, detection)


def test_box_separation_bounds_the_distance_and_is_tighter_than_capsules(chester):
    """The boxes' and spheres' projection bound never exceeds MuJoCo's distance
    (round-off 1e-9 m); on the skate's parallel shoulder boxes at rest, whose capsules
    overlap, it is the distance (within 1e-6 m), so the broad phase drops them."""
    m = chester.mj_model
    d = mujoco.MjData(m)
    shapes = cq.CollisionAvoidance(PAIRS, min_distance=0.02).bind(m)
    xpos, xmat = d.geom_xpos, d.geom_xmat
    tighter = 0
    for q in random_configurations(chester, 20, 7):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for a, b in shapes.pairs:
            dist = mujoco.mj_geomDistance(m, d, int(a), int(b), 10.0, None)
            bound = box_gap(a, b, xpos, xmat, *shapes.boxes[:2])
            assert bound <= dist + 1e-9, (a, b, bound, dist)
            tighter += bound > capsule_gap(a, b, xpos, xmat, *shapes.capsules)
    assert tighter > 0
    d.qpos[:] = 0.0
    mujoco.mj_kinematics(m, d)
    shoulders = [g for g in select_geoms(m, "front_left_shoulder_link")] + [
        g for g in select_geoms(m, "front_right_shoulder_link")
    ]
    a, b = sorted(shoulders)
    i = [tuple(p) for p in shapes.pairs.tolist()].index((a, b))
    dist = mujoco.mj_geomDistance(m, d, a, b, 10.0, None)
    assert capsule_gap(a, b, xpos, xmat, *shapes.capsules) < dist
    assert box_gap(a, b, xpos, xmat, *shapes.boxes[:2]) == pytest.approx(dist, abs=1e-6)
    assert i not in shapes.near(d, 0.99 * dist).tolist()


def test_selections_name_what_they_select_and_refuse_the_rest(chester):
    m = chester.mj_model
    legs = select_geoms(m, "front_left_*")
    assert len(legs) == 4
    assert select_geoms(m, "board") == [
        g for g in select_geoms(m, "*") if m.body(m.geom_bodyid[g]).name == "board"
    ]
    with pytest.raises(cq.UnknownNameError, match="did you mean"):
        select_geoms(m, "bord")
    with pytest.raises(cq.InvalidInputError, match="selects no collision shape"):
        select_geoms(m, "nothing_here_*")
    with pytest.raises(cq.InvalidInputError, match="pairs must be"):
        cq.CollisionAvoidance(["board"])
    with pytest.raises(cq.InvalidInputError, match="must exceed"):
        cq.CollisionAvoidance(PAIRS, min_distance=0.02, detection_distance=0.01)
    # A body against itself, or its parent, gives no pair.
    assert (
        geom_pairs(
            m, select_geoms(m, "front_left_foot_link"), select_geoms(m, "front_left_leg_link")
        )
        == []
    )
    with pytest.raises(cq.TaskDefinitionError, match="no pair"):
        cq.CollisionAvoidance(("front_left_foot_link", "front_left_toe_link")).check(chester)


def test_dls_refuses_collision_avoidance(chester):
    sc = cq.load_scenario("skate")
    ca = cq.CollisionAvoidance(PAIRS)
    levels = [[s.task for s in sc.task_specs if s.level == 0], [ca]]
    with pytest.raises(cq.TaskDefinitionError, match="dls"):
        cq.Controller(sc.robot, levels, mode="dls")
    with pytest.raises(cq.TaskDefinitionError, match="dls"):
        cq.Controller(sc.robot, levels[:1], [ca], mode="dls")


QUADRUPED = Path(__file__).resolve().parents[1] / "control" / "models" / "floating_quadruped.xml"


def test_jacobians_on_free_and_ball_joints_match_central_differences():
    """A floating quadruped of capsules with a free trunk and a ball-jointed tail: the
    rows come from mj_jac there (the compiled pass takes hinges and slides), checked
    against central differences along every dof (mj_integratePos)."""
    robot = cq.Robot(QUADRUPED)
    m = robot.mj_model
    d = mujoco.MjData(m)
    ca = cq.CollisionAvoidance(
        [("FR_*", "FL_*"), ("tail", ["RR_*", "RL_*"]), ("FR_*", "RR_*")], min_distance=0.01
    )
    shapes = ca.bind(m)
    assert not shapes.compiled
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = m.key_qpos[0].copy() if m.nkey else m.qpos0.copy()
        v = rng.normal(scale=0.3, size=m.nv)
        mujoco.mj_integratePos(m, q, v, 1.0)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        found, values, jac = shapes.rows(d, 10.0)
        assert found.size == len(shapes)
        for row, i in enumerate(found):
            a, b = (int(g) for g in shapes.pairs[i])
            assert values[row] == pytest.approx(
                mujoco.mj_geomDistance(m, d, a, b, 10.0, None), abs=1e-12
            )
            fd = np.empty(m.nv)
            for j in range(m.nv):
                step = np.zeros(m.nv)
                step[j] = FD_STEP
                plus, minus = q.copy(), q.copy()
                mujoco.mj_integratePos(m, plus, step, 1.0)
                mujoco.mj_integratePos(m, minus, -step, 1.0)
                fd[j] = (distance_at(m, d, plus, a, b) - distance_at(m, d, minus, a, b)) / (
                    2 * FD_STEP
                )
            np.testing.assert_allclose(jac[row], fd, atol=FD_TOL)
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)


def test_a_steps_hard_collision_rows_are_named_active_or_violated():
    from chester_qp.control.qp_stepper import HardBlock, _constraint_states

    # Rows 1..3 of C are the constraint's, for its pairs 5, 6, 7: on the bound,
    # 0.5 beyond it, 1 inside it; row 0 is another constraint's and is not looked at.
    block = HardBlock("apart", slice(1, 4), lambda pairs: [f"p{i}" for i in pairs], np.arange(5, 8))
    C, upper = np.eye(4), np.array([-9.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 1.0, 2.5, 2.0])
    active, violated = _constraint_states([block], C, upper, y)
    assert active == {"apart": ["p5"]}
    assert violated == {"apart": {"p6": pytest.approx(0.5, abs=1e-15)}}


def test_a_hard_avoidance_in_a_controller_reports_its_pairs(robot):
    # Chester's front shoulders start 41 mm apart, inside a 50 mm minimum: the damper's
    # rows ask them to open, and the record names the constraint's rows.
    avoid = cq.CollisionAvoidance(
        [("front_left_*", "front_right_*")], min_distance=0.05, name="front_apart"
    )
    posture = cq.PostureTask({"front_right_shoulder": 0.0}, gain=1.0)
    ctrl = cq.Controller(robot, [[posture]], [cq.JointLimits(), avoid], mode="hqp")
    q = np.zeros(robot.nq)
    q[robot.joint_index("world_vert")] = 0.4
    _, info = ctrl.step(q, 0.01)
    # The shoulders' pair is the only one within the detection distance; the step
    # opens the gap exactly as fast as the damper asks (the posture wants no move).
    assert info.active_constraints == {
        "front_apart": ["front_left_shoulder_link#0|front_right_shoulder_link#0"]
    }
    assert info.constraint_violations == {"front_apart": {}}
    assert info.active_bounds == []  # the constraint has no level
