"""The robocap graph with a stock ROS 2 Jazzy: `ros2 launch robocap_captioner robocap.launch.py [name:=value ...]`.

    ros2 launch robocap_captioner robocap.launch.py                       # simulator + segmenter + captioner
    ros2 launch robocap_captioner robocap.launch.py sim:=false intake_poll_period_s:=0.1 twist_source:=odometry \\
        params_file:=my_robot.yaml joint_states_topic:=/my_robot/joint_states odom_topic:=/odom \\
        image_topic:=/camera/color/image_raw                             # beside a real robot
    ros2 launch robocap_captioner robocap.launch.py namespace:=/robot2 seed:=3 num_actions:=10 speed_factor:=3.0
    ros2 launch robocap_captioner robocap.launch.py --show-args

The nodes read the installed parameters files (share/robocap_captioner/config/robocap_params.yaml,
share/robocap_sim/config/sim_params.yaml; their `/**/node_name` keys apply in any namespace), then `params_file`
if given (the same layout: a robot's `joint_map`, `max_image_age_s`, ...), then the parameter arguments below that
are given; an argument left empty leaves the parameter to those files. The `*_topic` arguments remap the sensor
topics of the simulator and the segmenter onto a robot's own names. The simulator holds still until the segmenter
listens to its sensors and the captioner to the segmenter's closed actions (`wait_for_subscribers`,
`wait_for_captioner`), so no action is lost while the nodes start. Each node ends within 2 s of SIGINT or SIGTERM,
and also when this launch process dies. (launch is not installable from PyPI: tests/test_launch_file.py loads this
file with a stand-in for the launch API and checks that every argument reaches a parameter the node declares, or a
topic it uses.)
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from robocap_msgs_py import topics

GRAPH_ARGUMENTS = (
    # (name, default, description)
    ("namespace", topics.DEFAULT_NAMESPACE, "Namespace of the graph (topics are relative to it); one per robot."),
    ("sim", "true", "Also start the pybullet simulator (false: caption a real robot's topics)."),
    ("params_file", "", "Your own parameters file for the nodes (keys /**/robocap_segmenter, /**/robocap_captioner, "
                        "/**/robocap_sim), read after the installed ones; empty: none."),
)
PARAMETER_ARGUMENTS = (
    # (name, the nodes it sets, the value's type, description); empty (the default): the params files decide
    ("seed", ("robocap_sim",), int, "Simulator: seed of the world layout and of every action drawn."),
    ("num_actions", ("robocap_sim",), int, "Simulator: actions to perform, then stop (0 = endless)."),
    ("speed_factor", ("robocap_sim",), float, "Simulator: simulated seconds per wall second."),
    ("model", ("robocap_segmenter", "robocap_captioner"), str,
     "Model bundle directory for segmenter and captioner (the installed file: the shipped bundle)."),
    ("use_boundary_topic", ("robocap_segmenter",), bool, "Segmenter: close actions on the executive's boundary hints."),
    ("intake_poll_period_s", ("robocap_segmenter",), float,
     "Segmenter: > 0 takes joint states, base velocities and images in batches (0.1 for a real robot's 50-1000 Hz "
     "joint_states; the installed file's 0: one executor wake-up each)."),
    ("twist_source", ("robocap_segmenter",), str,
     "Segmenter: base velocity from base_velocity (twist: geometry_msgs/Twist) or odom (odometry: nav_msgs/Odometry)."),
    ("image_transport", ("robocap_segmenter",), str,
     "Segmenter: camera as sensor_msgs/Image (raw) or CompressedImage (compressed)."),
    ("beam_size", ("robocap_captioner",), int, "Captioner: beam width of caption decoding (1 = greedy)."),
)
TOPIC_ARGUMENTS = (
    # (name, the robocap topic it remaps in the simulator and the segmenter); empty: not remapped
    ("joint_states_topic", topics.JOINT_STATES),
    ("image_topic", topics.HAND_CAMERA_IMAGE),
    ("compressed_image_topic", topics.HAND_CAMERA_COMPRESSED),
    ("odom_topic", topics.ODOMETRY),
    ("base_velocity_topic", topics.BASE_VELOCITY),
)
SIM_FIXED = {"wait_for_subscribers": 1, "wait_for_captioner": True}
"""What the launched simulator always gets: it waits for the graph before its first action."""


def _typed(name: str, text: str, kind: type) -> object:
    """A launch argument's text as its parameter's type; ValueError naming the argument otherwise."""
    if kind is str:
        return text
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"launch argument {name}:={text!r}: expected true or false")
        return text.lower() == "true"
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = None
    if type(value) is int or (kind is float and type(value) is float):
        return kind(value)
    raise ValueError(f"launch argument {name}:={text!r}: expected {'an integer' if kind is int else 'a number'}")


def _nodes(context: LaunchContext) -> list[Node]:
    """The graph's nodes, for the launch arguments' values."""
    given = context.launch_configurations
    with_sim = _typed("sim", given.get("sim", "true"), bool)
    params = os.path.join(get_package_share_directory("robocap_captioner"), "config", "robocap_params.yaml")
    installed = {"robocap_segmenter": params, "robocap_captioner": params}
    if with_sim:  # (robocap_sim is looked up only then: a robot's workspace may not have it)
        installed = {"robocap_sim": os.path.join(get_package_share_directory("robocap_sim"), "config",
                                                 "sim_params.yaml"), **installed}
    remaps = [(topic, given[name]) for name, topic in TOPIC_ARGUMENTS if given.get(name)]
    params_file = given.get("params_file", "")
    if params_file and not os.path.isfile(params_file):
        raise ValueError(f"launch argument params_file:={params_file!r}: no such file")
    nodes = []
    for name in installed:  # (each node's package has its name)
        overrides: dict[str, object] = dict(SIM_FIXED) if name == "robocap_sim" else {}
        overrides.update({argument: _typed(argument, given[argument], kind)
                          for argument, targets, kind, _ in PARAMETER_ARGUMENTS
                          if name in targets and given.get(argument, "") != ""})
        files = [installed[name], *([os.path.abspath(params_file)] if params_file else [])]
        nodes.append(Node(package=name, executable="node", name=name,
                          namespace=given.get("namespace", topics.DEFAULT_NAMESPACE), output="screen",
                          parameters=[*files, overrides],
                          remappings=[] if name == "robocap_captioner" else remaps))
    return nodes


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in GRAPH_ARGUMENTS),
        *(DeclareLaunchArgument(name, default_value="", description=f"{description} Empty: the params files' value.")
          for name, _, _, description in PARAMETER_ARGUMENTS),
        *(DeclareLaunchArgument(name, default_value="", description=f"Your robot's name for {topic} (the simulator "
                                                                    f"and the segmenter are remapped); empty: {topic}.")
          for name, topic in TOPIC_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
