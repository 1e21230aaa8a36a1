<?xml version="1.0"?>
<!--
  Pelican 2-DOF direct-drive arm (CICESE), the example of seed 001 (Kelly, Santibanez, Loria 2005, Control of Robot
  Manipulators in Joint Space). Numbers from ../shared/PARAMETERS.md: l1 = l2 = 0.26 m, lc1 = 0.0983 m,
  lc2 = 0.0229 m, m1 = 6.5225 kg, m2 = 2.0458 kg, I1 = 0.1213 kg·m², I2 = 0.0116 kg·m² (about the COM, about the
  joint axis). Vertical plane, angles measured from the downward vertical: both joints turn about +y and the links
  hang along -z at q = 0, so g1 = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2).
  ixx/izz do not enter a planar motion about y; they are set to physically consistent values (assumed).
-->
<robot name="pelican">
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
    <axis xyz="0 1 0"/>
    <limit velocity="10" effort="15" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.0983" rpy="0 0 0"/>
      <mass value="6.5225"/>
      <inertia ixx="0.1213" ixy="0" ixz="0" iyy="0.1213" iyz="0" izz="0.01213"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.26" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="10" effort="4" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.0229" rpy="0 0 0"/>
      <mass value="2.0458"/>
      <inertia ixx="0.0116" ixy="0" ixz="0" iyy="0.0116" iyz="0" izz="0.00116"/>
    </inertial>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link2"/>
    <child link="end_effector_link"/>
    <origin xyz="0 0 -0.26" rpy="0 0 0"/>
  </joint>
  <link name="end_effector_link"/>
</robot>
