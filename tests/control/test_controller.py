"""The controller: strict priority, the weighted mode against mink's own solver, the
checks of its construction and step inputs, infeasible steps, and the per-step record."""

import itertools
import math
import warnings

import mink
import numpy as np
import pytest
from conftest import (
    BOARD_COUPLING,
    LOCKED_SHOULDERS,
    SKATE_DAMPING,
    WORLD_BASE,
    bent_configuration,
    set_joints,
    skate_stack,
)

import chester_qp as cq
from chester_qp.constraints import Coupling, JointLimits, JointLock, Prescribed
from chester_qp.control.controller import Controller
from chester_qp.solvers import installed_solvers
from chester_qp.tasks import PointTask, PostureTask

DT = 0.01
LEG = ["front_right_shoulder", "front_right_leg", "front_right_foot"]
PRIORITY_TOL = 1e-8  # level 0's residual with or without the levels below it
GAINS = [0.1, 1.0, 10.0, 100.0]


def leg_problem(robot, axes="xz"):
    """Front right leg bent (leg 0.6, foot -1.2), every other joint locked: its toe in
    level 0, a few cm from its target, and a posture on the same leg that pulls the leg
    and foot joints opposite to the way the toe needs them (level 0 alone moves the leg
    joint down and the foot joint up; the posture asks leg 1.5 and foot -2.5)."""
    q = set_joints(robot, np.zeros(robot.nq), {"front_right_leg": 0.6, "front_right_foot": -1.2})
    toe = PointTask("front_right_toe_link", relative_to="world_yaw_d", axes=axes, gain=20.0)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to) + [0.03, 0.02, -0.03])
    lock = JointLock([j for j in robot.joint_names if j not in LEG])
    return q, toe, [JointLimits(), lock]


def posture(gain):
    return PostureTask({"front_right_leg": 1.5, "front_right_foot": -2.5}, gain=gain)


def level0_residual(robot, toe, q, q_next):
    """‖J Δq − r‖ of the toe task at q for the step taken, computed afresh."""
    configuration = mink.Configuration(robot.mj_model, q)
    jac, wanted = toe.rows(configuration, DT)
    return float(np.linalg.norm(jac @ (q_next - q) - wanted))


# -- strict priority ---------------------------------------------------------------------


@pytest.mark.parametrize("gain", GAINS)
def test_hqp_level0_ignores_a_conflicting_level1(robot, gain):
    q, toe, constraints = leg_problem(robot, axes="xz")
    alone_q, alone = Controller(robot, [[toe]], constraints, mode="hqp").step(q, DT)
    both_q, both = Controller(robot, [[toe], [posture(gain)]], constraints, mode="hqp").step(q, DT)
    assert both.level_residuals[0] == pytest.approx(alone.level_residuals[0], abs=PRIORITY_TOL)
    # The same, from the step itself rather than the record.
    assert level0_residual(robot, toe, q, both_q) == pytest.approx(
        level0_residual(robot, toe, q, alone_q), abs=PRIORITY_TOL
    )
    # The conflict is real: level 0 is not met exactly (damping, 2 rows) and level 1
    # moves the leg in the dof level 0 leaves (3 joints, 2 rows).
    assert alone.level_residuals[0] > 1e-8
    assert both.freedom == [3, 1]
    assert np.max(np.abs(both_q - alone_q)) > 1e-4
    assert both.level_residuals[1] > 1e-3


def test_hqp_with_no_freedom_left_level1_changes_nothing(robot):
    q, toe, constraints = leg_problem(robot, axes="xyz")  # 3 rows on 3 joints
    alone_q, _ = Controller(robot, [[toe]], constraints).step(q, DT)
    both_q, info = Controller(robot, [[toe], [posture(100.0)]], constraints).step(q, DT)
    assert info.freedom == [3, 0]
    np.testing.assert_allclose(both_q, alone_q, atol=1e-12, rtol=0)


