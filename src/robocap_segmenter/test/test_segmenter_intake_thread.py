"""The segmenter's intake thread (intake_poll_period_s > 0) publishes /diagnostics on its own schedule: every
diagnostics_period_s, however long the poll period, with no executor timer to wake for, and still takes its batches
(default bundle, real rclpy)."""

import statistics
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from robocap_msgs_py import topics
from robocap_msgs_py.conversions import array_to_joint_state, ns_to_stamp
from robocap_msgs_py.qos import SENSOR_PUBLISHER_QOS
from robocap_segmenter.node import SegmenterNode

pytestmark = pytest.mark.ros

ACCEPTED_JOINT_STATES = f"accepted/{topics.resolve(topics.JOINT_STATES)}"


def _diagnostics_in(seconds: float, parameters: dict[str, float],
                    domain_id: int) -> tuple[list[float], int, int]:
    """(wall times of the segmenter's /diagnostics reports over `seconds`, the node's executor timers, the joint
    states its last report counts as accepted), with a joint state published every 0.1 s."""
    arguments = ["--ros-args", *(a for k, v in parameters.items() for a in ("-p", f"{k}:={v}"))]
    rclpy.init(args=arguments, domain_id=domain_id)
    node: SegmenterNode | None = None
    listener = None
    try:
        node = SegmenterNode()
        listener = rclpy.create_node("diagnostics_listener")
        reports: list[float] = []
        accepted = [0]

        def on_report(msg: DiagnosticArray) -> None:
            reports.append(time.monotonic())
            values = {kv.key: kv.value for status in msg.status for kv in status.values}
            accepted[0] = int(values.get(ACCEPTED_JOINT_STATES, "0"))

        listener.create_subscription(DiagnosticArray, topics.resolve(topics.DIAGNOSTICS), on_report, 10)
        joints = listener.create_publisher(JointState, topics.resolve(topics.JOINT_STATES), SENSOR_PUBLISHER_QOS)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(listener)
        end, stamp = time.monotonic() + seconds, 1_000_000_000_000
        next_joint_state = time.monotonic()
        while time.monotonic() < end:
            if time.monotonic() >= next_joint_state:
                stamp += 100_000_000
                joints.publish(array_to_joint_state(np.zeros(9), ns_to_stamp(stamp)))
                next_joint_state += 0.1
            executor.spin_once(timeout_sec=0.02)
        return reports, len(list(node.timers)), accepted[0]
    finally:
        if listener is not None:
            listener.destroy_node()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def test_the_intake_thread_publishes_diagnostics_every_period_however_long_its_poll(ros_domain: int) -> None:
    reports, timers, accepted = _diagnostics_in(
        3.0, {"intake_poll_period_s": 0.8, "diagnostics_period_s": 0.2}, ros_domain)
    assert timers == 0  # (nothing wakes the executor on a schedule)
    # 0.2 s apart, not one per 0.8 s batch nor back to back (generous bounds: a slow day, discovery at the start)
    assert 6 <= len(reports) <= 3.0 / 0.2 + 3, reports
    assert 0.1 <= statistics.median(np.diff(reports)) <= 0.4, reports
    assert accepted > 0  # (and the batches are still taken)
    assert not any(t.name == "robocap_intake" for t in threading.enumerate())


def test_without_the_intake_thread_an_executor_timer_publishes_them(ros_domain: int) -> None:
    reports, timers, accepted = _diagnostics_in(2.0, {"diagnostics_period_s": 0.2}, ros_domain)
    assert timers == 1 and len(reports) >= 4 and accepted > 0, reports
