"""Reliability: every kind of bad input is refused before anything is solved, with a
ChesterError subclass whose message names the input (and the valid choices where there
is a fixed set); infeasible steps and failing backends are reported, or handled by a
fallback the user chose, never answered silently."""

import numpy as np
import pytest
from conftest import BOARD_COUPLING, LOCKED_SHOULDERS, WORLD_BASE, bent_configuration

import chester_qp as cq
from chester_qp.solvers import QPBackend, installed_solvers

DT = 0.01


def toe(robot, q, name="front_right_toe_link", **kwargs):
    task = cq.PointTask(name, relative_to="world_yaw_d", gain=20.0, **kwargs)
    task.set_target(robot.frame_position(q, name, "world_yaw_d") + [0.01, 0.0, -0.01])
    return task


def controller(robot, q, **kwargs):
    return cq.Controller(robot, [[toe(robot, q)]], [cq.JointLimits()], **kwargs)


def bad_q(robot):
    q = bent_configuration(robot)
    q[robot.joint_index("rear_left_leg")] = np.nan
    return q


def infinite_q(robot):
    q = bent_configuration(robot)
    q[robot.joint_index("base_roll")] = np.inf
    return q


STEP_INPUTS = [
    # (what, q, dt, error type, words the message must contain)
    ("NaN in q", bad_q, DT, cq.InvalidInputError, ["rear_left_leg"]),
    ("inf in q", infinite_q, DT, cq.InvalidInputError, ["base_roll"]),
    ("q too short", lambda r: np.zeros(19), DT, cq.InvalidInputError, ["(20,)", "(19,)"]),
    ("q not numbers", lambda r: ["a"] * 20, DT, cq.InvalidInputError, ["20 numbers"]),
    ("dt = 0", bent_configuration, 0.0, cq.InvalidInputError, ["dt", "> 0"]),
    ("dt < 0", bent_configuration, -0.01, cq.InvalidInputError, ["dt", "-0.01"]),
    ("dt NaN", bent_configuration, float("nan"), cq.InvalidInputError, ["dt", "nan"]),
    ("dt inf", bent_configuration, float("inf"), cq.InvalidInputError, ["dt", "inf"]),
    ("dt text", bent_configuration, "fast", cq.InvalidInputError, ["dt", "fast"]),
]


@pytest.mark.parametrize(
    ("make_q", "dt", "error", "words"),
    [c[1:] for c in STEP_INPUTS],
    ids=[c[0] for c in STEP_INPUTS],
)
@pytest.mark.parametrize("mode", ["hqp", "weighted", "dls"])
def test_bad_step_input_is_refused_naming_it(robot, mode, make_q, dt, error, words):
    ctrl = controller(robot, bent_configuration(robot), mode=mode)
    with pytest.raises(error) as info:
        ctrl.step(make_q(robot), dt)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


@pytest.mark.parametrize(
    ("attribute", "value"), [("gain", float("nan")), ("gain", -1.0), ("cost", [1.0, 2.0])]
)
def test_a_gain_or_cost_set_live_is_checked_when_set(robot, attribute, value):
    task = toe(robot, bent_configuration(robot))
    with pytest.raises(cq.TaskDefinitionError, match=f"front_right_toe.*{attribute}"):
        setattr(task, attribute, value)


@pytest.mark.parametrize("mode", ["hqp", "weighted", "dls"])
def test_gains_and_costs_retuned_live_as_ints_or_scalars_take_effect(robot, mode):
    q = bent_configuration(robot)
    task = toe(robot, q)
    ctrl = cq.Controller(robot, [[task]], [cq.JointLimits()], mode=mode)
    task.set_target(task.target_position + 0.01)
    before, _ = ctrl.step(q, DT)
    task.gain, task.cost = 40, 1  # ints: stored as floats, cost as one per axis
    assert isinstance(task.gain, float) and task.cost.shape == (3,)
    after, _ = ctrl.step(q, DT)
    assert np.all(np.isfinite(after)) and not np.allclose(after, before)


