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
file with a stand-in for the launch API and checks that every argument reaches a parameter the nodes declare, or a
remap of a robocap sensor topic.)
"""

import difflib
import math
import os
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.logging import get_logger
from launch_ros.actions import Node

from robocap_msgs_py import topics
from robocap_msgs_py.parameters import flatten_parameters, generated_parameters

NODES = ("robocap_sim", "robocap_segmenter", "robocap_captioner")
"""The graph's nodes; each one's package has its name."""
GRAPH_ARGUMENTS = (
    # (name, default, description)
    ("namespace", topics.DEFAULT_NAMESPACE, "Namespace of the graph (topics are relative to it); one per robot."),
    ("sim", "true", "Also start the pybullet simulator (false: caption a real robot's topics)."),
    ("params_file", "", "Your own parameters file for the nodes (sections /**/robocap_segmenter, "
                        "/**/robocap_captioner, /**/robocap_sim), read after the installed ones; empty: none."),
)
PARAMETER_ARGUMENTS = (
    # (name, the nodes it sets, the value's type, description); empty (the default): the params files decide
    ("seed", ("robocap_sim",), int, "Simulator: seed of the world layout and of every action drawn."),
    ("num_actions", ("robocap_sim",), int, "Simulator: actions to perform, then stop (0 = endless)."),
    ("speed_factor", ("robocap_sim",), float, "Simulator: simulated seconds per wall second."),
    ("model", ("robocap_segmenter", "robocap_captioner"), str,
     "Model bundle directory for segmenter and captioner (empty in the installed files: the shipped bundle; an empty "
     "argument cannot undo a params_file's model)."),
    ("use_boundary_topic", ("robocap_segmenter",), bool, "Segmenter: close actions on the executive's boundary hints."),
    ("intake_poll_period_s", ("robocap_segmenter",), float,
     "Segmenter: > 0 takes joint states, base velocities and images in batches (0.1 for a real robot's 50-1000 Hz "
     "joint_states; 0: one executor wake-up each)."),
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
ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""What every rclpy node declares itself, besides the parameters in robocap's files."""
_TRUE, _FALSE = ("true", "1"), ("false", "0")  # (what launch's IfCondition accepts, in any case)


def _installed_params(name: str) -> str | None:
    """The installed params file of node `name`, None if its package is not installed."""
    package, file = ("robocap_sim", "sim_params.yaml") if name == "robocap_sim" else \
        ("robocap_captioner", "robocap_params.yaml")
    try:
        return os.path.join(get_package_share_directory(package), "config", file)
    except PackageNotFoundError:
        return None


def _installed_values(path: str, name: str) -> dict[str, Any]:
    """Node `name`'s parameters in an installed (generated) params file, empty lists included."""
    with open(path, encoding="utf-8") as stream:
        return generated_parameters(stream.read(), name)


def _typed(name: str, text: str, kind: type) -> object:
    """A launch argument's text as its parameter's type; ValueError naming the argument otherwise."""
    if kind is str:
        return text
    if kind is bool:
        if text.lower() not in _TRUE + _FALSE:
            raise ValueError(f"launch argument {name}:={text!r}: expected true or false")
        return text.lower() in _TRUE
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or (kind is float and not math.isfinite(value)):
        raise ValueError(f"launch argument {name}:={text!r}: expected {'an integer' if kind is int else 'a number'}")
    return value


def _check_params_file(path: str, known: dict[str, set[str]]) -> None:
    """A user's params file: each section names a robocap node (`/**/robocap_segmenter`, a full name such as
    `/robot/robocap_segmenter`, or `/**`) and holds `ros__parameters`; ValueError naming the argument otherwise.
    Names no node declares are warned about (the nodes would ignore them)."""
    try:
        with open(path, encoding="utf-8") as stream:
            data = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"launch argument params_file:={path!r}: cannot read it ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"launch argument params_file:={path!r}: expected sections such as /**/robocap_segmenter")
    for key, section in data.items():
        node = str(key).rsplit("/", 1)[-1]
        if str(key) != "/**" and (not str(key).startswith("/") or node not in NODES):
            hint = f"/**/{node}" if node in NODES else "/**/robocap_segmenter, /**/robocap_captioner or /**/robocap_sim"
            raise ValueError(f"launch argument params_file:={path!r}: section {key!r} applies to no robocap node in a "
                             f"namespace; use {hint}")
        parameters = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(parameters, dict):
            raise ValueError(f"launch argument params_file:={path!r}: section {key!r} has no ros__parameters mapping")
        if node not in known and str(key) != "/**":
            continue  # (robocap_sim not installed: nothing to check its names against)
        names = set(ROS_PARAMETERS).union(*(known.get(n, set()) for n in (NODES if str(key) == "/**" else (node,))))
        for unknown in sorted(n for n in flatten_parameters(parameters) if n not in names):
            close = difflib.get_close_matches(unknown, sorted(names), n=1)
            get_logger("robocap.launch").warning(
                f"params_file {path}: {key} sets {unknown!r}, which no node there declares (ignored)"
                + (f"; did you mean {close[0]!r}?" if close else ""))


