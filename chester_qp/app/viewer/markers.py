"""Goal markers: a sphere at every point task's goal, a smaller one at its point, and
the traces both leave over a run.

Colours tell the tasks apart (one per task, in turn); the goal is the larger, paler
sphere, the tracked point the smaller, darker one. All goals are instances of one
sphere mesh, all points of another, so that a frame moves them with two arrays. A
trace is a polyline of line segments; a jump longer than :data:`MAX_SEGMENT` (the
skate's wrap-around from the end of its path back to the start) is left out rather
than drawn across the floor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from .geometry import primitive_mesh
from .scene import instance_colours

__all__ = ["MAX_SEGMENT", "TASK_COLOURS", "GoalMarkers", "trace_segments"]

#: Task colours (RGB 0–255), one per point task in turn.
TASK_COLOURS = (
    (230, 60, 50),
    (40, 120, 220),
    (30, 170, 80),
    (240, 150, 20),
    (150, 80, 200),
    (20, 170, 180),
)
#: Longest step of a trace drawn as a segment (m).
MAX_SEGMENT = 0.25


def _pale(colour: tuple[int, int, int]) -> tuple[int, int, int]:
    r, g, b = (int(c + 0.45 * (255 - c)) for c in colour)
    return r, g, b


def trace_segments(points: np.ndarray, max_segment: float = MAX_SEGMENT) -> np.ndarray:
    """``(S, 2, 3)`` segments between consecutive ``points`` ``(N, 3)``, without the
    jumps longer than ``max_segment``."""
    points = np.asarray(points, dtype=float)
    if points.shape[0] < 2:
        return np.zeros((0, 2, 3))
    segments = np.stack([points[:-1], points[1:]], axis=1)
    keep = np.linalg.norm(points[1:] - points[:-1], axis=1) <= max_segment
    return segments[keep]


class GoalMarkers:
    """Spheres at the goals and points of named tasks.

    Parameters
    ----------
    server
        The viser server.
    names
        The point tasks.
    name
        The scene-tree folder of the markers.
    radius
        The goal spheres' radius (m); the point's is half of it.
    """

    def __init__(
        self, server: Any, names: Sequence[str], name: str = "/goals", radius: float = 0.012
    ) -> None:
        self.server = server
        self.name = root = name.rstrip("/")
        self.names = list(names)
        self.colours = {n: TASK_COLOURS[i % len(TASK_COLOURS)] for i, n in enumerate(self.names)}
        self.traces: list[Any] = []
        # One instanced sphere for the goals and one for the points: a frame is two
        # arrays of positions, whatever the number of tasks.
        sphere = primitive_mesh(int(mujoco.mjtGeom.mjGEOM_SPHERE), [1.0, 0.0, 0.0])
        assert sphere is not None  # a sphere is a primitive
        vertices, faces = sphere
        count = max(len(self.names), 1)
        own = [self.colours[n] for n in self.names] or [(0, 0, 0)]
        colours = instance_colours(np.array(own) / 255)
        pale = instance_colours(np.array([_pale(c) for c in own]) / 255)
        self._positions = {
            "goal": np.zeros((count, 3), dtype=np.float32),
            "point": np.zeros((count, 3), dtype=np.float32),
        }
        self.nodes = {
            kind: server.scene.add_batched_meshes_simple(
                f"{root}/{kind}s",
                vertices.astype(np.float32),
                faces,
                batched_wxyzs=np.tile(np.array([1.0, 0, 0, 0], dtype=np.float32), (count, 1)),
                batched_positions=self._positions[kind],
                batched_scales=np.full(count, size, dtype=np.float32),
                batched_colors=colour,
                opacity=opacity,
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
            )
            for kind, size, colour, opacity in (
                ("goal", radius, pale, 0.8),
                ("point", 0.5 * radius, colours, None),
            )
        }

    def show(self, goals: Mapping[str, np.ndarray], points: Mapping[str, np.ndarray]) -> None:
        """Place the spheres (world positions by task; a missing task stays)."""
        with self.server.atomic():
            for kind, given in (("goal", goals), ("point", points)):
                positions = self._positions[kind].copy()
                for name, position in given.items():
                    positions[self.names.index(name)] = position
                self._positions[kind] = positions
                self.nodes[kind].batched_positions = positions

    def add_traces(self, goals: Mapping[str, np.ndarray], points: Mapping[str, np.ndarray]) -> None:
        """Draw each task's goal trace (pale, thin) and point trace (its colour)."""
        for name in self.names:
            for kind, track, colour, width in (
                ("goal", goals.get(name), _pale(self.colours[name]), 0.002),
                ("point", points.get(name), self.colours[name], 0.003),
            ):
                if track is None:
                    continue
                segments = trace_segments(track)
                if segments.shape[0]:
                    self.traces.append(
                        self.server.scene.add_line_segments(
                            f"{self.name}/{name}/{kind}_trace", segments, colour, thickness=width
                        )
                    )

    def set_traces_visible(self, visible: bool) -> None:
        """Show or hide the traces."""
        for trace in self.traces:
            trace.visible = bool(visible)
