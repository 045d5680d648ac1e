"""The browser viewer: replays of saved runs and live, steerable control, on viser.

:func:`view_rollouts` (``chester-qp view``) replays runs; :class:`LiveSession`
(``chester-qp live``) runs a scenario's controller in real time while the page shows
it and the user drags its goals. viser is imported only when a viewer starts;
without it they raise :class:`ViewerUnavailableError`.
"""

from __future__ import annotations

from .replay import ReplayViewer, view_rollouts
from .server import ViewerError, ViewerUnavailableError, page_address, start_server

__all__ = [
    "ReplayViewer",
    "ViewerError",
    "ViewerUnavailableError",
    "page_address",
    "start_server",
    "view_rollouts",
]
