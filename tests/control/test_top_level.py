"""The top level's corrections after a QP step (``top_level_corrections``): level 0
held to second order on a floating-base robot, the lower levels, the hard bounds and
the fixed joints as they were, and the option checked."""

import warnings

import mink
import numpy as np
import pytest
from conftest import EXAMPLE_ROBOTS, QUADRUPED_FEET, needs_example_robot_data, quadruped_stack

import chester_qp as cq
from chester_qp.control.top_level import (
    MAX_CORRECTIONS,
    TopLevelCorrection,
    curvature_error,
    least_norm_correction,
    predicted_values,
)

FEET = QUADRUPED_FEET
DT = 0.01
STEPS = 60
G1 = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
G1_BENT = {
    "hip_pitch_joint": -0.3,
    "knee_joint": 0.6,
    "ankle_pitch_joint": -0.3,
    "elbow_joint": 0.8,
}


def _sway(p0, t):
    """The trunk's goal: 3 cm side to side at 1 Hz, rising 5 cm/s (within reach over
    the run), and its velocity."""
    w = 2 * np.pi
    position = p0 + [0.0, 0.03 * np.sin(w * t), 0.05 * t]
    velocity = np.array([0.0, 0.03 * w * np.cos(w * t), 0.05])
    return position, velocity


def _run(robot, corrections, constraints=(), mode="hqp", steps=STEPS, trunk_goal=_sway, level0=()):
    """Feet held at gain 100/s (the whole error corrected each step), the trunk's pose
    below, the start posture last; returns per step the feet's largest distance from
    their goals, the trunk's distance from its goal, the configurations and records."""
    q, feet, goals, trunk, posture, p0, r0 = quadruped_stack(robot)
    ctrl = cq.Controller(
        robot,
        [[*feet, *level0], [trunk], [posture]],
        [cq.JointLimits(), *constraints],
        mode=mode,
        top_level_corrections=corrections,
    )
    feet_error, trunk_error, qs, infos = [], [], [], []
    for k in range(1, steps + 1):
        # The goal at the step's start, its velocity at the step's end.
        position, velocity = trunk_goal(p0, (k - 1) * DT)[0], trunk_goal(p0, k * DT)[1]
        trunk.set_target(position, r0, velocity=velocity)
        q, info = ctrl.step(q, DT)
        feet_error.append(
            max(np.linalg.norm(robot.frame_position(q, f) - g) for f, g in zip(FEET, goals))
        )
        trunk_error.append(
            np.linalg.norm(robot.frame_position(q, "trunk") - trunk_goal(p0, k * DT)[0])
        )
        qs.append(q.copy())
        infos.append(info)
    return np.array(feet_error), np.array(trunk_error), qs, infos


def test_one_correction_holds_the_feet_ten_times_closer(quadruped):
    plain, trunk_plain, _, infos_plain = _run(quadruped, 0)
    held, trunk_held, qs, infos = _run(quadruped, 1)
    # Without corrections the feet end each step off by the step's curvature error
    # (about 1e-5 m here); the linear residual is far below it.
    assert plain.max() > 1e-6
    assert held.max() <= plain.max() / 10
    assert held.max() <= 1e-9  # the order of the first error's square
    assert infos_plain[-1].top_level_correction is None
    record = infos[-1].top_level_correction
    assert isinstance(record, TopLevelCorrection)
    assert len(record.errors) == len(record.sizes) == 1
    assert 0 < record.sizes[0] < 1e-4 and not record.unsolved
    assert "correction" in infos[-1].timings
    # A least-norm correction moves the lower levels by about its own size at every
    # step (the trunk by up to 0.9 × the feet's uncorrected error here), which the
    # trunk's gain takes back at 10 % a step: its tracking (0.45 mm off its moving
    # goal at most) changes by no more than ten times the feet's uncorrected error.
    assert trunk_plain.max() > 30 * plain.max()
    np.testing.assert_allclose(trunk_held, trunk_plain, rtol=0, atol=10 * plain.max())
    for q in qs:
        assert np.all(np.isfinite(q))
        assert np.all(q >= quadruped.lower - 1e-9) and np.all(q <= quadruped.upper + 1e-9)


