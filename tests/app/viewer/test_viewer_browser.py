"""The viewer in a real browser: headless Chromium on the page chester_qp serves.

Replay: the page draws the robot (a screenshot differs from the same view with the
robot hidden, over more than 1 % of the 3D view) and moving the timeline changes the
picture. Live (one skate and its page for these tests): the goal fields follow the
scenario's goals; a goal typed into the page's panel becomes the controller's
target, the robot then moves its toe to it, and the field keeps what was typed; the
mode, gain and damping controls change the controller. Another robot (example-robot-
data's Panda, as ``chester-qp live --robot panda.urdf --frames panda_hand`` opens
it): its hand follows a goal typed in the page. Screenshots:
``test-artefacts/viewer/``. Every page is drawn with ``lighting="plain"``, which a
CPU-drawn canvas answers many times faster (the full lighting is viser's own, which
``start_server`` leaves as it is).

Debian's ``chromium`` (``.ci/run`` installs it) is launched directly
(:func:`chester_qp.app.viewer.browser.launch_chromium`): Playwright's own browser
download cannot work offline. WebGL then runs on SwiftShader, Chromium's CPU renderer,
which is what draws the 3D canvas on a machine without a GPU.
"""

from __future__ import annotations

import re
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from viewer_page import Page, changed_fraction, drawn, free_port

import chester_qp as cq
from chester_qp.app.cli import build_parser
from chester_qp.app.viewer.browser import chromium_path, launch_chromium
from chester_qp.app.viewer.commands import open_live
from chester_qp.app.viewer.live import LiveSession
from chester_qp.app.viewer.replay import ReplayViewer
from chester_qp.model.resources import registry_robots

ARTEFACTS = Path(__file__).resolve().parents[3] / "test-artefacts" / "viewer"


ROBOTS = registry_robots()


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
    with ReplayViewer(runs, skate, port=free_port(), lighting="plain") as viewer:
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


def _labelled(page: Page, label: str):
    """The control whose label is ``label`` (its first input: viser ties the label to it)."""
    exact = re.compile(f"^{re.escape(label)}$")  # not "Dark mode" for "mode"
    tag = page.page.locator("label").filter(has_text=exact).first
    return page.page.locator(f'[id="{tag.get_attribute("for")}"]')


def _goal_inputs(page: Page, name: str):
    row = _labelled(page, name).locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    return row.locator("input")


def _field(page: Page, name: str) -> np.ndarray:
    """A goal's x, y, z as the page's fields show them."""
    inputs = _goal_inputs(page, name)
    return np.array([float(inputs.nth(i).input_value()) for i in range(3)])


def _type(inputs, values) -> None:
    for i, value in enumerate(values):
        inputs.nth(i).fill(f"{value:.4f}")
        inputs.nth(i).press("Tab")


@pytest.fixture(scope="module")
def live(browser, skate):
    """One live skate and its page for the module's live tests (each page load costs
    tens of seconds on a CPU-drawn canvas)."""
    with LiveSession(skate, port=free_port(), fps=30, lighting="plain") as session:
        page = Page(browser, session.url)
        try:
            page.wait_for(drawn, "the live scene")
            yield session, page
        finally:
            page.close()


#: The fields show four decimals; a followed field is rewritten past half a millimetre.
FIELD_ATOL = 1e-3


def test_live_goal_fields_follow_the_scenario_goals(live, artefacts):
    session, page = live
    name = "front_right_toe"
    start = _field(page, name)
    _until(lambda: session.state.t > 1.0, 60, "a second of the scenario's motion")
    page.page.get_by_text("scenario motion").click()
    _until(lambda: not session.motion, 30, "stopping the scenario's motion from the page")
    # The goal stands now; the field is rewritten within a readout period or two.
    _until(
        lambda: np.allclose(_field(page, name), session.goal_positions()[name], atol=FIELD_ATOL),
        30,
        "the goal field showing the scenario's goal",
    )
    goal = session.goal_positions()[name]
    # It followed the goal's motion: the goal is far from where the field started.
    assert np.linalg.norm(goal - start) > 0.01
    # The gizmo stands at the goal too.
    np.testing.assert_allclose(session.panel.gizmos[name].position, goal, atol=1e-4)
    page.shot(artefacts / "live_fields_follow.png")


