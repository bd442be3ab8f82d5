"""Topic names: relative, resolved against a namespace as rclpy does."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from robocap_msgs_py import topics

NAMES = [getattr(topics, n) for n in dir(topics) if n.isupper() and n != "DEFAULT_NAMESPACE"]


@pytest.mark.parametrize("namespace", ["/robot", "/robot2", "/site/robot_3", "/"])
def test_resolve_and_relative_agree_with_rclpy(namespace: str) -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("robocap_topics_test", namespace="/robot", context=context,
                    cli_args=["--ros-args", "-r", f"__ns:={namespace}"])  # the remap wins over the constructor's
        assert node.get_namespace() == namespace
        for name in NAMES:
            assert topics.resolve(name, namespace) == node.resolve_topic_name(name)
            if name != topics.DIAGNOSTICS:
                assert topics.relative(topics.resolve(name, namespace), namespace) == name
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_only_diagnostics_is_absolute_and_bad_namespaces_are_refused() -> None:
    assert [n for n in NAMES if n.startswith("/")] == [topics.DIAGNOSTICS]
    assert topics.hardware_id("/robot") == "robot" and topics.hardware_id("/robot2") == "robot2"
    for bad in ("robot", "/robot/", "/2robot", "/ro bot", ""):
        with pytest.raises(ValueError, match="namespace"):
            topics.resolve(topics.CAPTION, bad)
