"""A headless Chromium for the viewer's browser tests, driven by Playwright.

Debian's ``chromium`` (``.ci/run`` installs it) is launched directly
(:func:`chester_qp.app.viewer.browser.launch_chromium`): Playwright's own browser
download cannot work offline. WebGL then runs on SwiftShader, Chromium's CPU renderer,
which is what draws the 3D canvas on a machine without a GPU. Screenshots go to
``test-artefacts/viewer/`` at the top of the checkout.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from chester_qp.app.viewer.browser import chromium_path, launch_chromium

ARTEFACTS = Path(__file__).resolve().parents[3] / "test-artefacts" / "viewer"


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    if chromium_path() is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium; .ci/run does)")
    playwright = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    pytest.importorskip("viser", reason="the viewer extra (viser) is not installed")
    with playwright.sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture(scope="session")
def artefacts() -> Path:
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    print(f"\nviewer screenshots: {ARTEFACTS}")
    return ARTEFACTS
