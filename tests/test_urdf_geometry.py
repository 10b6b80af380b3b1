"""solvers.urdf_geometry: the one URDF geometry parser (known answers, errors, agreement with collision)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.errors import DescriptionError
from solvers.urdf_geometry import read_urdf_geometry, rpy_matrix

TINY = """<robot name="tiny">
  <material name="red"><color rgba="1 0 0 1"/></material>
  <link name="base">
    <visual name="body"><origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/>
      <geometry><box size="0.1 0.2 0.3"/></geometry><material name="red"/></visual>
    <collision><geometry><cylinder radius="0.05" length="0.4"/></geometry></collision>
    <collision name="ball"><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <link name="tip">
    <visual><geometry><mesh filename="package://tiny/meshes/tip.stl" scale="2 2 2"/></geometry>
      <material name="inline"><color rgba="0 1 0 0.5"/></material></visual>
  </link>
</robot>"""


def _write(tmp_path, text, name="t.urdf"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_tiny_urdf_known_answers(tmp_path):
    body, cyl, ball, tip = read_urdf_geometry(_write(tmp_path, TINY))
    assert [(g.link, g.role, g.index, g.name, g.kind) for g in (body, cyl, ball, tip)] == [
        ("base", "visual", 0, "body", "box"), ("base", "collision", 0, None, "cylinder"),
        ("base", "collision", 1, "ball", "sphere"), ("tip", "visual", 0, None, "mesh")]
    assert body.size == (0.1, 0.2, 0.3) and body.rgba == (1, 0, 0, 1) and body.material == "red"
    np.testing.assert_allclose(body.origin[:3, 3], [0, 0, 0.5])
    np.testing.assert_allclose(body.origin[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    assert not body.origin.flags.writeable
    assert cyl.size == (0.05, 0.4) and cyl.rgba is None and cyl.material is None
    np.testing.assert_array_equal(cyl.origin, np.eye(4))
    assert tip.size == (2, 2, 2) and tip.mesh_filename == "package://tiny/meshes/tip.stl"
    assert tip.rgba == (0, 1, 0, 0.5)
    only = read_urdf_geometry(_write(tmp_path, TINY), roles=("collision",))
    assert [g.name or g.index for g in only] == [0, "ball"]


@pytest.mark.parametrize("bad, match", [
    ("<robot><link name='a'><visual><geometry><cone/></geometry></visual></link></robot>", "cone"),
    ("<robot><link name='a'><visual/></link></robot>", "geometry must be one of"),
    ("<robot><link name='a'><collision><geometry><sphere/><box size='1 1 1'/></geometry></collision></link></robot>",
     "geometry must be one of"),
    ("<robot><link name='a'><visual><geometry><box size='1 x 1'/></geometry></visual></link></robot>",
     "a visual 0 box size: expected 3 finite numbers"),
    ("<robot><link name='a'><visual><origin xyz='0 nan 0'/><geometry><sphere radius='1'/></geometry></visual>"
     "</link></robot>", "origin xyz"),
    ("<robot><link name='a'><visual><geometry><mesh/></geometry></visual></link></robot>", "filename"),
    ("<robot><link", "not a readable URDF"),
])
def test_bad_urdf_names_file_link_and_element(tmp_path, bad, match):
    with pytest.raises(DescriptionError, match=match) as info:
        read_urdf_geometry(_write(tmp_path, bad, "bad.urdf"))
    assert "bad.urdf" in str(info.value)


@settings(max_examples=50, deadline=None)
@given(st.tuples(*[st.floats(-math.pi, math.pi)] * 3))
def test_rpy_matrix_is_rz_ry_rx(rpy):
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_matrix(r, p, y), rz @ ry @ rx, atol=1e-12)


def test_agrees_with_the_collision_reader_on_the_bundled_urdf():
    """What solvers.collision.read_urdf_collisions parses itself, this parser gives too (switch-over proof)."""
    from retarget.robot import urdf_path
    from solvers.collision import read_urdf_collisions

    ours = read_urdf_geometry(urdf_path(), roles=("collision",))
    theirs = read_urdf_collisions(urdf_path())
    assert len(ours) == len(theirs) > 0
    for g, c in zip(ours, theirs):
        assert (g.name or f"{g.link}_{g.index}", g.link, g.kind, g.size) == (c.name, c.link, c.shape, c.size)
        np.testing.assert_allclose(g.origin, c.placement, atol=1e-15)
