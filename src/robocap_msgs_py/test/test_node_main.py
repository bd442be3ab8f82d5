"""run_node: a shutdown that lands while a callback publishes is a clean exit; other errors are not hidden."""

import os
import sys
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from robocap_msgs_py import node_main
from robocap_msgs_py.node_main import run_node


@pytest.fixture(autouse=True)
def _loopback(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(os.getpid() % 50 + 100))
    yield
    rclpy.try_shutdown()


def test_shutdown_while_a_callback_publishes_exits_0() -> None:
    """What SIGTERM does to a busy node: rclpy shuts the context down, the callback's next publish raises."""

    def publish_after_shutdown(node: Node) -> None:
        publisher = node.create_publisher(String, "/robocap_test/node_main", 1)
        rclpy.shutdown(context=node.context)
        publisher.publish(String(data="late"))  # raises: the publisher's context is invalid

    assert run_node("test_node", lambda: Node("robocap_test_node_main"), run=publish_after_shutdown, args=[]) == 0


def test_an_error_while_running_is_still_raised() -> None:
    def fail(node: Node) -> None:
        raise RuntimeError("a bug in a callback")

    with pytest.raises(RuntimeError, match="a bug in a callback"):
        run_node("test_node", lambda: Node("robocap_test_node_main"), run=fail, args=[])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_pages_sets_glibcs_thresholds() -> None:
    assert node_main.keep_freed_pages()
