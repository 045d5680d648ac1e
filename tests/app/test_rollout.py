"""Rollout: its log survives a save and load, and its summary counts what it says."""

import json

import numpy as np
import pytest

import chester_qp as cq


@pytest.fixture(scope="module")
def rollout():
    return cq.load_scenario("skate").run(duration=1.0)


def test_save_and_load_keep_everything(rollout, tmp_path):
    path = rollout.save(tmp_path / "log.npz")
    again = cq.Rollout.load(path)
    assert again.scenario == "skate" and again.mode == "hqp" and again.dt == rollout.dt
    np.testing.assert_array_equal(again.q, rollout.q)
    np.testing.assert_array_equal(again.t, rollout.t)
    for name in rollout.task_error:
        np.testing.assert_array_equal(again.task_error[name], rollout.task_error[name])
        np.testing.assert_array_equal(again.out_of_reach[name], rollout.out_of_reach[name])
    for name in rollout.condition:
        np.testing.assert_array_equal(again.condition[name], rollout.condition[name])
    assert again.summary() == rollout.summary()


def test_logs_written_before_summary_settings_was_named_so_load(rollout, tmp_path):
    path = rollout.save(tmp_path / "log.npz")
    data = dict(np.load(path))
    meta = json.loads(str(data["meta"]))
    meta["report"] = meta.pop("summary_settings")
    data["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **data)
    assert cq.Rollout.load(tmp_path / "old.npz").summary_settings == rollout.summary_settings


def test_loading_something_else_is_a_clear_error(tmp_path):
    path = tmp_path / "not_a_log.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(cq.ChesterError, match="not a chester_qp log"):
        cq.Rollout.load(path)


def test_summary_figures_follow_the_arrays(rollout):
    summary = rollout.summary()
    name = "front_right_toe"
    error = rollout.task_error[name]
    assert summary["toes"][name]["rms_mm"] == pytest.approx(1e3 * np.sqrt(np.mean(error**2)))
    assert summary["toes"][name]["max_mm"] == pytest.approx(1e3 * error.max())
    assert summary["steps"] == 100
    assert summary["timing"]["real_time_factor"] == pytest.approx(
        0.01 / np.median(rollout.step_time)
    )
    # Windows beyond the run are left out.
    assert set(summary["tracking"]["left"]["rms_mm"]) == {"all", "0-10s"}


def test_qdot_is_the_rate_over_each_step(rollout):
    np.testing.assert_allclose(rollout.qdot[1:], np.diff(rollout.q, axis=0) / 0.01, atol=1e-9)


@pytest.mark.parametrize(
    "arrays",
    [
        {"meta": np.array('{"scenario": "skate"}')},  # metadata incomplete
        {"meta": np.array("[1, 2]")},  # metadata not a table
        {"meta": np.array("not json")},
    ],
)
def test_odd_logs_are_clear_errors(tmp_path, arrays):
    path = tmp_path / "odd.npz"
    np.savez(path, **arrays)
    with pytest.raises(cq.InvalidInputError, match="not a chester_qp log"):
        cq.Rollout.load(path)


def test_a_log_missing_an_array_names_it(rollout, tmp_path):
    path = rollout.save(tmp_path / "log.npz")
    data = dict(np.load(path))
    del data["q"]
    np.savez(tmp_path / "cut.npz", **data)
    with pytest.raises(cq.InvalidInputError, match=r"missing arrays \['q'\]"):
        cq.Rollout.load(tmp_path / "cut.npz")
