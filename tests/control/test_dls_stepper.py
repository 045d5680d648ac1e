"""The report's controller ("dls" mode) against an independent re-derivation of
CHESTER.md §3 written out here: its own Jacobians (finite differences of
Robot.frame_position), its own step order, and the skate scenario of CHESTER.md §2."""

import math

import mink
import numpy as np
import pytest
from conftest import BOARD_COUPLING, LOCKED_SHOULDERS, WORLD_BASE, bent_configuration, set_joints

import chester_qp as cq
from chester_qp.constraints import Coupling, JointLimits, JointLock, Prescribed
from chester_qp.control.controller import Controller
from chester_qp.tasks import PointTask, PostureTask

# -- the scenario of CHESTER.md §2, in one place ------------------------------------------

DT = 0.01  # s (100 Hz)
STEPS = 200
LAMBDA = 20.0  # primary gain λ, 1/s
LAMBDA_S = 10.0  # secondary (elbow-down) gain λs, 1/s
GAMMA = 0.1  # damping γ of the pseudoinverse
ELBOW = -math.pi / 2  # every foot joint's secondary target
OMEGA = 3.0  # rad/s, the right toes' ellipse
SPEED = 0.5  # m/s along d
BOARD_OFFSET = 0.02  # board thickness 0.016 + 0.004
REFERENCE = "world_yaw_d"
START = {"world_horiz": -3.0, "world_vert": 0.4}  # every other joint 0
LEGS = {  # toe frame: (leg, rows kept, columns zeroed besides the base's)
    "front_left_toe_link": ("front_left", (0, 2), ("shoulder",)),
    "rear_left_toe_link": ("rear_left", (0, 2), ("shoulder",)),
    "front_right_toe_link": ("front_right", (0, 1, 2), ()),
    "rear_right_toe_link": ("rear_right", (0, 1, 2), ()),
}
DEG = math.pi / 180

