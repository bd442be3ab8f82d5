"""ROS 2 node: runs the home simulator and publishes what the robot's sensors see.

`publish_mode:=lockstep` (default): sensor_msgs/JointState, geometry_msgs/Twist and sensor_msgs/Image with one
shared stamp every observation period (stamp = node start time + simulated time, so faster-than-real-time runs keep
a 0.3 s spacing of stamps). `publish_mode:=robot_like`: the streams a real robot publishes instead
(robocap_sim.robot_like): JointState at 50 Hz with extra joints in shuffled order, nav_msgs/Odometry at 50 Hz, a
15 Hz 640x480 bgr8 camera on its own clock with jitter, optional drops; for a segmenter with
`twist_source:=odometry`. Both publish the ground truth of each finished action (JSON in std_msgs/String) and an
executive boundary hint (std_msgs/Header).
"""

import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import CompressedImage, Image, JointState
from std_msgs.msg import Header, String

from robocap_data.domain import GroundTruth
from robocap_msgs_py import topics
from robocap_msgs_py.config import group, setting, validate
from robocap_msgs_py.conversions import (
    array_to_image,
    array_to_joint_state,
    array_to_twist,
    ns_to_stamp,
    rgb_to_compressed_image,
    seconds_to_ns,
)
from robocap_msgs_py.node_main import run_node
from robocap_msgs_py.parameters import LiveParameters
from robocap_msgs_py.qos import EVENT_QOS, SENSOR_PUBLISHER_QOS
from robocap_msgs_py.wire import ActionRecord
from robocap_sim.config import SimConfig
from robocap_sim.episode import Observation
from robocap_sim.robot_like import CameraSample, JointSample, RobotLikeConfig, RobotLikeStreams
from robocap_sim.simulator import HomeSimulator

PUBLISH_MODES = ("lockstep", "robot_like")


def robot_like_messages(item: JointSample | CameraSample, frame_id: str,
                        image_transport: str = "raw") -> list[tuple[str, JointState | Odometry | Image |
                                                                     CompressedImage]]:
    """The (relative topic, message) pairs a robot publishes for one robot-like sample: a JointState and an Odometry
    with its stamp, or one camera frame (raw in the sample's encoding, or JPEG)."""
    stamp = ns_to_stamp(item.stamp_ns)
    if isinstance(item, JointSample):
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, "odom", "base_footprint"
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.angular.z = (
            float(v) for v in item.twist)
        return [(topics.JOINT_STATES, array_to_joint_state(item.positions, stamp, item.names)),
                (topics.ODOMETRY, odom)]
    if image_transport == "compressed":
        rgb = item.pixels if item.encoding == "rgb8" else np.ascontiguousarray(item.pixels[:, :, ::-1])
        return [(topics.HAND_CAMERA_COMPRESSED, rgb_to_compressed_image(rgb, stamp, frame_id))]
    msg = array_to_image(item.pixels, stamp, frame_id)
    msg.encoding = item.encoding
    return [(topics.HAND_CAMERA_IMAGE, msg)]


