"""The robot's visual shapes, as triangle meshes in their bodies' frames.

The browser draws what the video draws: the geoms of :data:`~chester_qp.app.render.VISIBLE_GROUPS`
that belong to a body of the robot (not the world's floor), each with its colour (the
geom's ``rgba``, or its material's where the geom keeps MuJoCo's default grey). Every
shape is a mesh placed in its body's frame, so that a frame only moves the bodies:

- ``mesh`` geoms: the model's own vertices and faces (``mesh_vert``, ``mesh_face``);
- primitives (box, sphere, capsule, cylinder, ellipsoid) tessellated with trimesh
  from MuJoCo's sizes (half extents, radii, half lengths along the geom's z).

For drawing, :func:`shape_groups` gathers the same geoms into groups that share one
mesh (every box is a unit box scaled per geom, likewise spheres, ellipsoids and
cylinders; a capsule or a model mesh is its own mesh), so that a frame is a few
arrays of geom poses (MuJoCo's ``geom_xpos`` and ``geom_xmat``) rather than a message
per body.

Planes and height fields are ground, drawn by the scene as its floor; geoms of other
types (lines, arrows, SDFs) are left out and listed in :attr:`VisualShapes.skipped`.
Textures are not drawn: a textured geom shows its material's colour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..render import VISIBLE_GROUPS

__all__ = [
    "DEFAULT_RGBA",
    "Shape",
    "ShapeGroup",
    "VisualShapes",
    "primitive_mesh",
    "shape_groups",
    "visual_shapes",
]

#: MuJoCo's default geom colour: a geom with a material and this colour shows the
#: material's.
DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
_GEOM = mujoco.mjtGeom


@dataclass(frozen=True)
class Shape:
    """One visual geom as a mesh in its body's frame.

    Attributes
    ----------
    geom, body
        MuJoCo ids of the geom and of its body.
    name
        The geom's name, or ``geom{id}``.
    vertices, faces
        ``(V, 3)`` float32 vertices in the body's frame and ``(F, 3)`` uint32 faces.
    rgba
        Colour and opacity, each in [0, 1].
    """

    geom: int
    body: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class VisualShapes:
    """Every visual shape of a model, and what was left out.

    Attributes
    ----------
    shapes
        The robot's shapes, in geom order.
    floor
        The geom id of the ground (a plane or height field of the world body), or -1.
    floor_height
        Its height (world z, m); 0 without a floor.
    skipped
        Names of visible geoms of a type the browser does not draw.
    """

    shapes: list[Shape]
    floor: int = -1
    floor_height: float = 0.0
    skipped: list[str] = field(default_factory=list)

    @property
    def bodies(self) -> list[int]:
        """The bodies that carry at least one shape, in id order."""
        return sorted({s.body for s in self.shapes})


def primitive_mesh(
    geom_type: int, size: np.ndarray | Sequence[float]
) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and faces of a MuJoCo primitive in its geom's frame, or None.

    Parameters
    ----------
    geom_type
        A ``mujoco.mjtGeom`` value.
    size
        The geom's ``geom_size`` row (MuJoCo's meaning for that type).
    """
    import trimesh

    geom_type = int(geom_type)
    if geom_type == _GEOM.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2.0 * np.asarray(size[:3]))
    elif geom_type == _GEOM.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=float(size[0]))
    elif geom_type == _GEOM.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(np.asarray(size[:3]))
    elif geom_type == _GEOM.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2.0 * float(size[1]), radius=float(size[0]))
    elif geom_type == _GEOM.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(
            radius=float(size[0]), height=2.0 * float(size[1]), sections=24
        )
    else:
        return None
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.uint32)


def _geom_mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The geom's mesh in its own frame."""
    if int(model.geom_type[g]) == int(_GEOM.mjGEOM_MESH):
        m = int(model.geom_dataid[g])
        start, count = model.mesh_vertadr[m], model.mesh_vertnum[m]
        fstart, fcount = model.mesh_faceadr[m], model.mesh_facenum[m]
        vertices = np.array(model.mesh_vert[start : start + count], dtype=float)
        return vertices, np.array(model.mesh_face[fstart : fstart + fcount], dtype=np.uint32)
    return primitive_mesh(int(model.geom_type[g]), model.geom_size[g])


def _rgba(model: mujoco.MjModel, g: int) -> tuple[float, float, float, float]:
    rgba = model.geom_rgba[g]
    material = int(model.geom_matid[g])
    if material >= 0 and np.allclose(rgba, DEFAULT_RGBA):
        rgba = model.mat_rgba[material]
    r, gr, b, a = (float(np.clip(v, 0.0, 1.0)) for v in rgba)
    return r, gr, b, a


