"""Scenarios: the skate file says what the skate is; the skate, crouch and reach run in
every mode; the skate meets its goals. (Bad files: test_loader.py.)"""

import numpy as np
import pytest

import chester_qp as cq

H = 1e-6


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


def test_the_skate_file_is_the_skate(skate, robot):
    """Goals and prescribed joints equal the scenario's formulas, written here anew."""
    p0 = {
        leg: robot.frame_position(np.zeros(20), f"{leg}_toe_link", "world_yaw_d")
        for leg in cq.Chester.LEGS
    }
    for t in (0.0, 0.37, 2.5, 11.0):
        alpha = np.deg2rad(15) * np.sin(t)
        fr = p0["front_right"] + Ry(alpha) @ (
            np.array([-0.06 * np.sin(3 * t), 0, 0.04 - 0.04 * np.cos(3 * t)]) - [0, 0, 0.02]
        )
        expected = {
            "front_left_toe": p0["front_left"],
            "rear_left_toe": p0["front_left"] + Ry(alpha) @ (p0["rear_left"] - p0["front_left"]),
            "front_right_toe": fr,
            "rear_right_toe": fr + Ry(alpha) @ (p0["rear_right"] - p0["front_right"]),
        }
        for name, position in expected.items():
            np.testing.assert_allclose(skate.goal(name, t)[0], position, atol=1e-12)
        values = dict(zip(skate.prescribed_joints, skate.prescribed_values(t, skate.q_start)))
        assert values["world_yaw"] == pytest.approx(np.deg2rad(10) * np.sin(t), abs=1e-15)
        assert values["base_vert"] == pytest.approx(-0.1 * np.sin(0.4 * t) ** 2, abs=1e-15)
        assert values["base_roll"] == pytest.approx(alpha, abs=1e-15)
        assert values["base_pitch"] == pytest.approx(np.deg2rad(15) * np.sin(0.5 * t), abs=1e-15)
    assert skate.dt == 0.01
    assert skate.locked == ["front_left_shoulder", "rear_left_shoulder"]
    assert skate.q_start[robot.joint_index("world_horiz")] == -3.0
    assert skate.q_start[robot.joint_index("world_vert")] == 0.4


def test_goal_velocities_are_exact_derivatives(skate):
    for name in ("front_left_toe", "rear_left_toe", "front_right_toe", "rear_right_toe"):
        for t in np.linspace(0, 20, 41):
            numeric = (skate.goal(name, t + H)[0] - skate.goal(name, t - H)[0]) / (2 * H)
            np.testing.assert_allclose(skate.goal(name, t)[1], numeric, atol=1e-8)


def test_travel_moves_along_the_heading_and_wraps(skate, robot):
    q = skate.q_start.copy()
    t = 1.3
    values = dict(zip(skate.prescribed_joints, skate.prescribed_values(t, q)))
    yaw, pitch = values["world_yaw"], values["base_roll"]
    d = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    assert values["world_horiz"] == pytest.approx(-3.0 + 0.5 * 0.01 * d[0], abs=1e-15)
    assert values["world_y"] == pytest.approx(0.5 * 0.01 * d[1], abs=1e-15)
    assert values["world_vert"] == pytest.approx(0.4 + 0.5 * 0.01 * d[2], abs=1e-15)
    q[robot.joint_index("world_horiz")] = 2.9999
    values = dict(zip(skate.prescribed_joints, skate.prescribed_values(0.0, q)))
    assert values["world_horiz"] == -3.0


# ---- runs --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["crouch", "skate"])
@pytest.mark.parametrize("mode", ["hqp", "weighted", "dls"])
def test_scenarios_run_in_every_mode_with_finite_figures(name, mode):
    rollout = cq.load_scenario(name).run(duration=3.0, mode=mode, clearance=False)
    assert rollout.q.shape == (300, 20)
    assert np.all(np.isfinite(rollout.q))
    summary = rollout.summary()
    for group in summary["tracking"].values():
        assert np.isfinite(group["rms_mm"]["all"])
    assert np.isfinite(summary["timing"]["median_us"])
    assert summary["board"]["max_coupling_error"] <= 1e-9


@pytest.mark.parametrize("mode", ["hqp", "weighted", "dls"])
def test_reach_runs_ten_seconds_finite_in_every_mode(mode):
    rollout = cq.load_scenario("reach").run(mode=mode, clearance=False)
    assert rollout.t[-1] == pytest.approx(10.0)
    assert np.all(np.isfinite(rollout.q))
    if mode != "dls":
        assert rollout.summary()["joint_limits"]["steps_outside"] == 0
    # The legs straighten at 5 s: from then on every toe is reported out of reach.
    late = rollout.t > 6.0
    for name in rollout.condition:
        assert np.all(rollout.out_of_reach[name][late]), name


@pytest.fixture(scope="module")
def skate_runs(skate):
    return {mode: skate.run(duration=20.0, mode=mode, solver="daqp") for mode in ("hqp", "dls")}


# Goals of the 20 s skate (hqp, daqp, the report's gains). The best any controller can
# do (a converged least-squares solve at every step within the limits) is 9.9 mm RMS
# for the left toes (0.0 in the first 10 s) and 4.4 mm for the right ones.
LEFT_FIRST_10S_MM = 1.0
LEFT_20S_MM = 11.0
RIGHT_20S_MM = 6.0
HQP_OVER_DLS = 0.5


def test_skate_tracking_goals(skate_runs):
    tracking = skate_runs["hqp"].summary()["tracking"]
    assert tracking["left"]["rms_mm"]["0-10s"] <= LEFT_FIRST_10S_MM
    assert tracking["left"]["rms_mm"]["all"] <= LEFT_20S_MM
    assert tracking["right"]["rms_mm"]["all"] <= RIGHT_20S_MM


def test_skate_hqp_tracks_at_least_twice_as_well_as_the_report(skate_runs):
    hqp = skate_runs["hqp"].summary()["tracking"]
    dls = skate_runs["dls"].summary()["tracking"]
    for side in ("left", "right"):
        assert hqp[side]["rms_mm"]["all"] <= HQP_OVER_DLS * dls[side]["rms_mm"]["all"], side


def test_skate_hard_constraints_and_posture(skate_runs):
    summary = skate_runs["hqp"].summary()
    assert summary["joint_limits"]["steps_outside"] == 0
    assert summary["elbow_down"]["held"] and summary["elbow_down"]["flips"] == 0
    assert summary["board"]["max_coupling_error"] <= 1e-9
    # The report's controller leaves the joint limits on this run; the QP does not.
    assert skate_runs["dls"].summary()["joint_limits"]["steps_outside"] > 0


def test_skate_reports_when_toes_are_out_of_reach(skate_runs):
    rollout = skate_runs["hqp"]
    summary = rollout.summary()
    late = rollout.t > 15.0
    for name in ("front_left_toe", "rear_left_toe"):
        # The body rises and turns too far for the left toes in the last 5 s.
        assert np.count_nonzero(rollout.out_of_reach[name][late]) > 100
        assert summary["toes"][name]["out_of_reach_steps"] == np.count_nonzero(
            rollout.out_of_reach[name]
        )
    middle = (rollout.t > 2.0) & (rollout.t < 10.0)
    assert not np.any(rollout.out_of_reach["front_left_toe"][middle])


def test_skate_clearance_is_measured(skate_runs):
    clearance = skate_runs["hqp"].summary()["clearance"]
    assert 0.0 < clearance["legs"] < 0.1
    assert 0.0 < clearance["board"] < 0.1