@dataclass(frozen=True)
class SimNodeConfig:
    """The simulator node's parameters: what the node adds around the simulator, and the SimConfig fields it
    exposes (flattened: period_s, action_mix, idle_between_actions_s, layout_seed). speed_factor,
    idle_between_actions_s and (until the first action) start_still_s are live (`ros2 param set`), the rest start-up
    only."""

    seed: int = setting(0, "Seed of where the objects start and of every action drawn (layout_seed picks the home)",
                        range=(0, 2**31 - 1))
    num_actions: int = setting(0, "Actions to perform, then stop (0 = endless)", range=(0, None))
    speed_factor: float = setting(1.0, "Simulated seconds per wall second (> 1 runs faster than real time)",
                                  range=(0.01, 1000.0), live=True)
    frame_id: str = setting("hand_camera_frame", "frame_id of the camera image and joint state headers")
    exit_when_done: bool = setting(True, "Exit the process once num_actions are done")
    wait_for_subscribers: int = setting(0, "Start simulating only once this many nodes subscribe to the joint states, "
                                           "the images and the base motion (twist or odometry)", range=(0, None))
    wait_for_captioner: bool = setting(False, "Also hold the simulation until a captioner subscribes to the "
                                              "segmenter's closed actions (so the first action is captioned too)")
    settle_s: float = setting(1.0, "With wait_for_subscribers: wall seconds to wait after they appear, before the "
                                   "first tick (so that their side of discovery completes too)", unit="s",
                              range=(0.0, 60.0))
    start_still_s: float = setting(4.0, "Simulated seconds the robot holds still before its first action; longer "
                                        "than the segmenter's hold_time_s (3 s), so a segmenter without an "
                                        "end-pose model also knows no action is open (live until the first action "
                                        "starts: a shorter time starts it at the next tick)", unit="s",
                                   range=(0.0, 600.0), live=True)
    publish_boundaries: bool = setting(True, "Publish the executive's boundary hint (/robot/executive/action_done) "
                                             "at the end of each action (false: segmenters find ends from the "
                                             "stream alone, as with a robot without one)")
    publish_mode: str = setting("lockstep", "lockstep: joint state, twist and image with one stamp every period; "
                                            "robot_like: a real robot's streams at their own rates (robot_like.*)",
                                choices=PUBLISH_MODES)
    robot_like: RobotLikeConfig = group(RobotLikeConfig, "Robot-like publishing (publish_mode robot_like)")
    sim: SimConfig = group(SimConfig, "The simulated home and robot", flatten=True)

    def __post_init__(self) -> None:
        validate(self)


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("robocap_sim", namespace=topics.DEFAULT_NAMESPACE)
        self._live = LiveParameters.declare(self, SimNodeConfig(), self._reconfigure)
        self.config = self._live.config
        self._sim = HomeSimulator(self.sim_config, self.config.seed)
        self._t0_ns = self.get_clock().now().nanoseconds
        self._joints_pub = self.create_publisher(JointState, topics.JOINT_STATES, SENSOR_PUBLISHER_QOS)
        self._twist_pub = self.create_publisher(Twist, topics.BASE_VELOCITY, SENSOR_PUBLISHER_QOS)
        self._robot_like: RobotLikeStreams | None = None
        self._odom_pub: Publisher | None = None
        robot_like = self.config.publish_mode == "robot_like"
        if robot_like and self.config.robot_like.image_transport == "compressed":
            self._image_pub = self.create_publisher(CompressedImage, topics.HAND_CAMERA_COMPRESSED,
                                                    SENSOR_PUBLISHER_QOS)
        else:
            self._image_pub = self.create_publisher(Image, topics.HAND_CAMERA_IMAGE, SENSOR_PUBLISHER_QOS)
        if robot_like:
            self._robot_like = RobotLikeStreams(seconds_to_ns(self.sim_config.period_s), self.config.robot_like)
            self._odom_pub = self.create_publisher(Odometry, topics.ODOMETRY, SENSOR_PUBLISHER_QOS)
        self._sample_publishers = {topics.JOINT_STATES: self._joints_pub, topics.ODOMETRY: self._odom_pub,
                            topics.HAND_CAMERA_IMAGE: self._image_pub, topics.HAND_CAMERA_COMPRESSED: self._image_pub}
        # robot-like samples not yet published, in stamp order, with the ground truth to publish after them
        self._due: list[tuple[int, JointSample | CameraSample | GroundTruth]] = []
        self._cursor_ns = 0
        self._truth_pub = self.create_publisher(String, topics.GROUND_TRUTH, EVENT_QOS)
        self._boundary_pub = self.create_publisher(Header, topics.ACTION_BOUNDARY, EVENT_QOS)
        self._stream = self._ticks()
        self._actions_done = 0
        self._started = False
        self._ready_since: float | None = None
        self.done = False
        self._timer = self.create_timer(self._tick_period_s(), self._on_timer)
        self.get_logger().info(
            f"simulating seed={self.config.seed} actions={self.config.num_actions or 'endless'} "
            f"speed x{self.config.speed_factor} period {self.sim_config.period_s} s"
        )

    @property
    def sim_config(self) -> SimConfig:
        return self.config.sim

    def _tick_period_s(self) -> float:
        """Wall seconds between two timer ticks: one observation (lockstep), or one joint-state period."""
        if self.config.publish_mode == "robot_like":
            return 1.0 / self.config.robot_like.joint_rate_hz / self.config.speed_factor
        return self.config.sim.period_s / self.config.speed_factor

    def _reconfigure(self, config: SimNodeConfig) -> None:
        """A live parameter change was accepted (LiveParameters validated it): a new speed factor re-creates the
        tick timer at once; a new idle time applies from the next pause between actions."""
        old, self.config = self.config, config
        if config.speed_factor != old.speed_factor and not self.done:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(self._tick_period_s(), self._on_timer)
        self.get_logger().info(f"speed x{config.speed_factor}, idle between actions "
                               f"{config.sim.idle_between_actions_s} s")

    def _ticks(self) -> Iterator[tuple[Observation, GroundTruth | None]]:
        """Observations in publication order, the last one of each action paired with its ground truth. The idle
        time between actions is read at each pause (it may change live)."""
        count = 0
        while self.config.num_actions == 0 or count < self.config.num_actions:
            idle = self._start_still() if count == 0 else self._sim.idle(self.config.sim.idle_between_actions_s)
            for obs in idle:
                yield obs, None
            previous: Observation | None = None
            for obs in self._sim.perform(self._sim.sample_action()):
                if previous is not None:
                    yield previous, None
                previous = obs
            if previous is not None:
                yield previous, self._sim.last_ground_truth
            count += 1
        # A still tail so a hold-time segmenter can close the last action too.
        for obs in self._sim.idle(self.config.sim.idle_between_actions_s):
            yield obs, None

    def _start_still(self) -> Iterator[Observation]:
        """The stillness before the first action: exactly idle(start_still_s) while start_still_s does not change; a
        live change re-plans from the next tick (a time already reached ends it at once)."""
        start, period = self._sim.sim_time, self.config.sim.period_s
        while round((remaining := self.config.start_still_s - (self._sim.sim_time - start)) / period) > 0:
            planned = self.config.start_still_s
            for obs in self._sim.idle(remaining):
                yield obs
                if self.config.start_still_s != planned:
                    break

    def _stamp_ns(self, sim_time: float) -> int:
        return self._t0_ns + seconds_to_ns(sim_time)

    def _subscribers_ready(self) -> bool:
        """Each of the three sources (joints, camera, base motion) has `wait_for_subscribers` subscribers. Base
        motion counts both its topics: a segmenter reads the Twist or, in robot-like mode, the Odometry."""
        wanted = self.config.wait_for_subscribers
        motion = self._twist_pub.get_subscription_count() + (
            self._odom_pub.get_subscription_count() if self._odom_pub is not None else 0)
        counts = {"joint states": self._joints_pub.get_subscription_count(),
                  "images": self._image_pub.get_subscription_count(), "base motion": motion}
        captioner = not self.config.wait_for_captioner or \
            self.count_subscribers(self.resolve_topic_name(topics.CLOSED_ACTION)) >= 1
        if all(n >= wanted for n in counts.values()) and captioner:
            return True
        self.get_logger().info(
            f"waiting for {wanted} subscriber(s) on each sensor stream ("
            + ", ".join(f"{name} {n}" for name, n in counts.items())
            + (")" if captioner else ") and for a captioner"), throttle_duration_sec=10.0)
        return False

    def _on_timer(self) -> None:
        if not self._started:
            if not self._subscribers_ready():
                self._ready_since = None
                return
            now = time.monotonic()
            if (self.config.wait_for_subscribers or self.config.wait_for_captioner) and self._ready_since is None:
                self._ready_since = now
            if self._ready_since is not None and now - self._ready_since < self.config.settle_s:
                return
            self._started = True
            # Stamps count from the first published tick.
            self._t0_ns = self.get_clock().now().nanoseconds - seconds_to_ns(self._sim.sim_time)
        if self._robot_like is not None:
            self._robot_like_tick()
            return
        try:
            obs, truth = next(self._stream)
        except StopIteration:
            self._finish()
            return
        stamp = ns_to_stamp(self._stamp_ns(obs.t))
        self._joints_pub.publish(array_to_joint_state(obs.joints, stamp))
        self._twist_pub.publish(array_to_twist(obs.twist))
        self._image_pub.publish(array_to_image(obs.image, stamp, self.config.frame_id))
        if truth is not None:
            self._publish_truth(truth)

    def _finish(self) -> None:
        self._timer.cancel()
        self.get_logger().info(f"done: {self._actions_done} actions performed")
        self.done = True

    def _robot_like_tick(self) -> None:
        """One joint-state period of simulated time: publish the samples stamped up to it, simulating the next
        observation when the samples run out."""
        assert self._robot_like is not None
        if not self._due or self._due[-1][0] < self._cursor_ns:
            try:
                obs, truth = next(self._stream)
            except StopIteration:
                self._flush_due(None)
                self._finish()
                return
            stamp_ns = self._stamp_ns(obs.t)
            joints, cameras = self._robot_like.add(stamp_ns, obs.joints, obs.twist, obs.image)
            samples: list[tuple[int, JointSample | CameraSample | GroundTruth]] = [
                *((s.stamp_ns, s) for s in joints), *((c.stamp_ns, c) for c in cameras)]
            self._due = sorted([*self._due, *samples], key=lambda item: item[0])
            if truth is not None:
                self._due.append((stamp_ns, truth))
            if not self._cursor_ns:
                self._cursor_ns = stamp_ns
        self._flush_due(self._cursor_ns)
        self._cursor_ns += round(1e9 / self.config.robot_like.joint_rate_hz)

    def _flush_due(self, upto_ns: int | None) -> None:
        """Publish the robot-like samples stamped up to `upto_ns` (all of them if None)."""
        while self._due and (upto_ns is None or self._due[0][0] <= upto_ns):
            _, item = self._due.pop(0)
            if isinstance(item, JointSample | CameraSample):
                for topic, msg in robot_like_messages(item, self.config.frame_id,
                                                      self.config.robot_like.image_transport):
                    self._sample_publishers[topic].publish(msg)  # type: ignore[union-attr]
            else:
                self._publish_truth(item)

    def _publish_truth(self, truth: GroundTruth) -> None:
        record = ActionRecord(index=self._actions_done, kind=truth.kind.value, object_name=truth.object_name,
                              place=truth.place, start_time=truth.start_time, end_time=truth.end_time,
                              start_stamp_ns=self._stamp_ns(truth.start_time),
                              end_stamp_ns=self._stamp_ns(truth.end_time))
        self._truth_pub.publish(record.to_msg())
        if self.config.publish_boundaries:
            boundary = Header(stamp=ns_to_stamp(self._stamp_ns(truth.end_time)), frame_id=str(self._actions_done))
            self._boundary_pub.publish(boundary)
        self._actions_done += 1
        self.get_logger().info(f"action {record.index} done: {truth.kind.value} {truth.object_name} {truth.place}")

    def destroy_node(self) -> None:
        self._sim.close()
        super().destroy_node()


def _simulate(node: SimNode) -> None:
    while rclpy.ok() and not node.done:
        rclpy.spin_once(node, timeout_sec=0.1)
    if node.done and not node.config.exit_when_done:
        rclpy.spin(node)


def main(args: list[str] | None = None) -> int:
    return run_node("robocap_sim", SimNode, _simulate, args=args)


if __name__ == "__main__":
    sys.exit(main())
