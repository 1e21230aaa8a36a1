# ros2_control controllers for driving the real OpenMANIPULATOR-X with omx_controller (issue 13), for
# ROBOTIS' Jazzy stack (ROBOTIS-GIT/open_manipulator: ros2_control_node + dynamixel_hardware_interface):
#   ros2 launch omx_control real_arm.launch.py        (launch/real_arm.launch.py loads this file)
# joint_state_broadcaster publishes /joint_states (joint1..joint4 and gripper_left_joint; omx_controller takes
# its joints by name); effort_controller takes std_msgs/Float64MultiArray on /effort_controller/commands, N·m in
# the order of `joints` below, which is omx_controller's `joints` order (its command_interface forward_effort,
# command_topic /effort_controller/commands). The arm joints' command interface must be `effort` in the
# ros2_control xacro, with the servos in Operating Mode 0 (current): see README "Real arm (ros2_control)".
controller_manager:
  ros__parameters:
    # ROBOTIS' config/omx/hardware_controller_manager.yaml runs at 100 Hz: gains must be stable there with the
    # one period a command waits for the next update (config/gains/tuned_ise_100hz.yaml is)
    update_rate: 100  # Hz

    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster

    effort_controller:
      type: effort_controllers/JointGroupEffortController

effort_controller:
  ros__parameters:
    joints:
      - joint1
      - joint2
      - joint3
      - joint4