def test_a_target_made_non_finite_in_place_is_refused_at_the_step(robot):
    q = bent_configuration(robot)
    task = toe(robot, q)
    ctrl = cq.Controller(robot, [[task]], [cq.JointLimits()])
    task.target_position[0] = np.nan  # the array itself, past set_target's check
    with pytest.raises(cq.InvalidInputError, match="front_right_toe"):
        ctrl.step(q, DT)


BUILD_INPUTS = [
    # (what, builder, error type, words)
    (
        "unknown frame",
        lambda r, q: cq.Controller(r, [[cq.PointTask("front_right_toe")]]),
        cq.UnknownNameError,
        ["front_right_toe", "front_right_toe_link"],
    ),
    (
        "unknown reference frame",
        lambda r, q: cq.Controller(r, [[cq.PointTask("board", relative_to="world_yaw")]]),
        cq.UnknownNameError,
        ["world_yaw", "world_yaw_d"],
    ),
    (
        "unknown posture joint",
        lambda r, q: cq.Controller(r, [[cq.PostureTask({"front_right_fot": 0.0})]]),
        cq.UnknownNameError,
        ["front_right_fot", "front_right_foot"],
    ),
    (
        "unknown locked joint",
        lambda r, q: cq.Controller(r, [[toe(r, q)]], [cq.JointLock(["rear_left_shouldr"])]),
        cq.UnknownNameError,
        ["rear_left_shouldr"],
    ),
    (
        "unknown coupled joint",
        lambda r, q: cq.Controller(r, [[toe(r, q)]], [cq.Coupling({"attach_board": 1.0})]),
        cq.UnknownNameError,
        ["attach_board", "attach-board"],
    ),
    (
        "unknown mode",
        lambda r, q: controller(r, q, mode="qp"),
        cq.UnknownNameError,
        ["'qp'", "dls, hqp, weighted"],
    ),
    (
        "unknown solver",
        lambda r, q: controller(r, q, solver="gurobi"),
        cq.UnknownNameError,
        ["gurobi", *installed_solvers()],
    ),
    (
        "empty level",
        lambda r, q: cq.Controller(r, [[toe(r, q)], []]),
        cq.TaskDefinitionError,
        ["level 1", "empty"],
    ),
    (
        "no levels",
        lambda r, q: cq.Controller(r, []),
        cq.TaskDefinitionError,
        ["levels"],
    ),
    (
        "locked and prescribed",
        lambda r, q: controller(r, q).__class__(
            r, [[toe(r, q)]], [cq.JointLock(["base_vert"]), cq.Prescribed(["base_vert"])]
        ),
        cq.ConstraintConflictError,
        ["base_vert", "JointLock", "Prescribed"],
    ),
    (
        "coupling out of the limits",
        lambda r, q: cq.Controller(
            r, [[toe(r, q)]], [cq.JointLimits(), cq.Coupling({"attach-board": 1.0}, value=3.5)]
        ),
        cq.ConstraintConflictError,
        ["attach-board", "3.5", "JointLimits"],
    ),
    (
        "posture on locked joints only",
        lambda r, q: cq.Controller(
            r,
            [[toe(r, q)], [cq.PostureTask({"front_left_shoulder": 0.2}, name="shoulder")]],
            [cq.JointLock(LOCKED_SHOULDERS)],
        ),
        cq.TaskDefinitionError,
        ["shoulder", "front_left_shoulder", "never move"],
    ),
    (
        "point task on fixed joints only",
        lambda r, q: cq.Controller(
            r,
            [[cq.PointTask("base_link", relative_to="world_yaw_d")]],
            [cq.Prescribed(["base_vert", "base_roll", "base_pitch"])],
        ),
        cq.TaskDefinitionError,
        ["base_link", "never move"],
    ),
    (
        "bad axes",
        lambda r, q: cq.PointTask("board", axes="xw"),
        cq.TaskDefinitionError,
        ["'xw'", "xyz"],
    ),
    (
        "negative gain",
        lambda r, q: cq.PointTask("board", gain=-1.0),
        cq.TaskDefinitionError,
        ["gain", "-1.0"],
    ),
    (
        "NaN gain",
        lambda r, q: cq.PostureTask({"front_left_foot": 0.0}, gain=float("nan")),
        cq.TaskDefinitionError,
        ["gain", "nan"],
    ),
    (
        "NaN target",
        lambda r, q: cq.PointTask("board").set_target([0.0, np.nan, 0.0]),
        cq.InvalidInputError,
        ["board", "finite"],
    ),
    (
        "unknown outside-limits policy",
        lambda r, q: controller(r, q, outside_limits="ignore"),
        cq.UnknownNameError,
        ["ignore", "clip, raise"],
    ),
]


