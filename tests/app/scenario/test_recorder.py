"""The recorder's batches give the numbers a step-by-step record gives, bit for bit."""

import mink
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.scenario import recorder, row_poses


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_batches_of_any_size_record_the_same_run(skate, mode, monkeypatch):
    whole = skate.run(duration=1.0, mode=mode, clearance=False)
    monkeypatch.setattr(recorder, "BATCH", 7)  # 100 steps: 14 batches and a part
    batched = skate.run(duration=1.0, mode=mode, clearance=False)
    for table in ("task_error", "condition"):
        for name, values in getattr(whole, table).items():
            np.testing.assert_array_equal(getattr(batched, table)[name], values, err_msg=name)
    for name in ("q", "qdot", "limit_excess", "coupling_error"):
        np.testing.assert_array_equal(getattr(batched, name), getattr(whole, name))


# hqp: a step's poses come from the controller's next kinematics; dls evaluates after
# moving the prescribed joints, so the recorder runs the kinematics itself.
@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_batched_errors_and_rates_are_those_of_each_step_measured_alone(skate, mode):
    rollout = skate.run(duration=0.6, mode=mode, clearance=False)
    configuration = mink.Configuration(skate.robot.mj_model)
    robot = skate.robot
    q_previous = skate.q_start
    for i, t in enumerate(rollout.t):
        configuration.update(rollout.q[i])
        for spec in skate.task_specs:
            alone = float(np.linalg.norm(spec.error(configuration, t)))
            assert rollout.task_error[spec.name][i] == alone, (spec.name, i)  # exactly
        np.testing.assert_array_equal(rollout.qdot[i], (rollout.q[i] - q_previous) / skate.dt)
        excess = max(np.max(robot.lower - rollout.q[i]), np.max(rollout.q[i] - robot.upper), 0.0)
        assert rollout.limit_excess[i] == excess
        q_previous = rollout.q[i]


def test_condition_numbers_are_those_each_step_reports(skate):
    scenario = skate.copy()
    controller, prescribed = scenario.build_controller(mode="dls")
    rollout = skate.run(duration=0.3, mode="dls", clearance=False)
    q = skate.q_start.copy()
    for k in range(rollout.steps):
        prescribed.set_values(scenario.prescribed_values((k + 1) * skate.dt, q))
        scenario.set_targets(k * skate.dt, (k + 1) * skate.dt)
        q, info = controller.step(q, skate.dt)
        for name, value in info.condition.items():
            assert rollout.condition[name][k] == value, (name, k)


@pytest.mark.parametrize(("mode", "own"), [("hqp", 1), ("dls", 30)])
def test_the_recorder_runs_the_kinematics_only_where_the_controller_has_not(
    skate, mode, own, monkeypatch
):
    from chester_qp.app.scenario import scenario as scenario_module

    made, calls = [], []

    class Watched(recorder.Recorder):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)

    kinematics = recorder.mujoco.mj_kinematics

    def counted(model, data):
        calls.append(data)
        kinematics(model, data)

    monkeypatch.setattr(scenario_module, "Recorder", Watched)
    monkeypatch.setattr(recorder.mujoco, "mj_kinematics", counted)
    # The rows posed one by one through the bindings, to be counted (the compiled
    # loop poses the same rows: test_row_poses.py).
    monkeypatch.setattr(row_poses, "kinematics_function", lambda: None)
    rollout = skate.run(duration=0.3, mode=mode, clearance=False)
    (made,) = made
    # hqp: only the last step's (no step follows it); dls: every step's, as its
    # controller evaluates after moving the prescribed joints.
    assert rollout.steps == 30
    assert sum(1 for data in calls if data is made.data) == own
    assert made.waiting == -1  # every row's poses were taken


def _stepped(scenario, mode, steps):
    """Every step of ``scenario`` stepped by hand, as a run steps it: ``(q_next, info)``."""
    own = scenario.copy()
    controller, prescribed = own.build_controller(mode=mode)
    q = scenario.q_start.copy()
    for k in range(steps):
        if prescribed is not None:
            prescribed.set_values(own.prescribed_values((k + 1) * scenario.dt, q))
        own.set_targets(k * scenario.dt, (k + 1) * scenario.dt)
        q, info = controller.step(q, scenario.dt)
        yield q, info


# The rollout derives the tasks' residuals, reach and condition numbers from every
# step's rows after the run; each step's StepInfo gives them one by one: the same
# numbers, bit for bit. The reach scenario's goals are out of reach part of the time.
@pytest.mark.parametrize(
    ("name", "mode"),
    [("skate", "hqp"), ("skate", "weighted"), ("skate", "dls"), ("reach", "hqp")],
)
def test_residuals_reach_and_condition_are_those_each_step_reports(name, mode):
    scenario = cq.load_scenario(name)
    rollout = scenario.run(duration=0.5, mode=mode, clearance=False)
    reached = 0
    for k, (q, info) in enumerate(_stepped(scenario, mode, rollout.steps)):
        assert info.rows is not None  # the run took the fast path
        np.testing.assert_array_equal(rollout.q[k], q)
        for task in scenario.task_names:
            assert rollout.task_residual[task][k] == info.task_residuals.get(task, 0.0), (task, k)
            assert rollout.out_of_reach[task][k] == (task in info.out_of_reach), (task, k)
            reached += task in info.out_of_reach
        for task in rollout.condition:
            assert rollout.condition[task][k] == info.condition.get(task, np.nan), (task, k)
    if name == "reach":
        assert reached > 0, "the reach scenario's goals go out of reach"


