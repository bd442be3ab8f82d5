"""Replay a rosbag2 bag (MCAP or sqlite3) into the robocap graph, as if the robot were running.

    ros2 run robocap_data replay --ros-args -p bag:=BAG [-p rate:=1.0] \\
        [-p topic_map:='["/hsr/joint_states:=/robot/joint_states"]'] [-p joint_map:='["my_lift:=arm_lift_joint"]']

Publishes the bag's JointState, Twist and Image (and ground truth / action boundary when present) on robocap's
topics with their original relative timing (log times) scaled by `rate`; header stamps stay as recorded, since the
segmenter works on stamps. `topic_map` renames another robot's topics onto robocap's, `joint_map` renames its
joints onto the model's (and JointStates are reordered, the model's joints first; a robot's JointStates may each
carry only some of them). A bag that cannot be read, lacks a sensor topic or whose joint states do not name every
model joint within their first 2 s stops the node before it publishes anything: one error line, exit code 2.
"""

import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

import rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState

from robocap_data.bags.io import (
    DEFAULT_QOS,
    EVENT_TOPICS,
    HAND_CAMERA_IMAGE,
    JOINT_STATES,
    MESSAGE_CLASSES,
    SENSOR_TOPICS,
    TOPIC_TYPES,
    BagError,
    BagInfo,
    BagMessage,
    UnknownJoints,
    missing_joints_error,
    open_bag,
    parse_topic_map,
    read_messages,
    remap_joint_state,
)
from robocap_data.stream.resample import ResampleConfig, parse_joint_map
from robocap_msgs_py import topics
from robocap_msgs_py.config import ConfigError, setting, validate
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.node_main import run_node
from robocap_msgs_py.parameters import declare_config, parameters_text


@dataclass(frozen=True)
class ReplayConfig:
    """The replay node's parameters (all start-up only)."""

    bag: str = setting("", "rosbag2 directory to replay (MCAP or sqlite3); required")
    rate: float = setting(1.0, "Playback speed relative to the recording's log times (2.0: twice as fast)",
                          range=(0.01, 100.0))
    topic_map: tuple[str, ...] = setting((), "Bag topics renamed onto robocap's: "
                                             "['/hsr/joint_states:=/robot/joint_states', ...]")
    joint_map: tuple[str, ...] = setting((), "Bag joint names renamed onto the model's: "
                                             "['my_arm_lift:=arm_lift_joint', ...]")
    exit_when_done: bool = setting(True, "Exit once the whole bag is published")
    wait_for_subscribers: int = setting(0, "Start publishing only once this many nodes subscribe to joint states "
                                           "and images", range=(0, None))
    start_delay_s: float = setting(1.0, "Seconds between finding the subscribers and the first message (a publisher "
                                        "sees a subscriber before that subscriber has matched it, and best-effort "
                                        "messages sent in between are lost)", unit="s", range=(0.0, 60.0))
    linger_s: float = setting(1.0, "Seconds to stay up after the last message, so that reliable deliveries "
                                   "complete", unit="s", range=(0.0, 60.0))

    def __post_init__(self) -> None:
        validate(self)
        for name, parse in (("topic_map", parse_topic_map), ("joint_map", parse_joint_map)):
            try:
                parse(getattr(self, name), name, *((JOINT_NAMES,) if name == "joint_map" else ()))
            except ValueError as exc:
                path, _, problem = str(exc).partition(": ")
                raise ConfigError(path, problem) from None


@dataclass(frozen=True)
class ReplayPlan:
    """A checked bag: what will be published."""

    info: BagInfo
    topics: tuple[str, ...]
    topic_map: dict[str, str]
    joint_map: dict[str, str]


def plan_replay(config: ReplayConfig) -> ReplayPlan:
    """Open and check the bag (readable, sensor topics present, its first JOINT_SCAN_S of joint states name every
    model joint, in one message or several).
    Raises BagError, ValueError or UnknownJoints with a message that says what is wrong."""
    topic_map = parse_topic_map(config.topic_map)
    joint_map = parse_joint_map(config.joint_map, model_joints=JOINT_NAMES)
    info = open_bag(config.bag, topic_map)
    info.require_sources()
    present = tuple(t for t in (*SENSOR_TOPICS, *EVENT_TOPICS) if t in info.topics
                    and info.topics[t].msgtype == TOPIC_TYPES[t])
    seen: dict[str, None] = {}  # the bag's joint names, in order of appearance
    first: int | None = None
    for message in read_messages(config.bag, [JOINT_STATES], topic_map):
        first = message.log_ns if first is None else first
        if message.log_ns - first > JOINT_SCAN_S * 1e9:
            break
        check_joint_state(message, joint_map, info)
        seen.update(dict.fromkeys(message.msg.name))
    named = {joint_map.get(n, n) for n in seen}
    missing = [n for n in JOINT_NAMES if n not in named]
    if missing:
        bag_topic = info.topics[JOINT_STATES].name
        raise UnknownJoints(f"{info.path}: topic {bag_topic}: " + str(missing_joints_error(
            missing, list(seen), joint_map, f"its joint states of the first {JOINT_SCAN_S:g} s name")))
    return ReplayPlan(info, present, topic_map, joint_map)


