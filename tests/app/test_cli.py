"""The chester-qp command line, called in-process through chester_qp.cli.main.

Runs are 0.5 s of a scenario; every file goes to pytest's tmp_path.
"""

from __future__ import annotations

import json
import os
import struct
import zipfile

if not os.environ.get("DISPLAY"):  # the --video and render commands draw offscreen
    os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.cli import main

# Every run of the skate measures its clearance: clearance.png with the report's figures.
FIGURES = [
    "clearance.png",
    "condition_left.png",
    "condition_right.png",
    "joints.png",
    "tracking.png",
]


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


def test_scenarios_lists_one_that_cannot_load_here_with_its_reason(monkeypatch, capsys):
    # The arm's model comes from example-robot-data, an optional package: without it,
    # the listing still names every scenario and says why that one cannot load.
    from chester_qp.app.scenario import loader

    monkeypatch.setattr(loader, "registry_robots", lambda: None)
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == cq.list_scenarios()
    (arm,) = [line for line in lines if line.startswith("arm_figure_eight")]
    assert "cannot load here" in arm and "example-robot-data is not installed" in arm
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


# ---- reliability: damaged logs, sizes, output folders, names -----------------------


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short")
    return cq.load_scenario("skate").run(duration=0.3, clearance=False).save(folder / "log.npz")


def _damaged(short_log, folder, how):
    raw = short_log.read_bytes()
    path = folder / "damaged.npz"
    if how == "npy":
        with open(path, "wb") as file:
            np.save(file, np.zeros((30, 20)))
        return path
    if how in ("rows", "scenario"):
        data = dict(np.load(short_log))
        if how == "rows":
            data["q"] = data["q"][:10]  # fewer configurations than steps
        else:
            meta = json.loads(str(data["meta"]))
            meta["scenario"] = "../../skate"
            data["meta"] = np.array(json.dumps(meta))
        np.savez(path, **data)
        return path
    if how == "flipped":  # a bit of q's compressed data
        with zipfile.ZipFile(short_log) as archive:
            member = archive.getinfo("q.npy")
        start = member.header_offset
        names, extra = struct.unpack("<HH", raw[start + 26 : start + 30])  # local header
        header = 30 + names + extra
        damaged = bytearray(raw)
        damaged[member.header_offset + header + member.compress_size // 2] ^= 0x10
        raw = bytes(damaged)
    path.write_bytes({"empty": b"", "truncated": raw[: len(raw) // 2]}.get(how, raw))
    return path


@pytest.mark.parametrize("how", ["empty", "truncated", "flipped", "npy", "rows", "scenario"])
def test_render_of_a_damaged_log_prints_the_error_and_writes_nothing(
    short_log, tmp_path, capsys, how
):
    log = _damaged(short_log, tmp_path, how)
    out = tmp_path / "video.mp4"
    assert main(["render", str(log), "--scenario", "skate", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("chester-qp: error: ") and err.count("\n") == 1, err
    assert "damaged.npz: not a chester_qp log" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["damaged.npz"]


@pytest.mark.parametrize("fps", ["1e-9", "0.5", "500", "nan"])
def test_render_refuses_a_frame_rate_outside_1_to_240(short_log, tmp_path, capsys, fps):
    out = tmp_path / "video.mp4"
    assert main(["render", str(short_log), "--fps", fps, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--fps must be between 1 and 240 frames per second" in err
    assert not out.exists()


def test_an_output_folder_that_cannot_be_written_is_refused_before_the_run(
    tmp_path, capsys, monkeypatch
):
    def no_run(*args, **kwargs):
        raise AssertionError("the scenario ran")

    monkeypatch.setattr(cq.Scenario, "run", no_run)
    (tmp_path / "a_file").write_text("")
    for command in (["run"], ["compare", "--modes", "hqp"]):
        out = tmp_path / "a_file" / "out"
        assert main([*command, "--duration", "0.1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "a_file/out' cannot be written to" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cq.Scenario, "run", lambda *a, **k: pytest.fail("the scenario ran"))
    out = tmp_path / "read_only"
    out.mkdir()
    out.chmod(0o555)
    try:
        assert main(["run", "--duration", "0.1", "--out", str(out)]) == 2
    finally:
        out.chmod(0o755)
    assert "read_only' cannot be written to" in capsys.readouterr().err


@pytest.mark.parametrize("duration", ["1e9", "1e300"])
@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_run_too_long_for_the_machine_is_refused_saying_how_much_it_needs(
    tmp_path, capsys, command, duration
):
    assert main([command, "--duration", duration, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "more than the 100,000,000 a run may have" in err
    assert "GiB of memory (this machine has" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["log", "figures", "video"])
def test_an_interrupted_run_leaves_the_previous_outputs_as_they_were(
    tmp_path, monkeypatch, capsys, where
):
    out = tmp_path / "run"
    args = ["run", "--duration", "0.2", "--out", str(out)]
    assert main([*args, "--video"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    import chester_qp.app.cli as cli
    import chester_qp.app.plots as plots

    target = {"log": (cq.Rollout, "save"), "figures": (plots, "save_figures")}
    monkeypatch.setattr(*target.get(where, (cli, "_render")), interrupt)
    assert main(["run", "--duration", "0.1", "--out", str(out), "--video"]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_run_replaces_every_output_of_the_previous_one(tmp_path):
    from chester_qp.app.files import check_outputs

    out = tmp_path / "run"
    assert main(["run", "--duration", "0.2", "--out", str(out), "--video", "--no-plots"]) == 0
    assert (out / "skate.mp4").exists()
    assert main(["run", "--duration", "0.1", "--out", str(out)]) == 0
    # The video was the previous run's: it went with it.
    assert sorted(p.name for p in out.iterdir()) == sorted(["log.npz", "summary.json", *FIGURES])
    assert set(check_outputs(out)) == {"log.npz", *FIGURES}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == cq.Rollout.load(out / "log.npz").steps == 10


def test_compare_records_its_files_in_every_summary(tmp_path):
    from chester_qp.app.files import check_outputs

    out = tmp_path / "compare"
    assert main(["compare", "--duration", "0.1", "--modes", "hqp,dls", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hqp"]["run"] == summary["dls"]["run"]
    assert set(check_outputs(out)) == {"log_hqp.npz", "log_dls.npz", *FIGURES}


@pytest.mark.parametrize("name", ["../../escaped", "ABSOLUTE"])
def test_a_scenario_name_never_chooses_where_files_go(tmp_path, monkeypatch, capsys, name):
    from chester_qp.model.resources import tasks_dir

    if name == "ABSOLUTE":
        name = str(tmp_path / "absolute")
    text = (tasks_dir() / "skate.toml").read_text().replace('name = "skate"', f'name = "{name}"')
    (tmp_path / "mine.toml").write_text(text)
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert main(["run", str(tmp_path / "mine.toml"), "--duration", "0.1", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "mine.toml: [scenario] name:" in err and "not a plain name" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "mine.toml"]
    assert list(work.iterdir()) == []


def test_compare_without_modes_is_an_invalid_input(capsys):
    assert main(["compare", "--modes", " , "]) == 2
    assert "--modes needs at least one mode, got ' , '" in capsys.readouterr().err