# The comparison's tolerance (rad): the two sides differ in their Jacobians only
# (analytic vs central differences, error ~h² ≈ 1e-12 and round-off ~eps/h ≈ 1e-10),
# which the damped, stable feedback keeps from growing over the run.
MATCH_TOL = 1e-6
FD_STEP = 1e-6


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_y_dot(a, a_dot):
    c, s = math.cos(a), math.sin(a)
    return a_dot * np.array([[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def alpha(t):
    """base_roll(t) (about y) and its derivative."""
    return 15 * DEG * math.sin(t), 15 * DEG * math.cos(t)


def prescribed_angles(t):
    """world_yaw, base_vert, base_roll, base_pitch at t."""
    return (
        10 * DEG * math.sin(t),
        -0.1 * math.sin(0.4 * t) ** 2,
        alpha(t)[0],
        15 * DEG * math.sin(0.5 * t),
    )


class World:
    """The prescribed joints: the angles as functions of t, the translation integrated
    step by step along d = Rz(yaw) Ry(roll) [1, 0, 0] at SPEED, wrapping at x = 3."""

    def __init__(self):
        self.position = np.array([START["world_horiz"], START["world_vert"], 0.0])

    def advance(self, t):
        yaw, base_vert, roll, pitch = prescribed_angles(t)
        d = rot_z(yaw) @ rot_y(roll) @ np.array([1.0, 0.0, 0.0])
        self.position = self.position + SPEED * DT * d
        if self.position[0] >= 3.0:
            self.position[0] = -3.0
        horiz, vert, y = self.position
        return dict(zip(WORLD_BASE, [horiz, vert, y, yaw, base_vert, roll, pitch], strict=True))


def p0(robot):
    return {frame: robot.frame_position(np.zeros(robot.nq), frame, REFERENCE) for frame in LEGS}


def goals(robot, t):
    """Toe goals p_d(t) and their exact derivatives v_d(t), relative to world_yaw_d."""
    P = p0(robot)
    a, a_dot = alpha(t)
    R, R_dot = rot_y(a), rot_y_dot(a, a_dot)
    ellipse = np.array(
        [-0.06 * math.sin(OMEGA * t), 0.0, 0.04 - 0.04 * math.cos(OMEGA * t) - BOARD_OFFSET]
    )
    ellipse_dot = np.array(
        [-0.06 * OMEGA * math.cos(OMEGA * t), 0.0, 0.04 * OMEGA * math.sin(OMEGA * t)]
    )
    fl, rl = "front_left_toe_link", "rear_left_toe_link"
    fr, rr = "front_right_toe_link", "rear_right_toe_link"
    p = {fl: P[fl], rl: P[fl] + R @ (P[rl] - P[fl])}
    v = {fl: np.zeros(3), rl: R_dot @ (P[rl] - P[fl])}
    p[fr] = P[fr] + R @ ellipse
    v[fr] = R_dot @ ellipse + R @ ellipse_dot
    p[rr] = p[fr] + R @ (P[rr] - P[fr])
    v[rr] = v[fr] + R_dot @ (P[rr] - P[fr])
    return p, v


# -- the report's controller, re-derived -------------------------------------------------


def chain(robot, leg):
    names = ["base_vert", "base_roll", "base_pitch", f"{leg}_shoulder", f"{leg}_leg", f"{leg}_foot"]
    return [robot.joint_index(j) for j in names]


def fd_jacobian(robot, q, frame, columns):
    """∂p/∂q on the given joints by central differences of Robot.frame_position."""
    jac = np.zeros((3, len(columns)))
    for c, i in enumerate(columns):
        dq = np.zeros(robot.nq)
        dq[i] = FD_STEP
        plus = robot.frame_position(q + dq, frame, REFERENCE)
        minus = robot.frame_position(q - dq, frame, REFERENCE)
        jac[:, c] = (plus - minus) / (2 * FD_STEP)
    return jac


def reference_step(robot, q, k, world):
    """One step k of CHESTER.md §3, from the configuration of step k − 1."""
    t, t_prev = k * DT, (k - 1) * DT
    q = q.copy()
    for joint, value in world.advance(t).items():  # 1. prescribed joints at t_k
        q[robot.joint_index(joint)] = value
    p_prev, _ = goals(robot, t_prev)
    _, v_now = goals(robot, t)
    change = {}
    for frame, (leg, rows, zeroed) in LEGS.items():
        columns = chain(robot, leg)
        p = robot.frame_position(q, frame, REFERENCE)  # 2. at this q
        J = fd_jacobian(robot, q, frame, columns)
        J[:, :3] = 0.0  # 3. no base columns; no shoulder for the left toes
        for part in zeroed:
            J[:, columns.index(robot.joint_index(f"{leg}_{part}"))] = 0.0
        rows = list(rows)
        J = J[rows]
        J_pinv = J.T @ np.linalg.inv(J @ J.T + GAMMA**2 * np.eye(len(rows)))
        beta = q[robot.joint_index(f"{leg}_foot")]
        qdot_s = np.array([0, 0, 0, 0, 0, LAMBDA_S * (ELBOW - beta)])
        wanted = v_now[frame][rows] + LAMBDA * (p_prev[frame][rows] - p[rows])
        qdot = J_pinv @ wanted + (np.eye(6) - J_pinv @ J) @ qdot_s
        change[leg] = (columns[3:], DT * qdot[3:])
    for columns, dq in change.values():  # 4. the leg joints
        q[columns] += dq
    board = robot.joint_index("attach-board")  # 5. the board parallel to the body
    q[board] = -(q[robot.joint_index("front_left_leg")] + q[robot.joint_index("front_left_foot")])
    return q


def skate_start(robot):
    return set_joints(robot, np.zeros(robot.nq), START)


def dls_controller(robot, **extra):
    toes = []
    for frame, (_, rows, _) in LEGS.items():
        axes = "".join("xyz"[r] for r in rows)
        toes.append(PointTask(frame, relative_to=REFERENCE, axes=axes, gain=LAMBDA))
    elbow = PostureTask({f"{leg}_foot": ELBOW for leg in cq.Chester.LEGS}, gain=LAMBDA_S)
    prescribed = Prescribed(WORLD_BASE)
    constraints = [JointLock(LOCKED_SHOULDERS), prescribed, Coupling(BOARD_COUPLING)]
    controller = Controller(
        robot, [toes, [elbow]], constraints, mode="dls", dls_damping=GAMMA, **extra
    )
    return controller, toes, prescribed


# -- tests -------------------------------------------------------------------------------


def test_goal_velocities_are_the_derivatives_of_the_goals(robot):
    """The scenario written here is consistent: v_d = dp_d/dt (central differences, error
    ~h² · |p'''| ≈ 1e-10 with h = 1e-5)."""
    h = 1e-5
    for t in (0.0, 0.37, 1.0, 1.99):
        _, v = goals(robot, t)
        plus, _ = goals(robot, t + h)
        minus, _ = goals(robot, t - h)
        for frame in LEGS:
            np.testing.assert_allclose(
                v[frame], (plus[frame] - minus[frame]) / (2 * h), atol=1e-8, rtol=0
            )


def test_goals_at_the_start(robot):
    """p_d(0): the left toes where they are at q = 0; the right toes 0.02 below."""
    P = p0(robot)
    p, _ = goals(robot, 0.0)
    for frame in ("front_left_toe_link", "rear_left_toe_link"):
        np.testing.assert_allclose(p[frame], P[frame], atol=1e-15, rtol=0)
    for frame in ("front_right_toe_link", "rear_right_toe_link"):
        np.testing.assert_allclose(p[frame], P[frame] - [0, 0, 0.02], atol=1e-15, rtol=0)


def test_dls_mode_equals_the_report_over_200_skate_steps(robot):
    controller, toes, prescribed = dls_controller(robot)
    q_ours = q_ref = skate_start(robot)
    world_ours, world_ref = World(), World()
    worst = 0.0
    for k in range(1, STEPS + 1):
        t = k * DT
        q_ref = reference_step(robot, q_ref, k, world_ref)
        p_prev, _ = goals(robot, t - DT)
        _, v_now = goals(robot, t)
        prescribed.set_values(world_ours.advance(t))
        for task in toes:
            task.set_target(p_prev[task.frame], v_now[task.frame])
        q_ours, info = controller.step(q_ours, DT)
        worst = max(worst, float(np.max(np.abs(q_ours - q_ref))))
        assert info.mode == "dls"
    assert worst <= MATCH_TOL
    # The run is not trivial: the legs moved and the board followed them.
    legs = [robot.joint_index(f"{leg}_{p}") for leg in cq.Chester.LEGS for p in ("leg", "foot")]
    assert np.max(np.abs(q_ours[legs])) > 0.1
    board = [robot.joint_index(j) for j in BOARD_COUPLING]
    assert abs(q_ours[board].sum()) <= 1e-12
    for joint in LOCKED_SHOULDERS:
        assert q_ours[robot.joint_index(joint)] == 0.0


def test_dls_record(robot):
    controller, toes, prescribed = dls_controller(robot)
    q = bent_configuration(robot)
    prescribed.set_values(q[[robot.joint_index(j) for j in WORLD_BASE]])
    for task in toes:
        task.set_target(robot.frame_position(q, task.frame, REFERENCE) + [0.01, 0.0, 0.01])
    _, info = controller.step(q, DT)
    assert info.mode == "dls" and info.solver == "dls"
    # One residual per level: the toes, and the posture in their null spaces.
    assert len(info.level_residuals) == len(controller.levels) == 2
    assert np.all(np.isfinite(info.level_residuals))
    assert {"kinematics", "assembly", "solve", "total"} <= set(info.timings)
    assert sorted(info.condition) == sorted(t.name for t in toes)
    assert all(1.0 <= c < math.inf for c in info.condition.values())
    assert set(info.task_residuals) >= {t.name for t in toes}


def test_dls_ignores_joint_limits_as_the_report_did(robot):
    """A goal that drives the shoulder past its limit: dls follows, hqp stops at it."""
    q = set_joints(robot, bent_configuration(robot), {"front_right_shoulder": 0.545})
    toe = PointTask("front_right_toe_link", relative_to=REFERENCE, gain=LAMBDA)
    toe.set_target(robot.frame_position(q, toe.frame, REFERENCE) + [0.0, 0.2, 0.0])
    lock = JointLock([j for j in robot.joint_names if not j.startswith("front_right")])
    shoulder = robot.joint_index("front_right_shoulder")
    steps = {}
    for mode in ("dls", "hqp"):
        controller = Controller(robot, [[toe]], [JointLimits(), lock], mode=mode)
        steps[mode] = controller.step(q, DT)[0][shoulder]
    assert steps["dls"] > robot.upper[shoulder]
    assert steps["hqp"] <= robot.upper[shoulder] + 1e-9


@pytest.mark.parametrize("gamma", [0.0, 1e-3])
def test_small_damping_tends_to_the_pseudoinverse(robot, gamma):
    """γ → 0 at a bent configuration: the step of every toe is J⁺ (v + λ e), here with
    toes of 2 and 3 rows side by side (no posture, so no null-space term)."""
    q = bent_configuration(robot)
    toes = {
        "front_left_toe_link": PointTask("front_left_toe_link", REFERENCE, "xz", LAMBDA),
        "front_right_toe_link": PointTask("front_right_toe_link", REFERENCE, "xyz", LAMBDA),
    }
    for task in toes.values():
        task.set_target(robot.frame_position(q, task.frame, REFERENCE) + [0.01, -0.01, 0.02])
    lock = JointLock([*WORLD_BASE, *LOCKED_SHOULDERS])
    controller = Controller(robot, [list(toes.values())], [lock], mode="dls", dls_damping=gamma)
    q_next, _ = controller.step(q, DT)
    configuration = mink.Configuration(robot.mj_model, q)
    for frame, task in toes.items():
        leg = LEGS[frame][0]
        columns = [robot.joint_index(f"{leg}_{p}") for p in ("shoulder", "leg", "foot")]
        columns = [c for c in columns if robot.joint_names[c] not in LOCKED_SHOULDERS]
        jac = task.compute_jacobian(configuration)[:, columns]
        wanted = -task.gain * task.compute_error(configuration)
        expected = DT * np.linalg.pinv(jac) @ wanted
        # γ² / σ² relative bias: σ ≈ 0.1 here, so ~1e-4 at γ = 1e-3; exact at γ = 0.
        np.testing.assert_allclose(
            q_next[columns] - q[columns], expected, atol=1e-12 + 1e-4 * (gamma > 0), rtol=0
        )


def test_dls_refuses_stacks_it_cannot_run(robot):
    posture = PostureTask({"front_right_foot": ELBOW})
    toe = PointTask("front_right_toe_link", relative_to=REFERENCE)
    toe.set_target([0.1, -0.1, -0.2])
    with pytest.raises(cq.TaskDefinitionError, match="point tasks in level 0"):
        Controller(robot, [[posture]], mode="dls")
    other = PointTask("rear_right_toe_link", relative_to=REFERENCE)
    other.set_target([0.1, -0.1, -0.2])
    # Without the base prescribed, base_vert moves both toes.
    with pytest.raises(cq.TaskDefinitionError, match=r"'base_vert'.*both"):
        Controller(robot, [[toe, other]], mode="dls")


def test_no_damping_at_a_singular_jacobian_steps_by_the_pseudoinverse(robot):
    """γ = 0 and a toe row that no free joint moves (the left shoulder locked at 0: the
    leg and the foot turn about y, and the toe's y does not change): JJᵀ is singular,
    and the step is the pseudoinverse's limit, J⁺ (v + λ e), finite."""
    q = bent_configuration(robot)
    toe = PointTask("front_left_toe_link", REFERENCE, "xyz", LAMBDA)
    toe.set_target(robot.frame_position(q, toe.frame, REFERENCE) + [0.01, 0.0, 0.02])
    lock = JointLock([j for j in robot.joint_names if not j.startswith("front_left")])
    shoulder = JointLock(["front_left_shoulder"])
    controller = Controller(robot, [[toe]], [lock, shoulder], mode="dls", dls_damping=0.0)
    columns = [robot.joint_index(f"front_left_{p}") for p in ("leg", "foot")]
    configuration = mink.Configuration(robot.mj_model, q)
    jac = toe.compute_jacobian(configuration)[:, columns]
    assert np.all(jac[1] == 0.0)  # the case this test is about
    q_next, info = controller.step(q, DT)
    expected = DT * np.linalg.pinv(jac) @ (-toe.gain * toe.compute_error(configuration))
    np.testing.assert_allclose(q_next[columns] - q[columns], expected, atol=1e-12, rtol=0)
    assert np.all(np.isfinite(info.level_residuals))
