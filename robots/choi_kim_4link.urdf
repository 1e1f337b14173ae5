<?xml version="1.0"?>
<!--
  The 4-link arm of Choi & Kim, "Obstacle Avoidance Control for Redundant Manipulators
  Using Collidability Measure", Section 4.

  Given by the paper: link lengths 1 m, masses 10 kg, inertia 5/6 kg m^2 (a uniform 1 m rod,
  m l^2 / 12) about the transverse axes.
  Chosen here (the paper does not say):
    - joint 1 yaws about the base z axis; joints 2, 3, 4 pitch about their local y axes,
      so a 3-D position task (m = 3) on 4 joints leaves one degree of redundancy;
    - every link extends along its local +z; q = 0 is the arm pointing straight up
      (a singular pose for the position task, so configs start elsewhere);
    - links are solid cylinders of radius 0.05 m (axial inertia m r^2 / 2 = 0.0125 kg m^2);
    - effort limit 300 N m on every joint (the paper's tau_max); velocity limit 10 rad/s;
      position limits of +-pi (joint 1: +-2 pi).
-->
<robot name="choi_kim_4link">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.1"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="300" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.8333333333333334" ixy="0" ixz="0" iyy="0.8333333333333334" iyz="0" izz="0.0125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="300" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.8333333333333334" ixy="0" ixz="0" iyy="0.8333333333333334" iyz="0" izz="0.0125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="300" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.8333333333333334" ixy="0" ixz="0" iyy="0.8333333333333334" iyz="0" izz="0.0125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="green"><color rgba="0.2 0.7 0.3 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="300" velocity="10"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.8333333333333334" ixy="0" ixz="0" iyy="0.8333333333333334" iyz="0" izz="0.0125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="purple"><color rgba="0.6 0.3 0.7 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
    </collision>
  </link>
  <joint name="end_effector_joint" type="fixed">
    <parent link="link4"/>
    <child link="end_effector"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
  </joint>
  <link name="end_effector"/>
</robot>
