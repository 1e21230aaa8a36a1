<?xml version="1.0"?>
<!--
  SYNTHETIC test robot (no real arm): a 5-joint serial revolute chain that exercises every generic branch of
  omx_control/model/description.py and dynamics.py that the shipped URDFs leave unused (issue 12, item 1):
  * every joint origin has rpy != 0 (JOINT_ROTATED), and so does the fixed mount in front of joint1;
  * axes 0 0 1 (+z), 0 -1 0 (-y), 0.6 0 0.8 (AXIS_GENERAL), -1 0 0 (-x), 0 0 -1 (-z);
  * every <inertial> has origin rpy != 0 and a full (non-diagonal) inertia tensor;
  * fixed links carrying mass: "bracket" between joint2 and joint3 (merged into link2, its joint offset goes into
    joint3's placement) and "tool_link" after joint5 (merged into link5), then a rotated end-effector frame.
  Inertia tensors: principal moments rotated by an arbitrary rotation (positive definite, triangle inequality
  holds). Masses kg, lengths m, inertias kg·m² about the COM in the inertial frame.
-->
<robot name="generic_5r">
  <link name="world"/>
  <joint name="base_mount" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0.05 -0.02 0.1" rpy="0.1 -0.2 0.3"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0.2 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>
    </inertial>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.01 0.02 0.08" rpy="0.2 0.1 -0.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="5" effort="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.012 -0.008 0.045" rpy="0.3 -0.5 0.7"/>
      <mass value="0.8"/>
      <inertia ixx="1.873179e-03" ixy="2.033845e-04" ixz="3.920753e-05" iyy="1.779020e-03" iyz="2.862824e-04" izz="1.347800e-03"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.03 -0.01 0.06" rpy="-0.35 0.25 0.15"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="5" effort="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.07 0.006 0.11" rpy="-0.4 0.6 0.2"/>
      <mass value="1.2"/>
      <inertia ixx="4.389083e-03" ixy="2.792788e-04" ixz="-4.157615e-05" iyy="2.949879e-03" iyz="-1.327937e-03" izz="2.061037e-03"/>
    </inertial>
  </link>

  <joint name="bracket_fixed" type="fixed">
    <parent link="link2"/>
    <child link="bracket"/>
    <origin xyz="0.12 0.02 0.01" rpy="0.5 0 -0.3"/>
  </joint>
  <link name="bracket">
    <inertial>
      <origin xyz="0.01 -0.015 0.02" rpy="0.15 -0.25 0.45"/>
      <mass value="0.15"/>
      <inertia ixx="3.030204e-04" ixy="-4.348653e-05" ixz="1.290843e-05" iyy="2.022874e-04" iyz="5.766412e-05" izz="2.146923e-04"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="bracket"/>
    <child link="link3"/>
    <origin xyz="0.02 0 0.03" rpy="0 0.4 0.2"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-2.5" upper="2.5" velocity="5" effort="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.08 0.01 -0.012" rpy="0.5 0.3 -0.6"/>
      <mass value="0.9"/>
      <inertia ixx="2.590421e-03" ixy="2.904807e-04" ixz="-8.926135e-04" iyy="2.687793e-03" iyz="5.689372e-04" izz="1.521786e-03"/>
    </inertial>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.15 0.01 -0.02" rpy="0.6 -0.1 0.05"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-2.5" upper="2.5" velocity="5" effort="10"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.05 -0.007 0.009" rpy="-0.7 0.2 0.9"/>
      <mass value="0.6"/>
      <inertia ixx="1.283748e-03" ixy="1.166645e-04" ixz="4.039710e-04" iyy="1.377490e-03" iyz="6.076129e-05" izz="8.387616e-04"/>
    </inertial>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.11 0 0.01" rpy="-0.2 0.3 -0.6"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.0" upper="3.0" velocity="5" effort="10"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0.03 0.004 -0.006" rpy="0.35 -0.15 0.25"/>
      <mass value="0.35"/>
      <inertia ixx="5.936238e-04" ixy="-6.234321e-06" ixz="3.436820e-05" iyy="3.989166e-04" iyz="1.296335e-04" izz="3.674597e-04"/>
    </inertial>
  </link>

  <joint name="tool_fixed" type="fixed">
    <parent link="link5"/>
    <child link="tool_link"/>
    <origin xyz="0.05 0.01 0.02" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="tool_link">
    <inertial>
      <origin xyz="0.02 0.0 0.01" rpy="-0.3 0.4 0.1"/>
      <mass value="0.1"/>
      <inertia ixx="1.809181e-04" ixy="-1.458263e-05" ixz="-2.672301e-05" iyy="1.549659e-04" iyz="2.408868e-05" izz="1.041160e-04"/>
    </inertial>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="tool_link"/>
    <child link="end_effector_link"/>
    <origin xyz="0.04 0 0" rpy="0 -0.5 0.25"/>
  </joint>
  <link name="end_effector_link"/>
</robot>
