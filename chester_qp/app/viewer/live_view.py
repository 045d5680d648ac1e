"""What the page shows of a live session: the robot, its floor, the goals, the panel.

:class:`LiveView` builds the scene once (the scene's root that follows the robot,
the robot's shapes, the floor, the goal markers, the panel) and then sends one
frame per :meth:`LiveView.show`: everything a frame changes goes in one atomic
block of viser messages, flushed at once.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from ..camera import CameraSettings
from .follow import ROOT, Follower
from .goals import PointGoals
from .held_goals import HeldGoals
from .live_panel import LivePanel
from .markers import GoalMarkers
from .scene import Floor, RobotScene

if TYPE_CHECKING:
    from .live import LiveSession

__all__ = ["LiveView"]


class LiveView:
    """The scene and panel of a :class:`~chester_qp.app.viewer.live.LiveSession`.

    Parameters
    ----------
    server
        The viser server.
    session
        The session shown (its robot, scenario and goals; the panel acts on it).
    """

    def __init__(self, server: Any, session: LiveSession) -> None:
        self.server = server
        self.camera = CameraSettings.from_mapping(session.scenario.render.get("camera"))
        self.goals = PointGoals(session.scenario)  # kinematics of its own: one thread at a time
        origin = session.robot.frame_pose(session.state.q, self.camera.body)[0]
        self.follower = Follower(server, self.camera, origin)  # first: the root of the rest
        self.scene = RobotScene(server, session.robot, f"{ROOT}/robot")
        floor = session.scenario.render.get("floor", "fixed")
        self.floor = Floor(server, self.scene.shapes.floor_height, floor, name=f"{ROOT}/floor")
        self.markers = GoalMarkers(server, self.goals.names, f"{ROOT}/goals")
        self.panel = LivePanel(server, session)
        # Frames are sent from the control thread (after a change) and the frame thread.
        self._lock = threading.Lock()

    def show(self, q: np.ndarray, t: float, held: HeldGoals) -> None:
        """Send one frame: the robot at ``q``, the goals at time ``t`` (``held``'s
        where the user holds them), the tracked points and the panel."""
        with self._lock, self.server.atomic():
            # One atomic block: viser wakes its sending loop once per frame, not once
            # per changed node (each wake is a hand-over of the interpreter lock).
            self.scene.show(q)
            self.floor.place(self.scene, self.camera.body)
            holding = held.copy()
            goals = held.world(self.goals, q, t, holding)
            points = {n: self.goals.tracked_world(q, n) for n in self.goals.names}
            self.markers.show(goals, points)
            self.panel.show(goals, holding)
            self.follower.move(self.scene.body_position(self.camera.body))
        self.server.flush()  # now, not at the end of viser's sending window
