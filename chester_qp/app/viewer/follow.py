"""Following the robot: the scene is carried so that a body of the robot stays in view.

The skate travels six metres along its path; a camera left where it started would
soon show an empty floor. Rather than move the pages' cameras (which the pages
themselves move as the user orbits), every node of the scene hangs under one root,
:data:`ROOT`, which :class:`Follower` shifts horizontally by the body's position:
the body stays above the origin the cameras look at, and the user's orbit and zoom
are left alone. Nodes under the root keep world coordinates (a gizmo dragged there
reports a world position).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..camera import CameraSettings
from .scene import camera_pose

__all__ = ["ROOT", "Follower"]

#: The scene-tree node every drawn node hangs under.
ROOT = "/world"


class Follower:
    """Keep a body above the origin of the pages' view.

    Parameters
    ----------
    server
        The viser server.
    settings
        The view pages open with (the scenario's video camera, about the body).
    start
        The body's world position at the first frame.
    """

    def __init__(self, server: Any, settings: CameraSettings, start: np.ndarray) -> None:
        self.server = server
        self.settings = settings
        self.enabled = True
        self.root = server.scene.add_frame(ROOT, show_axes=False)
        self.shift = np.zeros(3)
        self.move(start)
        position, look_at = camera_pose(settings, np.asarray(start, dtype=float) + self.shift)
        server.initial_camera.position = tuple(position)
        server.initial_camera.look_at = tuple(look_at)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    def move(self, body: np.ndarray) -> None:
        """The body is at ``body`` (world): shift the scene to keep it above the origin."""
        body = np.asarray(body, dtype=float)
        shift = np.array([-body[0], -body[1], 0.0]) if self.enabled else np.zeros(3)
        if not np.array_equal(shift, self.shift):
            self.shift = shift
            self.root.position = shift
