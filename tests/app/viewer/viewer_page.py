"""What the viewer's browser tests read of a page: screenshots and their pixels."""

from __future__ import annotations

import io
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The page's size: small, since SwiftShader draws every frame on the CPU and the
#: tests share the machine's cores with the rest of the suite.
VIEWPORT = {"width": 720, "height": 450}
#: Width of the panel viser draws at the page's right edge, margin included (px).
PANEL_WIDTH = 345
#: How long a page may take to load and draw on a busy CPU-only machine (s).
PAGE_TIMEOUT = 120.0


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class Page:
    """A page of the viewer and what the tests read of it."""

    def __init__(self, browser: Any, url: str) -> None:
        self.page = browser.new_page(viewport=VIEWPORT)
        # A click waits for the page's next input frame, which a CPU-drawn canvas on a
        # busy machine may hold back for long: every action gets the page's timeout.
        self.page.set_default_timeout(PAGE_TIMEOUT * 1e3)
        self.page.goto(url, timeout=PAGE_TIMEOUT * 1e3)
        self.page.wait_for_selector("canvas", timeout=PAGE_TIMEOUT * 1e3)
        # The notice that WebGL runs in software covers a corner of the view.
        close = self.page.locator(".mantine-Notification-closeButton")
        try:
            close.first.click(timeout=20_000)
        except Exception:  # no notice (a GPU), or it went by itself
            pass

    def shot(self, path: Path | None = None) -> np.ndarray:
        """The page as an ``(H, W, 3)`` uint8 array (also written to ``path``)."""
        from PIL import Image

        png = self.page.screenshot(timeout=PAGE_TIMEOUT * 1e3)
        if path is not None:
            path.write_bytes(png)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    @staticmethod
    def view(image: np.ndarray) -> np.ndarray:
        """The part of the picture the 3D view has to itself (left of the panel)."""
        return image[:, : image.shape[1] - PANEL_WIDTH]

    def wait_for(self, test: Any, what: str, timeout: float = PAGE_TIMEOUT) -> np.ndarray:
        """Screenshots until ``test(image)`` holds; the last image."""
        deadline = time.monotonic() + timeout
        while True:
            image = self.shot()
            if test(image):
                return image
            if time.monotonic() > deadline:
                raise AssertionError(f"the page did not show {what} within {timeout:.0f} s")
            time.sleep(1.0)

    def close(self) -> None:
        self.page.close()


def changed_fraction(a: np.ndarray, b: np.ndarray, level: int = 30) -> float:
    """Share of pixels whose colour differs by more than ``level`` (of 255) in a channel."""
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=2) > level))


def drawn(image: np.ndarray) -> bool:
    """Whether the 3D view shows something: not one flat colour (its pixels' spread,
    over 255 levels, above 20)."""
    return float(Page.view(image).std()) > 20.0