def test_two_corrections_square_the_error(quadruped):
    _, _, _, infos = _run(quadruped, 2, steps=10)
    for info in infos[1:]:
        first, second = info.top_level_correction.errors
        # Gauss–Newton: the second starts from about the first's square (relative to
        # the rows' scale, 1 here), far below the first.
        assert second <= max(first**2 * 1e3, 1e-14)
        assert second < first


@pytest.mark.filterwarnings("ignore:task 'posture'")  # its row on the prescribed hip
def test_fixed_joints_and_couplings_hold(quadruped):
    """A locked ball joint stays bit for bit, a prescribed hinge at its value, a
    coupling of two hips exact, with the feet still ten times closer."""
    lock = cq.JointLock(["tail_ball"])
    prescribed = cq.Prescribed(["RL_hip_joint"])
    prescribed.set_values([0.0])  # where it starts: the feet stay within reach
    coupling = cq.Coupling({"FR_hip_joint": 1.0, "FL_hip_joint": 1.0}, 0.0)
    constraints = [lock, prescribed, coupling]
    plain, *_ = _run(quadruped, 0, constraints)
    held, _, qs, _ = _run(quadruped, 1, constraints)
    assert held.max() <= plain.max() / 10
    start = quadruped.q_keyframe("stand")
    tail = quadruped.joint_qpos("tail_ball")
    rl = quadruped.joint_index("RL_hip_joint")
    fr, fl = quadruped.joint_index("FR_hip_joint"), quadruped.joint_index("FL_hip_joint")
    for q in qs:
        np.testing.assert_array_equal(q[tail], start[tail])
        assert q[rl] == 0.0
        assert abs(q[fr] + q[fl]) <= 1e-15
    quaternion = qs[-1][quadruped.joint_qpos("root")][3:]
    assert abs(np.linalg.norm(quaternion) - 1.0) <= 1e-12


def _crouch(p0, t):
    """The trunk's goal: down at 0.5 m/s, past what the knees' limit allows."""
    return p0 + [0.0, 0.0, -0.5 * t], np.array([0.0, 0.0, -0.5])


def test_the_corrections_keep_the_joint_limits(quadruped):
    """The trunk pushed down until the knees reach their limit: corrections that
    would cross it are solved within it, and every step ends within the limits."""
    held, _, qs, infos = _run(quadruped, 1, steps=80, trunk_goal=_crouch)
    assert any(info.active for info in infos)  # the knees reach their limit
    assert any(info.top_level_correction.bounded for info in infos)  # and a correction meets it
    for q in qs:
        assert np.all(q >= quadruped.lower - 1e-12) and np.all(q <= quadruped.upper + 1e-12)
    plain, *_ = _run(quadruped, 0, steps=80, trunk_goal=_crouch)
    assert held.max() <= plain.max() / 10


def test_speed_limits_bound_the_whole_step(quadruped):
    """With speed limits, the step and its correction together stay within them."""
    speed = {j: 1.5 for j in quadruped.joint_names if "_joint" in j}
    _, _, qs, _ = _run(quadruped, 1, [cq.VelocityLimits(speed)], steps=30, trunk_goal=_crouch)
    previous = quadruped.q_keyframe("stand")
    index = [quadruped.joint_index(j) for j in speed]
    for q in qs:
        assert np.abs(q[index] - previous[index]).max() <= 1.5 * DT + 1e-12
        previous = q


def test_weighted_mode_is_corrected_too(quadruped):
    plain, *_ = _run(quadruped, 0, mode="weighted", steps=20)
    held, *_ = _run(quadruped, 1, mode="weighted", steps=20)
    assert held.max() < plain.max()


@pytest.mark.parametrize("value", [-1, MAX_CORRECTIONS + 1, 1.5, True, "1", None])
def test_bad_counts_are_refused_by_name(quadruped, value):
    with pytest.raises(cq.InvalidInputError, match="top_level_corrections"):
        cq.Controller(quadruped, [[cq.PointTask("FR_foot")]], top_level_corrections=value)


