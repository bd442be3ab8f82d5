"""The segmenter's intake thread (intake_poll_period_s > 0) publishes /diagnostics on its own schedule: every
diagnostics_period_s, however long the poll period, with no executor timer to wake for (default bundle, real rclpy)."""

import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor

from robocap_msgs_py import topics
from robocap_segmenter.node import SegmenterNode


def _diagnostics_in(seconds: float, parameters: dict[str, float], domain_id: int) -> tuple[list[float], int]:
    """(wall times of the segmenter's /diagnostics reports over `seconds`, the node's executor timers)."""
    arguments = ["--ros-args", *(a for k, v in parameters.items() for a in ("-p", f"{k}:={v}"))]
    rclpy.init(args=arguments, domain_id=domain_id)
    node: SegmenterNode | None = None
    listener = None
    try:
        node = SegmenterNode()
        listener = rclpy.create_node("diagnostics_listener")
        reports: list[float] = []
        listener.create_subscription(DiagnosticArray, topics.resolve(topics.DIAGNOSTICS),
                                     lambda _: reports.append(time.monotonic()), 10)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(listener)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        return reports, len(list(node.timers))
    finally:
        if listener is not None:
            listener.destroy_node()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def test_the_intake_thread_publishes_diagnostics_every_period_however_long_its_poll(ros_domain: int) -> None:
    reports, timers = _diagnostics_in(3.0, {"intake_poll_period_s": 0.8, "diagnostics_period_s": 0.2}, ros_domain)
    assert timers == 0  # (nothing wakes the executor on a schedule)
    # 0.2 s apart, not one per 0.8 s batch (generous bounds: a slow day, the first reports before discovery)
    assert len(reports) >= 6, reports
    assert not any(t.name == "robocap_intake" for t in threading.enumerate())


def test_without_the_intake_thread_an_executor_timer_publishes_them(ros_domain: int) -> None:
    reports, timers = _diagnostics_in(2.0, {"diagnostics_period_s": 0.2}, ros_domain)
    assert timers == 1 and len(reports) >= 4, reports
