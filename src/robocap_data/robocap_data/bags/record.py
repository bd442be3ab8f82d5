"""Record robocap's sensor and event topics into a rosbag2 bag (MCAP by default).

    ros2 run robocap_data record --out BAG [--duration S | --actions N] [--storage mcap|sqlite3] [--best-effort]

Subscribes to the joint states, base velocity (Twist) and odometry, hand camera (raw and compressed), ground truth
and action boundary topics, and writes each message as it arrived, at the publisher's own rate (the rmw's CDR bytes,
standard types, the publisher's offered QoS in metadata.yaml, the DDS reception time as log time), so a stock
`ros2 bag info` / `ros2 bag play` accepts the bag.

The bag is written into a hidden temporary sibling (``.BAG.partial-*``) and moved to BAG only once finalised.
Stopping: ``--duration S`` (wall seconds after the first message), ``--actions N`` (after the N-th action boundary
and ``--tail`` seconds of stamps after it), or Ctrl-C / SIGTERM at any time: the recorder then finalises what it
has received, moves it to BAG and exits 0. Only a SIGKILL or power loss leaves the temporary sibling behind (never
a half bag at BAG); delete it by hand.
"""

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from robocap_data.bags.io import (
    ACTION_BOUNDARY,
    GROUND_TRUTH,
    HAND_CAMERA_COMPRESSED,
    HAND_CAMERA_IMAGE,
    JOINT_STATES,
    MESSAGE_CLASSES,
    ODOMETRY,
    STORAGES,
    TOPIC_TYPES,
    AtomicBagWriter,
    BagError,
    header_stamp_ns,
)
from robocap_msgs_py import topics
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import REQUIRED, ConfigError, OptionTable, add_options, setting, validate
from robocap_msgs_py.qos import EVENT_QOS


@dataclass(frozen=True)
class RecordConfig:
    """What to record and when to stop."""

    out: str = setting(REQUIRED, "Bag directory to create (must not exist)", cli=False)
    duration_s: float = setting(0.0, "Stop this many wall seconds after the first message (0 = until Ctrl-C)",
                                unit="s", range=(0.0, None))
    actions: int = setting(0, "Stop after this many action boundaries and --tail seconds after the last (0 = no "
                              "limit)", range=(0, None))
    tail_s: float = setting(1.0, "With actions: keep recording until joint states and images this many stamp "
                                 "seconds after the last boundary have arrived (so a hold-time segmenter sees the "
                                 "robot still)", unit="s", range=(0.0, None))
    tail_timeout_s: float = setting(5.0, "With actions: stop anyway after this many wall seconds without sensor "
                                         "messages after the last boundary", unit="s", range=(0.0, None),
                                    open=(True, False))
    storage: str = setting("mcap", "rosbag2 storage plugin", choices=sorted(STORAGES))
    best_effort: bool = setting(False, "Subscribe to the sensor topics best effort (to match a best-effort camera "
                                       "driver)")
    topics: tuple[str, ...] = setting(tuple(TOPIC_TYPES), "Topics to record", choices=tuple(TOPIC_TYPES), cli=False)

    def __post_init__(self) -> None:
        validate(self)
        if not self.out:
            raise ConfigError("out", "required: the bag directory to create")
        if self.duration_s and self.actions:
            raise ConfigError("duration_s", "give a duration or a number of actions, not both")


_CAMERA = (HAND_CAMERA_IMAGE, HAND_CAMERA_COMPRESSED)


@dataclass
class StopRule:
    """Decides when a recording is complete (pure: fed stamps and wall times)."""

    config: RecordConfig
    first_wall_s: float | None = None
    first_joint_stamp_ns: int | None = None
    boundaries: list[int] = field(default_factory=list)
    last_sensor_wall_s: float | None = None
    _tail_seen: set[str] = field(default_factory=set)

    def message(self, topic: str, stamp_ns: int | None, wall_s: float) -> None:
        """A message was recorded; `stamp_ns` is its header stamp where it has one."""
        if self.first_wall_s is None:
            self.first_wall_s = wall_s
        if topic == JOINT_STATES and self.first_joint_stamp_ns is None:
            self.first_joint_stamp_ns = stamp_ns
        # Boundaries from before the first frame (transient local history) end no recorded action.
        if topic == ACTION_BOUNDARY and stamp_ns is not None and self.first_joint_stamp_ns is not None \
                and stamp_ns >= self.first_joint_stamp_ns:
            self.boundaries.append(stamp_ns)
        if topic == JOINT_STATES or topic in _CAMERA:
            self.last_sensor_wall_s = wall_s
            if self._actions_reached() and stamp_ns is not None and \
                    stamp_ns >= self.boundaries[self.config.actions - 1] + self.config.tail_s * 1e9:
                self._tail_seen.add("camera" if topic in _CAMERA else topic)

    def _actions_reached(self) -> bool:
        return self.config.actions > 0 and len(self.boundaries) >= self.config.actions

    def done(self, wall_s: float) -> bool:
        if self.config.duration_s and self.first_wall_s is not None:
            return wall_s - self.first_wall_s >= self.config.duration_s
        if self._actions_reached():
            if self._tail_seen >= {JOINT_STATES, "camera"}:
                return True
            last = self.last_sensor_wall_s
            return last is not None and wall_s - last >= self.config.tail_timeout_s
        return False


