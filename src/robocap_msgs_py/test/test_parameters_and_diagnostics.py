"""Config dataclasses declared as ROS parameters; rejection counters reported as diagnostics."""

import os
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter

from robocap_msgs_py.config import ConfigError, setting, validate
from robocap_msgs_py.conversions import ns_to_stamp
from robocap_msgs_py.diagnostics import RejectionCounter, diagnostic_array
from robocap_msgs_py.parameters import declare_config


@dataclass(frozen=True)
class _Config:
    rate: float = setting(0.3, "r", unit="Hz")
    count: int = setting(2, "c", range=(0, None))
    name: str = setting("x", "n")
    enabled: bool = setting(True, "e")
    weights: tuple[float, ...] = setting((1.0, 2.0), "w")
    hidden: int = setting(7, "not a parameter", ros=False)

    def __post_init__(self) -> None:
        validate(self)


@pytest.fixture
def node() -> Iterator[Node]:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=os.getpid() % 50 + 150)
    node = Node("params_test", context=context, parameter_overrides=[Parameter("count", value=5)])
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def test_declare_config_uses_overrides_and_descriptors(node: Node) -> None:
    config = declare_config(node, _Config())
    assert config == _Config(count=5)
    assert node.describe_parameter("rate").description == "r [Hz]"
    assert list(node.get_parameter("weights").value) == [1.0, 2.0]
    assert not node.has_parameter("hidden")


def test_declare_config_validation_error_names_the_field(node: Node) -> None:
    bad = Node("bad_params", context=node.context, parameter_overrides=[Parameter("count", value=-1)])
    try:
        with pytest.raises(ConfigError, match=r"^count: must be an integer >= 0, got -1$"):
            declare_config(bad, _Config())
    finally:
        bad.destroy_node()


def test_rejection_counter_reports_counts_and_level() -> None:
    counter = RejectionCounter()
    counter.accept("/a")
    status = counter.to_status("seg", "robot")
    assert status.level == DiagnosticStatus.OK
    counter.reject("/a", "image_size", "320x240")
    counter.reject("/a", "image_size", "320x240")
    status = counter.to_status("seg", "robot", extra={"frames": "3"})
    assert status.level == DiagnosticStatus.WARN
    values = {kv.key: kv.value for kv in status.values}
    assert values["rejected//a/image_size"] == "2"
    assert values["accepted//a"] == "1"
    assert values["last_error//a"] == "image_size: 320x240"
    assert values["frames"] == "3"
    assert counter.total_rejected() == 2
    assert diagnostic_array(ns_to_stamp(5), [status]).status[0].name == "seg"


@dataclass(frozen=True)
class _ListConfig:
    names: tuple[str, ...] = setting((), "n")
    more: tuple[str, ...] = setting(("a", "b"), "m")
    counts: tuple[int, ...] = setting((), "integers stay integers")

    def __post_init__(self) -> None:
        validate(self)


def test_declare_config_string_arrays_with_empty_defaults(node: Node) -> None:
    overridden = Node("list_params", context=node.context,
                      parameter_overrides=[Parameter("names", value=["x:=y", "z:=w"]),
                                           Parameter("counts", value=[1, 2])])
    try:
        assert declare_config(overridden, _ListConfig()) == _ListConfig(names=("x:=y", "z:=w"), counts=(1, 2))
        assert declare_config(node, _ListConfig()) == _ListConfig()
    finally:
        overridden.destroy_node()
