"""``desk_arm``: a robot description laid out as published ROS description packages are.

What a researcher brings when they try the book on the arm on their desk, written from scratch
(trimesh makes its meshes; nothing is copied from anywhere)::

    desk_arm_description/
      package.xml                  names the package (package:// and $(find) look for it)
      urdf/desk_arm.urdf.xacro     the robot: includes the macros, takes xacro arguments
      urdf/macros.xacro            a link-with-a-mesh macro and a joint macro
      meshes/*.stl                 binary STL in millimetres, used with scale="0.001 0.001 0.001"

The arm: a continuous yaw joint (``shoulder_pan``, no limits, as a base that turns all the way
is usually described), three pitch joints (``shoulder_lift``, ``elbow``, ``wrist_pitch``), a
palm on the wrist, a ``tool0`` frame without geometry, and a two-finger gripper on prismatic
joints (the right finger mimics the left). Its colours are its own (a grey base, orange links,
a silver gripper), as a CAD export gives them, so segmentation only works once it is painted.
xacro arguments: ``forearm_length`` (metres, default 0.13) and ``prefix`` (of every name).

Chapter 10 (``notebooks/10_your_own_arm``) and ``tests/test_desk_arm.py`` run the book on it.
"""

from __future__ import annotations

from pathlib import Path

import trimesh

from ffksm_lite.files import atomic_write_bytes, atomic_write_text

__all__ = ["PACKAGE_NAME", "write_desk_arm_package"]

PACKAGE_NAME = "desk_arm_description"

# mesh name -> box extents in millimetres (x, y, z), centred on the mesh's origin (the URDF places it)
_BOXES_MM = {
    "base": (120.0, 120.0, 50.0),
    "turntable": (70.0, 70.0, 30.0),
    "upper_arm": (36.0, 44.0, 120.0),
    "wrist": (30.0, 36.0, 50.0),
    "palm": (36.0, 70.0, 18.0),
    "finger": (14.0, 10.0, 40.0),
}

_PACKAGE_XML = """<?xml version="1.0"?>
<package format="3">
  <name>desk_arm_description</name>
  <version>0.1.0</version>
  <description>A four-joint desk arm with a two-finger gripper (ffksm-book's example description).</description>
  <maintainer email="book@example.org">ffksm-book</maintainer>
  <license>MIT</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <exec_depend>xacro</exec_depend>
</package>
"""

_MACROS = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <!-- a link whose visual and collision are one STL mesh in millimetres -->
  <xacro:macro name="mesh_link" params="name mesh material *origin">
    <link name="${name}">
      <visual>
        <xacro:insert_block name="origin"/>
        <geometry><mesh filename="package://desk_arm_description/meshes/${mesh}.stl" scale="0.001 0.001 0.001"/></geometry>
        <material name="${material}"/>
      </visual>
      <collision>
        <xacro:insert_block name="origin"/>
        <geometry><mesh filename="package://desk_arm_description/meshes/${mesh}.stl" scale="0.001 0.001 0.001"/></geometry>
      </collision>
      <inertial>
        <mass value="0.08"/>
        <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
      </inertial>
    </link>
  </xacro:macro>

  <xacro:macro name="pitch_joint" params="name parent child z">
    <joint name="${name}" type="revolute">
      <parent link="${parent}"/>
      <child link="${child}"/>
      <origin xyz="0 0 ${z}" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="${-radians(120)}" upper="${radians(120)}" effort="2.5" velocity="5.0"/>
    </joint>
  </xacro:macro>