_STAMPED = {JOINT_STATES, ODOMETRY, HAND_CAMERA_IMAGE, HAND_CAMERA_COMPRESSED, ACTION_BOUNDARY}


class RecordNode(Node):
    """Raw subscriptions into an AtomicBagWriter; the first message on a topic fixes its offered QoS."""

    def __init__(self, config: RecordConfig, writer: AtomicBagWriter) -> None:
        super().__init__("robocap_record", namespace=topics.DEFAULT_NAMESPACE)
        self.config = config
        self.writer = writer
        self.rule = StopRule(config)
        sensor_qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT if config.best_effort
                                else ReliabilityPolicy.RELIABLE)
        self._names: dict[str, str] = {}
        for topic in config.topics:
            qos = EVENT_QOS if topic in (GROUND_TRUTH, ACTION_BOUNDARY) else sensor_qos
            # relative, so that `-r __ns:=/robot2` records the second robot; the bag holds the resolved name
            relative = topics.relative(topic)
            self._names[topic] = self.resolve_topic_name(relative)
            self.create_subscription(MESSAGE_CLASSES[TOPIC_TYPES[topic]], relative, partial(self._on_message, topic),
                                     qos, raw=True)
        self.get_logger().info(f"recording {len(config.topics)} topics into {writer.out}")

    def _on_message(self, topic: str, data: bytes, info: dict[str, Any]) -> None:
        # The DDS reception time, not the time of this callback: the executor serves ready topics in creation
        # order, so callback order is not arrival order (which pairs a stamp-less Twist with its JointState).
        log_ns = int(info.get("received_timestamp") or 0) or self.get_clock().now().nanoseconds
        qos: list[QoSProfile] = []
        name = self._names[topic]
        if name not in self.writer.counts:
            qos = [info.qos_profile for info in self.get_publishers_info_by_topic(name)]
        self.writer.write(name, log_ns, data, TOPIC_TYPES[topic], qos)
        stamp: int | None = None
        if topic in _STAMPED:
            try:
                stamp = header_stamp_ns(data)
            except ValueError:
                stamp = None
        self.rule.message(topic, stamp, time.monotonic())

    @property
    def done(self) -> bool:
        return self.rule.done(time.monotonic())


# -------------------------------------------------------------------------------------------------- CLI


def build_parser() -> tuple[argparse.ArgumentParser, OptionTable]:
    p = OneLineParser(prog="record", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="bag directory to create (must not exist)")
    options = add_options(p, RecordConfig, aliases={"--duration": ["duration_s"], "--tail": ["tail_s"]})
    return p, options


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(args: Sequence[str] | None = None) -> int:
    """Console entry point: 0 recorded (also after Ctrl-C), 1 nothing received, 2 bad arguments."""
    argv = list(sys.argv if args is None else args)
    parser, options = build_parser()
    cli = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        base = RecordConfig(out=cli.out)
    except ConfigError as exc:
        fail(f"--out: {exc.problem}")
    config = options.build(RecordConfig, cli, base)
    try:
        writer = AtomicBagWriter(config.out, config.storage)
    except BagError as exc:
        fail(f"--out: {exc}")
    previous = signal.signal(signal.SIGTERM, _interrupt)
    rclpy.init(args=argv)
    node: RecordNode | None = None
    interrupted = False
    try:
        node = RecordNode(config, writer)
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except BaseException:
        writer.abort()
        raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGTERM, previous)
    counts = dict(writer.counts)
    if writer.message_count == 0:
        writer.abort()
        fail(f"--out: no message arrived on {', '.join(config.topics)}; nothing written (is the robot "
              "publishing, in this ROS_DOMAIN_ID?)", 1)
    try:
        path = writer.commit()
    except (BagError, OSError) as exc:
        fail(f"--out: cannot finalise the bag: {exc}", 1)
    how = "interrupted; finalised" if interrupted else "wrote"
    summary = ", ".join(f"{t} {n}" for t, n in counts.items())
    print(f"{how} {path}: {sum(counts.values())} messages ({summary})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
