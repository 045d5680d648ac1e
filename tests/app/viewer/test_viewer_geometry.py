"""The robot's visual shapes as meshes in their bodies' frames."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.render import VISIBLE_GROUPS, visible_robot_geoms
from chester_qp.app.viewer.geometry import primitive_mesh, visual_shapes

pytest.importorskip("trimesh", reason="trimesh comes with viser (the viewer extra)")


def _in_geom_frame(model: mujoco.MjModel, g: int, vertices: np.ndarray) -> np.ndarray:
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.geom_quat[g])
    return (vertices - model.geom_pos[g]) @ rotation.reshape(3, 3)


def test_chester_every_visible_robot_geom_is_a_shape_and_the_floor_is_found():
    robot = cq.Chester(floor_height=0.12)
    shapes = visual_shapes(robot.mj_model)
    assert [s.geom for s in shapes.shapes] == visible_robot_geoms(robot.mj_model).tolist()
    assert shapes.skipped == []
    assert shapes.floor == robot.floor_geom
    assert shapes.floor_height == pytest.approx(0.12, abs=1e-12)
    assert all(int(robot.mj_model.geom_group[s.geom]) in VISIBLE_GROUPS for s in shapes.shapes)


def test_boxes_span_their_half_extents_in_the_geom_frame():
    model = cq.Chester().mj_model
    boxes = [s for s in visual_shapes(model).shapes if model.geom_type[s.geom] == 6]
    assert boxes
    for shape in boxes:
        local = _in_geom_frame(model, shape.geom, shape.vertices.astype(float))
        # float32 vertices: 1e-6 m
        np.testing.assert_allclose(local.max(axis=0), model.geom_size[shape.geom], atol=1e-6)
        np.testing.assert_allclose(local.min(axis=0), -model.geom_size[shape.geom], atol=1e-6)


@pytest.mark.parametrize(
    ("kind", "size"), [(2, [0.1, 0, 0]), (3, [0.05, 0.2, 0]), (5, [0.05, 0.2, 0])]
)
def test_sphere_capsule_cylinder_sizes(kind, size):
    vertices, faces = primitive_mesh(kind, np.array(size, dtype=float))
    radius, half = size[0], size[1]
    assert faces.shape[1] == 3 and faces.max() < len(vertices)
    r = np.linalg.norm(vertices[:, :2], axis=1).max()
    assert r == pytest.approx(radius, rel=1e-6)
    z = np.abs(vertices[:, 2]).max()
    expected = {2: radius, 3: half + radius, 5: half}[kind]
    assert z == pytest.approx(expected, rel=1e-6)


def test_mesh_geoms_keep_the_models_vertices_and_material_colours():
    xml = """
    <mujoco>
      <asset>
        <mesh name="wedge" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/>
        <material name="red" rgba="0.9 0.1 0.1 1"/>
      </asset>
      <worldbody>
        <geom name="ground" type="plane" size="1 1 0.1" pos="0 0 -0.3"/>
        <body name="link" pos="0 0 1">
          <joint name="hinge" type="hinge"/>
          <geom name="shell" type="mesh" mesh="wedge" material="red" pos="0.1 0 0" group="1"/>
          <geom name="hidden" type="box" size="0.1 0.1 0.1" group="3"/>
        </body>
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    shapes = visual_shapes(model)
    assert [s.name for s in shapes.shapes] == ["shell"]
    shape = shapes.shapes[0]
    assert shape.rgba == pytest.approx((0.9, 0.1, 0.1, 1.0))
    local = _in_geom_frame(model, shape.geom, shape.vertices.astype(float))
    np.testing.assert_allclose(local, model.mesh_vert, atol=1e-6)
    assert shapes.floor_height == pytest.approx(-0.3)


def test_instanced_groups_draw_every_geom_where_its_body_puts_it(rng):
    """Each instance (unit mesh, scaled, at the geom's world pose) covers the same
    points as the geom's own mesh placed by its body's pose (to 1e-5 m, float32)."""
    from chester_qp.app.viewer.geometry import shape_groups

    robot = cq.Chester()
    model = robot.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = np.clip(rng.uniform(-1, 1, robot.nq), robot.lower, robot.upper)
    mujoco.mj_kinematics(model, data)
    own = {s.geom: s for s in visual_shapes(model).shapes}
    groups = shape_groups(model)
    assert sorted(g for group in groups for g in group.geoms) == sorted(own)
    assert [g.key for g in groups] == ["box", "cylinder", "sphere"]
    for group in groups:
        for i, g in enumerate(group.geoms):
            rotation = data.geom_xmat[g].reshape(3, 3)
            drawn = (group.vertices * group.scales[i]) @ rotation.T + data.geom_xpos[g]
            shape = own[g]
            body_rotation = data.xmat[shape.body].reshape(3, 3)
            placed = shape.vertices @ body_rotation.T + data.xpos[shape.body]
            # Same mesh construction for both: vertex for vertex.
            np.testing.assert_allclose(drawn, placed, atol=1e-5)
            np.testing.assert_allclose(group.rgba[i], shape.rgba)
