"""The object's mesh from its URDF: placed where the simulator draws it, in the rig frame."""

import cv2
import numpy as np
import pytest

from drwlc.capture.config import DEFAULT_OBJECT
from drwlc.core.errors import InputError
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import c2w_to_Rt
from drwlc.geometry.viewpoint import viewpoint_to_c2w
from drwlc.sim.mesh import object_mesh
from drwlc.sim.simulator import Simulator

SIZE, FOV = 96, 40.0

# A base with an offset inertial frame and an offset box visual, a revolute child link with a
# cylinder and one with a sphere: every frame pybullet composes, and three primitive shapes.
PRIMITIVES_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base">
    <inertial><origin xyz="0.05 0.02 0.01" rpy="0 0 0"/><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0.0 0.0 0.05" rpy="0 0 0.4"/><geometry><box size="0.3 0.1 0.1"/></geometry></visual>
  </link>
  <link name="arm">
    <inertial><origin xyz="0 0 -0.03" rpy="0 0 0"/><mass value="0.2"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0 0 0.06" rpy="0.3 0 0"/><geometry><cylinder radius="0.03" length="0.12"/></geometry></visual>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0.1 0 0.1" rpy="0 0.5 0"/><axis xyz="0 0 1"/>\
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="ball">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.04"/></geometry></visual>
  </link>
  <joint name="k" type="fixed"><parent link="base"/><child link="ball"/><origin xyz="-0.12 0.0 0.12"/></joint>
</robot>
"""


def _off_edge(drawn, mask):
    """Pixels where the two silhouettes differ that are not within one pixel of the mask's edge,
    as a share of the mask: 0 for the same silhouette up to its edge pixels."""
    k = np.ones((3, 3), np.uint8)
    m = mask.astype(np.uint8)
    band = cv2.dilate(m, k).astype(bool) & ~cv2.erode(m, k).astype(bool)
    return ((drawn ^ mask) & ~band).sum() / mask.sum()


def _compare(urdf):
    mesh = object_mesh(urdf)
    out = []
    with Simulator(urdf) as sim:
        distance = 3.0 * float(max(sim.extent))
        intr = Intrinsics.from_fov(SIZE, FOV)
        for theta, phi in ((30.0, 20.0), (135.0, 55.0), (260.0, 85.0), (90.0, 0.0)):
            c2w = viewpoint_to_c2w(theta, phi, distance)
            mask = sim.render(c2w, SIZE, FOV)["mask"]
            drawn = mesh.silhouette(*c2w_to_Rt(c2w), intr)
            out.append(((drawn & mask).sum() / (drawn | mask).sum(), _off_edge(drawn, mask)))
    return mesh, np.array(out)


def test_racecar_mesh_is_where_the_simulator_draws_it():
    mesh, cmp = _compare(DEFAULT_OBJECT)
    assert cmp[:, 0].min() > 0.88 and cmp[:, 1].max() < 0.01, cmp  # IoU 0.90-0.97 at 96 px: edge pixels only
    with Simulator(DEFAULT_OBJECT) as sim:
        extent = sim.extent
    # The rig frame: pybullet's box (collision shapes, with a margin) holds the visual mesh.
    assert np.all(mesh.extents <= extent + 1e-6) and np.all(mesh.extents > 0.9 * extent)
    assert 0.5 < mesh.diameter < 0.53  # metres


def test_link_frames_and_primitive_shapes(tmp_path):
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(PRIMITIVES_URDF)
    mesh, cmp = _compare(str(urdf))
    assert cmp[:, 0].min() > 0.88 and cmp[:, 1].max() < 0.01, cmp


def test_a_missing_mesh_file_names_it(tmp_path):
    urdf = tmp_path / "broken.urdf"
    urdf.write_text(PRIMITIVES_URDF.replace('<box size="0.3 0.1 0.1"/>', '<mesh filename="gone.obj"/>'))
    with pytest.raises(InputError) as e:
        object_mesh(str(urdf))
    assert "\n" not in str(e.value) and ("gone.obj" in str(e.value) or "cannot load" in str(e.value))


def test_a_zero_size_shape_draws_nothing_and_exports_nothing(tmp_path):
    """laikago's toes are spheres of radius 0: they must not put NaN vertices in the model."""
    urdf = tmp_path / "toes.urdf"
    urdf.write_text(PRIMITIVES_URDF.replace('<sphere radius="0.04"/>', '<sphere radius="0"/>'))
    mesh = object_mesh(str(urdf))
    assert np.isfinite(mesh.vertices).all()
    whole = object_mesh(_write(tmp_path / "whole.urdf", PRIMITIVES_URDF))
    assert len(mesh.vertices) < len(whole.vertices)  # the ball is gone, the box and cylinder stay


def _write(path, text):
    path.write_text(text)
    return str(path)
