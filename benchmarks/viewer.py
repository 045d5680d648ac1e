"""The live viewer as a page sees it: updates per second received while the controller
runs at 100 Hz on Chester, and the delay from a goal typed in the page to the robot's
response arriving in it.

A :class:`~chester_qp.app.viewer.live.LiveSession` runs the skate (``dt`` = 10 ms) and
serves its page to a headless Chromium (Debian's, WebGL on SwiftShader). Playwright
hands this script every WebSocket message the page receives (viser's client keeps its
socket in a worker, out of reach of page scripts), as it arrives; the script notes
the time and decodes the message (viser's wire format: zstd-compressed msgpack) to
tell which carry a pose of the robot. The arrival time so taken is an upper bound:
it includes Playwright's own relay from the browser.

- **Rate**: over ``--seconds`` windows (``--repeats`` of them), the messages carrying a
  pose of the robot's base received per second, the controller steps per second
  taken, and the frames per second the session sent.
- **Delay**: with the scenario's motion stopped (the robot still), a new height is
  typed into the front right toe's goal field (an input event dispatched in the page,
  timed there with the machine's clock); the delay is from that event to the arrival
  of the first message in which the toe's point has moved by more than 0.5 mm (the
  robot responding), split at the moment the session received the goal. Goals
  alternate ±20 mm, ``--trials`` of them.

Goals: at least 30 updates per second, a response within 50 ms.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._common import default_output, machine_line, markdown_table, write_table

_TYPE = """(input, value) => {
  const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
  const start = Date.now();  // the machine's clock, as time.time() reads it
  setter.call(input, value);
  input.dispatchEvent(new Event("input", { bubbles: true }));
  return start;
}"""
ROBOT = "/world/robot/"
#: The tracked points' markers: where each point task's point is, every frame.
POINTS = "/world/goals/points"
#: One of Chester's shape groups: each update of its poses is one frame of the robot.
BOXES = ROBOT + "box"
TOE = "front_right_toe"


def _decode(payload: bytes) -> list[dict]:
    import msgspec
    import zstandard

    size = int.from_bytes(payload[:8], "little")
    compressed = int.from_bytes(payload[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(
        payload[16 : 16 + compressed], max_output_size=size
    )
    decoded = msgspec.msgpack.decode(inner)
    # The arrays follow the msgpack, each 8-byte aligned; placeholders name them.
    buffers, offset = [], 16 + compressed
    for length in decoded["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(payload[offset : offset + length])
        offset += length

    def arrays(value):
        if isinstance(value, dict):
            if "__binary_index" in value and "dtype" in value:
                return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"])
            return {k: arrays(v) for k, v in value.items()}
        if isinstance(value, list):
            return [arrays(v) for v in value]
        return value

    return arrays(list(decoded["messages"]))


def _robot_frames(messages: list[dict]) -> int:
    """How many poses of the robot's boxes a message carries (a message may hold
    several frames)."""
    return sum(
        1
        for m in messages
        if m.get("name") == BOXES and "batched_positions" in m.get("updates", {})
    )


def _toe(messages: list[dict], index: int) -> np.ndarray | None:
    """The front right toe's position in a message's update of the point markers."""
    for m in messages:
        if m.get("name") == POINTS and "batched_positions" in m.get("updates", {}):
            return np.asarray(m["updates"]["batched_positions"], dtype=float).reshape(-1, 3)[index]
    return None


def _moves_robot(messages: list[dict]) -> bool:
    """Whether a message moves the robot: an update of its shapes' poses (viser sends
    one only when a pose changed)."""
    return any(
        str(m.get("name", "")).startswith(ROBOT) and "batched_positions" in m.get("updates", {})
        for m in messages
    )


class Recorder:
    """The page's messages: their arrival times (epoch s) and decoded contents."""

    def __init__(self, page) -> None:
        self.page = page
        self.payloads: list[bytes] = []
        self.arrivals: list[float] = []
        self._decoded: list[list[dict]] = []
        page.on("websocket", lambda ws: ws.on("framereceived", self._received))

    def _received(self, payload) -> None:
        if isinstance(payload, bytes):
            self.arrivals.append(time.time())
            self.payloads.append(payload)

    def messages(self) -> list[tuple[float, list[dict]]]:
        count = len(self.payloads)
        while len(self._decoded) < count:  # each message decoded once
            self._decoded.append(_decode(self.payloads[len(self._decoded)]))
        return [(self.arrivals[i], self._decoded[i]) for i in range(count)]