def test_weighted_level0_gives_way_more_as_level1_pushes_harder(robot):
    q, toe, constraints = leg_problem(robot, axes="xz")
    _, strict = Controller(robot, [[toe]], constraints, mode="hqp").step(q, DT)
    residuals = []
    for gain in GAINS:
        controller = Controller(
            robot, [[toe], [posture(gain)]], constraints, mode="weighted", level_weights=[1, 1]
        )
        residuals.append(controller.step(q, DT)[1].level_residuals[0])
    assert all(b > a for a, b in itertools.pairwise(residuals)), residuals
    assert residuals[0] > strict.level_residuals[0]


# -- weighted is mink's QP ---------------------------------------------------------------


def mink_cases(robot):
    bent = bent_configuration(robot)
    return {
        "bent": (bent, {}),
        "straight legs": (set_joints(robot, np.zeros(robot.nq), {"world_vert": 0.4}), {}),
        # The posture asks past the shoulder's and leg's limits: two bounds active.
        "limits active": (
            set_joints(robot, bent, {"front_right_shoulder": 0.54}),
            {"front_right_shoulder": 2.0, "rear_left_leg": -3.0},
        ),
    }


def mink_stack(robot, q, extra_posture):
    toes = []
    for frame, axes in (
        ("front_left_toe_link", "xz"),
        ("front_right_toe_link", "xyz"),
        ("rear_right_toe_link", "xyz"),
    ):
        task = PointTask(frame, relative_to="world_yaw_d", axes=axes, gain=20.0)
        p = robot.frame_position(q, frame, "world_yaw_d")
        task.set_target(p + [0.02, -0.05, 0.03], [0.1, 0.0, -0.1])
        toes.append(task)
    targets = {f"{leg}_foot": -np.pi / 2 for leg in cq.Chester.LEGS} | extra_posture
    return toes, PostureTask(targets, gain=10.0)


MINK_TOL = 1e-6  # the brief's bound; measured ~1e-16 (the same QP, the same backend)


@pytest.mark.parametrize("case", ["bent", "straight legs", "limits active"])
def test_weighted_equals_mink_solve_ik(robot, case):
    q, extra = mink_cases(robot)[case]
    toes, elbow = mink_stack(robot, q, extra)
    damping = 1e-4
    controller = Controller(
        robot,
        [toes, [elbow]],
        [JointLimits()],
        mode="weighted",
        level_weights=[1, 1],
        damping=damping,
        solver="daqp",
    )
    q_next, info = controller.step(q, DT)
    assert bool(info.active) == (case == "limits active")
    configuration = mink.Configuration(robot.mj_model, q)
    for task in [*toes, elbow]:
        task.set_dt(DT)
    velocity = mink.solve_ik(
        configuration,
        [*toes, elbow],
        DT,
        solver="daqp",
        damping=damping,
        limits=[mink.ConfigurationLimit(robot.mj_model, gain=1.0)],
    )
    assert np.max(np.abs(q + velocity * DT - q_next)) <= MINK_TOL


def test_weighted_locks_equal_mink_dof_freezing(robot):
    q, extra = mink_cases(robot)["limits active"]
    toes, elbow = mink_stack(robot, q, extra)
    locked = [*LOCKED_SHOULDERS, *WORLD_BASE]
    controller = Controller(
        robot,
        [toes, [elbow]],
        [JointLimits(), JointLock(locked)],
        mode="weighted",
        level_weights=[1, 1],
        damping=1e-4,
    )
    q_next, _ = controller.step(q, DT)
    freeze = mink.DofFreezingTask(robot.mj_model, [robot.joint_index(j) for j in locked])
    velocity = mink.solve_ik(
        mink.Configuration(robot.mj_model, q),
        [*toes, elbow],
        DT,
        solver="daqp",
        damping=1e-4,
        limits=[mink.ConfigurationLimit(robot.mj_model, gain=1.0)],
        constraints=[freeze],
    )
    assert np.max(np.abs(q + velocity * DT - q_next)) <= MINK_TOL