def test_a_mink_task_in_level_0_is_refused(quadruped):
    task = mink.FrameTask("trunk", "body", position_cost=1.0, orientation_cost=1.0)
    with pytest.raises(cq.TaskDefinitionError, match="top_level_corrections"):
        cq.Controller(quadruped, [[task]], top_level_corrections=1)
    cq.Controller(quadruped, [[task]])  # without corrections, as before


def test_linear_level_0_and_dls_make_none(robot):
    posture = cq.PostureTask({"front_right_leg": 0.3}, gain=5.0)
    ctrl = cq.Controller(robot, [[posture]], top_level_corrections=1)
    _, info = ctrl.step(robot.q_neutral(), DT)
    assert info.top_level_correction is None  # a linear level: nothing to correct
    toe = cq.PointTask("front_right_toe_link", gain=20.0)
    toe.set_target(robot.frame_position(robot.q_neutral(), "front_right_toe_link"))
    dls = cq.Controller(robot, [[toe]], mode="dls", top_level_corrections=1)
    _, info = dls.step(robot.q_neutral(), DT)
    assert info.top_level_correction is None
    assert "corrected" not in dls.describe()
    qp = cq.Controller(robot, [[toe]], top_level_corrections=2)
    assert "level 0 corrected 2×" in qp.describe()


def test_a_scenario_file_sets_it(tmp_path):
    scenario = cq.load_scenario("skate", overrides={"controller.top_level_corrections": 1})
    ctrl, _ = scenario.build_controller()
    assert ctrl.top_level_corrections == 1
    with pytest.raises(cq.ScenarioError, match="top_level_corrections"):
        cq.load_scenario("skate", overrides={"controller.top_level_corrections": -2})


