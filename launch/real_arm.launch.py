"""omx_controller against ROBOTIS' ros2_control stack on the real OpenMANIPULATOR-X (issue 13; README "Real arm
(ros2_control)"), for a ROS 2 Jazzy install with ROBOTIS-GIT/open_manipulator (jazzy) and ros2_controllers:

    ros2 launch omx_control real_arm.launch.py description:=/path/to/omx_effort.urdf.xacro port_name:=/dev/ttyUSB0

Starts what ROBOTIS' open_manipulator_bringup omx.launch.py starts — ros2_control_node with the robot description
(the DYNAMIXEL hardware interface), robot_state_publisher, the spawner — but with config/ros2_control/
omx_effort_controllers.yaml (joint_state_broadcaster + effort_controller, an effort_controllers/
JointGroupEffortController on joint1..joint4) instead of ROBOTIS' position controllers, and our controller with
command_interface forward_effort on /effort_controller/commands. `description` must be a xacro whose arm joints
have the `effort` command interface with the servos in Operating Mode 0 (current); ROBOTIS' omx.urdf.xacro as it
ships has `position` only, and the spawner then fails to claim the effort interfaces (nothing moves).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import Command, FindExecutable, LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

EFFORT_CONTROLLER = "effort_controller"     # the name in config/ros2_control/omx_effort_controllers.yaml
COMMAND_TOPIC = f"/{EFFORT_CONTROLLER}/commands"
JOINTS = ["joint1", "joint2", "joint3", "joint4"]


def generate_launch_description():
    share = get_package_share_directory("omx_control")
    controllers_file = os.path.join(share, "config", "ros2_control", "omx_effort_controllers.yaml")
    gains_file = PythonExpression(["'", os.path.join(share, "config", "gains", ""), "' + '",
                                   LaunchConfiguration("gains"), "' + '.yaml'"])
    try:
        robotis_xacro = os.path.join(get_package_share_directory("open_manipulator_description"),
                                     "urdf", "omx", "omx.urdf.xacro")
    except Exception:  # noqa: BLE001 - ROBOTIS' packages not installed: `description` must be given
        robotis_xacro = ""
    args = [
        DeclareLaunchArgument("description", default_value=robotis_xacro,
                              description="robot xacro with effort command interfaces on joint1..joint4 "
                                          "(ROBOTIS' omx.urdf.xacro edited as README 'Real arm (ros2_control)' says)"),
        DeclareLaunchArgument("port_name", default_value="/dev/ttyUSB0", description="U2D2 serial port"),
        DeclareLaunchArgument("gains", default_value="tuned_ise_100hz",
                              description="gain file under config/gains, stable at the controller manager's 100 Hz "
                                          "with its one period of command delay"),
        DeclareLaunchArgument("torque_limit", default_value="1.0",
                              description="|u| per joint in N·m (first runs: low; seed 000 used 4.0)"),
        DeclareLaunchArgument("control_law", default_value="pdgc",
                              description="pdgc | pd_desired_gravity | pd | pd_feedforward | pd_feedforward_desired"),
    ]
    description = Command([FindExecutable(name="xacro"), " ", LaunchConfiguration("description"),
                           " port_name:=", LaunchConfiguration("port_name")])
    robot_description = {"robot_description": description}
    control_node = Node(package="controller_manager", executable="ros2_control_node", output="both",
                        parameters=[robot_description, controllers_file])
    spawner = Node(package="controller_manager", executable="spawner", output="both",
                   arguments=["joint_state_broadcaster", EFFORT_CONTROLLER, "--param-file", controllers_file])
    state_publisher = Node(package="robot_state_publisher", executable="robot_state_publisher", output="both",
                           parameters=[robot_description])
    controller = Node(package="omx_control", executable="omx_controller", name="pdgc_controller", output="screen",
                      parameters=[gains_file, {
                          "joints": JOINTS,
                          "command_interface": "forward_effort",
                          "command_topic": COMMAND_TOPIC,
                          "torque_limit": PythonExpression(["float(", LaunchConfiguration("torque_limit"), ")"]),
                          "control_law": LaunchConfiguration("control_law"),
                      }])
    return LaunchDescription(args + [control_node, spawner, state_publisher, controller])
