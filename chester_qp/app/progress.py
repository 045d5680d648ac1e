"""A one-line progress bar on stderr for runs and renders, with no dependency.

It stays silent for work that finishes quickly: the bar appears only once the work
has taken ``delay`` seconds, so short runs (and test suites) print nothing.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """Progress of a counted piece of work, drawn in place on a terminal.

    An instance is a callable ``bar(done, total)``, the signature that
    :meth:`chester_qp.Scenario.run` expects of its ``progress`` argument.

    Parameters
    ----------
    label
        What is being done (``"run hqp"``, ``"render"``), printed before the bar.
    stream
        Where to draw; stderr by default, so that printed tables stay clean on stdout.
    delay
        Seconds of work before the bar first appears.
    enabled
        Draw at all; ``False`` for a silent bar.
    width
        Characters of the bar itself.
    eta
        Also show the time left, from the rate so far.

    Attributes
    ----------
    note
        Text drawn after the counts (``"3 failed"``); empty by default.

    Examples
    --------
    >>> bar = ProgressBar("run hqp")
    >>> rollout = scenario.run(progress=bar)  # doctest: +SKIP
    >>> bar.close()  # doctest: +SKIP
    """

    def __init__(
        self,
        label: str,
        stream: TextIO | None = None,
        delay: float = 1.0,
        enabled: bool = True,
        width: int = 30,
        eta: bool = False,
    ) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = float(delay)
        self.enabled = enabled
        self.width = int(width)
        self.eta = eta
        self.note = ""
        self._start = time.perf_counter()
        self._last_draw = -1.0
        self._shown = False
        # Carriage-return redraws garble log files; elsewhere only the final line is written.
        isatty = getattr(self.stream, "isatty", None)
        self._interactive = bool(isatty and isatty())
        self._done, self._total = 0, 0

    def __call__(self, done: int, total: int) -> None:
        """Record that ``done`` of ``total`` units are finished (and redraw, at most 10 Hz)."""
        self._done, self._total = done, total
        if not self.enabled or not self._interactive:
            return
        now = time.perf_counter() - self._start
        if now < self.delay or (now - self._last_draw < 0.1 and done < total):
            return
        self._last_draw = now
        self._shown = True
        self.stream.write("\r" + self._line(now))
        self.stream.flush()

    def _line(self, elapsed: float) -> str:
        fraction = self._done / self._total if self._total else 1.0
        filled = round(self.width * fraction)
        bar = "#" * filled + "-" * (self.width - filled)
        line = (
            f"{self.label} [{bar}] {100 * fraction:3.0f}% "
            f"{self._done}/{self._total} {elapsed:5.1f} s"
        )
        if self.eta and 0 < self._done < self._total:
            line += f", {elapsed * (self._total - self._done) / self._done:.0f} s left"
        return line + (f"  {self.note}" if self.note else "")

    def close(self) -> None:
        """End the line; prints a final line if the work was slow enough to be shown."""
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._start
        if self._shown:
            self.stream.write("\r" + self._line(elapsed) + "\n")
        elif elapsed >= self.delay:
            self.stream.write(self._line(elapsed) + "\n")
        self.stream.flush()
        self._shown = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