@needs_example_robot_data
def test_a_humanoid_holds_its_feet_to_1e_10_m():
    """example-robot-data's G1 (29 joints and a free base): both feet held in full
    pose at 100/s, the hands on 5 cm circles below them, the start posture last. hqp's
    steps leave the feet a few µm off; one correction leaves them 1e-10 m off."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # meshes MuJoCo cannot read
        robot = cq.Robot(EXAMPLE_ROBOTS / G1, floating_base=True)
    q0 = robot.q_neutral()
    q0[robot.joint_qpos(robot.joint_names[0])[2]] = 0.76
    for joint, value in G1_BENT.items():
        for name in robot.joint_names:
            if name.endswith(joint):
                q0[robot.joint_index(name)] = value
    feet = ["left_ankle_roll_link", "right_ankle_roll_link"]
    hands = ["left_rubber_hand", "right_rubber_hand"]
    poses = [robot.frame_pose(q0, f) for f in feet]
    starts = [robot.frame_position(q0, h) for h in hands]

    def run(corrections):
        foot_tasks = [cq.FrameTask(f, gain=100.0, name=f) for f in feet]
        for task, (p, r) in zip(foot_tasks, poses):
            task.set_target(p, r)
        hand_tasks = [cq.PointTask(h, gain=20.0, name=h) for h in hands]
        hinges = {
            j: float(q0[robot.joint_index(j)])
            for j in robot.joint_names
            if robot.joint_type(j) != "free"
        }
        posture = cq.PostureTask(hinges, gain=2.0, cost=1e-2)
        ctrl = cq.Controller(
            robot,
            [foot_tasks, hand_tasks, [posture]],
            [cq.JointLimits()],
            top_level_corrections=corrections,
        )
        q, feet_error, hand_error = q0.copy(), [], []
        w = np.pi  # rad/s
        for k in range(1, 41):
            for task, h0 in zip(hand_tasks, starts):
                t, s, c = (k - 1) * DT, np.sin(w * k * DT), np.cos(w * k * DT)
                goal = h0 + 0.05 * np.array([0.0, np.sin(w * t), np.cos(w * t) - 1.0])
                task.set_target(goal, 0.05 * w * np.array([0.0, c, -s]))
            q, _ = ctrl.step(q, DT)
            assert np.all(np.isfinite(q))
            assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
            at = [robot.frame_position(q, f) for f in feet]
            feet_error.append(max(np.linalg.norm(a - p) for a, (p, _) in zip(at, poses)))
            goals = [h0 + 0.05 * np.array([0.0, s, c - 1.0]) for h0 in starts]
            at = [robot.frame_position(q, h) for h in hands]
            hand_error.append(max(np.linalg.norm(a - g) for a, g in zip(at, goals)))
        return np.array(feet_error), np.array(hand_error)

    plain, hands_plain = run(0)
    held, hands_held = run(1)
    assert plain.max() > 1e-6
    assert held.max() <= plain.max() / 10 and held.max() <= 1e-10
    # The hands (0.1-0.2 mm behind their moving goals) change by less than twice the
    # feet's uncorrected error.
    assert hands_plain.max() > 10 * plain.max()
    np.testing.assert_allclose(hands_held, hands_plain, rtol=0, atol=2 * plain.max())


def test_goals_out_of_reach_at_a_singularity_stay_smooth():
    """The reach scenario (the toes at level 0 go out of reach as the legs straighten,
    with the file's residual damping): with a correction per step the joints stay as
    slow as without it (below 10 rad/s, within 10 %), and the toes as far off."""
    scenario = cq.load_scenario("reach")
    rolls = [scenario.run(duration=6.0, top_level_corrections=n) for n in (0, 1)]
    speeds = [np.abs(np.diff(roll.q, axis=0)).max() / DT for roll in rolls]
    assert speeds[1] < 10.0 and speeds[1] <= 1.1 * speeds[0]
    for name, plain in rolls[0].task_error.items():
        held = rolls[1].task_error[name]
        assert np.sqrt(np.mean(held**2)) <= np.sqrt(np.mean(plain**2)) + 1e-4  # m


def test_linear_and_bounding_tasks_in_level_0(quadruped):
    """Level 0 with the feet, a posture of the ball-jointed tail (linear rows: nothing
    to correct, their value held) and a task that only bounds the trunk's height
    (not corrected): the feet still ten times closer, the tail where it was."""

    def level0():
        q = quadruped.q_keyframe("stand")
        tail_ball = {"tail_ball": q[quadruped.joint_qpos("tail_ball")]}
        tail = cq.PostureTask(tail_ball, gain=5.0, name="tail")
        floor = cq.PointTask("imu", axes="z", gain=10.0, name="trunk_height")
        floor.set_bounds(lower=0.1, track=False)  # 15 cm below where it stays
        return [tail, floor]

    plain, *_ = _run(quadruped, 0, level0=level0())
    held, _, qs, infos = _run(quadruped, 1, level0=level0())
    assert held.max() <= plain.max() / 10
    tail = quadruped.joint_qpos("tail_ball")
    start = quadruped.q_keyframe("stand")[tail]
    for q in qs:
        np.testing.assert_allclose(q[tail], start, rtol=0, atol=1e-12)
    assert all(info.top_level_correction.errors[0] > 0 for info in infos)


@pytest.mark.parametrize("rows", [3, 12])
def test_the_correction_kernel_is_its_numpy_statement(rows):
    """least_norm_correction against its docstring's NumPy, with fewer and as many
    rows as unknowns (1e-12 relative), and its bound test both ways."""
    rng = np.random.default_rng(rows)
    n, eps = 12, 1e-6
    M, d = rng.normal(size=(rows, n)), rng.normal(size=rows) * 1e-5
    want = -M.T @ np.linalg.solve(M @ M.T + eps * np.eye(rows), d)
    np.testing.assert_allclose(want, -np.linalg.solve(M.T @ M + eps * np.eye(n), M.T @ d))
    C = rng.normal(size=(5, n))
    Cy = C @ want
    G, w, y = np.empty((rows, rows)), np.empty(rows), np.empty(n)
    assert least_norm_correction(M, d, eps, C, Cy - 1e-9, Cy + 1e-9, G, w, y)
    np.testing.assert_allclose(y, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    upper = Cy.copy()
    upper[2] -= 1e-6 * np.abs(Cy).max()  # one bound the correction would break
    assert not least_norm_correction(M, d, eps, C, Cy - 1.0, upper, G, w, y)
    none = np.zeros((0, n))
    assert least_norm_correction(M, d, eps, none, np.zeros(0), np.zeros(0), G, w, y)


def test_a_level_0_with_more_rows_than_unknowns(quadruped):
    """The trunk and the tail locked, the feet held in full pose: 24 rows of level 0
    on 12 free hinges, so level 0 cannot be met and each correction takes the
    least-squares best of what the step predicted (the normal equations' path): the
    second correction starts from no more than the first left."""
    q = quadruped.q_keyframe("stand")
    feet = [cq.FrameTask(f, gain=100.0, name=f) for f in FEET]
    for task in feet:
        task.set_target(*quadruped.frame_pose(q, task.frame))
    knees = {f"{leg}_calf_joint": -1.2 for leg in ("FR", "FL", "RR", "RL")}
    lock = cq.JointLock(["root", "tail_ball"])
    ctrl = cq.Controller(
        quadruped,
        [feet, [cq.PostureTask(knees, gain=5.0)]],
        [cq.JointLimits(), lock],
        top_level_corrections=2,
    )
    assert ctrl.reduction.unknowns == 12 and sum(t.dim for t in feet) == 24
    for _ in range(10):
        q, info = ctrl.step(q, DT)
        first, second = info.top_level_correction.errors
        assert second <= first * (1 + 1e-9)
        assert np.all(np.isfinite(q))


def test_the_prediction_kernels_are_their_numpy_statements():
    """predicted_values and curvature_error against their docstrings' NumPy (1e-15)."""
    rng = np.random.default_rng(7)
    rows, nv = 9, 14
    cost, E = rng.uniform(0.0, 2.0, rows), rng.normal(size=rows)
    A, dq = rng.normal(size=(rows, nv)), rng.normal(size=nv)
    target = np.empty(rows)
    predicted_values(cost, E, A, dq, target)
    np.testing.assert_allclose(target, cost * E + A @ dq, rtol=1e-15, atol=1e-15)
    curved = rng.random(rows) < 0.6
    E_next, d = E + 0.01 * rng.normal(size=rows), np.empty(rows)
    total = curvature_error(cost, E_next, target, curved, d)
    want = np.where(curved, cost * E_next - target, 0.0)
    np.testing.assert_allclose(d, want, rtol=1e-15, atol=1e-15)
    assert total == pytest.approx(want @ want, rel=1e-14)


def test_a_retuned_level_zero_cost_is_corrected_with(quadruped):
    """A foot's cost set between steps is the cost the next correction weighs its rows
    by: its curvature error and the step then match, to round-off, those of a
    controller built with it (a stale cost would weigh the step's prediction and the
    new value differently: the error then differs by far more than round-off)."""

    def controller(cost):
        q = quadruped.q_keyframe("stand")
        feet = [cq.PointTask(f, gain=100.0, name=f) for f in FEET]
        for task in feet:
            task.set_target(quadruped.frame_position(q, task.frame))
        # A foot 1 mm from its goal: level 0 moves it, so its rows' weights matter.
        feet[0].set_target(quadruped.frame_position(q, feet[0].frame) + [0.0, 0.0, 1e-3])
        trunk = cq.FrameTask("trunk", gain=10.0)
        p0, r0 = quadruped.frame_pose(q, "trunk")
        trunk.set_target(p0 + [0.0, 0.0, 0.02], r0)
        feet[0].cost = cost
        ctrl = cq.Controller(quadruped, [feet, [trunk]], [cq.JointLimits()],
                             top_level_corrections=1)  # fmt: skip
        return ctrl, feet, q

    retuned, feet, q = controller(1.0)
    q1, _ = retuned.step(q, DT)  # the corrector's costs are built at this step
    feet[0].cost = 3.0
    q2, info = retuned.step(q1, DT)
    fresh, _, _ = controller(3.0)
    expected, fresh_info = fresh.step(q1, DT)
    assert info.top_level_correction.errors[0] == pytest.approx(
        fresh_info.top_level_correction.errors[0], rel=1e-9
    )
    np.testing.assert_allclose(q2, expected, rtol=0, atol=1e-12)
