"""``chester-qp view`` and ``live``: the address printed, the page served, mistakes
refused with exit code 2."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

import chester_qp as cq
from chester_qp.app.cli import main

pytest.importorskip("viser", reason="the viewer extra (viser) is not installed")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("viewer_log")
    run = cq.load_scenario("skate").run(duration=0.2, clearance=False)
    return run.save(folder / "log.npz")


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_view_prints_the_address_and_serves_the_page_until_interrupted(log):
    port = free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    process = subprocess.Popen(
        [sys.executable, "-m", "chester_qp.app.cli", "view", str(log), "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # Ctrl-C's signal as a shell starts a command: an ignored SIGINT would be
        # inherited from the test runner's worker, which may ignore it.
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "open http" not in line:
            line = process.stdout.readline()
            if not line and process.poll() is not None:
                pytest.fail(f"view exited: {process.stderr.read()}")
            if time.monotonic() > deadline:
                pytest.fail("view printed no address within 120 s")
        url = f"http://127.0.0.1:{port}"
        assert f"open {url} in a browser" in line
        with urllib.request.urlopen(url, timeout=30) as response:
            assert response.status == 200
            assert b"<html" in response.read().lower()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_mistakes_exit_with_2_and_say_what_is_wrong(log, capsys):
    assert main(["live", "skate", "--mode", "fast", "--port", str(free_port())]) == 2
    assert "unknown mode 'fast'; valid choices: dls, hqp, weighted" in capsys.readouterr().err
    # The solver is checked as 'chester-qp run' checks it, before any server starts.
    assert main(["live", "skate", "--solver", "nosuch", "--port", str(free_port())]) == 2
    assert "unknown QP solver 'nosuch'; valid choices: " in capsys.readouterr().err
    assert main(["live", "--frames", "tip"]) == 2
    assert "--frames goes with --robot" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["view", str(log), "--port", str(port)]) == 2
        assert f"cannot listen on 127.0.0.1:{port}" in capsys.readouterr().err
