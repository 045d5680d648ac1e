"""The viewer's server: viser imported only when needed, host and port checked."""

from __future__ import annotations

import socket
import sys

import pytest

from chester_qp import ChesterError
from chester_qp.app.viewer.server import (
    ViewerError,
    ViewerUnavailableError,
    import_viser,
    page_address,
    start_server,
)
from chester_qp.errors import InvalidInputError

pytest.importorskip("viser", reason="the viewer extra (viser) is not installed")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_without_viser_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser then raises ImportError
    with pytest.raises(ViewerUnavailableError, match=r'pip install "chester_qp\[viewer\]"'):
        import_viser()
    assert issubclass(ViewerUnavailableError, ChesterError)


@pytest.mark.parametrize("port", [0, 70000, "8080", True, 1.5])
def test_bad_ports_are_refused(port):
    with pytest.raises(InvalidInputError, match="port must be a whole number"):
        start_server("127.0.0.1", port)


def test_a_taken_port_is_refused_not_silently_moved():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ViewerError, match=f"cannot listen on 127.0.0.1:{port}"):
            start_server("127.0.0.1", port)


def test_unknown_host_is_refused():
    with pytest.raises(ViewerError, match="cannot listen on host"):
        start_server("no-such-host.invalid", free_port())


def test_the_address_printed_is_where_the_page_is():
    port = free_port()
    server = start_server("127.0.0.1", port)
    try:
        assert page_address(server) == f"http://127.0.0.1:{port}"
    finally:
        server.stop()


def test_an_unknown_lighting_is_refused_with_the_choices():
    with pytest.raises(ChesterError, match="unknown lighting 'dim'; valid choices: full, plain"):
        start_server("127.0.0.1", free_port(), lighting="dim")


@pytest.mark.parametrize(
    ("lighting", "expected"),
    [("full", []), ("plain", [("environment", None), ("lights", True, False)])],
)
def test_plain_lighting_drops_the_environment_map_and_the_shadows(monkeypatch, lighting, expected):
    import viser

    calls: list[tuple] = []
    monkeypatch.setattr(
        viser.SceneApi,
        "configure_environment_map",
        lambda self, hdri="warehouse", **kw: calls.append(("environment", hdri)),
    )
    monkeypatch.setattr(
        viser.SceneApi,
        "configure_default_lights",
        lambda self, enabled=True, cast_shadow=True: calls.append(("lights", enabled, cast_shadow)),
    )
    server = start_server("127.0.0.1", free_port(), lighting=lighting)
    try:
        assert calls == expected
    finally:
        server.stop()
