<?xml version="1.0"?>
<!--
  2-DOF direct-drive glass-cutting robot of seed 002 (Chen, Wang, Chen 2003), horizontal plane (gravity along the
  joint axes, so G = 0). The paper gives only D11 = 2.462, D22 = 0.362, D12 = 0.147 kg·m² for the model in absolute
  link angles (omx chen2003.yaml maps them onto this serial chain). Link lengths l1 = l2 = 0.6 m are ASSUMED
  (the paper gives none). The split of the D's into masses, COMs and inertias is ASSUMED and does not change the
  dynamics: D12 = m2 l1 lc2 (m2 = 1 kg, lc2 = 0.245 m), D22 = m2 lc2² + I2 (I2 = 0.301975),
  D11 = m1 lc1² + I1 + m2 l1² (m1 = 4 kg, lc1 = 0.3 m, I1 = 1.742). Only the 1 kg end load of the paper's second
  experiment (a point mass at l2) depends on the assumed lengths.
-->
<robot name="chen2003">
  <link name="world"/>
  <joint name="base_fixed" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit velocity="10" effort="20" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0871" ixy="0" ixz="0" iyy="1.742" iyz="0" izz="1.742"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit velocity="10" effort="20" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.245 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0151" ixy="0" ixz="0" iyy="0.301975" iyz="0" izz="0.301975"/>
    </inertial>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link2"/>
    <child link="end_effector_link"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector_link"/>
</robot>
