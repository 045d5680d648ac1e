"""The replay's timeline: a time slider, play and pause, speed, and the clock that
plays it.

The slider holds the time shown; playing moves it on by the wall-clock time passed
times the speed, at most :attr:`Timeline.fps` times a second, in a thread of its own.
Whoever moves it (the user scrubbing, the clock, a script calling :meth:`Timeline.seek`)
ends in the one callback the viewer gave, with the time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ...errors import InvalidInputError, as_number

__all__ = ["SPEEDS", "Timeline"]

#: Playback speeds offered, as the dropdown shows them.
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


class Timeline:
    """Play, pause, speed and scrubbing over ``[0, duration]``.

    Parameters
    ----------
    server
        The viser server whose GUI gets the controls.
    duration, step
        The last time (s) and the slider's step (the log's ``dt``).
    show
        Called with the time (s) whenever it changes.
    fps
        How often, at most, playing moves the time on (per second).
    """

    def __init__(
        self,
        server: Any,
        duration: float,
        step: float,
        show: Callable[[float], None],
        fps: float = 30.0,
    ) -> None:
        self.duration = as_number(duration, "timeline duration", minimum=0.0)
        self.step = as_number(step, "timeline step", minimum=1e-9)
        self.fps = as_number(fps, "timeline fps", minimum=1.0)
        self._show = show
        self._lock = threading.Lock()
        self._playing = threading.Event()
        self._stop = threading.Event()
        gui = server.gui
        with gui.add_folder("Timeline"):
            self.slider = gui.add_slider(
                "time (s)", min=0.0, max=max(self.duration, self.step), step=self.step,
                initial_value=0.0,
            )  # fmt: skip
            self.play_button = gui.add_button("Play")
            self.pause_button = gui.add_button("Pause", visible=False)
            self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
            self.loop = gui.add_checkbox("loop", initial_value=True)
        self.slider.on_update(self._scrubbed)
        self.play_button.on_click(lambda _: self.play())
        self.pause_button.on_click(lambda _: self.pause())
        self._thread = threading.Thread(target=self._clock, name="chester_qp-timeline", daemon=True)
        self._thread.start()

    @property
    def time(self) -> float:
        """The time shown (s)."""
        return float(self.slider.value)

    @property
    def playing(self) -> bool:
        """Whether the clock is moving the time on."""
        return self._playing.is_set()

    def seek(self, t: float) -> None:
        """Show time ``t`` (clipped into the run)."""
        t = min(max(as_number(t, "time"), 0.0), self.duration)
        with self._lock:
            self.slider.value = t
            self._show(t)

    def play(self) -> None:
        """Start the clock (from the start when at the end)."""
        if self.time >= self.duration:
            self.seek(0.0)
        self.play_button.visible, self.pause_button.visible = False, True
        self._playing.set()

    def pause(self) -> None:
        """Stop the clock where it is."""
        self._playing.clear()
        self.play_button.visible, self.pause_button.visible = True, False

    def set_speed(self, speed: str) -> None:
        """Choose a playback speed of :data:`SPEEDS`."""
        if speed not in SPEEDS:
            raise InvalidInputError(f"unknown speed {speed!r}; valid choices: {', '.join(SPEEDS)}")
        self.speed.value = speed

    def close(self) -> None:
        """Stop the clock's thread."""
        self._stop.set()
        self._playing.set()  # wake it
        self._thread.join(timeout=2.0)

    def _scrubbed(self, event: Any) -> None:
        if event.client is None:  # set by the server (seek), already shown
            return
        with self._lock:
            self._show(float(self.slider.value))

    def _clock(self) -> None:
        last = time.perf_counter()
        while not self._stop.is_set():
            if not self._playing.is_set():
                self._playing.wait()
                last = time.perf_counter()
                continue
            time.sleep(1.0 / self.fps)
            now = time.perf_counter()
            t = self.time + (now - last) * float(self.speed.value)
            last = now
            if t >= self.duration:
                if self.loop.value:
                    t = 0.0
                else:
                    t = self.duration
                    self.pause()
            if not self._stop.is_set():
                self.seek(t)
