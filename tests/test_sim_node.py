"""The simulator node over real Fast DDS, in its own process: period, message validity, ground truth."""

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import Twist
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, String

from robocap_data.domain import ActionKind
from robocap_msgs_py import topics
from robocap_msgs_py.conversions import image_to_array, joint_state_to_array, stamp_to_ns
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_msgs_py.qos import EVENT_QOS, SENSOR_QOS
from robocap_msgs_py.ros2_run import RunningNode, loopback_environment, ros_args
from robocap_msgs_py.wire import ActionRecord

pytestmark = pytest.mark.ros

SPEED = 4.0
PERIOD_NS = 300_000_000


def test_sim_node_publishes_valid_messages_at_the_configured_period(ros_domain: int, tmp_path: Path) -> None:
    rclpy.init(domain_id=ros_domain)
    listener = Node("sim_node_test", namespace=topics.DEFAULT_NAMESPACE)
    joints: list[tuple[float, int, JointState]] = []
    images: list[Image] = []
    truths: list[ActionRecord] = []
    boundaries: list[Header] = []
    twists: list[Twist] = []

    def on_joints(msg: JointState) -> None:
        joints.append((time.monotonic(), stamp_to_ns(msg.header.stamp), msg))

    def on_truth(msg: String) -> None:
        truths.append(ActionRecord.from_msg(msg))

    listener.create_subscription(JointState, topics.JOINT_STATES, on_joints, SENSOR_QOS)
    listener.create_subscription(Image, topics.HAND_CAMERA_IMAGE, images.append, SENSOR_QOS)
    listener.create_subscription(Twist, topics.BASE_VELOCITY, twists.append, SENSOR_QOS)  # the sim waits for all 3
    listener.create_subscription(String, topics.GROUND_TRUTH, on_truth, EVENT_QOS)
    listener.create_subscription(Header, topics.ACTION_BOUNDARY, boundaries.append, EVENT_QOS)
    log = tmp_path / "sim.log"
    sim = RunningNode(
        "robocap_sim", "node", ros_args({"seed": 3, "num_actions": 2, "speed_factor": SPEED,
                                       # best-effort frames sent before this listener matched would be missed
                                       "wait_for_subscribers": 1, "settle_s": 2.0}),
        loopback_environment(ros_domain), log_path=log,
    )
    try:
        deadline = time.monotonic() + 180
        while sim.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(listener, timeout_sec=0.05)
        for _ in range(20):
            rclpy.spin_once(listener, timeout_sec=0.05)
    finally:
        code = sim.stop()
        listener.destroy_node()
        rclpy.try_shutdown()
    assert code == 0, log.read_text()

    assert len(truths) == 2 and len(boundaries) == 2
    for index, truth in enumerate(truths):
        assert truth.index == index
        assert ActionKind(truth.kind)
        assert truth.start_stamp_ns < truth.end_stamp_ns
    assert [stamp_to_ns(b.stamp) for b in boundaries] == [t.end_stamp_ns for t in truths]

    assert len(joints) > 40
    stamps = np.array([s for _, s, _ in joints])
    # Stamps are simulated time: exactly one period apart whatever the speed factor (1 us rounding).
    assert np.all(np.abs(np.diff(stamps) - PERIOD_NS) <= 1000), np.diff(stamps)[:20]
    # speed_factor paces publishing by wall time: never faster than asked. (Only a lower bound: a loaded machine
    # publishes later, never earlier. How close to the speed factor it keeps up is bench_live's to measure.)
    arrivals = np.array([t for t, _, _ in joints])
    assert np.median(np.diff(arrivals)) > 0.7 * 0.3 / SPEED
    for _, _, msg in joints:
        assert list(msg.name) == list(JOINT_NAMES)
        assert joint_state_to_array(msg).shape == (9,)
    assert {stamp_to_ns(m.header.stamp) for m in images} <= set(stamps.tolist())
    assert len(images) >= len(joints) - 2
    assert image_to_array(images[-1]).shape == (120, 160, 3)
    assert len(twists) >= len(joints) - 2  # one Twist per observation
    # Every action starts and ends on a published tick.
    for truth in truths:
        assert truth.start_stamp_ns in stamps and truth.end_stamp_ns in stamps


def test_sim_node_rejects_bad_parameters_with_one_clear_line(ros_domain: int, tmp_path: Path) -> None:
    log = tmp_path / "sim.log"
    sim = RunningNode(
        "robocap_sim", "node", ros_args({"speed_factor": -1.0}), loopback_environment(ros_domain), log_path=log
    )
    sim.process.wait(timeout=60)
    assert sim.stop() == 2
    text = log.read_text()
    assert "speed_factor" in text and "Traceback" not in text
