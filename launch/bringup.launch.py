"""Driver + controller for a real ROS 2 Jazzy install:

    ros2 launch omx_control bringup.launch.py gains:=paper_ise mode:=lockstep rate:=4000

(The PyPI wheels used by `make demo` have no launch; there the demo starts the same executables itself.)
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("omx_control")
    gains_file = PythonExpression(["'", os.path.join(share, "config", "gains", ""), "' + '",
                                   LaunchConfiguration("gains"), "' + '.yaml'"])
    args = [
        DeclareLaunchArgument("gains", default_value="paper_ise",
                              description="gain file under config/gains (seed 000 Table III: paper_iae ... paper_ptl)"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="driver mode: realtime | lockstep"),
        DeclareLaunchArgument("rate", default_value="4000",
                              description="driver rate in Hz (seed 000's gains need 4 kHz, DESIGN §6)"),
        DeclareLaunchArgument("control_law", default_value="pdgc",
                              description="pdgc | pd_desired_gravity | pd | pd_feedforward | pd_feedforward_desired"),
    ]
    driver = Node(package="omx_control", executable="omx_driver", name="omx_driver", output="screen",
                  parameters=[{"mode": LaunchConfiguration("mode"),
                               "rate": PythonExpression(["float(", LaunchConfiguration("rate"), ")"])}])
    controller = Node(package="omx_control", executable="omx_controller", name="pdgc_controller", output="screen",
                      parameters=[gains_file, {"control_law": LaunchConfiguration("control_law")}])
    return LaunchDescription(args + [driver, controller])
