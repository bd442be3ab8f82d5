"""Stock ROS 2 Jazzy: `ros2 launch robocap_captioner robocap.launch.py [sim:=true] [speed_factor:=1.0]`.

Starts the segmenter and the captioner with the installed parameters file, and optionally the simulator.
(launch is not installable from PyPI, so this file is not exercised by the tests; `make demo` starts the same three
executables as separate processes.)
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("robocap_captioner"), "config", "robocap_params.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("sim", default_value="true", description="Also start the pybullet simulator."),
        DeclareLaunchArgument("speed_factor", default_value="1.0", description="Simulator speed factor."),
        Node(package="robocap_sim", executable="node", name="robocap_sim",
             condition=IfCondition(LaunchConfiguration("sim")),
             parameters=[{"speed_factor": LaunchConfiguration("speed_factor")}], output="screen"),
        Node(package="robocap_segmenter", executable="node", name="robocap_segmenter", parameters=[params],
             output="screen"),
        Node(package="robocap_captioner", executable="node", name="robocap_captioner", parameters=[params],
             output="screen"),
    ])