</robot>
"""

_ROBOT = """<?xml version="1.0"?>
<robot name="desk_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="forearm_length" default="0.13"/>
  <xacro:arg name="prefix" default=""/>
  <xacro:property name="p" value="$(arg prefix)"/>
  <xacro:property name="forearm" value="$(arg forearm_length)"/>
  <xacro:include filename="$(find desk_arm_description)/urdf/macros.xacro"/>

  <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="orange"><color rgba="1.0 0.45 0.05 0.8"/></material>
  <material name="silver"><color rgba="0.8 0.8 0.82 1"/></material>

  <xacro:mesh_link name="${p}base_link" mesh="base" material="grey"><origin xyz="0 0 0.025"/></xacro:mesh_link>
  <xacro:mesh_link name="${p}turntable" mesh="turntable" material="grey"><origin xyz="0 0 0.015"/></xacro:mesh_link>
  <xacro:mesh_link name="${p}upper_arm" mesh="upper_arm" material="orange"><origin xyz="0 0 0.075"/></xacro:mesh_link>
  <link name="${p}forearm">
    <visual>
      <origin xyz="0 0 ${forearm / 2 + 0.012}"/>
      <geometry><cylinder radius="0.016" length="${forearm - 0.024}"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 ${forearm / 2 + 0.012}"/>
      <geometry><cylinder radius="0.016" length="${forearm - 0.024}"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 ${forearm / 2}"/>
      <mass value="0.06"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <xacro:mesh_link name="${p}wrist" mesh="wrist" material="orange"><origin xyz="0 0 0.030"/></xacro:mesh_link>
  <xacro:mesh_link name="${p}palm" mesh="palm" material="silver"><origin xyz="0 0 0.009"/></xacro:mesh_link>
  <link name="${p}tool0"/>
  <xacro:mesh_link name="${p}finger_left" mesh="finger" material="silver"><origin xyz="0 0 0.020"/></xacro:mesh_link>
  <xacro:mesh_link name="${p}finger_right" mesh="finger" material="silver"><origin xyz="0 0 0.020"/></xacro:mesh_link>

  <joint name="${p}shoulder_pan" type="continuous">
    <parent link="${p}base_link"/>
    <child link="${p}turntable"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <xacro:pitch_joint name="${p}shoulder_lift" parent="${p}turntable" child="${p}upper_arm" z="0.05"/>
  <xacro:pitch_joint name="${p}elbow" parent="${p}upper_arm" child="${p}forearm" z="0.15"/>
  <xacro:pitch_joint name="${p}wrist_pitch" parent="${p}forearm" child="${p}wrist" z="${forearm}"/>
  <joint name="${p}wrist_to_palm" type="fixed">
    <parent link="${p}wrist"/>
    <child link="${p}palm"/>
    <origin xyz="0 0 0.062"/>
  </joint>
  <joint name="${p}palm_to_tool0" type="fixed">
    <parent link="${p}palm"/>
    <child link="${p}tool0"/>
    <origin xyz="0 0 0.06"/>
  </joint>
  <joint name="${p}finger_left_joint" type="prismatic">
    <parent link="${p}palm"/>
    <child link="${p}finger_left"/>
    <origin xyz="0 0.027 0.02"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.018" effort="5" velocity="0.05"/>
  </joint>
  <joint name="${p}finger_right_joint" type="prismatic">
    <parent link="${p}palm"/>
    <child link="${p}finger_right"/>
    <origin xyz="0 -0.027 0.02"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.018" effort="5" velocity="0.05"/>
    <mimic joint="${p}finger_left_joint" multiplier="1" offset="0"/>
  </joint>
</robot>
"""


def write_desk_arm_package(root: str | Path) -> Path:
    """Write the package under ``root`` (``root/desk_arm_description/...``); returns the xacro file."""
    pkg = Path(root) / PACKAGE_NAME
    (pkg / "urdf").mkdir(parents=True, exist_ok=True)
    (pkg / "meshes").mkdir(exist_ok=True)
    atomic_write_text(pkg / "package.xml", _PACKAGE_XML)
    atomic_write_text(pkg / "urdf" / "macros.xacro", _MACROS)
    atomic_write_text(pkg / "urdf" / "desk_arm.urdf.xacro", _ROBOT)
    for name, extents_mm in _BOXES_MM.items():
        mesh = trimesh.creation.box(extents=extents_mm)
        atomic_write_bytes(pkg / "meshes" / f"{name}.stl", trimesh.exchange.stl.export_stl(mesh))
    return pkg / "urdf" / "desk_arm.urdf.xacro"