# -- construction errors -----------------------------------------------------------------


@pytest.fixture
def toe(robot):
    task = PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    task.set_target(robot.frame_position(bent_configuration(robot), task.frame, task.relative_to))
    return task


def test_unknown_mode_lists_the_modes(robot, toe):
    with pytest.raises(cq.UnknownNameError, match=r"'qp'.*dls, hqp, weighted"):
        Controller(robot, [[toe]], mode="qp")


def test_unknown_solver_lists_the_installed_ones(robot, toe):
    with pytest.raises(cq.UnknownNameError) as info:
        Controller(robot, [[toe]], solver="gurobi")
    assert "'gurobi'" in str(info.value)
    assert ", ".join(installed_solvers()) in str(info.value)


def test_unknown_on_infeasible_policy(robot, toe):
    with pytest.raises(cq.UnknownNameError, match=r"'ignore'.*hold, raise, relax"):
        Controller(robot, [[toe]], on_infeasible="ignore")


def test_empty_level_is_named(robot, toe):
    with pytest.raises(cq.TaskDefinitionError, match="level 1 is empty"):
        Controller(robot, [[toe], []])
    with pytest.raises(cq.TaskDefinitionError, match="non-empty"):
        Controller(robot, [])


def test_a_level_must_be_a_list(robot, toe):
    with pytest.raises(cq.TaskDefinitionError, match=r"level 0 must be a list.*PointTask"):
        Controller(robot, [toe])


def test_a_task_twice_and_repeated_names(robot, toe):
    with pytest.raises(cq.TaskDefinitionError, match="twice"):
        Controller(robot, [[toe], [toe]])
    other = PointTask("front_left_toe_link", name="front_right_toe")
    other.set_target([0, 0, 0])
    with pytest.raises(cq.TaskDefinitionError, match=r"repeated: \['front_right_toe'\]"):
        Controller(robot, [[toe, other]])


def test_not_a_task(robot, toe):
    with pytest.raises(cq.TaskDefinitionError, match="not a task"):
        Controller(robot, [[toe, "front_left_toe"]])


def test_unknown_frame_of_a_task_is_named(robot):
    task = PointTask("front_right_toe")
    with pytest.raises(cq.UnknownNameError, match="'front_right_toe'"):
        Controller(robot, [[task]])


def test_a_joint_both_locked_and_prescribed(robot, toe):
    with pytest.raises(cq.ConstraintConflictError, match=r"'base_vert'.*JointLock.*Prescribed"):
        Controller(
            robot, [[toe]], [JointLock(["base_vert"]), Prescribed(["base_roll", "base_vert"])]
        )


def test_a_coupling_on_an_unknown_joint(robot, toe):
    with pytest.raises(cq.UnknownNameError, match="'attach_board'"):
        Controller(robot, [[toe]], [Coupling({"attach_board": 1.0, "front_left_leg": 1.0})])


def test_a_coupling_of_fixed_joints_only(robot, toe):
    with pytest.raises(cq.ConstraintConflictError, match="only fixed joints"):
        Controller(
            robot,
            [[toe]],
            [JointLock(LOCKED_SHOULDERS), Coupling(dict.fromkeys(LOCKED_SHOULDERS, 1))],
        )


def test_dependent_couplings(robot, toe):
    twice = [
        Coupling(BOARD_COUPLING, name="a"),
        Coupling({k: 2 * v for k, v in BOARD_COUPLING.items()}, name="b"),
    ]
    with pytest.raises(cq.ConstraintConflictError, match="linearly dependent"):
        Controller(robot, [[toe]], twice)


def test_not_a_constraint_and_limits_twice(robot, toe):
    with pytest.raises(cq.ConstraintConflictError, match="not a constraint"):
        Controller(robot, [[toe]], [object()])
    with pytest.raises(cq.ConstraintConflictError, match="JointLimits is given twice"):
        Controller(robot, [[toe]], [JointLimits(), JointLimits()])