def test_live_goal_typed_in_the_page_moves_the_target_then_the_robot(live, artefacts):
    session, page = live
    name = "front_right_toe"
    if session.motion:
        page.page.get_by_text("scenario motion").click()
        _until(lambda: not session.motion, 30, "stopping the scenario's motion from the page")
    # From the start configuration, however long the page took to draw (on a loaded
    # machine the skate may have run on to where the toe cannot lift).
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
    _type(inputs, goal)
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
        lambda: np.linalg.norm(session.goals.tracked_world(session.state.q, name) - goal) < 2e-3,
        30,
        "the toe reaching the typed goal",
    )
    assert not np.allclose(session.state.q, q_before)
    assert np.all(np.isfinite(session.state.q))
    assert session.state.error is None
    page.wait_for(drawn, "the scene after the goal moved")
    page.shot(artefacts / "live_after.png")
    # A held goal's field is the user's: the scenario's motion, on again, moves the
    # scenario's goal but not what the field shows.
    typed = _field(page, name)
    page.page.get_by_text("scenario motion").click()
    _until(lambda: session.motion and session.state.t > 0.5, 30, "the motion running again")
    scenario_goal = session.goals.goal_world(session.state.q, name, session.state.t)
    assert np.linalg.norm(scenario_goal - typed) > 0.005
    np.testing.assert_allclose(_field(page, name), typed, atol=1e-9)


def test_live_mode_gain_and_damping_set_from_the_page(live, artefacts):
    session, page = live
    points = session.goals.names
    # The mode dropdown (a searchable select): open it, pick dls.
    _labelled(page, "mode").click()
    page.page.get_by_role("option", name="dls", exact=True).click()
    _until(
        lambda: (
            session.controller.mode == "dls"
            and session.state.info is not None
            and session.state.info.mode == "dls"
        ),
        30,
        "the controller switching to dls",
    )
    # Sliders and numbers through their number inputs, as a user types them; one at a
    # time (the page sends at most one change per 50 ms, the last one kept).
    for label, value, applied in (
        (
            "point gain (1/s)",
            "5",
            lambda: all(session.scenario.task(n).gain == 5.0 for n in points),
        ),
        ("dls damping γ", "0.2", lambda: session.dls_damping == 0.2),
        ("damping ε (level 0)", "0.001", lambda: session.damping[0] == 1e-3),
    ):
        field = _labelled(page, label)
        if field.evaluate("e => e.tagName") != "INPUT":  # a slider: its number box
            field = field.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
            field = field.locator("input").last
        field.fill(value)
        field.press("Tab")
        _until(applied, 30, f"{label} at {value} in the session")
    steps = session.state.steps
    _until(lambda: session.state.steps > steps + 10, 30, "steps after the changes")
    assert session.controller.mode == "dls"
    assert session.state.error is None and np.all(np.isfinite(session.state.q))
    page.shot(artefacts / "live_controls.png")


#: Least share of the 3D view that changes when the Panda's hand moves 5 cm.
ARM_MOVED = 0.001

PANDA = ROBOTS / "panda_description" / "urdf" / "panda.urdf" if ROBOTS is not None else None


@pytest.mark.skipif(
    PANDA is None,
    reason="example-robot-data is not installed (pip install -e '.[test]' installs it)",
)
def test_live_of_another_robot_follows_a_goal_typed_in_the_page(browser, artefacts):
    frame = "panda_hand"
    args = build_parser().parse_args(
        [
            "live",
            *("--robot", str(PANDA), "--frames", frame),
            *("--port", str(free_port()), "--lighting", "plain"),
        ]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the URDF's .dae visuals are left out, with a warning
        session = open_live(args)
    with session:
        assert session.goals.names == [frame]
        page = Page(browser, session.url)
        try:
            start = page.wait_for(drawn, "the Panda")
            page.shot(artefacts / "live_panda_before.png")
            robot = session.robot
            here = robot.frame_position(session.state.q, frame)
            np.testing.assert_allclose(_field(page, frame), here, atol=FIELD_ATOL)
            # Forward, which the arm reaches from its start (down it meets its limits).
            goal = here + np.array([0.05, 0.0, 0.0])
            _type(_goal_inputs(page, frame), goal)
            _until(
                lambda: np.linalg.norm(robot.frame_position(session.state.q, frame) - goal) < 2e-3,
                60,
                "the hand reaching the typed goal",
            )
            assert session.state.error is None and np.all(np.isfinite(session.state.q))
            # The arm is drawn where it went: a slim arm 5 cm on, at 2 m, changes less
            # of the view than a whole robot does.
            page.wait_for(
                lambda im: changed_fraction(Page.view(im), Page.view(start)) > ARM_MOVED,
                "the arm moved",
            )
            page.shot(artefacts / "live_panda_after.png")
        finally:
            page.close()