def _nodes(context: LaunchContext) -> list[Node]:
    """The graph's nodes, for the launch arguments' values."""
    given = context.launch_configurations
    with_sim = _typed("sim", given.get("sim", "true"), bool)
    installed = {name: _installed_params(name) for name in NODES if with_sim or name != "robocap_sim"}
    if installed.get("robocap_sim", "") is None:
        raise ValueError("launch argument sim:=true, but robocap_sim is not installed in this workspace: build it, or "
                         "give sim:=false to caption a real robot")
    params_file = os.path.abspath(os.path.expanduser(given["params_file"])) if given.get("params_file") else ""
    if params_file:
        _check_params_file(params_file, {name: set(_installed_values(path, name))
                                         for name in NODES if (path := _installed_params(name)) is not None})
    remaps = {topic: given[name] for name, topic in TOPIC_ARGUMENTS if given.get(name)}
    if topics.HAND_CAMERA_IMAGE in remaps and topics.HAND_CAMERA_COMPRESSED not in remaps:
        # (image_transport's convention: a camera's compressed stream is its image topic + /compressed)
        remaps[topics.HAND_CAMERA_COMPRESSED] = remaps[topics.HAND_CAMERA_IMAGE].rstrip("/") + "/compressed"
    nodes = []
    for name, path in installed.items():
        assert path is not None
        overrides: dict[str, object] = dict(SIM_FIXED) if name == "robocap_sim" else {}
        overrides.update({argument: _typed(argument, given[argument], kind)
                          for argument, targets, kind, _ in PARAMETER_ARGUMENTS
                          if name in targets and given.get(argument, "") != ""})
        nodes.append(Node(package=name, executable="node", name=name,
                          namespace=given.get("namespace", topics.DEFAULT_NAMESPACE), output="screen",
                          parameters=[path, *([params_file] if params_file else []), overrides],
                          remappings=[] if name == "robocap_captioner" else sorted(remaps.items())))
    return nodes


def _shown(value: Any) -> str:
    """A parameter's installed value as `--show-args` shows it."""
    if isinstance(value, bool):
        return str(value).lower()
    return "empty" if value in ("", []) else str(value)


def generate_launch_description() -> LaunchDescription:
    """The arguments (with the installed value of each parameter argument) and the graph's nodes."""
    installed = {name: _installed_values(path, name) for name in NODES if (path := _installed_params(name)) is not None}

    def now(argument: str, targets: tuple[str, ...]) -> str:
        values = {_shown(installed[n][argument]) for n in targets if argument in installed.get(n, {})}
        return f" Empty (the default): the params files' value (installed: {', '.join(sorted(values))})." if values \
            else " Empty (the default): the params files' value."

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in GRAPH_ARGUMENTS),
        *(DeclareLaunchArgument(name, default_value="", description=description + now(name, targets))
          for name, targets, _, description in PARAMETER_ARGUMENTS),
        *(DeclareLaunchArgument(name, default_value="", description=(
            f"Your robot's name for {topic} (absolute, e.g. /my_robot/{topic}; a relative one is in the namespace): "
            "the simulator's and the segmenter's topic is remapped onto it; empty: not remapped"
            + (f" ({topics.HAND_CAMERA_COMPRESSED}: image_topic + /compressed when image_topic is given)."
               if topic == topics.HAND_CAMERA_COMPRESSED else ".")))
          for name, topic in TOPIC_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