def test_a_posture_whose_joints_are_all_locked(robot, toe):
    shoulder = PostureTask({"front_left_shoulder": 0.2}, name="shoulder")
    with pytest.raises(cq.TaskDefinitionError, match=r"'shoulder'.*front_left_shoulder"):
        Controller(robot, [[toe], [shoulder]], [JointLock(LOCKED_SHOULDERS)])


def test_a_posture_with_some_joints_locked_warns(robot, toe):
    mixed = PostureTask({"front_left_shoulder": 0.2, "front_left_foot": -1.0}, name="mixed")
    with pytest.warns(UserWarning, match=r"'mixed'.*front_left_shoulder"):
        Controller(robot, [[toe], [mixed]], [JointLock(LOCKED_SHOULDERS)])


def test_a_point_task_whose_moving_joints_are_all_locked(robot, toe):
    # The toe seen from its leg link moves with the foot joint only.
    foot_toe = PointTask("front_left_toe_link", relative_to="front_left_leg_link", name="ft")
    foot_toe.set_target([0.0, 0.0, -0.2])
    with pytest.raises(cq.TaskDefinitionError, match=r"'ft'.*'front_left_toe_link'.*locked"):
        Controller(robot, [[toe, foot_toe]], [JointLock(["front_left_foot"])])


@pytest.mark.parametrize(
    ("name", "value"),
    [("damping", [1e-6, 1e-6, 1e-6]), ("damping", -1.0), ("level_weights", [1.0, math.nan])],
)
def test_per_level_numbers_must_fit_the_levels(robot, toe, name, value):
    elbow = PostureTask({"front_right_foot": -1.5})
    with pytest.raises(cq.InvalidInputError, match=f"{name}.*one per level \\(2\\)"):
        Controller(robot, [[toe], [elbow]], **{name: value})


@pytest.mark.parametrize("name", ["dls_damping", "reach_tolerance", "sv_tolerance"])
def test_tolerances_must_be_finite(robot, toe, name):
    with pytest.raises(cq.InvalidInputError, match=name):
        Controller(robot, [[toe]], **{name: math.nan})


# -- step input errors -------------------------------------------------------------------


def test_nan_in_q_names_the_joint(robot, toe):
    q = set_joints(robot, bent_configuration(robot), {"front_right_leg": math.nan})
    with pytest.raises(cq.InvalidInputError, match="front_right_leg"):
        Controller(robot, [[toe]]).step(q, DT)


def test_q_of_the_wrong_length(robot, toe):
    with pytest.raises(cq.InvalidInputError, match=r"shape \(20,\).*\(19,\)"):
        Controller(robot, [[toe]]).step(np.zeros(19), DT)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf, "fast"])
def test_bad_dt(robot, toe, dt):
    with pytest.raises(cq.InvalidInputError, match=f"dt .*got {dt!r}"):
        Controller(robot, [[toe]]).step(bent_configuration(robot), dt)


def test_q_outside_the_limits_is_named_or_clipped(robot, toe):
    q = set_joints(robot, bent_configuration(robot), {"front_right_shoulder": 0.6})
    with pytest.raises(cq.InvalidInputError, match=r"front_right_shoulder = 0\.6"):
        Controller(robot, [[toe]], [JointLimits()]).step(q, DT)
    controller = Controller(robot, [[toe]], [JointLimits()], outside_limits="clip")
    q_next, _ = controller.step(q, DT)
    assert q_next[robot.joint_index("front_right_shoulder")] <= robot.upper[11] + 1e-9


def test_a_target_never_set_is_named(robot, toe):
    unset = PointTask("rear_right_toe_link", relative_to="world_yaw_d")
    controller = Controller(robot, [[toe, unset]])
    with pytest.raises(cq.TaskDefinitionError, match=r"'rear_right_toe'.*set_target\(\)"):
        controller.step(bent_configuration(robot), DT)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])  # dls: the same Controller._step