def visual_shapes(model: mujoco.MjModel) -> VisualShapes:
    """The visual shapes of ``model``'s robot and where its floor is.

    Parameters
    ----------
    model
        A compiled MuJoCo model (a :class:`~chester_qp.Robot`'s ``mj_model``).

    Returns
    -------
    VisualShapes
        One :class:`Shape` per visible robot geom, placed in its body's frame
        (``geom_pos``/``geom_quat`` applied to the geom's mesh). A robot without a
        geom in :data:`~chester_qp.app.render.VISIBLE_GROUPS` (a URDF whose visual
        meshes could not be loaded, only its collision shapes) is drawn from all
        its geoms: a robot shown by its collision shapes rather than not at all.
    """
    shapes: list[Shape] = []
    skipped: list[str] = []
    floor, floor_height = -1, 0.0
    ground = (int(_GEOM.mjGEOM_PLANE), int(_GEOM.mjGEOM_HFIELD))
    robot = model.geom_bodyid != 0
    drawn = np.isin(model.geom_group, VISIBLE_GROUPS)
    if not np.any(drawn & robot):
        drawn = np.ones(model.ngeom, dtype=bool)
    for g in range(model.ngeom):
        if not drawn[g]:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        body = int(model.geom_bodyid[g])
        if int(model.geom_type[g]) in ground:
            if body == 0 and floor < 0:
                floor, floor_height = g, float(model.geom_pos[g, 2])
            continue
        mesh = _geom_mesh(model, g)
        if mesh is None:
            skipped.append(name)
            continue
        vertices, faces = mesh
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, model.geom_quat[g])
        placed = vertices @ rotation.reshape(3, 3).T + model.geom_pos[g]
        shapes.append(
            Shape(
                g, body, name, placed.astype(np.float32), faces.astype(np.uint32), _rgba(model, g)
            )
        )
    return VisualShapes(shapes, floor, floor_height, skipped)


@dataclass(frozen=True)
class ShapeGroup:
    """Visual geoms drawn as instances of one mesh.

    Attributes
    ----------
    key
        What they share (``"box"``, ``"capsule-0.03-0.1"``, ``"mesh-2"``…).
    vertices, faces
        The shared mesh, in a geom's frame before its scale.
    geoms
        ``(N,)`` geom ids, one per instance.
    scales
        ``(N, 3)`` per-axis scale of every instance.
    rgba
        ``(N, 4)`` colours and opacities in [0, 1].
    """

    key: str
    vertices: np.ndarray
    faces: np.ndarray
    geoms: np.ndarray
    scales: np.ndarray
    rgba: np.ndarray


_UNIT = np.ones(3)


def _instance(model: mujoco.MjModel, g: int) -> tuple[str, np.ndarray, int, np.ndarray]:
    """The group key of geom ``g``, its scale, and the (type, size) of the shared mesh."""
    kind, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], dtype=float)
    if kind == _GEOM.mjGEOM_BOX:
        return "box", size[:3].copy(), kind, _UNIT
    if kind in (_GEOM.mjGEOM_SPHERE, _GEOM.mjGEOM_ELLIPSOID):
        scale = np.full(3, size[0]) if kind == _GEOM.mjGEOM_SPHERE else size[:3].copy()
        return "sphere", scale, int(_GEOM.mjGEOM_ELLIPSOID), _UNIT
    if kind == _GEOM.mjGEOM_CYLINDER:
        return "cylinder", np.array([size[0], size[0], size[1]]), kind, _UNIT
    if kind == _GEOM.mjGEOM_CAPSULE:  # caps do not scale along the axis: one mesh per size
        return f"capsule-{size[0]:.6g}-{size[1]:.6g}", _UNIT.copy(), kind, size
    return f"mesh-{int(model.geom_dataid[g])}", _UNIT.copy(), kind, size


def shape_groups(model: mujoco.MjModel) -> list[ShapeGroup]:
    """The robot's visual geoms (those of :func:`visual_shapes`) grouped by shared mesh.

    Parameters
    ----------
    model
        A compiled MuJoCo model.

    Returns
    -------
    list of ShapeGroup
        In the order their first geom comes.
    """
    shapes = visual_shapes(model)
    gathered: dict[str, tuple[np.ndarray, np.ndarray, list[int], list[np.ndarray]]] = {}
    for shape in shapes.shapes:
        g = shape.geom
        key, scale, kind, size = _instance(model, g)
        if key not in gathered:
            if key.startswith("mesh-"):
                mesh = _geom_mesh(model, g)
            else:
                mesh = primitive_mesh(kind, size)
            assert mesh is not None  # visual_shapes kept only geoms it can mesh
            gathered[key] = (mesh[0].astype(np.float32), mesh[1].astype(np.uint32), [], [])
        gathered[key][2].append(g)
        gathered[key][3].append(scale)
    rgba = {s.geom: s.rgba for s in shapes.shapes}
    return [
        ShapeGroup(
            key,
            vertices,
            faces,
            np.array(geoms, dtype=int),
            np.array(scales, dtype=float),
            np.array([rgba[g] for g in geoms], dtype=float),
        )
        for key, (vertices, faces, geoms, scales) in gathered.items()
    ]
