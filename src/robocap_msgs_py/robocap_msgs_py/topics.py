"""Topic names of the robocap graph.

Every robocap topic is relative: it resolves against the node's namespace, and every robocap node starts in
`DEFAULT_NAMESPACE` (`/robot`) unless `--ros-args -r __ns:=/robot2` (or a launch file's `namespace`) overrides it,
so `ros2 run robocap_captioner node` publishes `/robot/caption`, and a second graph in `/robot2` captions a second
robot. Only `/diagnostics` is absolute (the ROS convention; statuses carry their namespace as `hardware_id`).
Bags hold the resolved (absolute) names: `resolve(JOINT_STATES)` is `/robot/joint_states`.
"""

from typing import Final

DEFAULT_NAMESPACE: Final[str] = "/robot"
"""The namespace every robocap node starts in (rclpy applies a `__ns` remap over it)."""

JOINT_STATES: Final[str] = "joint_states"
"""sensor_msgs/JointState: joint positions by name (the simulator: the 9 actuated joints; a robot: any set)."""
BASE_VELOCITY: Final[str] = "base_velocity"
"""geometry_msgs/Twist: the observed omnidirectional base velocity (vx, vy, wz) in the base frame."""
ODOMETRY: Final[str] = "odom"
"""nav_msgs/Odometry: the base's odometry; its twist is the base velocity (a robot's alternative to a Twist)."""
HAND_CAMERA_IMAGE: Final[str] = "hand_camera/image_raw"
"""sensor_msgs/Image: the arm-tip camera."""
HAND_CAMERA_COMPRESSED: Final[str] = "hand_camera/image_raw/compressed"
"""sensor_msgs/CompressedImage (jpeg/png): the arm-tip camera, compressed (image_transport's name)."""
GROUND_TRUTH: Final[str] = "ground_truth/action"
"""std_msgs/String (JSON): what the simulator actually did, one message per finished action; for evaluation."""
ACTION_BOUNDARY: Final[str] = "executive/action_done"
"""std_msgs/Header: optional hint from a robot executive that the current action just ended (stamp = end)."""
TOKENS: Final[str] = "segmenter/tokens"
CLOSED_ACTION: Final[str] = "segmenter/action"
CAPTION: Final[str] = "caption"
"""std_msgs/String: one plain-English caption per finished action."""
CAPTION_DETAIL: Final[str] = "caption/detail"
DIAGNOSTICS: Final[str] = "/diagnostics"


def check_namespace(namespace: str) -> str:
    """`namespace` if it is an absolute ROS namespace ("/", "/robot2", "/site/robot_3"); ValueError otherwise."""
    parts = namespace.split("/")
    if not namespace.startswith("/") or (namespace != "/" and not all(
            p and (p[0].isalpha() or p[0] == "_") and all(c.isalnum() or c == "_" for c in p) for p in parts[1:])):
        raise ValueError(f"namespace {namespace!r}: expected an absolute ROS namespace such as /robot or /robot2")
    return namespace


def resolve(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """The absolute name a node in `namespace` uses for topic `name` (as rclpy resolves it; no remaps)."""
    if name.startswith("/"):
        return name
    check_namespace(namespace)
    return f"{namespace.rstrip('/')}/{name}"


def relative(absolute: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """The inverse of `resolve`: "/robot/joint_states" -> "joint_states" (absolute names outside `namespace`, such
    as /diagnostics, are returned unchanged)."""
    prefix = namespace.rstrip("/") + "/"
    return absolute[len(prefix):] if absolute.startswith(prefix) else absolute


def hardware_id(namespace: str) -> str:
    """The /diagnostics `hardware_id` of robocap's nodes in `namespace`: "/robot" -> "robot" (one per robot)."""
    return namespace.strip("/")
