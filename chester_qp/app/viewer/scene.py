"""A robot in a viser scene: one node per body, posed from a configuration.

:class:`RobotScene` adds the robot's visual shapes (:mod:`.geometry`) once, each under
its body's node, and afterwards only moves the bodies: a frame sends one pose per
body (its ``xpos`` and ``xquat`` after MuJoCo's forward kinematics), never a mesh.
A second scene of the same robot, see-through, is a ghost (another run beside the
first). :class:`Floor` is the model's ground as a grid, where the model has it or
following the robot down, as the video's floor does.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from ...model.robot import Robot
from ..camera import FLOORS, CameraSettings
from ..render import lowest_point, visible_robot_geoms
from .geometry import VisualShapes, visual_shapes

__all__ = ["Floor", "RobotScene", "camera_pose"]


def _rgb(rgba: tuple[float, ...]) -> tuple[int, int, int]:
    red, green, blue = (round(255 * c) for c in rgba[:3])
    return red, green, blue


def _own_opacity(rgba: tuple[float, ...]) -> float | None:
    """A shape's own opacity: None (solid) unless its alpha is below 1."""
    return rgba[3] if rgba[3] < 1 else None


class RobotScene:
    """The robot drawn in a viser scene, one node per body.

    Parameters
    ----------
    server
        A ``viser.ViserServer`` (see :func:`~chester_qp.app.viewer.server.start_server`).
    robot
        The robot.
    name
        The scene-tree folder of its nodes (``"/robot"``).
    opacity
        None for solid shapes; a number in (0, 1) draws a see-through ghost.
    tint
        An RGB colour (0–255) every shape takes instead of its own (a ghost's), or
        None.
    shapes
        The shapes to draw (default :func:`~.geometry.visual_shapes` of the robot).
    """

    def __init__(
        self,
        server: Any,
        robot: Robot,
        name: str = "/robot",
        opacity: float | None = None,
        tint: tuple[int, int, int] | None = None,
        shapes: VisualShapes | None = None,
    ) -> None:
        self.server = server
        self.robot = robot
        self.name = name.rstrip("/")
        self.shapes = shapes if shapes is not None else visual_shapes(robot.mj_model)
        self.data = mujoco.MjData(robot.mj_model)
        self._bodies = np.array(self.shapes.bodies, dtype=int)
        self._visible = visible_robot_geoms(robot.mj_model)
        body_names = robot.body_names
        self._nodes = []
        for body in self._bodies:
            self._nodes.append(
                server.scene.add_frame(f"{self.name}/{body_names[body]}", show_axes=False)
            )
        for shape in self.shapes.shapes:
            server.scene.add_mesh_simple(
                f"{self.name}/{body_names[shape.body]}/{shape.name}",
                shape.vertices,
                shape.faces,
                color=tint if tint is not None else _rgb(shape.rgba),
                opacity=opacity
                if opacity is not None
                else (shape.rgba[3] if shape.rgba[3] < 1 else None),
                flat_shading=False,
                cast_shadow=opacity is None,
                receive_shadow=opacity is None,
            )
        self.q: np.ndarray | None = None

    @property
    def updates(self) -> int:
        """Pose messages one :meth:`show` sends (one per drawn body)."""
        return int(self._bodies.size)

    def pose(self, q: np.ndarray) -> None:
        """Forward kinematics of ``q`` into :attr:`data`, without sending anything."""
        self.data.qpos[:] = self.robot.check_configuration(q)
        mujoco.mj_kinematics(self.robot.mj_model, self.data)
        self.q = np.array(q, dtype=float)

    def show(self, q: np.ndarray) -> None:
        """Pose every body at ``q`` in the page (one batch of pose messages)."""
        self.pose(q)
        xpos, xquat = self.data.xpos, self.data.xquat
        with self.server.atomic():
            for node, body in zip(self._nodes, self._bodies):
                node.position = xpos[body]
                node.wxyz = xquat[body]

    def body_position(self, body: str) -> np.ndarray:
        """World position of a body as last posed."""
        return self.data.xpos[self.robot.body_id(body)].copy()

    def lowest_point(self) -> float:
        """World height of the lowest point of the robot's visible shapes, as last posed."""
        return lowest_point(self.robot.mj_model, self.data, self._visible)

    def set_visible(self, visible: bool) -> None:
        """Show or hide every node of the robot."""
        for node in self._nodes:
            node.visible = bool(visible)


class Floor:
    """The ground as a grid: where the model has it, or following the robot.

    Parameters
    ----------
    server
        The viser server.
    height
        The floor's height (world z, m) when fixed.
    mode
        ``"fixed"`` or ``"follow"`` (:data:`~chester_qp.app.camera.FLOORS`): follow
        keeps the grid just under the robot's lowest point and centred under it (in
        whole cells, so that the lines stay put on the ground while the robot
        travels).
    size
        The side of the grid (m).
    name
        Its node in the scene tree.
    """

    #: The side of a grid cell (m).
    CELL = 0.25

    def __init__(
        self,
        server: Any,
        height: float,
        mode: str = "fixed",
        size: float = 8.0,
        name: str = "/floor",
    ) -> None:
        from ...errors import InvalidInputError

        if mode not in FLOORS:
            raise InvalidInputError(f"unknown floor {mode!r}; valid choices: {', '.join(FLOORS)}")
        self.mode = mode
        self.height = float(height)
        self.node = server.scene.add_grid(
            name,
            width=size,
            height=size,
            cell_size=self.CELL,
            section_size=1.0,
            cell_color=(185, 185, 185),
            section_color=(120, 120, 120),
            plane_color=(236, 236, 232),
            plane_opacity=1.0,
            position=(0.0, 0.0, self.height),
        )

    def place(self, scene: RobotScene, body: str) -> None:
        """Under ``scene``'s robot as last posed (follow), centred under ``body``."""
        centre = scene.body_position(body)
        x, y = (np.round(centre[:2] / self.CELL) * self.CELL).tolist()
        z = scene.lowest_point() - 1e-3 if self.mode == "follow" else self.height
        self.node.position = (x, y, z)


def camera_pose(settings: CameraSettings, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a camera of :class:`~chester_qp.app.camera.CameraSettings` stands, looking
    at ``target``: ``(position, look_at)``, with MuJoCo's azimuth and elevation (the
    video's view)."""
    azimuth, elevation = np.radians(settings.azimuth), np.radians(settings.elevation)
    forward = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    target = np.asarray(target, dtype=float)
    return target - settings.distance * forward, target
