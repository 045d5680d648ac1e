"""Files are whole or absent: every writer of the application (log, summary, figures,
video) leaves the previous file of a name as it was when it is interrupted, and no
partial or temporary file behind; a run's output folder holds one run's files."""

from __future__ import annotations

import json
import os
import signal

if not os.environ.get("DISPLAY"):  # the video is drawn offscreen
    os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

import chester_qp as cq


@pytest.fixture(scope="module")
def rollouts():
    skate = cq.load_scenario("skate")
    return skate.run(duration=0.2, clearance=False), skate.run(duration=0.3, clearance=False)


def _save_log(rollout, path):
    return rollout.save(path)


def _save_summary(rollout, path):
    from chester_qp.app.summary import save_summary

    return save_summary(rollout.summary(), path)


def _save_figure(rollout, path):
    from chester_qp.app.plots import plot_joints

    plot_joints(rollout, path)
    return path


def _save_video(rollout, path):
    from chester_qp.app.render import render_rollout

    return render_rollout(rollout, "skate", path, width=64, height=48, fps=10)


WRITERS = {
    "log.npz": _save_log,
    "summary.json": _save_summary,
    "joints.png": _save_figure,
    "skate.mp4": _save_video,
}


def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize("name", list(WRITERS))
def test_an_interrupted_write_leaves_the_previous_file_and_nothing_else(
    rollouts, tmp_path, monkeypatch, name
):
    first, second = rollouts
    path = tmp_path / name
    WRITERS[name](first, path)
    before = path.read_bytes()
    # Ctrl-C at the last moment: the new file is complete but has not taken the name.
    monkeypatch.setattr(os, "replace", _interrupt)
    with pytest.raises(KeyboardInterrupt):
        WRITERS[name](second, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_a_log_cut_short_while_its_arrays_are_written_is_absent(rollouts, tmp_path, monkeypatch):
    calls = []

    def write_array(*args, **kwargs):  # Ctrl-C after three arrays of the archive
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    real = np.lib.format.write_array
    monkeypatch.setattr(np.lib.format, "write_array", write_array)
    with pytest.raises(KeyboardInterrupt):
        rollouts[0].save(tmp_path / "log.npz")
    assert list(tmp_path.iterdir()) == []


def test_a_video_interrupted_while_rendering_is_absent(rollouts, tmp_path):
    from chester_qp.app.render import render_rollout

    def progress(frame, frames):
        if frame == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_rollout(
            rollouts[1], "skate", tmp_path / "v.mp4", width=64, height=48, progress=progress
        )
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_the_permissions_of_a_new_file(rollouts, tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    path = rollouts[0].save(tmp_path / "log.npz")
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_the_previous_file_survives_an_error_in_the_writer(tmp_path):
    from chester_qp.app.files import atomic_path

    path = tmp_path / "a.txt"
    path.write_text("old")
    with pytest.raises(ZeroDivisionError), atomic_path(path) as tmp:
        tmp.write_text("half")
        1 / 0  # noqa: B018
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    with atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt" and tmp.name.startswith(".a-")
        tmp.write_text("new")
    assert path.read_text() == "new"


# ---- a run's folder ----------------------------------------------------------------


def _commit(folder, rollout, names):
    from chester_qp.app.files import OutputFolder

    with OutputFolder(folder) as out:
        staged = []
        for name in names:
            staged.append(WRITERS[name](rollout, out.staging / name))
        return out.commit(staged, rollout.summary())


def test_summary_json_records_the_run_and_its_files(rollouts, tmp_path):
    from chester_qp.app.files import check_outputs, file_sha256

    written = _commit(tmp_path, rollouts[0], ["log.npz", "joints.png"])
    assert [p.name for p in written] == ["summary.json", "log.npz", "joints.png"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 20
    record = summary["run"]
    assert set(record["files"]) == {"log.npz", "joints.png"}
    assert record["files"]["log.npz"] == file_sha256(tmp_path / "log.npz")
    assert set(check_outputs(tmp_path)) == {"log.npz", "joints.png"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["joints.png", "log.npz", "summary.json"]


def test_a_file_of_another_run_is_found_out(rollouts, tmp_path):
    from chester_qp.app.files import check_outputs

    _commit(tmp_path, rollouts[0], ["log.npz"])
    rollouts[1].save(tmp_path / "log.npz")  # another run's log, put there by hand
    with pytest.raises(cq.InvalidInputError, match=r"log\.npz: not the file .* another run"):
        check_outputs(tmp_path)
    (tmp_path / "log.npz").unlink()
    with pytest.raises(cq.InvalidInputError, match=r"log\.npz: missing"):
        check_outputs(tmp_path)


def test_the_previous_runs_files_go_and_nothing_else(rollouts, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    _commit(tmp_path, rollouts[0], ["log.npz", "joints.png"])
    _commit(tmp_path, rollouts[1], ["log.npz"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz", "notes.txt", "summary.json"]
    assert cq.Rollout.load(tmp_path / "log.npz").steps == 30


def test_an_interrupted_run_leaves_the_folder_as_it_was(rollouts, tmp_path):
    from chester_qp.app.files import OutputFolder

    _commit(tmp_path, rollouts[0], ["log.npz", "joints.png"])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(KeyboardInterrupt), OutputFolder(tmp_path) as out:
        rollouts[1].save(out.staging / "log.npz")
        raise KeyboardInterrupt  # while the figures are drawn
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_ctrl_c_while_the_files_move_in_waits_until_they_have(rollouts, tmp_path, monkeypatch):
    from chester_qp.app.files import OutputFolder

    # Ctrl-C as a user's terminal delivers it, whatever the test runner's worker made
    # of SIGINT before this test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    real = os.replace
    moves = []

    def replace(src, dst):
        if os.path.dirname(dst) == str(tmp_path):
            moves.append(dst)
            if len(moves) == 1:
                signal.raise_signal(signal.SIGINT)  # Ctrl-C as the first file moves in
        real(src, dst)

    try:
        with pytest.raises(KeyboardInterrupt), OutputFolder(tmp_path) as out:
            staged = [rollouts[1].save(out.staging / "log.npz")]
            staged.append(_save_figure(rollouts[1], out.staging / "joints.png"))
            monkeypatch.setattr(os, "replace", replace)
            out.commit(staged, rollouts[1].summary())
    finally:
        signal.signal(signal.SIGINT, previous)
    monkeypatch.undo()
    from chester_qp.app.files import check_outputs

    assert set(check_outputs(tmp_path)) == {"log.npz", "joints.png"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["joints.png", "log.npz", "summary.json"]


def test_an_output_folder_that_cannot_be_written_is_refused_on_entering(tmp_path):
    from chester_qp.app.files import OutputFolder

    (tmp_path / "file").write_text("")
    with pytest.raises(cq.InvalidInputError, match="file/out' cannot be written to"):
        OutputFolder(tmp_path / "file" / "out").__enter__()


@pytest.mark.parametrize(
    ("name", "plain"),
    [
        ("skate", True),
        ("skate-2.v1", True),
        ("a_b", True),
        ("", False),
        (".hidden", False),
        ("..", False),
        ("../x", False),
        ("/tmp/x", False),
        ("a b", False),
        ("a\\b", False),
        ("x" * 65, False),
        (3, False),
    ],
)
def test_plain_names(name, plain):
    from chester_qp.app.files import check_plain_name, is_plain_name

    assert is_plain_name(name) is plain
    if not plain:
        with pytest.raises(cq.InvalidInputError, match=r"not a plain name.*letters, digits"):
            check_plain_name(name, "the name")


_KILLED_WRITER = """
import sys, time
from chester_qp.app.files import OutputFolder, atomic_path
with OutputFolder(sys.argv[1]) as out:
    (out.staging / "log.npz").write_bytes(b"half a log")
    with atomic_path(sys.argv[1] + "/joints.png") as tmp:
        tmp.write_bytes(b"half a figure")
        print("writing", flush=True)
        time.sleep(60)
"""


def test_what_a_killed_run_leaves_goes_when_the_folder_is_next_used(tmp_path):
    import subprocess
    import sys

    from chester_qp.app.files import OutputFolder

    out = tmp_path / "skate"
    (out).mkdir()
    (out / "notes.txt").write_text("the user's")
    writer = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(out)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert writer.stdout.readline().strip() == "writing"
    writer.kill()  # SIGKILL: nothing of the writer's own clean-up runs
    writer.wait()
    left = sorted(p.name for p in out.iterdir())
    assert any(n.endswith(".partial") for n in left) and any(".tmp" in n for n in left), left
    with OutputFolder(out) as live:  # a live writer's staging is never touched
        with OutputFolder(out) as second:
            assert live.staging.is_dir() and second.staging.is_dir()
        names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["notes.txt", live.staging.name])
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
