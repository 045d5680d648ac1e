"""A headless Chromium on the viewer's page, for screenshots, tests and measurements.

Playwright drives the system's ``chromium`` (Debian's package): Playwright's own
browser download needs the network. Headless Chromium on a machine without a GPU
draws WebGL with SwiftShader, its CPU renderer, which :data:`CHROMIUM_ARGS` allow;
the other flags keep the browser from reaching out to the network.
"""

from __future__ import annotations

import shutil
from typing import Any

from .server import ViewerError

__all__ = ["CHROMIUM_ARGS", "chromium_path", "launch_chromium"]

#: Command-line flags of the headless Chromium.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # WebGL on the CPU: SwiftShader through ANGLE.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


def chromium_path() -> str | None:
    """The ``chromium`` on the ``PATH``, or None."""
    return shutil.which("chromium")


def launch_chromium(playwright: Any) -> Any:
    """A headless Chromium browser from a started ``sync_playwright()``.

    Raises
    ------
    ViewerError
        No ``chromium`` on the ``PATH`` (on Debian: ``apt-get install chromium``).
    """
    path = chromium_path()
    if path is None:
        raise ViewerError("no chromium on the PATH; install it (Debian: apt-get install chromium)")
    return playwright.chromium.launch(executable_path=path, args=list(CHROMIUM_ARGS))
