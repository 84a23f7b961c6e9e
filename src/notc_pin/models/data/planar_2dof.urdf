<?xml version="1.0"?>
<!--
  Planar 2-link arm of the NOTC paper, as the controller designer believes it
  (Table I "inaccurate" values). Links are uniform rods of radius 0.01 m along +x:
  COM at mid-link, Iyy = Izz = m a^2 / 12, Ixx = m r^2 / 2 (about the COM).
  The arm moves in the vertical x-z plane (world z up, gravity -z); joint axes are
  (0, -1, 0) so that q = 0 is the stretched horizontal arm and positive q lifts a link.
  Gear reductions theta_motor = n q are carried by the <transmission> elements.
    link1: a1 = 0.25 m, m1 = 1.95 kg   link2: a2 = 0.15 m, m2 = 0.93 kg
-->
<robot name="planar_2dof">
  <material name="base_grey"><color rgba="0.4 0.4 0.4 1.0"/></material>
  <material name="link_blue"><color rgba="0.2 0.4 0.8 1.0"/></material>
  <material name="link_orange"><color rgba="0.9 0.5 0.1 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.10"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="20.0" velocity="3.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="1.95"/>
      <inertia ixx="9.75e-05" ixy="0" ixz="0" iyy="0.01015625" iyz="0" izz="0.01015625"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.01" length="0.25"/></geometry>
      <material name="link_blue"/>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="10.0" velocity="3.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <mass value="0.93"/>
      <inertia ixx="4.65e-05" ixy="0" ixz="0" iyy="0.00174375" iyz="0" izz="0.00174375"/>
    </inertial>
    <visual>
      <origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.01" length="0.15"/></geometry>
      <material name="link_orange"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>

  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>88</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>210</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