JOINT_SCAN_S = ResampleConfig().missing_joint_after_s
"""Seconds of the bag's joint states in which every model joint must be named (the segmenter's default
missing_joint_after_s, 2 s): a robot may split its joints over several messages."""


def check_joint_state(message: BagMessage, joint_map: dict[str, str], info: BagInfo) -> JointState:
    """The message's JointState renamed into the model's names, the model's joints first (it may have only some of
    them, or bad values: the segmenter rejects and counts those as it would live); UnknownJoints naming the topic if
    the joint map makes two of its joints one."""
    try:
        return remap_joint_state(message.msg, joint_map, require_all=False)
    except UnknownJoints as exc:
        raise UnknownJoints(f"{info.path}: topic {message.bag_topic}: {exc}") from None


def schedule(messages: Iterator[BagMessage], rate: float) -> Iterator[tuple[float, BagMessage]]:
    """(seconds after the start at which to publish, message), keeping the recording's relative log times."""
    first: int | None = None
    for message in messages:
        if first is None:
            first = message.log_ns
        yield (message.log_ns - first) / 1e9 / rate, message


class ReplayNode(Node):
    def __init__(self) -> None:
        super().__init__("robocap_replay", namespace=topics.DEFAULT_NAMESPACE)
        self.config = declare_config(self, ReplayConfig())
        if not self.config.bag:
            raise ValueError("bag: required; pass --ros-args -p bag:=PATH_TO_BAG")
        self.plan = plan_replay(self.config)
        self._topic_publishers: dict[str, Publisher] = {
            # relative: `-r __ns:=/robot2` replays into the second robot's graph
            t: self.create_publisher(MESSAGE_CLASSES[TOPIC_TYPES[t]], topics.relative(t), DEFAULT_QOS[t])
            for t in self.plan.topics
        }
        self.published = 0
        info = self.plan.info
        self.get_logger().info(
            f"replaying {info.path} ({info.message_count} messages, {(info.end_ns - info.start_ns) / 1e9:.1f} s) "
            f"at x{self.config.rate} on {', '.join(p.topic_name for p in self._topic_publishers.values())}")

    def subscribers_ready(self) -> bool:
        wanted = self.config.wait_for_subscribers
        return wanted == 0 or all(self._topic_publishers[t].get_subscription_count() >= wanted
                                  for t in (JOINT_STATES, HAND_CAMERA_IMAGE))

    def messages(self) -> Iterator[tuple[float, BagMessage]]:
        return schedule(read_messages(self.config.bag, self.plan.topics, self.plan.topic_map), self.config.rate)

    def publish(self, message: BagMessage) -> None:
        msg = message.msg
        if message.topic == JOINT_STATES:
            msg = check_joint_state(message, self.plan.joint_map, self.plan.info)
        self._topic_publishers[message.topic].publish(msg)
        self.published += 1


def _wait(node: Node, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while rclpy.ok() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))


def run(node: ReplayNode) -> None:
    """Wait for subscribers, publish the bag on schedule, linger."""
    while rclpy.ok() and not node.subscribers_ready():
        rclpy.spin_once(node, timeout_sec=0.05)
    _wait(node, node.config.start_delay_s)
    start = time.monotonic()
    for offset, message in node.messages():
        delay = start + offset - time.monotonic()
        if delay > 0:
            _wait(node, delay)
        if not rclpy.ok():
            return
        node.publish(message)
    node.get_logger().info(f"done: {node.published} messages replayed")
    _wait(node, node.config.linger_s)


def usage() -> str:
    """`--help` text: the command line and every parameter."""
    lines = ["usage: " + __doc__.split("\n\n")[1].strip(), "", "parameters (--ros-args -p NAME:=VALUE):"]
    return "\n".join(lines) + "\n" + parameters_text(ReplayConfig()).rstrip("\n")


def _replay(node: "ReplayNode") -> None:
    run(node)
    if not node.config.exit_when_done:
        rclpy.spin(node)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    if any(a in ("-h", "--help") for a in remove_ros_args(argv)[1:]):
        print(usage())
        return 0
    bad_bag = ((BagError, "error"), (UnknownJoints, "error"))
    return run_node("robocap_data replay", ReplayNode, _replay, args=argv,
                    startup_errors=(*bad_bag, (ValueError, "invalid parameter")), run_errors=bad_bag)


if __name__ == "__main__":
    sys.exit(main())