@pytest.mark.parametrize(
    ("build", "error", "words"), [c[1:] for c in BUILD_INPUTS], ids=[c[0] for c in BUILD_INPUTS]
)
def test_bad_stacks_and_constraints_are_refused_naming_them(robot, build, error, words):
    with pytest.raises(error) as info:
        build(robot, bent_configuration(robot))
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_a_configuration_outside_the_limits_is_refused_or_clipped_on_request(robot):
    q = bent_configuration(robot)
    q[robot.joint_index("front_right_foot")] = 2.5  # limit 2.0
    with pytest.raises(cq.InvalidInputError, match=r"front_right_foot = 2\.5.*clip"):
        controller(robot, q).step(q, DT)
    q_next, _ = controller(robot, q, outside_limits="clip").step(q, DT)
    assert q_next[robot.joint_index("front_right_foot")] <= 2.0 + 1e-9


# ---- infeasible steps -------------------------------------------------------------------


def prescribed_past_limit(robot, **kwargs):
    q = bent_configuration(robot)
    prescribed = cq.Prescribed(WORLD_BASE)
    values = q[[robot.joint_index(j) for j in WORLD_BASE]]
    values[WORLD_BASE.index("base_vert")] = 0.7  # limit 0.5
    prescribed.set_values(values)
    ctrl = cq.Controller(robot, [[toe(robot, q)]], [cq.JointLimits(), prescribed], **kwargs)
    return ctrl, q


def test_a_prescription_past_a_limit_is_an_infeasible_step_naming_both(robot):
    ctrl, q = prescribed_past_limit(robot)
    with pytest.raises(cq.InfeasibleStep) as info:
        ctrl.step(q, DT)
    assert info.value.constraints == ["Prescribed", "JointLimits"]
    assert "base_vert = 0.7" in str(info.value)


def test_hold_keeps_the_configuration_and_says_why(robot):
    ctrl, q = prescribed_past_limit(robot, on_infeasible="hold")
    q_next, info = ctrl.step(q, DT)
    np.testing.assert_array_equal(q_next, q)
    assert "base_vert" in info.infeasible


def test_relax_lets_the_prescription_pass_its_limit(robot):
    ctrl, q = prescribed_past_limit(robot, on_infeasible="relax")
    q_next, info = ctrl.step(q, DT)
    assert q_next[robot.joint_index("base_vert")] == 0.7
    assert info.infeasible is None


# ---- failing backends -------------------------------------------------------------------


class Broken(QPBackend):
    """A backend that finds nothing, as a backend might on a bad day."""

    name = "broken"

    def solve(self, H, g, C, lower, upper):
        return None


class Raising(QPBackend):
    name = "raising"

    def solve(self, H, g, C, lower, upper):
        raise RuntimeError("workspace corrupted")


@pytest.mark.parametrize("backend", [Broken(), Raising()])
def test_a_failing_backend_is_named_with_its_level(robot, backend):
    q = bent_configuration(robot)
    ctrl = cq.Controller(robot, [[toe(robot, q)]], [cq.JointLimits()], solver=backend)
    with pytest.raises(cq.SolverError) as info:
        ctrl.step(q, DT)
    assert info.value.solver == backend.name and info.value.level == 0
    assert backend.name in str(info.value) and "level 0" in str(info.value)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_a_fallback_backend_takes_over(robot, mode):
    q = bent_configuration(robot)
    task = toe(robot, q)
    ctrl = cq.Controller(
        robot, [[task]], [cq.JointLimits()], mode=mode, solver=Broken(), fallback_solvers=["daqp"]
    )
    reference = cq.Controller(robot, [[task]], [cq.JointLimits()], mode=mode)
    q_next, info = ctrl.step(q, DT)
    assert info.fallback_solver == "daqp"
    np.testing.assert_allclose(q_next, reference.step(q, DT)[0], atol=1e-12)


