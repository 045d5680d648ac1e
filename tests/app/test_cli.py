"""The chester-qp command line, called in-process through chester_qp.cli.main.

Runs are 0.5 s of a scenario; every file goes to pytest's tmp_path.
"""

from __future__ import annotations

import json
import os

if not os.environ.get("DISPLAY"):  # the --video and render commands draw offscreen
    os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio
import pytest

import chester_qp as cq
from chester_qp.app.cli import main

FIGURES = ["condition_left.png", "condition_right.png", "joints.png", "tracking.png"]


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: chester-qp" in capsys.readouterr().out


def test_info(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "20 joints" in out
    assert "front_left_toe_link" in out


def test_scenarios(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == cq.list_scenarios()
    assert any(line.startswith("skate") and "20.0 s" in line for line in lines)


def test_run_writes_summary_log_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "skate", "--duration", "0.5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for row in ("front_right_toe", "Tracking RMS per window", "real-time factor", "hqp (daqp)"):
        assert row in printed
    assert sorted(p.name for p in out.iterdir()) == sorted(["log.npz", "summary.json", *FIGURES])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "hqp" and summary["steps"] == 50
    log = cq.Rollout.load(out / "log.npz")
    assert log.steps == 50 and log.scenario == "skate"


def test_run_defaults_to_runs_scenario(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--duration", "0.1", "--mode", "dls", "--no-plots"]) == 0
    assert sorted(p.name for p in (tmp_path / "runs" / "skate").iterdir()) == [
        "log.npz",
        "summary.json",
    ]
    summary = json.loads((tmp_path / "runs" / "skate" / "summary.json").read_text())
    assert summary["mode"] == "dls"


def test_run_with_video(tmp_path):
    out = tmp_path / "video"
    args = ["run", "--duration", "0.5", "--out", str(out), "--video", "--no-plots"]
    assert main(args) == 0
    reader = imageio.get_reader(out / "skate.mp4")
    try:
        assert reader.count_frames() == 15  # 0.5 s at the scenario's 30 fps
        assert reader.get_meta_data()["size"] == (640, 480)
    finally:
        reader.close()


def test_compare(tmp_path, capsys):
    out = tmp_path / "compare"
    assert main(["compare", "--duration", "0.5", "--modes", "hqp,dls", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    header = printed.splitlines()[0].split()
    assert header[-2:] == ["hqp", "dls"]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["log_dls.npz", "log_hqp.npz", "summary.json", *FIGURES])
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary) == ["hqp", "dls"]
    assert summary["dls"]["solver"] == "dls"


def test_render(tmp_path):
    log = cq.load_scenario("skate").run(duration=0.3, clearance=False).save(tmp_path / "log.npz")
    assert main(["render", str(log), "--fps", "10"]) == 0
    reader = imageio.get_reader(tmp_path / "skate.mp4")
    try:
        assert reader.count_frames() == 3  # floor(0.29 * 10) + 1
    finally:
        reader.close()
    target = tmp_path / "out" / "chester.mp4"
    assert (
        main(["render", str(log), "--scenario", "skate", "--out", str(target), "--floor", "follow"])
        == 0
    )
    reader = imageio.get_reader(target)
    try:
        assert reader.count_frames() == 9  # floor(0.29 * 30) + 1
    finally:
        reader.close()


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["run", "nosuch", "--duration", "0.1"], "nosuch"),
        (["run", "--mode", "fast", "--duration", "0.1"], "fast"),
        (["run", "--solver", "gurobo", "--duration", "0.1"], "gurobo"),
        (["compare", "--modes", "hqp,fast", "--duration", "0.1"], "fast"),
        (["run", "--duration", "-1"], "duration"),
        (["render", "missing.npz"], "missing.npz"),
    ],
)
def test_errors_exit_2_naming_the_input(args, named, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("chester-qp: error: ")
    assert named in err
    # Refused before running: nothing was written.
    assert not (tmp_path / "runs").exists()


def test_usage_errors_exit_2(capsys):
    assert main(["run", "--no-such-option"]) == 2
    assert "unrecognized arguments" in capsys.readouterr().err
    assert main(["render"]) == 2  # the log is required