def test_a_step_without_rows_is_recorded_from_its_details(skate, monkeypatch):
    """A step whose StepInfo has no rows (a held step, another stepper) is recorded from
    the figures it reports, and the steps around it from their rows."""
    from chester_qp.control.records import StepInfo

    rows = StepInfo.rows
    every_third = iter(range(10**6))
    monkeypatch.setattr(
        StepInfo,
        "rows",
        property(lambda info: None if next(every_third) % 3 == 0 else rows.fget(info)),
    )
    mixed = skate.run(duration=0.3, mode="hqp", clearance=False)
    monkeypatch.setattr(StepInfo, "rows", rows)
    fast = skate.run(duration=0.3, mode="hqp", clearance=False)
    for table in ("task_residual", "out_of_reach", "condition"):
        for task, values in getattr(fast, table).items():
            np.testing.assert_array_equal(getattr(mixed, table)[task], values, err_msg=task)


def test_a_new_cost_gives_the_steps_rows_a_new_layout():
    """A toe given a new cost (a row of cost 0 is no longer controlled) is laid out
    anew in the next step's rows, and its condition number follows the new rows."""
    scenario = cq.load_scenario("skate")
    own = scenario.copy()
    controller, prescribed = own.build_controller(mode="hqp")
    q, dt = scenario.q_start.copy(), scenario.dt

    def step(k, q):
        prescribed.set_values(own.prescribed_values((k + 1) * dt, q))
        own.set_targets(k * dt, (k + 1) * dt)
        return controller.step(q, dt)

    q, first = step(0, q)
    q, same = step(1, q)
    assert same.rows.layout is first.rows.layout  # nothing changed: the one layout
    toe = own.task("front_right_toe")
    toe.cost = [1.0, 0.0, 1.0]
    q, after = step(2, q)
    assert after.rows.layout is not first.rows.layout
    k = after.rows.layout.condition_names.index("front_right_toe")
    kept = np.arange(after.rows.J.shape[0])[after.rows.layout.condition_rows[k]]
    assert kept.size == 2  # the row of cost 0 is left out
    # The figure the layout gives is the step's own.
    figures = after.rows.layout.condition(after.rows.J[None])
    assert figures[0, k] == after.condition["front_right_toe"]


@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_a_runs_clearance_is_that_of_its_configurations_measured_after(skate, mode, monkeypatch):
    """The record keeps the shapes' poses of the rows the clearance measures as it
    poses them (hqp: from the controller's next kinematics; dls: its own), so that the
    clearance poses none of them again: the same distances as measuring the run's
    configurations afresh."""
    checker = skate.clearance_checker
    over = type(checker).over
    kept = []

    def watched(self, qs, data=None, posed=None):
        kept.append(posed[2].copy())
        return over(self, qs, data, posed)

    monkeypatch.setattr(type(checker), "over", watched)
    rollout = skate.run(duration=0.5, mode=mode)
    monkeypatch.undo()
    (done,) = kept
    assert done.all()
    assert rollout.clearance_steps.tolist() == list(range(0, 50, 5))
    afresh = checker.over(rollout.q[rollout.clearance_steps])
    assert set(afresh) == set(rollout.clearance)
    for key, values in afresh.items():
        np.testing.assert_array_equal(rollout.clearance[key], values, err_msg=key)


def test_a_threads_next_run_poses_on_its_previous_runs_data_and_records_the_same(
    skate, monkeypatch
):
    import threading

    from chester_qp.app.scenario import scenario as scenario_module

    made = []

    class Watched(recorder.Recorder):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)

    monkeypatch.setattr(scenario_module, "Recorder", Watched)
    first = skate.run(duration=0.3, mode="dls")
    second = skate.run(duration=0.3, mode="dls")
    elsewhere = []
    thread = threading.Thread(target=lambda: elsewhere.append(skate.run(duration=0.3, mode="dls")))
    thread.start()
    thread.join()
    assert made[1].data is made[0].data  # given back at the end of the first run
    assert made[2].data is not made[1].data  # another thread's run has its own
    for other in (second, elsewhere[0]):
        for name, values in first.task_error.items():
            np.testing.assert_array_equal(other.task_error[name], values, err_msg=name)
        for key, values in first.clearance.items():
            np.testing.assert_array_equal(other.clearance[key], values, err_msg=key)
