"""A ROS-like package tree with a mobile manipulator that has the traits of real descriptions.

``make_tree(tmp_path)`` writes, under ``tmp_path / "ws" / "src"``:

* ``demo_description`` (``package.xml``): ``urdf/robot.urdf.xacro`` with xacro arguments
  (``wheel_radius``, ``upper_arm``, ``wheel_tilt``, ``right_radius``), a wheel macro included with
  ``$(find demo_description)``, mesh wheels (``package://demo_description/meshes/wheel.stl``, a
  disc, no primitive shape), a caster (swivel and wheel joints, passive), a 3-joint spatial arm
  (yaw, pitch, pitch) ending in ``tool_link``, a head whose mesh file ``head.stl`` is missing;
* ``demo_gripper`` (in a folder of another name, ``gripper-pkg``): ``urdf/gripper.xacro`` with
  two prismatic fingers whose links carry dummy inertias (mass 0 with a nonzero tensor), included
  with ``$(find demo_gripper)``.

Nothing is fetched from the network; the meshes are ASCII STL files written here.
"""

from __future__ import annotations

import math
from pathlib import Path

#: Radius [m] of the wheel mesh (a disc of this radius, WHEEL_WIDTH wide, axis along the link's y).
WHEEL_RADIUS = 0.1
WHEEL_WIDTH = 0.04


def _facet(a, b, c) -> str:
    vertices = "".join(f"  vertex {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in (a, b, c))
    return "facet normal 0 0 0\n outer loop\n" + vertices + " endloop\nendfacet\n"


def cylinder_stl(radius: float, width: float, n: int = 32) -> str:
    """An ASCII STL of a closed cylinder of ``radius`` [m] and ``width`` [m], its axis along y."""
    facets = []
    h = width / 2
    ring = [(radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)) for k in range(n)]
    for k in range(n):
        (x0, z0), (x1, z1) = ring[k], ring[(k + 1) % n]
        facets += [_facet((x0, -h, z0), (x1, -h, z1), (x1, h, z1)), _facet((x0, -h, z0), (x1, h, z1), (x0, h, z0)),
                   _facet((0, -h, 0), (x1, -h, z1), (x0, -h, z0)), _facet((0, h, 0), (x0, h, z0), (x1, h, z1))]
    return "solid wheel\n" + "".join(facets) + "endsolid wheel\n"


def box_stl(sx: float, sy: float, sz: float) -> str:
    """An ASCII STL of a box of size ``(sx, sy, sz)`` [m] centred on the origin."""
    x, y, z = sx / 2, sy / 2, sz / 2
    c = [(-x, -y, -z), (x, -y, -z), (x, y, -z), (-x, y, -z), (-x, -y, z), (x, -y, z), (x, y, z), (-x, y, z)]
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7),
             (2, 7, 6), (3, 0, 4), (3, 4, 7)]
    return "solid box\n" + "".join(_facet(c[i], c[j], c[k]) for i, j, k in faces) + "endsolid box\n"


def _inertia(mass: float, ixx: float, iyy: float, izz: float) -> str:
    return (f'<inertial><mass value="{mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" '
            f'izz="{izz}"/></inertial>')


PACKAGE_XML = """<?xml version="1.0"?>
<package format="3">
  <name>{name}</name>
  <version>0.0.1</version>
  <description>test description</description>
  <maintainer email="nobody@example.com">nobody</maintainer>
  <license>BSD</license>
</package>
"""

WHEEL_MACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="wheel" params="side y radius roll z">
    <joint name="wheel_${side}_joint" type="continuous">
      <parent link="base_link"/>
      <child link="wheel_${side}_link"/>
      <origin xyz="0 ${y} ${z}" rpy="${roll} 0 0"/>
      <axis xyz="0 1 0"/>
    </joint>
    <link name="wheel_${side}_link">
      """ + _inertia(1.0, 0.0026, 0.005, 0.0026) + """
      <visual><geometry><mesh filename="package://demo_description/meshes/wheel.stl"
        scale="${radius / 0.1} 1 ${radius / 0.1}"/></geometry></visual>
      <collision><geometry><mesh filename="package://demo_description/meshes/wheel.stl"
        scale="${radius / 0.1} 1 ${radius / 0.1}"/></geometry></collision>
    </link>
  </xacro:macro>
</robot>
"""

GRIPPER = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="gripper" params="parent">
    <joint name="gripper_joint" type="fixed">
      <parent link="${parent}"/><child link="gripper_link"/><origin xyz="0.3 0 0"/>
    </joint>
    <link name="gripper_link">""" + _inertia(0.3, 4e-4, 4e-4, 4e-4) + """
      <visual><geometry><box size="0.04 0.08 0.04"/></geometry></visual></link>
    <joint name="tool_joint" type="fixed">
      <parent link="gripper_link"/><child link="tool_link"/><origin xyz="0.06 0 0"/>
    </joint>
    <link name="tool_link"/>
    <xacro:macro name="finger" params="side sign">
      <joint name="finger_${side}_joint" type="prismatic">
        <parent link="gripper_link"/><child link="finger_${side}_link"/>
        <origin xyz="0.03 ${sign * 0.01} 0"/><axis xyz="0 ${sign} 0"/>
        <limit lower="0" upper="0.03" effort="20" velocity="0.1"/>
      </joint>
      <link name="finger_${side}_link">
        <inertial><mass value="0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
        <visual><geometry><box size="0.04 0.01 0.02"/></geometry></visual>
      </link>
    </xacro:macro>
    <xacro:finger side="left" sign="1"/>
    <xacro:finger side="right" sign="-1"/>
  </xacro:macro>
</robot>
"""