# ---- speed limits -------------------------------------------------------------------------


def test_a_coupling_out_of_one_steps_reach_names_the_velocity_limits(robot):
    q = bent_configuration(robot)
    q[robot.joint_index("attach-board")] = 1.5  # the board coupling is 1.0 off
    speed = cq.VelocityLimits(dict.fromkeys(BOARD_COUPLING, 0.5))
    ctrl = cq.Controller(
        robot, [[toe(robot, q)]], [cq.Coupling(BOARD_COUPLING, name="board"), speed]
    )
    with pytest.raises(cq.InfeasibleStep, match=r"board.*VelocityLimits.*in this step") as info:
        ctrl.step(q, DT)
    assert info.value.constraints == ["Coupling", "VelocityLimits"]


def test_a_prescription_faster_than_its_speed_limit_is_infeasible(robot):
    q = bent_configuration(robot)
    prescribed = cq.Prescribed(["base_vert"])
    prescribed.set_values([q[robot.joint_index("base_vert")] + 0.3])
    speed = cq.VelocityLimits({"base_vert": 0.1})
    ctrl = cq.Controller(robot, [[toe(robot, q)]], [prescribed, speed])
    with pytest.raises(cq.InfeasibleStep, match=r"base_vert moves 0\.3.*at most 0\.001") as info:
        ctrl.step(q, DT)
    assert info.value.constraints == ["Prescribed", "VelocityLimits"]


# ---- what the report's controller does not have -----------------------------------------


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ({"constraints": [cq.VelocityLimits({"front_right_leg": 5.0})]}, ["VelocityLimits"]),
        ({"cost": 2.0}, ["cost", "front_right_toe"]),
        ({"posture": {"rear_right_foot": -1.5}}, ["rear_right_foot", "chain"]),
    ],
)
def test_dls_refuses_what_it_would_silently_ignore(robot, extra, words):
    q = bent_configuration(robot)
    task = toe(robot, q, cost=extra.get("cost", 1.0))
    levels = [[task]]
    if "posture" in extra:
        levels.append([cq.PostureTask(extra["posture"])])
    with pytest.raises(cq.TaskDefinitionError) as info:
        cq.Controller(robot, levels, extra.get("constraints", []), mode="dls")
    for word in words:
        assert word in str(info.value)


WRONG_TYPES = [
    # (what, call, error type, words the message must contain)
    ("frame None", lambda r: cq.PointTask(None), cq.TaskDefinitionError, ["frame", "None"]),
    ("gain text", lambda r: cq.PointTask("board", gain="a"), cq.TaskDefinitionError, ["gain"]),
    ("cost text", lambda r: cq.PointTask("board", cost="a"), cq.TaskDefinitionError, ["cost"]),
    (
        "posture target text",
        lambda r: cq.PostureTask({"front_right_foot": "x"}),
        cq.InvalidInputError,
        ["targets", "'x'"],
    ),
    ("margin text", lambda r: cq.JointLimits("a"), cq.InvalidInputError, ["margin"]),
    (
        "speed text",
        lambda r: cq.VelocityLimits({"front_right_leg": "a"}),
        cq.InvalidInputError,
        ["front_right_leg"],
    ),
    ("lock None", lambda r: cq.JointLock(None), cq.InvalidInputError, ["JointLock", "None"]),
    (
        "coupling value None",
        lambda r: cq.Coupling({"front_right_leg": 1.0}, value=None, name="c"),
        cq.InvalidInputError,
        ["c: value"],
    ),
    (
        "mode list",
        lambda r: controller(r, bent_configuration(r), mode=["hqp"]),
        cq.UnknownNameError,
        ["mode"],
    ),
    (
        "damping text",
        lambda r: controller(r, bent_configuration(r), damping="a"),
        cq.InvalidInputError,
        ["damping"],
    ),
    (
        "robot None",
        lambda r: cq.Controller(None, [[cq.PointTask("board")]]),
        cq.InvalidInputError,
        ["robot"],
    ),
    (
        "constraints not a list",
        lambda r: cq.Controller(r, [[cq.PointTask("board")]], cq.JointLimits()),
        cq.ConstraintConflictError,
        ["constraints must be a list"],
    ),
    (
        "margin past half a range",
        lambda r: cq.Controller(r, [[cq.PointTask("board")]], [cq.JointLimits(margin=5.0)]),
        cq.ConstraintConflictError,
        ["margin", "world_yaw"],
    ),
]


