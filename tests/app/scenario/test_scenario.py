"""Scenarios: the skate file says what the skate is; the skate, crouch and reach run in
every mode; the skate meets its goals. (Bad files: test_loader.py.)"""

import threading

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


@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_a_runs_prescribed_values_are_those_asked_for_step_by_step(mode, monkeypatch):
    """A run computes the motions and the travel's displacements over its time grid
    before its first step (and writes them into the constraint's own array): each
    step's values, as the controller reads them, are still those prescribed_values
    gives from the configuration the step starts at, bit for bit, wraps included."""
    skate = cq.load_scenario("skate", overrides={"travel.wrap.at": -2.95})  # wraps at 0.1 s
    reads: list[list[np.ndarray]] = []
    values, step = cq.Prescribed.values, cq.Controller.step

    def read(self):
        reads[-1].append(values.fget(self).copy())  # what the step reads, as it reads it
        return values.fget(self)

    def stepped(self, *args, **kwargs):
        reads.append([])
        return step(self, *args, **kwargs)

    monkeypatch.setattr(cq.Prescribed, "values", property(read))
    monkeypatch.setattr(cq.Controller, "step", stepped)
    rollout = skate.run(duration=0.5, mode=mode, clearance=False)
    monkeypatch.undo()
    assert len(reads) == rollout.steps == 50
    assert all(len(r) >= 1 and all(x.tobytes() == r[0].tobytes() for x in r) for r in reads)
    seen = [r[0] for r in reads]
    q, wraps = skate.q_start, 0
    horiz = skate.prescribed_joints.index("world_horiz")
    for k in range(rollout.steps):
        expected = skate.prescribed_values((k + 1) * skate.dt, q)
        assert seen[k].tobytes() == expected.tobytes(), k
        wraps += expected[horiz] == -3.0
        q = rollout.q[k]
    assert wraps >= 4  # the travel jumped back several times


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


# ---- one scenario, several runs at once ------------------------------------------


def _same_record(a, b):
    """Two runs recorded the same, bit for bit (all but the controller's timings)."""
    for name in ("t", "q", "qdot", "coupling_error", "limit_excess", "infeasible"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for table in ("task_error", "task_residual", "out_of_reach", "condition", "clearance"):
        assert list(getattr(a, table)) == list(getattr(b, table)), table
        for key, values in getattr(a, table).items():
            np.testing.assert_array_equal(values, getattr(b, table)[key], err_msg=key)


def test_runs_of_one_scenario_in_two_threads_are_those_of_a_lone_run():
    skate = cq.load_scenario("skate")
    alone = {mode: skate.run(duration=1.0, mode=mode) for mode in ("hqp", "dls")}
    results: dict = {}
    start = threading.Barrier(2)

    def run(mode):
        start.wait()  # both at once
        results[mode] = skate.run(duration=1.0, mode=mode)

    threads = [threading.Thread(target=run, args=(mode,)) for mode in ("hqp", "dls")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for mode in ("hqp", "dls"):
        _same_record(results[mode], alone[mode])


def test_two_threads_running_the_same_mode_at_once_agree_with_a_lone_run():
    skate = cq.load_scenario("skate")
    alone = skate.run(duration=1.0, clearance=False)
    start = threading.Barrier(2)
    results = []

    def run():
        start.wait()
        results.append(skate.run(duration=1.0, clearance=False))

    threads = [threading.Thread(target=run) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for result in results:
        _same_record(result, alone)


def test_a_run_leaves_the_scenarios_own_tasks_to_a_controller_stepped_by_hand():
    """build_controller keeps the scenario's task objects, whose targets set_targets sets;
    a run meanwhile works on copies and changes neither."""
    skate = cq.load_scenario("skate")
    controller, prescribed = skate.build_controller()
    toe = skate.task("front_right_toe")
    assert any(task is toe for task in controller.tasks)
    skate.set_targets(0.0, 0.01)
    target = toe.target_position.copy()
    skate.run(duration=0.2, clearance=False)
    np.testing.assert_array_equal(toe.target_position, target)
    prescribed.set_values(skate.prescribed_values(0.01, skate.q_start))
    q, _ = controller.step(skate.q_start, skate.dt)
    alone = skate.run(duration=0.01, clearance=False)
    np.testing.assert_array_equal(q, alone.q[0])


def test_a_copy_has_tasks_of_its_own_and_the_rest_shared():
    skate = cq.load_scenario("skate")
    skate.task("front_right_toe").gain = 5.0
    copy = skate.copy()
    assert copy.task("front_right_toe") is not skate.task("front_right_toe")
    assert copy.task("front_right_toe").gain == 5.0  # copied as it is now
    assert copy.robot is skate.robot and copy.motions is skate.motions
    copy.task("front_right_toe").gain = 7.0
    assert skate.task("front_right_toe").gain == 5.0


# ---- sizes ---------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [1e9, 1e300, 2e6])
def test_a_run_that_cannot_fit_is_refused_before_it_starts(skate, duration):
    with pytest.raises(cq.ScenarioError) as info:
        skate.run(duration=duration)
    message = str(info.value)
    assert "GiB of memory (this machine has" in message
    if duration / skate.dt > cq.app.scenario.scenario.MAX_STEPS:
        assert "more than the 100,000,000 a run may have" in message


def test_the_memory_a_run_needs_is_compared_with_the_machines(skate, monkeypatch):
    import chester_qp.app.scenario.scenario as module

    monkeypatch.setattr(module, "physical_memory", lambda: 2**17)  # a 128 KiB machine
    expected = r"\(200 steps\) cannot fit: .* need 290 KiB .*has 128 KiB"
    with pytest.raises(cq.ScenarioError, match=expected):
        skate.run(duration=2.0)
    assert skate.steps(0.5) == 50  # 50 steps fit


def test_the_estimate_is_what_a_run_records(skate):
    from chester_qp.app.scenario.recorder import bytes_per_step

    rollout = skate.run(duration=1.0)
    recorded = sum(
        values.nbytes
        for values in (
            rollout.t, rollout.q, rollout.qdot, rollout.step_time, rollout.coupling_error,
            rollout.limit_excess, rollout.infeasible, rollout.clearance_steps,
            *rollout.task_error.values(), *rollout.task_residual.values(),
            *rollout.out_of_reach.values(), *rollout.condition.values(),
            *rollout.clearance.values(),
        )
    )  # fmt: skip
    recorded += rollout.clearance_steps.size * rollout.q.shape[1] * 8  # q at those steps
    # and the collision shapes' poses there (12 numbers a shape), kept as rows are posed
    recorded += rollout.clearance_steps.size * skate.robot.mj_model.ngeom * 12 * 8
    assert bytes_per_step(skate) * rollout.steps == pytest.approx(recorded)


@pytest.mark.parametrize("duration", [True, "1.0", -1.0, float("nan"), float("inf")])
def test_a_duration_must_be_a_finite_number_of_seconds(skate, duration):
    with pytest.raises(cq.ScenarioError, match="duration must be a"):
        skate.run(duration=duration)


def test_asking_for_a_task_it_does_not_have_names_the_ones_it_has(skate):
    with pytest.raises(cq.UnknownNameError, match=r"unknown skate task 'toe'; valid choices: "):
        skate.task("toe")
    with pytest.raises(cq.UnknownNameError, match=r"unknown skate point task 'toe'; .*rear_"):
        skate.goal("toe", 0.0)
    with pytest.raises(cq.InvalidInputError, match="'elbow_down' is a posture task"):
        skate.goal("elbow_down", 0.0)
