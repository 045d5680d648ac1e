"""The report's figures: which axes and lines they hold, what they plot, the files.

Runs are 0.5 s of the skate (50 steps) without clearance checks, to keep this fast.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.plots import (
    plot_clearance,
    plot_condition,
    plot_joints,
    plot_tracking,
    save_figures,
)
from chester_qp.app.summary import format_number

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs() -> dict[str, cq.Rollout]:
    scenario = cq.load_scenario("skate")
    return {mode: scenario.run(duration=0.5, mode=mode, clearance=False) for mode in ("hqp", "dls")}


def data_lines(ax) -> list:
    """The lines that plot recorded data (not grid or window markers)."""
    return [line for line in ax.lines if line.get_gid() == "data"]


def visible_axes(fig) -> list:
    return [ax for ax in fig.axes if ax.get_visible()]


def test_joints_one_panel_per_leg_and_base(runs):
    fig = plot_joints(runs["hqp"])
    axes = visible_axes(fig)
    titles = [ax.get_title() for ax in axes]
    assert titles == [
        "front left leg",
        "front right leg",
        "rear left leg",
        "rear right leg",
        "prescribed body angles",
        "prescribed body height",
    ]
    # Three joints per leg, plus the board joint with the front-left leg; yaw, roll and
    # pitch; base_vert.
    assert [len(data_lines(ax)) for ax in axes] == [4, 3, 3, 3, 3, 1]
    for ax in axes:
        assert ax.get_ylabel().endswith(("(rad)", "(m)"))
        assert ax.get_legend() is not None
    assert axes[-1].get_xlabel() == "time (s)"
    assert "joint values" in fig._suptitle.get_text()


def test_joints_plot_the_recorded_values(runs):
    run = runs["hqp"]
    fig = plot_joints(run)
    line = data_lines(fig.axes[1])[1]  # front right leg: its "leg" joint
    assert line.get_label() == "front_right_leg"
    np.testing.assert_array_equal(line.get_xdata(), run.t)
    np.testing.assert_array_equal(line.get_ydata(), run.joint("front_right_leg"))


def test_comparison_shares_the_axes(runs):
    both = [runs["hqp"], runs["dls"]]
    fig = plot_joints(both)
    axes = visible_axes(fig)
    assert [len(data_lines(ax)) for ax in axes] == [8, 6, 6, 6, 6, 2]
    # The runs differ by line style and a figure legend names them.
    styles = {line.get_linestyle() for line in data_lines(axes[0])}
    assert len(styles) == 2
    assert len(fig.legends) == 1
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["hqp", "dls"]
    assert "hqp vs dls" in fig._suptitle.get_text()


@pytest.mark.parametrize("side", ["left", "right"])
def test_condition_numbers_log_scale(runs, side):
    run = runs["hqp"]
    fig = plot_condition(run, side)
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    lines = data_lines(ax)
    toes = run.summary_settings[f"{side}_toes"]
    assert [line.get_label().split(" (")[0] for line in lines] == toes
    np.testing.assert_allclose(lines[0].get_ydata(), run.condition[toes[0]])
    assert ax.get_xlabel() == "time (s)"
    assert "condition number" in ax.get_ylabel()
    assert f"{side} toes" in fig._suptitle.get_text()


def test_condition_comparison_labels_by_mode(runs):
    fig = plot_condition([runs["hqp"], runs["dls"]], "right")
    labels = [line.get_label() for line in data_lines(fig.axes[0])]
    assert labels == [
        "hqp: front_right_toe",
        "hqp: rear_right_toe",
        "dls: front_right_toe",
        "dls: rear_right_toe",
    ]


def test_condition_gaps_where_rank_is_lost(runs):
    run = runs["hqp"]
    condition = {k: v.copy() for k, v in run.condition.items()}
    condition["front_left_toe"][:5] = np.inf
    singular = dataclasses.replace(run, condition=condition)
    fig = plot_condition(singular, "left")
    line = data_lines(fig.axes[0])[0]
    assert np.all(np.isnan(line.get_ydata()[:5]))
    assert "5 steps rank-deficient" in line.get_label()


def test_tracking_errors_in_mm(runs):
    run = runs["hqp"]
    fig = plot_tracking(run)
    assert len(fig.axes) == 2
    left, right = fig.axes
    assert [line.get_label() for line in data_lines(left)] == run.summary_settings["left_toes"]
    assert [line.get_label() for line in data_lines(right)] == run.summary_settings["right_toes"]
    np.testing.assert_allclose(
        data_lines(right)[0].get_ydata(), run.task_error["front_right_toe"] * 1e3
    )
    assert "(mm)" in left.get_ylabel()
    # The report's first window (0-10 s, cut to the run's 0.5 s) is annotated with its
    # RMS, as the summary has it.
    rms = run.summary()["tracking"]["left"]["rms_mm"]["0-10s"]
    texts = [t.get_text() for t in left.texts]
    assert texts == [f"0–0.5 s: RMS {format_number(rms)} mm"]


def test_tracking_comparison(runs):
    fig = plot_tracking([runs["hqp"], runs["dls"]])
    assert [len(data_lines(ax)) for ax in fig.axes] == [4, 4]


def test_save_figures_writes_pngs(runs, tmp_path):
    paths = save_figures([runs["hqp"], runs["dls"]], tmp_path / "figures")
    assert [p.name for p in paths] == [
        "joints.png",
        "condition_left.png",
        "condition_right.png",
        "tracking.png",
    ]
    for path in paths:
        assert path.parent == tmp_path / "figures"
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC)
        assert len(data) > 10_000  # a drawn figure, not an empty canvas


def test_every_plot_saves_to_a_path_and_reads_logs(runs, tmp_path):
    log = runs["hqp"].save(tmp_path / "log.npz")
    for name, draw in [
        ("joints.svg", lambda p: plot_joints(log, p)),
        ("left.pdf", lambda p: plot_condition(log, "left", p)),
        ("tracking.png", lambda p: plot_tracking(str(log), p)),
    ]:
        draw(tmp_path / name)
        assert (tmp_path / name).stat().st_size > 1000


def test_scenario_without_sides(runs, tmp_path):
    run = dataclasses.replace(runs["hqp"], summary_settings={})
    with pytest.raises(cq.ChesterError, match="left toes"):
        plot_condition(run, "left")
    assert len(data_lines(plot_condition(run, "all").axes[0])) == 4
    names = [p.name for p in save_figures(run, tmp_path)]
    assert names == ["joints.png", "condition.png", "tracking.png"]


def test_bad_input():
    with pytest.raises(cq.InvalidInputError, match="no rollout"):
        plot_joints([])
    with pytest.raises(cq.InvalidInputError, match="side"):
        plot_condition([], "top")
    with pytest.raises(cq.InvalidInputError, match="cannot plot"):
        plot_tracking([42])


def test_clearance_with_and_without_avoidance_on_the_same_axes(tmp_path):
    """The compare figure of clearance: a run of the skate and one of skate_clearance,
    one panel per distance, one line per run with its smallest value."""
    runs = [cq.load_scenario(n).run(duration=0.3, mode="hqp") for n in ("skate", "skate_clearance")]
    path = tmp_path / "clearance.png"
    fig = plot_clearance(runs, path)
    assert path.stat().st_size > 0
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["between different legs", "board legs to the board"]
    for ax in fig.axes:
        labels = [line.get_label() for line in ax.get_lines() if line.get_gid() == "data"]
        assert len(labels) == 2
        assert labels[0].startswith("skate hqp: smallest")
        assert labels[1].startswith("skate_clearance hqp: smallest")
    with pytest.raises(cq.InvalidInputError, match="no clearance"):
        plot_clearance(cq.load_scenario("skate").run(duration=0.05, clearance=False))
