"""Figures of a sweep's table, and the sweep and tune commands that write them."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import chester_qp as cq
from chester_qp.app.cli import main
from chester_qp.app.sweep.figures import (
    best_settings,
    pareto_front,
    plot_heatmap,
    plot_pareto,
    swept_keys,
)


def _table():
    """A sweep's table of a 3 × 2 grid with figures known by construction."""
    rows = []
    for k, (gain, mode) in enumerate([(g, m) for g in (10.0, 20.0, 30.0) for m in ("hqp", "dls")]):
        rows.append({
            "id": f"{k:016x}", "tasks.*_toe.gain": gain, "controller.mode": mode, "seed": 0,
            "status": "ok" if k != 5 else "failed", "error": "", "wall_s": 1.0,
            "rms": 40.0 / gain + (mode == "dls"), "cond": gain * (2 if mode == "dls" else 1),
        })  # fmt: skip
    return pd.DataFrame(rows)


def test_the_pareto_front_holds_exactly_the_rows_no_other_row_beats_on_both():
    frame = _table()
    front = pareto_front(frame, "rms", "cond")
    ok = frame[frame["status"] == "ok"]
    for _, row in ok.iterrows():
        beaten = ((ok["rms"] <= row["rms"]) & (ok["cond"] <= row["cond"])
                  & ((ok["rms"] < row["rms"]) | (ok["cond"] < row["cond"]))).any()  # fmt: skip
        assert (row["id"] in set(front["id"])) == (not beaten)
    assert list(front["rms"]) == sorted(front["rms"])
    assert "0000000000000005" not in set(front["id"])  # the failed row is no candidate


def test_heat_maps_reduce_the_other_keys_and_mark_settings(tmp_path):
    frame = _table()
    assert swept_keys(frame) == ["tasks.*_toe.gain", "controller.mode"]
    frame["lambda_s"] = [5.0, 5.0, 10.0, 10.0, 5.0, 5.0]
    path = tmp_path / "heat.png"
    fig = plot_heatmap(frame, "tasks.*_toe.gain", "lambda_s", "rms", reduce="min",
                       marks={"report": {"tasks.*_toe.gain": 20.0, "lambda_s": 10.0}},
                       path=path)  # fmt: skip
    assert isinstance(fig, Figure) and path.stat().st_size > 1000
    cells = fig.axes[0].images[0].get_array()
    assert cells[0, 0] == min(frame.loc[[0, 1], "rms"])  # gain 10, λs 5: min over modes
    assert np.ma.is_masked(cells[1, 0]) or np.isnan(cells[1, 0])  # no row there
    with pytest.raises(cq.InvalidInputError, match="reduce"):
        plot_heatmap(frame, "tasks.*_toe.gain", "lambda_s", "rms", reduce="mean")
    with pytest.raises(cq.InvalidInputError, match="column"):
        plot_heatmap(frame, "tasks.*_toe.gain", "lambda_s", "rmss")
    marks = {"report": {"tasks.*_toe.gain": 20.0}}
    plot_pareto(frame, "rms", "cond", color_by="controller.mode", marks=marks,
                path=tmp_path / "p.png")  # fmt: skip
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_best_settings_rank_by_the_objective():
    text = best_settings(_table(), "rms + cond / 100", count=2)
    lines = text.splitlines()
    assert lines[0].startswith("best 2 of 6")
    assert "tasks.*_toe.gain" in lines[1] and "objective" in lines[1]
    assert len(lines) == 5


def test_the_sweep_command_writes_rows_figures_and_prints_the_best(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main([
        "sweep", "skate", "--duration", "0.2", "--workers", "2", "--out", str(out),
        "--grid", "tasks.*_toe.gain=[10.0, 20.0]", "--grid", "tasks.elbow_down.gain=[5.0, 10.0]",
        "--set", "controller.mode=dls", "--objective", "tracking.right.rms_mm.all", "--figures",
    ])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "4 rollouts, 0 failed" in printed and "best 4 of 4" in printed
    frame = pd.read_parquet(out / "results.parquet")
    assert (frame["mode"] == "dls").all() and len(frame) == 4
    assert (out / "heatmap_tasks___toe_gain__tasks_elbow_down_gain.png").stat().st_size > 1000
    assert (out / "pareto.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--grid", "tasks.nope.gain=[1.0]"], "nope"),
        (["--grid", "tasks.*_toe.gain=3"], "TOML list"),
        (["--uniform", "tasks.*_toe.gain=[3, 1]"], "low < high"),
        ([], "needs a space"),
        (["--grid", "tasks.*_toe.gain=[1.0]", "--engine", "ray"], "dask, processes"),
    ],
)
def test_the_sweep_command_refuses_bad_spaces(args, message, tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "x"), "--samples", "2", *args]) == 2
    assert message in capsys.readouterr().err