@pytest.mark.parametrize(
    ("call", "error", "words"), [c[1:] for c in WRONG_TYPES], ids=[c[0] for c in WRONG_TYPES]
)
def test_wrong_types_are_chester_errors_naming_the_input(robot, call, error, words):
    with pytest.raises(error) as info:
        call(robot)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_a_single_fallback_name_is_one_fallback(robot):
    q = bent_configuration(robot)
    ctrl = controller(robot, q, solver=Broken(), fallback_solvers="daqp")
    assert ctrl.step(q, DT)[1].fallback_solver == "daqp"


def test_complex_configurations_are_refused(robot):
    q = bent_configuration(robot).astype(complex)
    with pytest.raises(cq.InvalidInputError, match="complex"):
        controller(robot, bent_configuration(robot)).step(q, DT)


def test_a_cost_too_large_to_square_is_refused_naming_the_task(robot):
    q = bent_configuration(robot)
    task = toe(robot, q)
    posture = cq.PostureTask({"front_right_foot": -1.5}, name="elbow")
    ctrl = cq.Controller(robot, [[task], [posture]], [cq.JointLimits()])
    posture.cost = 1e200  # finite, but its wanted change squared overflows
    with pytest.raises(cq.InvalidInputError, match=r"\['elbow'\]"):
        ctrl.step(q, DT)


def test_a_controller_stepped_from_two_threads_refuses_the_second(robot):
    """A controller steps in one thread at a time: the second thread gets a
    ConcurrentUseError, never a crash or a silently wrong step; the first thread's
    steps are all right."""
    import threading

    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    q = bent_configuration(robot)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to) + [0.01, 0, 0])
    ctrl = cq.Controller(robot, [[toe]], [cq.JointLimits()], solver="osqp")
    expected, _ = ctrl.step(q, 0.01)
    errors, wrong = [], []
    barrier = threading.Barrier(2)

    def work():
        barrier.wait()
        for _ in range(300):
            try:
                q_next, _ = ctrl.step(q, 0.01)
            except cq.ConcurrentUseError as error:
                errors.append(error)
                continue
            if not np.allclose(q_next, expected, atol=1e-7, rtol=0):
                wrong.append(q_next)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not wrong  # every step taken is the lone step (OSQP warm starts: 1e-7)
    assert errors and "one controller per thread" in str(errors[0])


def test_dt_true_is_not_a_step_of_one_second(robot):
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    q = bent_configuration(robot)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to))
    ctrl = cq.Controller(robot, [[toe]], [cq.JointLimits()])
    with pytest.raises(cq.InvalidInputError, match="dt must be a number"):
        ctrl.step(q, True)


@pytest.mark.parametrize(
    "make",
    [
        lambda robot, q: cq.Controller(robot, [[_posture()]], []).step(q, "0.01"),
        lambda robot, q: cq.Prescribed(["base_vert"]).set_values(["0.1"]),
        lambda robot, q: cq.PostureTask({"front_right_foot": "-1.5"}),
        lambda robot, q: cq.PointTask("front_right_toe_link").set_target(["0", "0", "0"]),
    ],
    ids=["dt text", "prescribed text", "posture text", "point target text"],
)
def test_text_is_not_taken_for_numbers(robot, make):
    with pytest.raises(cq.InvalidInputError, match=r"numbers|number of seconds|finite values"):
        make(robot, bent_configuration(robot))


def _posture():
    return cq.PostureTask({"front_right_foot": -1.5}, gain=1.0)
