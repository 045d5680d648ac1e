"""The viewer's web server: viser, imported only when a viewer starts, and its address.

viser serves its own bundled client (HTML, JavaScript) and a websocket from one port;
nothing is fetched from the network when a page opens. :func:`start_server` checks the
host and port first and says which address to open.
"""

from __future__ import annotations

import socket
from typing import Any

from ...errors import ChesterError, InvalidInputError, check_name

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LIGHTING",
    "ViewerError",
    "ViewerUnavailableError",
    "import_viser",
    "page_address",
    "start_server",
]

#: Where the viewer listens unless told: this machine only.
DEFAULT_HOST = "127.0.0.1"
#: viser's usual port.
DEFAULT_PORT = 8080
#: The page's lighting choices (see :func:`start_server`).
LIGHTING = ("full", "plain")


class ViewerError(ChesterError):
    """A viewer that cannot start or was given something it cannot show."""


class ViewerUnavailableError(ViewerError, ImportError):
    """viser, which serves the browser viewer, is not installed."""


def import_viser() -> Any:
    """The ``viser`` module, or :class:`ViewerUnavailableError` saying how to install it."""
    try:
        import viser
    except ImportError as error:
        raise ViewerUnavailableError(
            f"the browser viewer needs viser ({error}); install it with "
            'pip install "chester_qp[viewer]"'
        ) from None
    return viser


def _check_port(port: object) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        raise InvalidInputError(f"port must be a whole number from 1 to 65535, got {port!r}")
    return port


def _check_host(host: object, port: int) -> str:
    """``host`` if this machine can listen on it at ``port``, else a ViewerError."""
    if not isinstance(host, str) or not host.strip():
        raise InvalidInputError(f"host must be an address or host name, got {host!r}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as error:
        raise ViewerError(f"cannot listen on host {host!r}: {error.strerror}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as error:
            raise ViewerError(
                f"cannot listen on {host}:{port} ({error.strerror}); choose another "
                "--port (or --host)"
            ) from None
    return host


def start_server(
    host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, label: str = "", lighting: str = "full"
) -> Any:
    """A running ``viser.ViserServer`` on ``host:port``.

    Parameters
    ----------
    host
        The address to listen on: ``127.0.0.1`` (this machine only, the default) or
        ``0.0.0.0`` (every interface, to open the page from another machine).
    port
        The TCP port; a port already in use is refused (viser would silently take
        the next free one, and the printed address would be wrong).
    label
        Shown in the page's title bar.
    lighting
        ``"full"`` (viser's image-based environment light and shadows) or
        ``"plain"`` (lights without shadows, no environment map): for a browser that
        draws WebGL on the CPU (no GPU, as with SwiftShader), where those two take most
        of every frame's time and the page answers many times faster without them.

    Raises
    ------
    ViewerUnavailableError
        viser is not installed.
    ViewerError
        The host cannot be listened on, or the port is taken.
    InvalidInputError
        A port that is not a whole number from 1 to 65535.
    UnknownNameError
        A ``lighting`` not among :data:`LIGHTING`.
    """
    lighting = check_name("lighting", lighting, LIGHTING, show_all=True)
    viser = import_viser()
    port = _check_port(port)
    host = _check_host(host, port)
    server = viser.ViserServer(host=host, port=port, label=label or None, verbose=False)
    server.scene.set_up_direction("+z")
    if lighting == "plain":
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(True, cast_shadow=False)
    return server


def page_address(server: Any) -> str:
    """The address to open in a browser (``0.0.0.0`` shown as this machine's name)."""
    host = server.get_host()
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"http://{shown}:{server.get_port()}"
