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


# ---- damaged logs ------------------------------------------------------------------


def _bytes(rollout, tmp_path):
    return rollout.save(tmp_path / "whole.npz").read_bytes()


def _rewrite(rollout, tmp_path, change):
    """The log with ``change(arrays)`` applied, saved as numpy would."""
    data = dict(np.load(rollout.save(tmp_path / "whole.npz")))
    change(data)
    np.savez(tmp_path / "changed.npz", **data)
    return tmp_path / "changed.npz"


DAMAGES = {
    "empty": lambda raw: b"",
    "truncated": lambda raw: raw[: len(raw) // 2],
    "truncated_end": lambda raw: raw[:-10],
    "header_only": lambda raw: raw[:30],
    "npy": None,  # a plain .npy array, made below
    "text": lambda raw: b"t,q\n0,1\n",
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_file_is_an_invalid_input_naming_it(rollout, tmp_path, damage):
    path = tmp_path / "log.npz"
    if damage == "npy":
        with open(path, "wb") as file:
            np.save(file, rollout.q)
    else:
        path.write_bytes(DAMAGES[damage](_bytes(rollout, tmp_path)))
    with pytest.raises(cq.InvalidInputError, match=r"log\.npz: not a chester_qp log \("):
        cq.Rollout.load(path)


def test_flipped_bits_anywhere_are_refused_or_change_nothing(rollout, tmp_path):
    raw = _bytes(rollout, tmp_path)
    rng = np.random.default_rng(5)
    positions = np.unique(np.r_[np.linspace(0, len(raw) - 1, 150).astype(int), len(raw) - 30])
    refused = 0
    for position in positions:
        damaged = bytearray(raw)
        damaged[position] ^= 1 << int(rng.integers(8))
        path = tmp_path / "flipped.npz"
        path.write_bytes(bytes(damaged))
        try:
            again = cq.Rollout.load(path)
        except cq.InvalidInputError as error:
            assert "flipped.npz" in str(error)
            refused += 1
            continue
        # A bit of the archive nothing reads (a time stamp, a comment): the log is whole.
        np.testing.assert_array_equal(again.q, rollout.q)
        assert again.summary_settings == rollout.summary_settings
        assert sorted(again.task_error) == sorted(rollout.task_error)
    assert refused > len(positions) // 2


def _drop_rows(key, rows=1):
    def change(data):
        data[key] = data[key][:-rows]

    return change


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (_drop_rows("q"), r"q has shape \(99, 20\), but the log has 100 steps"),
        (_drop_rows("qdot"), "qdot has shape"),
        (_drop_rows("t"), r"q has shape \(100, 20\), but the log has 99 steps"),
        (_drop_rows("task_error/front_right_toe"), "task_error/front_right_toe has shape"),
        (_drop_rows("out_of_reach/elbow_down"), "out_of_reach/elbow_down has shape"),
        (_drop_rows("condition/rear_left_toe"), "condition/rear_left_toe has shape"),
        (_drop_rows("clearance/legs"), r"clearance/legs has shape \(19,\)"),
        (_drop_rows("infeasible"), "infeasible has shape"),
        (lambda d: d.update(q=d["q"][:, :19]), r"\(100, 19\).*\(20 joints\)"),
        (lambda d: d.update(infeasible=d["infeasible"] * 1.0), "infeasible must be true/false"),
        (lambda d: d.update(t=d["t"][::-1].copy()), "not finite and increasing"),
        (lambda d: d.pop("task_residual/front_left_toe"), r"missing arrays \['task_residual/"),
        (lambda d: d.pop("meta"), "no metadata"),
        (lambda d: d.update(clearance_steps=d["clearance_steps"] + 1000), "clearance_steps must"),
    ],
)
def test_arrays_that_disagree_with_the_step_count_are_refused(rollout, tmp_path, change, expected):
    path = _rewrite(rollout, tmp_path, change)
    with pytest.raises(cq.InvalidInputError, match=expected):
        cq.Rollout.load(path)


def test_a_log_cut_short_after_its_steps_is_refused(rollout, tmp_path):
    """As an interrupted save left one: the step arrays, none of the tables."""
    path = _rewrite(
        rollout, tmp_path, lambda d: [d.pop(k) for k in list(d) if k != "meta" and "/" in k]
    )
    with pytest.raises(cq.InvalidInputError, match="missing arrays"):
        cq.Rollout.load(path)


def test_a_log_whose_scenario_name_is_a_path_is_refused(rollout, tmp_path):
    def change(data):
        meta = json.loads(str(data["meta"]))
        meta["scenario"] = "../../elsewhere"
        data["meta"] = np.array(json.dumps(meta))

    with pytest.raises(cq.InvalidInputError, match=r"'\.\./\.\./elsewhere' is not a plain name"):
        cq.Rollout.load(_rewrite(rollout, tmp_path, change))


def test_save_returns_the_file_it_wrote(rollout, tmp_path):
    path = rollout.save(tmp_path / "dir" / "log")
    assert path == tmp_path / "dir" / "log.npz"
    assert path.is_file()
    assert cq.Rollout.load(path).steps == rollout.steps
