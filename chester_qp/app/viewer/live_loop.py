"""The live session's clock: a control thread stepping at ``dt`` and a frame thread
sending at ``fps``.

:class:`RealTimeLoop` knows nothing of controllers or pages: it calls a ``step``
function every ``dt`` and a ``publish`` function every ``1/fps``, each in a thread of
its own, so that drawing a frame never delays a step. What makes the loop quick to
answer the user is :meth:`RealTimeLoop.wake`: a change (a new goal) wakes the control
thread at once, instead of at its next tick, and the frame showing the step that
used the change is sent from the control thread right after that step, without
waiting for the frame thread's tick or a hand-over to it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

__all__ = ["RealTimeLoop"]

#: How far behind its ticks the control thread may fall before it drops the backlog (s).
_BACKLOG = 0.1


class RealTimeLoop:
    """Step at ``dt`` and publish at ``fps``, in two daemon threads.

    Parameters
    ----------
    dt
        Seconds between two steps.
    fps
        Frames per second, at most.
    step
        Called every ``dt`` (and at once after :meth:`wake`); returns whether it used
        a change, when a frame is sent at once.
    publish
        Sends one frame; called from either thread (it must lock what it shares).
    """

    def __init__(
        self,
        dt: float,
        fps: float,
        step: Callable[[], bool],
        publish: Callable[[], None],
    ) -> None:
        self.dt = float(dt)
        self.period = 1.0 / float(fps)
        self._step = step
        self._publish = publish
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def running(self) -> bool:
        """Whether the threads were started (and not stopped)."""
        return bool(self._threads) and not self._stop.is_set()

    def start(self) -> None:
        """Start both threads (once)."""
        if self._threads:
            return
        self._threads = [
            threading.Thread(target=self._control, name="chester_qp-live", daemon=True),
            threading.Thread(target=self._frames, name="chester_qp-live-frames", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def wake(self) -> None:
        """Step now rather than at the next tick (a change is waiting)."""
        self._wake.set()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop both threads and wait for them."""
        self._stop.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout=timeout)

    def _control(self) -> None:
        tick = time.perf_counter()
        while not self._stop.is_set():
            if self._step():
                # The step used a change: the page sees it now. The next tick stays
                # where it was, so the clock does not drift by the frame's time.
                self._publish()
            tick += self.dt
            now = time.perf_counter()
            if now - tick > _BACKLOG:  # far behind (a slow machine): drop the backlog
                tick = now
            if self._wake.wait(max(tick - now, 0.0)):
                # Cleared before the step, which takes every change queued so far.
                self._wake.clear()
                # An early step: the following ones keep ``dt`` apart from it.
                tick = time.perf_counter()

    def _frames(self) -> None:
        tick = time.perf_counter()
        while not self._stop.is_set():
            self._publish()
            tick += self.period
            wait = tick - time.perf_counter()
            if wait > 0:
                self._stop.wait(wait)
            else:
                tick = time.perf_counter()
