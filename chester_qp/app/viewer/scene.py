"""A robot in a viser scene, posed from a configuration.

:class:`RobotScene` adds the robot's visual shapes (:mod:`.geometry`) once, as
instanced meshes (one per group of like shapes), and afterwards only moves them: a
frame sends the geoms' poses after MuJoCo's forward kinematics, never a mesh.
A second scene of the same robot, see-through, is a ghost (another run beside the
first). :class:`Floor` is the model's ground as a grid, where the model has it or
following the robot down, as the video's floor does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from ...model.robot import Robot
from ..camera import FLOORS, CameraSettings
from ..render import lowest_point, visible_robot_geoms
from .geometry import ShapeGroup, shape_groups, visual_shapes

__all__ = ["Floor", "RobotScene", "camera_pose", "instance_colours"]


def instance_colours(rgb: np.ndarray) -> np.ndarray:
    """``(N, 3)`` uint8 colours for viser's instanced meshes from sRGB colours in [0, 1].

    viser's client applies per-instance colours as linear values (three.js converts
    linear to sRGB on output), where a plain mesh's colour is taken as sRGB: the
    colours are converted to linear first, so that an instance shows the colour the
    video shows.
    """
    rgb = np.clip(np.asarray(rgb, dtype=float), 0.0, 1.0)
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return np.round(255 * linear).astype(np.uint8)


class RobotScene:
    """The robot drawn in a viser scene: one instanced mesh per group of like shapes.

    Parameters
    ----------
    server
        A ``viser.ViserServer`` (see :func:`~chester_qp.app.viewer.server.start_server`).
    robot
        The robot.
    name
        The scene-tree folder of its nodes (``"/robot"``).
    opacity
        None for the shapes' own opacity; a number in (0, 1) draws a see-through ghost.
    tint
        An RGB colour (0–255) every shape takes instead of its own (a ghost's), or
        None.
    groups
        The shape groups to draw (default :func:`~.geometry.shape_groups` of the
        robot's model; another scene of the same robot may share them).

    Notes
    -----
    A frame sends, per group, the instances' positions and orientations (MuJoCo's
    ``geom_xpos`` and ``geom_xmat`` after forward kinematics): for Chester three
    groups (boxes, cylinders, spheres), six arrays, whatever the number of bodies.
    viser sends nothing for an array that did not change.
    """

    def __init__(
        self,
        server: Any,
        robot: Robot,
        name: str = "/robot",
        opacity: float | None = None,
        tint: tuple[int, int, int] | None = None,
        groups: Sequence[ShapeGroup] | None = None,
    ) -> None:
        self.server = server
        self.robot = robot
        self.name = name.rstrip("/")
        model = robot.mj_model
        self.shapes = visual_shapes(model)
        self.groups = list(groups) if groups is not None else shape_groups(model)
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)
        self._visible = visible_robot_geoms(model)
        self._nodes = []
        for group in self.groups:
            colours = instance_colours(
                group.rgba[:, :3] if tint is None else np.array([tint]) / 255
            )
            if tint is not None:
                colours = np.repeat(colours, group.geoms.size, axis=0)
            alpha = group.rgba[:, 3]
            positions, wxyzs = self._poses(group)
            self._nodes.append(
                server.scene.add_batched_meshes_simple(
                    f"{self.name}/{group.key}",
                    group.vertices,
                    group.faces,
                    batched_wxyzs=wxyzs,
                    batched_positions=positions,
                    batched_scales=group.scales.astype(np.float32),
                    batched_colors=colours,
                    batched_opacities=None if np.all(alpha >= 1) else alpha.astype(np.float32),
                    opacity=opacity,
                    lod="off",
                    cast_shadow=opacity is None,
                    receive_shadow=opacity is None,
                )
            )
        self.q: np.ndarray | None = None

    def _poses(self, group: ShapeGroup) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(N, 3)`` and quaternions ``(N, 4)`` of a group's geoms."""
        positions = np.array(self.data.geom_xpos[group.geoms], dtype=np.float32)
        wxyzs = np.zeros((group.geoms.size, 4))
        for i, g in enumerate(group.geoms):
            mujoco.mju_mat2Quat(wxyzs[i], self.data.geom_xmat[g])
        return positions, wxyzs.astype(np.float32)

    @property
    def updates(self) -> int:
        """Arrays one :meth:`show` sends at most (positions and orientations per group)."""
        return 2 * len(self.groups)

    def pose(self, q: np.ndarray) -> None:
        """Forward kinematics of ``q`` into :attr:`data`, without sending anything."""
        self.data.qpos[:] = self.robot.check_configuration(q)
        mujoco.mj_kinematics(self.robot.mj_model, self.data)
        self.q = np.array(q, dtype=float)

    def show(self, q: np.ndarray) -> None:
        """Pose every shape at ``q`` in the page (one batch of messages)."""
        self.pose(q)
        with self.server.atomic():
            for node, group in zip(self._nodes, self.groups):
                positions, wxyzs = self._poses(group)
                node.batched_positions = positions
                node.batched_wxyzs = wxyzs

    def body_position(self, body: str) -> np.ndarray:
        """World position of a body as last posed."""
        return self.data.xpos[self.robot.body_id(body)].copy()

    def lowest_point(self) -> float:
        """World height of the lowest point of the robot's visible shapes, as last posed."""
        return lowest_point(self.robot.mj_model, self.data, self._visible)

    def set_visible(self, visible: bool) -> None:
        """Show or hide the robot."""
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