def _rates(session, page, recorder, seconds: float, repeats: int) -> list[list[float]]:
    rows = []
    for _ in range(repeats):
        steps0, frames0, start = session.state.steps, session.state.frames, time.time()
        page.wait_for_timeout(seconds * 1e3)
        end = time.time()
        steps, frames = session.state.steps - steps0, session.state.frames - frames0
        page.wait_for_timeout(500)  # the last messages of the window arrive
        received = sum(
            _robot_frames(messages) for t, messages in recorder.messages() if start <= t <= end
        )
        span = end - start
        rows.append([received / span, steps / span, frames / span])
    return rows


def _inputs(page, name: str):
    label = page.locator("label", has_text=name).first
    first = page.locator(f'[id="{label.get_attribute("for")}"]')
    row = first.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
    return row.locator("input")


def _delays(session, page, recorder, trials: int) -> list[tuple[float, ...]]:
    received_at: list[float] = []
    steps_at: list[int] = []
    sent: list[tuple[float, int]] = []  # (time a frame went out, steps it shows)
    set_goal = session.set_goal

    def timed_set_goal(name, world):
        received_at.append(time.time())
        steps_at.append(session.state.steps)
        set_goal(name, world)

    session.set_goal = timed_set_goal  # type: ignore[method-assign]
    session.on_frame.append(lambda state: sent.append((time.time(), state.steps)))
    # The motion is stopped from Python: a click waits for the page's next input
    # frame, which a CPU-drawn canvas on a loaded machine may hold back for a minute.
    session.set_motion(False)
    while session.motion:
        page.wait_for_timeout(20)
    page.wait_for_timeout(1500)
    z_input = _inputs(page, TOE).nth(2)
    # The field keeps what was typed last: start from where the toe stands.
    point = session.goals.tracked_world(session.state.q, TOE)
    for i, value in enumerate(point):
        _inputs(page, TOE).nth(i).evaluate(_TYPE, f"{value:.4f}")
        page.wait_for_timeout(100)  # the page sends one change per 50 ms
    page.wait_for_timeout(1500)
    index = session.goals.names.index(TOE)
    out = []
    for trial in range(trials):
        height = float(point[2]) + (0.02 if trial % 2 == 0 else 0.0)
        before = len(recorder.messages())
        toes = [p for _, m in recorder.messages() if (p := _toe(m, index)) is not None]
        toe = toes[-1]
        still = not any(_moves_robot(m) for _, m in recorder.messages()[-10:])
        received_at.clear()
        # Typed as the page's own input event (React's value setter, then "input"),
        # timed in the page: Playwright's fill() first waits for the element to be
        # stable over animation frames, which SwiftShader draws slowly.
        start = z_input.evaluate(_TYPE, f"{height:.4f}") / 1e3
        response = None
        deadline = start + 5.0
        while response is None and time.time() < deadline:
            page.wait_for_timeout(2)
            for t, m in recorder.messages()[before:]:
                now = _toe(m, index)
                # The toe moving by more than 0.5 mm: a step towards the 20 mm goal
                # (the first step of gain 20/s at 10 ms closes 4 mm), not the
                # settling of the rest of the body.
                if now is not None and np.linalg.norm(now - toe) > 5e-4:
                    response = t
                    break
        if response is None or not received_at:  # counted, not timed
            out.append((np.nan, np.nan, np.nan, float(still)))
        else:
            # The first frame sent after the session had the goal that shows a step
            # taken after it: the response leaving the server.
            shown = next(
                (t for t, steps in list(sent) if t >= received_at[0] and steps > steps_at[0]),
                np.nan,
            )
            out.append((received_at[0] - start, shown - start, response - start, float(still)))
        page.wait_for_timeout(1500)  # the toe settles before the next goal
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of a rate window")
    parser.add_argument("--repeats", type=int, default=3, help="rate windows")
    parser.add_argument("--trials", type=int, default=10, help="goals typed for the delay")
    parser.add_argument("--fps", type=float, default=50.0, help="the session's frames per second")
    parser.add_argument("--output", type=Path, default=default_output("viewer"))
    args = parser.parse_args(argv)

    from playwright.sync_api import sync_playwright

    import chester_qp as cq
    from chester_qp.app.viewer.browser import launch_chromium
    from chester_qp.app.viewer.live import LiveSession

    with (
        LiveSession(cq.load_scenario("skate"), port=_free_port(), fps=args.fps) as session,
        sync_playwright() as playwright,
    ):
        browser = launch_chromium(playwright)
        page = browser.new_page(viewport={"width": 1000, "height": 650})
        # A loaded machine's CPU-drawn page answers Playwright slowly: no action times out.
        page.set_default_timeout(300_000)
        recorder = Recorder(page)
        page.goto(session.url, timeout=120_000)
        page.wait_for_selector("canvas", timeout=120_000)
        try:  # the notice that WebGL runs in software
            page.locator(".mantine-Notification-closeButton").first.click(timeout=20_000)
        except Exception:
            pass
        page.wait_for_timeout(5000)  # the scene is built and drawing
        rates = np.array(_rates(session, page, recorder, args.seconds, args.repeats))
        trials = np.array(_delays(session, page, recorder, args.trials))
        error = session.state.error
        browser.close()

    def spread(column: np.ndarray) -> str:
        return f"{column.min():.1f}–{column.max():.1f}"

    rate_rows = [
        [what, f"{np.median(rates[:, i]):.1f}", spread(rates[:, i]), goal]
        for i, (what, goal) in enumerate(
            [
                ("robot updates received by the page per s", "≥ 30"),
                ("controller steps per s (dt = 10 ms)", "100"),
                (f"frames sent per s (fps = {args.fps:g})", ""),
            ]
        )
    ]
    still = int(trials[:, 3].sum())
    missed = int(np.count_nonzero(np.isnan(trials[:, 2])))
    delays = trials[~np.isnan(trials[:, 2]), :3] * 1e3
    delay_rows = [
        [what, f"{np.nanmedian(delays[:, i]):.1f}", f"{np.nanpercentile(delays[:, i], 90):.1f}",
         f"{np.nanmax(delays[:, i]):.1f}", goal]
        for i, (what, goal) in enumerate(
            [("typed goal → session receives it (ms)", ""),
             ("typed goal → the server sends the robot's response (ms)", ""),
             ("typed goal → robot's response arrives in the page (ms)", "≤ 50")]
        )
    ]  # fmt: skip
    notes = [
        f"{args.repeats} windows of {args.seconds:g} s; {args.trials} goals typed (±20 mm); "
        f"the robot was still (no pose sent in the 10 messages before) in {still} of them; "
        f"{missed} goals brought no response within 5 s (left out of the delays).",
        "Headless Chromium with WebGL on SwiftShader (the CPU), on the same machine as the "
        "server; arrival = when Playwright relays the message to this script (an upper "
        "bound of when the page got it).",
        "The session stopped on an error: " + error
        if error
        else "The session ran without an error.",
        machine_line(),
    ]
    write_table(
        "Live viewer on Chester: rate",
        ["measure", "median", "range over windows", "goal"],
        rate_rows,
        args.output,
        notes,
        extra="## Live viewer on Chester: goal-to-response delay\n\n"
        + markdown_table(["measure", "median", "p90", "max", "goal"], delay_rows),
    )
    return 0


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


if __name__ == "__main__":
    sys.exit(main())
