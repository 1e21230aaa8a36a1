<?xml version="1.0"?>
<!--
  OpenMANIPULATOR-X (ROBOTIS), written for omx_control from ../shared/PARAMETERS.md.
  Source of every number: ROBOTIS-GIT/open_manipulator, branch humble,
  open_manipulator_x_description/urdf/open_manipulator_x.urdf.xacro (same inertials on noetic and jazzy).
  joint1 height z = 0.017 as on humble (jazzy sets 0.0 without a reason; 0.017 matches the meshes and seed 000's
  d1 = 0.077 = 0.017 + 0.0595 rounded).
  Gripper: the URDF's fingers are 1 g placeholders; this file uses ROBOTIS' own ROS 1 library values
  (open_manipulator_libs/src/open_manipulator.cpp, addTool("gripper")): 0.0644 kg in all, COM x = 0.028 + 8.3720668e-03
  in the link5 frame. Modelled physically as two fixed fingers of 0.032218127 kg at y = +/-0.0246 (the library's
  single-body COM y = 0.0246 is one finger's); each finger takes half of the library's inertia, the right one with
  ixy mirrored (assumed split). Fingers are fixed: this project controls the four arm joints.
  Joint angles are ROBOTIS' (zero = upright pose of seed 000 Fig. 1; joints 2-4 turn about +y).
  Velocity limit 4.8 rad/s; the URDF effort values (1 or 1000) are not torque limits (see omx_x.yaml).
-->
<robot name="open_manipulator_x">
  <link name="world"/>
  <joint name="world_fixed" type="fixed">
    <parent link="world"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="3.0876154e-04 0.0 -1.2176461e-04" rpy="0 0 0"/>
      <mass value="7.9119962e-02"/>
      <inertia ixx="1.2505234e-05" ixy="0.0" ixz="-1.7855208e-07" iyy="2.1898364e-05" iyz="0.0" izz="1.9267361e-05"/>
    </inertial>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.012 0.0 0.017" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit velocity="4.8" effort="1" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="-3.0184870e-04 5.4043684e-04 0.047433464" rpy="0 0 0"/>
      <mass value="9.8406837e-02"/>
      <inertia ixx="3.4543422e-05" ixy="-1.6031095e-08" ixz="-3.8375155e-07" iyy="3.2689329e-05" iyz="2.8511935e-08" izz="1.8850320e-05"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.0 0.0 0.0595" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="4.8" effort="1" lower="-1.5" upper="1.5"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="1.0308393e-02 3.7743363e-04 1.0170197e-01" rpy="0 0 0"/>
      <mass value="1.3850917e-01"/>
      <inertia ixx="3.3055381e-04" ixy="-9.7940978e-08" ixz="-3.8505711e-05" iyy="3.4290447e-04" iyz="-1.5717516e-06" izz="6.0346498e-05"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.024 0 0.128" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="4.8" effort="1" lower="-1.5" upper="1.4"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="9.0909590e-02 3.8929816e-04 2.2413279e-04" rpy="0 0 0"/>
      <mass value="1.3274562e-01"/>
      <inertia ixx="3.0654178e-05" ixy="-1.2764155e-06" ixz="-2.6874417e-07" iyy="2.4230292e-04" iyz="1.1559550e-08" izz="2.5155057e-04"/>
    </inertial>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.124 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit velocity="4.8" effort="1" lower="-1.7" upper="1.97"/>
  </joint>

  <link name="link5">
    <inertial>
      <origin xyz="4.4206755e-02 3.6839985e-07 8.9142216e-03" rpy="0 0 0"/>
      <mass value="1.4327573e-01"/>
      <inertia ixx="8.0870749e-05" ixy="0.0" ixz="-1.0157896e-06" iyy="7.5980465e-05" iyz="0.0" izz="9.3127351e-05"/>
    </inertial>
  </link>

  <joint name="gripper_left_fixed" type="fixed">
    <parent link="link5"/>
    <child link="gripper_left_link"/>
    <origin xyz="0.0363720668 0.0246 0.0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.032218127"/>
      <inertia ixx="4.7784413e-06" ixy="1.4212322e-06" ixz="0.0" iyy="1.12764355e-05" iyz="0.0" izz="8.802653e-06"/>
    </inertial>
  </link>

  <joint name="gripper_right_fixed" type="fixed">
    <parent link="link5"/>
    <child link="gripper_right_link"/>
    <origin xyz="0.0363720668 -0.0246 0.0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.032218127"/>
      <inertia ixx="4.7784413e-06" ixy="-1.4212322e-06" ixz="0.0" iyy="1.12764355e-05" iyz="0.0" izz="8.802653e-06"/>
    </inertial>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link5"/>
    <child link="end_effector_link"/>
    <origin xyz="0.126 0.0 0.0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector_link"/>
</robot>
