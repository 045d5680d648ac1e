"""Cameras that follow the robot: every page's camera moves by what a body moved.

The skate travels six metres along its path; a camera left where it started would
soon show an empty floor. Following moves each connected page's camera (its position
and the point it looks at) by the body's displacement since the last frame, so that
the view the user chose by orbiting and zooming is kept, only carried along.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..camera import CameraSettings
from .scene import camera_pose

__all__ = ["CameraFollower"]


class CameraFollower:
    """Carry every page's camera along with a body.

    Parameters
    ----------
    server
        The viser server.
    settings
        The view pages open with (the scenario's video camera).
    start
        The body's world position at the first frame.
    """

    def __init__(self, server: Any, settings: CameraSettings, start: np.ndarray) -> None:
        self.server = server
        self.settings = settings
        self.enabled = True
        self._last = np.asarray(start, dtype=float).copy()
        position, look_at = camera_pose(settings, self._last)
        server.initial_camera.position = tuple(position)
        server.initial_camera.look_at = tuple(look_at)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    def move(self, body: np.ndarray) -> None:
        """The body is now at ``body``: carry the cameras by its displacement."""
        body = np.asarray(body, dtype=float)
        delta = body - self._last
        self._last = body.copy()
        if not self.enabled or not np.any(delta):
            return
        for client in self.server.get_clients().values():
            try:
                position = np.asarray(client.camera.position)
            except AssertionError:  # viser's way of saying the page has not reported its camera yet
                continue
            # viser moves the point looked at with the position: the view is carried.
            client.camera.position = position + delta
