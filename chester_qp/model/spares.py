"""One object of a model per thread, kept by one user of it for the next.

A run allocates MuJoCo data (its controller's, its record's) that a new ``MjData``
clears in full, about 1 ms for Chester's. A run done with it leaves it here
(:meth:`ThreadSpare.leave`), and the thread's next run of the same model takes it
(:meth:`ThreadSpare.take`) instead of allocating: one object per thread and spare, so
runs in several threads never share one, and one taker at a time (taking it empties
the spare until it is left again).
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

import mujoco

__all__ = ["ThreadSpare"]

T = TypeVar("T")


class ThreadSpare(Generic[T]):
    """This thread's one spare object of a model, if any."""

    def __init__(self) -> None:
        self._local = threading.local()

    def take(self, model: mujoco.MjModel) -> T | None:
        """The spare left for ``model`` in this thread, now the caller's alone, or None
        (none left, or one of another model, which stays)."""
        kept = getattr(self._local, "kept", None)
        if kept is None or kept[0] is not model:
            return None
        self._local.kept = None
        return kept[1]

    def leave(self, model: mujoco.MjModel, spare: T) -> None:
        """Leave ``spare``, an object of ``model`` its user is done with, to this
        thread's next :meth:`take` of ``model`` (in place of any spare before it)."""
        self._local.kept = (model, spare)
