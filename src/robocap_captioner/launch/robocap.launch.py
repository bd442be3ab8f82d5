"""The robocap graph with a stock ROS 2 Jazzy: `ros2 launch robocap_captioner robocap.launch.py [name:=value ...]`.

    ros2 launch robocap_captioner robocap.launch.py                       # simulator + segmenter + captioner
    ros2 launch robocap_captioner robocap.launch.py sim:=false intake_poll_period_s:=0.1   # beside a real robot
    ros2 launch robocap_captioner robocap.launch.py namespace:=/robot2 seed:=3 num_actions:=10 speed_factor:=3.0
    ros2 launch robocap_captioner robocap.launch.py --show-args

The nodes read the installed parameters files (share/robocap_captioner/config/robocap_params.yaml,
share/robocap_sim/config/sim_params.yaml; their `/**/node_name` keys apply in any namespace); the arguments below
override them. The simulator holds still until the segmenter listens to its sensors and the
captioner to the segmenter's closed actions (`wait_for_subscribers`, `wait_for_captioner`), so no action is lost
while the nodes start. Each node ends within 2 s of SIGINT or SIGTERM, and also when this launch process dies.
(launch is not installable from PyPI: tests/test_launch_file.py loads this file with a stand-in for the launch API
and checks that every argument reaches a parameter the node declares.)
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

ARGUMENTS = (
    # (name, default, description, the value's type)
    ("namespace", "/robot", "Namespace of the graph (topics are relative to it); one per robot.", str),
    ("sim", "true", "Also start the pybullet simulator (false: caption a real robot's topics).", bool),
    ("seed", "0", "Simulator: seed of the world layout and of every action drawn.", int),
    ("num_actions", "0", "Simulator: actions to perform, then stop (0 = endless).", int),
    ("speed_factor", "1.0", "Simulator: simulated seconds per wall second.", float),
    ("model", "", "Model bundle directory for segmenter and captioner (empty: the shipped default).", str),
    ("use_boundary_topic", "true", "Segmenter: close actions on the executive's boundary hints.", bool),
    ("intake_poll_period_s", "0.0", "Segmenter: > 0 takes joint states and base velocities in batches (0.1 for a "
                                    "real robot's 50-1000 Hz joint_states; 0: one executor wake-up each).", float),
    ("beam_size", "5", "Captioner: beam width of caption decoding (1 = greedy).", int),
)


def _value(name: str, kind: type) -> ParameterValue:
    return ParameterValue(LaunchConfiguration(name), value_type=kind)


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("robocap_captioner"), "config", "robocap_params.yaml")
    sim_params = os.path.join(get_package_share_directory("robocap_sim"), "config", "sim_params.yaml")
    namespace = LaunchConfiguration("namespace")
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description, _ in ARGUMENTS),
        Node(package="robocap_sim", executable="node", name="robocap_sim", namespace=namespace,
             condition=IfCondition(LaunchConfiguration("sim")), output="screen",
             parameters=[sim_params, {"seed": _value("seed", int), "num_actions": _value("num_actions", int),
                          "speed_factor": _value("speed_factor", float),
                          "wait_for_subscribers": 1, "wait_for_captioner": True}]),
        Node(package="robocap_segmenter", executable="node", name="robocap_segmenter", namespace=namespace,
             output="screen",
             parameters=[params, {"model": _value("model", str),
                                  "use_boundary_topic": _value("use_boundary_topic", bool),
                                  "intake_poll_period_s": _value("intake_poll_period_s", float)}]),
        Node(package="robocap_captioner", executable="node", name="robocap_captioner", namespace=namespace,
             output="screen",
             parameters=[params, {"model": _value("model", str), "beam_size": _value("beam_size", int)}]),
    ])
