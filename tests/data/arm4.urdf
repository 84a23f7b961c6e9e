<?xml version="1.0"?>
<!-- hand-written test arm: 4 revolute joints with effort limits -->
<robot name="arm4">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0316" ixy="0" ixz="0" iyy="0.0316" iyz="0" izz="0.0032"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0637" ixy="0" ixz="0" iyy="0.0637" iyz="0" izz="0.0024"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="150.0" velocity="3.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0274667" ixy="0" ixz="0" iyy="0.0274667" iyz="0" izz="0.0016"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.4"/></geometry>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="60.0" velocity="3.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00298667" ixy="0" ixz="0" iyy="0.00298667" iyz="0" izz="0.00064"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2"/></geometry>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="15.0" velocity="3.0"/>
  </joint>
  <link name="tool"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
  </joint>
</robot>