ROBOT = """<?xml version="1.0"?>
<robot name="demo" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="wheel_radius" default="0.1"/>
  <xacro:arg name="right_radius" default="$(arg wheel_radius)"/>
  <xacro:arg name="upper_arm" default="0.35"/>
  <xacro:arg name="wheel_tilt" default="0"/>
  <xacro:property name="r" value="$(arg wheel_radius)"/>
  <xacro:include filename="$(find demo_description)/urdf/wheel.xacro"/>
  <xacro:include filename="$(find demo_gripper)/urdf/gripper.xacro"/>

  <link name="base_link">
    """ + _inertia(30.0, 0.5, 0.9, 1.2) + """
    <visual><origin xyz="0 0 0.2"/><geometry><mesh filename="package://demo_description/meshes/base.stl"/></geometry>
    </visual>
    <collision><origin xyz="0 0 0.2"/><geometry><box size="0.6 0.4 0.2"/></geometry></collision>
  </link>
  <xacro:wheel side="right" y="-0.22" radius="$(arg right_radius)" roll="$(arg wheel_tilt)" z="${r}"/>
  <xacro:wheel side="left" y="0.22" radius="${r}" roll="0" z="${r}"/>

  <joint name="caster_swivel_joint" type="continuous">
    <parent link="base_link"/><child link="caster_swivel_link"/><origin xyz="-0.25 0 0.08"/><axis xyz="0 0 1"/>
  </joint>
  <link name="caster_swivel_link">""" + _inertia(0.1, 1e-4, 1e-4, 1e-4) + """</link>
  <joint name="caster_wheel_joint" type="continuous">
    <parent link="caster_swivel_link"/><child link="caster_wheel_link"/><origin xyz="-0.03 0 -0.03"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_wheel_link">""" + _inertia(0.2, 1e-4, 1e-4, 1e-4) + """
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>

  <joint name="head_pan_joint" type="revolute">
    <parent link="base_link"/><child link="head_link"/><origin xyz="0.2 0 0.45"/><axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="1"/>
  </joint>
  <link name="head_link">""" + _inertia(0.5, 1e-3, 1e-3, 1e-3) + """
    <visual><geometry><mesh filename="package://demo_description/meshes/head.stl"/></geometry></visual></link>

  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/><child link="arm_base_link"/><origin xyz="0.1 0 0.3"/>
  </joint>
  <link name="arm_base_link">""" + _inertia(1.0, 1e-3, 1e-3, 1e-3) + """</link>
  <joint name="shoulder_yaw_joint" type="revolute">
    <parent link="arm_base_link"/><child link="shoulder_link"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="40" velocity="1.5"/>
  </joint>
  <link name="shoulder_link">""" + _inertia(1.0, 1e-3, 1e-3, 1e-3) + """</link>
  <joint name="shoulder_pitch_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/><origin xyz="0 0 0.05"/><axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.6" effort="40" velocity="1.5"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="${$(arg upper_arm) / 2} 0 0"/><mass value="2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="${$(arg upper_arm) / 2} 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.03" length="$(arg upper_arm)"/></geometry></visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/><origin xyz="$(arg upper_arm) 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2.6" upper="2.6" effort="30" velocity="1.5"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/></inertial>
    <visual><origin xyz="0.15 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.025" length="0.3"/></geometry>
    </visual>
  </link>
  <xacro:gripper parent="forearm_link"/>
</robot>
"""

ARM_JOINTS = ("shoulder_yaw_joint", "shoulder_pitch_joint", "elbow_joint")
WHEEL_JOINTS = ("wheel_right_joint", "wheel_left_joint")


def make_tree(root: Path, *, with_missing_mesh: bool = True) -> Path:
    """Write the tree under ``root / "ws" / "src"``; return the xacro file."""
    src = root / "ws" / "src"
    desc = src / "demo_description"
    grip = src / "gripper-pkg"
    for folder in (desc / "urdf", desc / "meshes", grip / "urdf"):
        folder.mkdir(parents=True, exist_ok=True)
    (desc / "package.xml").write_text(PACKAGE_XML.format(name="demo_description"))
    (grip / "package.xml").write_text(PACKAGE_XML.format(name="demo_gripper"))
    (desc / "urdf" / "wheel.xacro").write_text(WHEEL_MACRO)
    (grip / "urdf" / "gripper.xacro").write_text(GRIPPER)
    (desc / "meshes" / "wheel.stl").write_text(cylinder_stl(WHEEL_RADIUS, WHEEL_WIDTH))
    (desc / "meshes" / "base.stl").write_text(box_stl(0.6, 0.4, 0.2))
    if not with_missing_mesh:
        (desc / "meshes" / "head.stl").write_text(box_stl(0.1, 0.1, 0.1))
    path = desc / "urdf" / "robot.urdf.xacro"
    path.write_text(ROBOT)
    return path


def hold_scenario(urdf: str) -> dict:
    """A scenario document for the tree's robot (``urdf`` relative to the scenario's folder): a start
    posture, a hold-still task and a short push, 0.6 s; the case the scenario and sweep tests rerun."""
    return {
        "robot": {"urdf": urdf, "arm_joints": list(ARM_JOINTS), "end_frame": "tool_link",
                  "xacro_args": {"upper_arm": "0.4"}},
        "start": {"shoulder_pitch_joint": -0.4, "elbow_joint": 1.2},
        "task": {"kind": "hold"},
        "push": {"force": [20.0, 10.0, 5.0, 5.0, 5.0], "window": [0.2, 0.4]},
        "run": {"duration": 0.6},
    }
