"""The viewer in a real browser: headless Chromium on the page chester_qp serves.

Replay: the page draws the robot (a screenshot differs from the same view with the
robot hidden, over more than 1 % of the 3D view) and moving the timeline changes the
picture. Live: a goal typed into the page's panel becomes the controller's target,
and the robot then moves its toe to it. Screenshots: ``test-artefacts/viewer/``.

Debian's ``chromium`` (``.ci/run`` installs it) is launched directly
(:func:`chester_qp.app.viewer.browser.launch_chromium`): Playwright's own browser
download cannot work offline. WebGL then runs on SwiftShader, Chromium's CPU renderer,
which is what draws the 3D canvas on a machine without a GPU.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from viewer_page import Page, changed_fraction, drawn, free_port

import chester_qp as cq
from chester_qp.app.viewer.browser import chromium_path, launch_chromium
from chester_qp.app.viewer.live import LiveSession
from chester_qp.app.viewer.replay import ReplayViewer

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


#: Least share of the 3D view the robot covers at the scenario's camera distance.
ROBOT_SHARE = 0.01


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


def _until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {timeout:.0f} s")
        time.sleep(0.05)


def test_replay_draws_the_robot_and_follows_the_timeline(browser, artefacts, skate):
    runs = [skate.run(duration=3.0, mode=m, clearance=False) for m in ("hqp", "dls")]
    with ReplayViewer(runs, skate, port=free_port()) as viewer:
        page = Page(browser, viewer.url)
        try:
            start = page.wait_for(drawn, "the 3D scene")
            start = page.shot(artefacts / "replay_start.png")
            assert drawn(start)
            assert page.page.locator(".uplot").count() == 2  # error and condition charts
            for scene in viewer.scenes:
                scene.set_visible(False)
            hidden = page.wait_for(
                lambda im: changed_fraction(Page.view(im), Page.view(start)) > ROBOT_SHARE,
                "the scene without the robot",
            )
            page.shot(artefacts / "replay_robot_hidden.png")
            robot = changed_fraction(Page.view(hidden), Page.view(start))
            assert robot > ROBOT_SHARE
            for scene in viewer.scenes:
                scene.set_visible(True)
            page.wait_for(
                lambda im: changed_fraction(Page.view(im), Page.view(start)) < 0.2 * robot,
                "the robot again",
            )
            viewer.timeline.seek(2.0)
            later = page.wait_for(
                lambda im: changed_fraction(Page.view(im), Page.view(start)) > ROBOT_SHARE,
                "the robot at t = 2 s",
            )
            page.shot(artefacts / "replay_t2.png")
            assert viewer.row == 199
            assert changed_fraction(Page.view(later), Page.view(start)) > ROBOT_SHARE
        finally:
            page.close()


def _goal_inputs(page: Page, name: str):
    label = page.page.locator("label", has_text=name).first
    first = page.page.locator(f'[id="{label.get_attribute("for")}"]')
    row = first.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
    return row.locator("input")


def test_live_goal_typed_in_the_page_moves_the_target_then_the_robot(browser, artefacts, skate):
    name = "front_right_toe"
    with LiveSession(skate, port=free_port(), fps=30) as session:
        page = Page(browser, session.url)
        try:
            page.wait_for(drawn, "the live scene")
            page.page.get_by_text("scenario motion").click()
            _until(lambda: not session.motion, 30, "stopping the scenario's motion from the page")
            # From the start configuration, however long the page took to draw (on a
            # loaded machine the skate may have run on to where the toe cannot lift).
            session.reset()
            _until(lambda: session.state.t == 0.0 and session.state.steps > 0, 30, "the reset")
            time.sleep(1.0)  # the toe settles on its standing goal
            task = session.scenario.task(name)
            target_before = task.target_position.copy()
            q_before = session.state.q.copy()
            point = session.goals.tracked_world(q_before, name)
            goal = point + np.array([0.0, 0.0, 0.03])
            page.shot(artefacts / "live_before.png")
            inputs = _goal_inputs(page, name)
            assert inputs.count() == 3
            for i, value in enumerate(goal):
                inputs.nth(i).fill(f"{value:.4f}")
                inputs.nth(i).press("Tab")
            _until(
                lambda: (
                    name in session.held_goals()
                    and np.allclose(
                        session.goals.to_world(session.state.q, name, session.held_goals()[name]),
                        goal,
                        atol=2e-4,  # the page's four decimals, and the frame's drift
                    )
                ),
                60,
                "the typed goal reaching the controller",
            )
            # The controller's target changed (on the task's axes, in its frame), once the
            # control thread has applied the held goal at its next step.
            _until(
                lambda: np.linalg.norm(task.target_position - target_before) > 0.02,
                30,
                "the controller's target moving to the typed goal",
            )
            _until(
                lambda: (
                    np.linalg.norm(session.goals.tracked_world(session.state.q, name) - goal) < 2e-3
                ),
                30,
                "the toe reaching the typed goal",
            )
            assert not np.allclose(session.state.q, q_before)
            assert np.all(np.isfinite(session.state.q))
            assert session.state.error is None
            page.wait_for(drawn, "the scene after the goal moved")
            page.shot(artefacts / "live_after.png")
        finally:
            page.close()