def test_targets_are_asked_for_until_all_are_set(robot, toe, mode, monkeypatch):
    unset = PointTask("rear_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    controller = Controller(robot, [[toe, unset]], mode=mode)
    q = bent_configuration(robot)
    for _ in range(2):  # still missing at the second step: still named
        with pytest.raises(cq.TaskDefinitionError, match=r"'rear_right_toe'.*set_target"):
            controller.step(q, DT)
    unset.set_target(robot.frame_position(q, unset.frame, unset.relative_to))
    asked = []
    monkeypatch.setattr(unset, "missing_target", lambda: asked.append(1))
    for _ in range(3):
        q, _ = controller.step(q, DT)
    # Asked at the first step with every target set, never after: a target stays set.
    assert asked == [1]


def test_prescribed_without_values(robot, toe):
    controller = Controller(robot, [[toe]], [Prescribed(["base_vert"])])
    with pytest.raises(cq.InvalidInputError, match=r"Prescribed\(\['base_vert'\]\).*set_values"):
        controller.step(bent_configuration(robot), DT)


# -- infeasible steps --------------------------------------------------------------------


def beyond_limit(robot, toe, policy):
    prescribed = Prescribed(["base_vert", "base_roll"])
    prescribed.set_values({"base_vert": 0.7, "base_roll": 0.1})  # base_vert's limit is 0.5
    return Controller(robot, [[toe]], [JointLimits(), prescribed], on_infeasible=policy)


def test_a_prescription_beyond_its_limit_raises(robot, toe):
    with pytest.raises(cq.InfeasibleStep) as info:
        beyond_limit(robot, toe, "raise").step(bent_configuration(robot), DT)
    message = str(info.value)
    assert "Prescribed" in message and "JointLimits" in message
    assert "base_vert = 0.7" in message and "base_roll" not in message
    assert info.value.constraints == ["Prescribed", "JointLimits"]


def test_hold_returns_q_and_says_why(robot, toe):
    q = bent_configuration(robot)
    q_next, info = beyond_limit(robot, toe, "hold").step(q, DT)
    np.testing.assert_array_equal(q_next, q)
    assert "base_vert = 0.7" in info.infeasible
    assert len(info.level_residuals) == 1
    assert "total" in info.timings


def test_relax_takes_the_prescribed_value(robot, toe):
    q = bent_configuration(robot)
    q_next, info = beyond_limit(robot, toe, "relax").step(q, DT)
    assert q_next[robot.joint_index("base_vert")] == 0.7
    assert q_next[robot.joint_index("base_roll")] == 0.1
    assert info.infeasible is None
    free = [i for i, j in enumerate(robot.joint_names) if j not in ("base_vert", "base_roll")]
    assert np.all(q_next[free] >= robot.lower[free]) and np.all(q_next[free] <= robot.upper[free])


def test_a_coupling_of_free_joints_beyond_their_limits_is_refused_at_once(robot, toe):
    coupling = Coupling({"attach-board": 1.0}, value=3.5, name="board")  # limit ±3
    with pytest.raises(cq.ConstraintConflictError, match=r"'board'.*JointLimits.*3\.5"):
        Controller(robot, [[toe]], [JointLimits(), coupling], on_infeasible="hold")


def coupled_to_the_base(robot, toe, policy):
    """attach-board = −10 · base_vert, base_vert prescribed to 0.4: attach-board would
    need −4, beyond its limit of ±3."""
    coupling = Coupling({"attach-board": 1.0, "base_vert": 10.0}, name="board")
    prescribed = Prescribed(["base_vert"])
    prescribed.set_values([0.4])
    return Controller(robot, [[toe]], [JointLimits(), prescribed, coupling], on_infeasible=policy)


@pytest.mark.parametrize("policy", ["raise", "relax"])
def test_a_coupling_beyond_the_limits_raises_even_when_relaxing(robot, toe, policy):
    with pytest.raises(cq.InfeasibleStep, match=r"'board'.*JointLimits.*-4") as info:
        coupled_to_the_base(robot, toe, policy).step(bent_configuration(robot), DT)
    assert info.value.constraints == ["Coupling", "JointLimits"]


def test_a_coupling_beyond_the_limits_is_held(robot, toe):
    q = bent_configuration(robot)
    q_next, info = coupled_to_the_base(robot, toe, "hold").step(q, DT)
    np.testing.assert_array_equal(q_next, q)
    assert "'board'" in info.infeasible


# -- the record of a step ----------------------------------------------------------------

TIMINGS = {"kinematics", "assembly", "solve", "total"}


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_step_info_of_the_skate_stack(robot, mode):
    q = bent_configuration(robot)
    levels, constraints = skate_stack(robot, q)
    controller = Controller(robot, levels, constraints, mode=mode, damping=SKATE_DAMPING)
    _, info = controller.step(q, DT)
    assert info.mode == mode and info.solver == "daqp"
    assert len(info.level_residuals) == 2
    assert np.all(np.isfinite(info.level_residuals))
    names = [t.name for t in levels[0]]
    assert sorted(info.condition) == sorted(names)
    for name in names:
        assert np.isfinite(info.condition[name]) and info.condition[name] >= 1.0
    assert set(info.task_residuals) == {*names, "posture"}
    assert TIMINGS <= set(info.timings)
    assert all(v >= 0 for v in info.timings.values())
    assert info.timings["total"] >= info.timings["solve"]
    assert info.solve_time == info.timings["solve"]
    assert info.fallback_solver is None and info.infeasible is None


def test_level_residual_is_the_norm_of_its_task_residuals(robot):
    q = bent_configuration(robot)
    levels, constraints = skate_stack(robot, q)
    _, info = Controller(robot, levels, constraints, damping=SKATE_DAMPING).step(q, DT)
    toes = [t.name for t in levels[0]]
    # Away from singularities: the same number, computed two ways.
    combined = math.sqrt(sum(info.task_residuals[n] ** 2 for n in toes))
    assert info.level_residuals[0] == pytest.approx(combined, abs=1e-12)
    assert info.level_residuals[1] == pytest.approx(info.task_residuals["posture"], abs=1e-12)


def test_level_residual_is_that_of_the_step_at_the_singular_start(robot):
    q = set_joints(robot, np.zeros(robot.nq), {"world_horiz": -3.0, "world_vert": 0.4})
    levels, constraints = skate_stack(robot, q)
    _, info = Controller(robot, levels, constraints, damping=SKATE_DAMPING).step(q, DT)
    combined = math.sqrt(sum(info.task_residuals[t.name] ** 2 for t in levels[0]))
    # Recorded 0.00575; the level-0 residual of the step returned is 0.00473.
    assert info.level_residuals[0] == pytest.approx(combined, abs=1e-9)


def test_condition_is_inf_when_a_task_has_fewer_free_joints_than_rows(robot):
    q = bent_configuration(robot)
    left = PointTask("front_left_toe_link", relative_to="world_yaw_d", axes="xyz")
    right = PointTask("front_right_toe_link", relative_to="world_yaw_d", axes="xyz")
    for task in (left, right):
        task.set_target(robot.frame_position(q, task.frame, task.relative_to))
    prescribed = Prescribed(WORLD_BASE)
    prescribed.set_values(q[:7])
    # The left toe keeps two free joints (leg, foot) for three rows.
    controller = Controller(robot, [[left, right]], [JointLock(LOCKED_SHOULDERS), prescribed])
    _, info = controller.step(q, DT)
    assert info.condition["front_left_toe"] == math.inf
    assert 1.0 <= info.condition["front_right_toe"] < math.inf


def test_condition_grows_toward_the_straight_leg(robot):
    toe = PointTask("front_right_toe_link", relative_to="world_yaw_d", axes="xyz")
    lock = JointLock([j for j in robot.joint_names if j not in LEG])
    conditions = []
    for bend in (1.0, 0.3, 0.05):
        q = set_joints(
            robot, np.zeros(robot.nq), {"front_right_leg": bend / 2, "front_right_foot": -bend}
        )
        toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to))
        conditions.append(Controller(robot, [[toe]], [lock]).step(q, DT)[1].condition[toe.name])
    assert conditions[0] < conditions[1] < conditions[2]


def test_out_of_reach_names_the_task(robot):
    q = bent_configuration(robot)
    far = PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    far.set_target(robot.frame_position(q, far.frame, far.relative_to) + [0.0, 0.0, -5.0])
    near = PointTask("rear_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    near.set_target(robot.frame_position(q, near.frame, near.relative_to) + [0.0, 0.0, 0.01])
    # The base locked, so that the two legs' chains are apart.
    controller = Controller(robot, [[far, near]], [JointLimits(), JointLock(WORLD_BASE)])
    _, info = controller.step(q, DT)
    assert "front_right_toe" in info.out_of_reach
    assert "rear_right_toe" not in info.out_of_reach
    assert info.out_of_reach["front_right_toe"] == info.task_residuals["front_right_toe"]


def test_mink_posture_task_in_a_level_works_in_hqp(robot, toe):
    """mink.PostureTask (cost 1, gain 1) wants Δq = −(q − q*): the same rows as our
    PostureTask on every joint with gain 1/dt."""
    q = bent_configuration(robot)
    rng = np.random.default_rng(5)
    target = np.clip(q + rng.uniform(-0.05, 0.05, robot.nq), robot.lower, robot.upper)
    theirs = mink.PostureTask(robot.mj_model, cost=1.0, gain=1.0)
    theirs.set_target(target)
    ours = PostureTask(dict(zip(robot.joint_names, target)), gain=1.0 / DT)
    steps = []
    for posture_task in (theirs, ours):
        controller = Controller(robot, [[toe], [posture_task]], [JointLimits()], mode="hqp")
        q_next, info = controller.step(q, DT)
        assert len(info.level_residuals) == 2
        steps.append(q_next)
    np.testing.assert_allclose(steps[0], steps[1], atol=1e-10, rtol=0)
    # The toe keeps its level: the posture only uses what the toe leaves.
    alone, _ = Controller(robot, [[toe]], [JointLimits()]).step(q, DT)
    assert level0_residual(robot, toe, q, steps[0]) == pytest.approx(
        level0_residual(robot, toe, q, alone), abs=PRIORITY_TOL
    )


def test_mink_damping_task_in_a_level_works_in_hqp(robot, toe):
    q = bent_configuration(robot)
    damping = mink.DampingTask(robot.mj_model, cost=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        controller = Controller(robot, [[toe], [damping]], [JointLimits()])
    q_next, info = controller.step(q, DT)
    assert "DampingTask_1" in info.task_residuals
    assert np.all(np.isfinite(q_next))
    # The damping's rows want Δq = 0; the toe's 3 rows are still served first.
    alone, _ = Controller(robot, [[toe]], [JointLimits()]).step(q, DT)
    assert level0_residual(robot, toe, q, q_next) == pytest.approx(
        level0_residual(robot, toe, q, alone), abs=PRIORITY_TOL
    )


def test_the_record_does_not_change_when_the_caller_edits_q_next(robot):
    q = bent_configuration(robot)
    shoulder = PostureTask({"front_right_shoulder": 2.0}, gain=100.0)  # beyond its limit
    q_next, info = Controller(robot, [[shoulder]], [JointLimits()]).step(q, DT)
    q_next[robot.joint_index("front_right_shoulder")] = 0.0  # e.g. a buffer reused
    assert info.active == ["front_right_shoulder<=upper"]


def test_a_coupling_without_joint_limits_builds_quietly(robot, toe):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Controller(robot, [[toe]], [Coupling(BOARD_COUPLING)])
