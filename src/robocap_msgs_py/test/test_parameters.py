"""robocap_msgs_py.parameters with a real rclpy: descriptors, overrides (an integer for a float too), one-line
errors, read-only and live parameters through the parameter service, and the generated params YAML / tables,
proven on the toy greenhouse configs of config_samples."""

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from config_samples import GreenhouseNodeSample, HeaterSample, IrrigationNodeSample
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from robocap_msgs_py.config import ConfigError, fields_of, group, setting, validate
from robocap_msgs_py.node_main import run_node
from robocap_msgs_py.parameters import (
    LiveParameters,
    declare_config,
    descriptor,
    generated_parameters,
    main,
    parameters_markdown,
    parameters_text,
    parameters_yaml,
    ros_parameters,
)

DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", str(os.getpid() % 50 + 150)))
TAG = str(os.getpid())
"""In node names, so that parallel runs on one domain do not share parameter services."""
TIMEOUT_S = 60.0


@pytest.fixture
def context(monkeypatch: pytest.MonkeyPatch) -> Iterator[Context]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def make_node(context: Context) -> Iterator[Callable[..., Node]]:
    nodes: list[Node] = []

    def make(name: str, *ros_args: str) -> Node:
        node = Node(f"{name}_{TAG}", context=context, cli_args=["--ros-args", *ros_args] if ros_args else None)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()


# Declaring ----------------------------------------------------------------------------------------------


def test_each_ros_field_is_declared_with_a_descriptor_from_its_setting(make_node: Callable[..., Node]) -> None:
    house = make_node("house")
    assert declare_config(house, GreenhouseNodeSample()) == GreenhouseNodeSample()
    confirm = house.describe_parameter("confirm_s")
    assert confirm.description == "Frost guard acts once the air stays below freezing this long [s]; in [0.5, 90]"
    assert (confirm.type, confirm.read_only) == (ParameterType.PARAMETER_DOUBLE, False)
    assert [(r.from_value, r.to_value, r.step) for r in confirm.floating_point_range] == [(0.5, 90.0, 0.0)]
    site = house.describe_parameter("site")
    assert (site.type, site.read_only, site.additional_constraints) == (ParameterType.PARAMETER_STRING, True, "")
    pulse = house.describe_parameter("pulse_s")  # open lower end: checked by the config
    assert not pulse.floating_point_range and pulse.additional_constraints == "in (0, 60]"
    cycles = house.describe_parameter("min_cycles")
    assert not cycles.integer_range and cycles.additional_constraints == ">= 1"
    assert house.describe_parameter("night_mode").type == ParameterType.PARAMETER_BOOL

    irrigation = make_node("irrigation")
    assert declare_config(irrigation, IrrigationNodeSample()) == IrrigationNodeSample()
    address = irrigation.describe_parameter("controller_id")
    assert [(r.from_value, r.to_value, r.step) for r in address.integer_range] == [(0, 65535, 0)]
    retries = irrigation.describe_parameter("retry_minutes")
    assert (retries.type, retries.additional_constraints) == (ParameterType.PARAMETER_INTEGER_ARRAY,
                                                              "each item in [1, 60]")
    assert list(irrigation.get_parameter("retry_minutes").value) == [2, 5]
    assert irrigation.describe_parameter("bed_shares").type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert irrigation.describe_parameter("valve_names").type == ParameterType.PARAMETER_STRING_ARRAY
    assert not irrigation.has_parameter("control_hz")  # ros=False


def test_overrides_are_read_back_an_integer_for_a_float_too(make_node: Callable[..., Node]) -> None:
    irrigation = make_node("irrigation", "-p", "flow_rate:=2", "-p", "controller_id:=7",
                           "-p", "bed_shares:=[1, 0, 0, 2]", "-p", "valve_names:=['north:=v1']",
                           "-p", "retry_minutes:=[3]", "-p", "sensor_frame:=bench_9")
    config = declare_config(irrigation, IrrigationNodeSample())
    assert config == IrrigationNodeSample(flow_rate=2.0, controller_id=7, bed_shares=(1.0, 0.0, 0.0, 2.0),
                                          valve_names=("north:=v1",), retry_minutes=(3,), sensor_frame="bench_9")
    assert type(config.flow_rate) is float
    stored = irrigation.get_parameter("flow_rate")
    assert (stored.type_, stored.value) == (Parameter.Type.DOUBLE, 2.0)  # stored as the double it means
    assert irrigation.get_parameter("bed_shares").type_ == Parameter.Type.DOUBLE_ARRAY
    assert irrigation.describe_parameter("flow_rate").read_only is False
    house = make_node("house", "-p", "confirm_s:=5", "-p", "pause_s:=20.5", "-p", "site:=north_house")
    config_house = declare_config(house, GreenhouseNodeSample())
    assert (config_house.frost.confirm_s, config_house.misting.pause_s, config_house.site) == \
        (5.0, 20.5, "north_house")


@pytest.mark.parametrize(("cls", "override", "line"), [
    (IrrigationNodeSample, "flow_rate:=0", "flow_rate: must be a number in [0.1, 50], got 0.0"),  # int, range
    (IrrigationNodeSample, "flow_rate:=500.0", "flow_rate: must be a number in [0.1, 50], got 500.0"),
    (IrrigationNodeSample, "flow_rate:=fast", "flow_rate: must be a number in [0.1, 50], got 'fast'"),
    (IrrigationNodeSample, "controller_id:=-1", "controller_id: must be an integer in [0, 65535], got -1"),
    (IrrigationNodeSample, "controller_id:=1.5", "controller_id: must be an integer in [0, 65535], got 1.5"),
    (IrrigationNodeSample, "controller_id:=true", "controller_id: must be an integer in [0, 65535], got True"),
    (IrrigationNodeSample, "sensor_frame:=3", "sensor_frame: must be a string, got 3"),
    (IrrigationNodeSample, "bed_shares:=[1.0, 2.0]", "bed_shares: must be a list of 4 numbers, each >= 0, got 2 "
                                                     "items: [1, 2]"),
    (IrrigationNodeSample, "bed_shares:=[0, 0, 0, 0]", "bed_shares: at least one share must be > 0, got [0, 0, 0, 0]"),
    (IrrigationNodeSample, "retry_minutes:=[0]", "retry_minutes[0]: must be an integer in [1, 60], got 0"),
    (GreenhouseNodeSample, "pulse_s:=0.0", "pulse_s: must be a number in (0, 60], got 0.0"),
    (GreenhouseNodeSample, "pause_s:=0.5", "pause_s: must be larger than pulse_s (1), got 0.5"),
    (GreenhouseNodeSample, "max_run_s:=1", "max_run_s: must exceed confirm_s (2), got 1"),
])
def test_a_bad_override_is_a_config_error_naming_the_parameter(make_node: Callable[..., Node], cls: type,
                                                               override: str, line: str) -> None:
    node = make_node("bad", "-p", override)
    with pytest.raises(ConfigError) as info:
        declare_config(node, cls())
    assert str(info.value) == line
    assert isinstance(info.value, ValueError)


def test_run_node_prints_a_bad_parameter_as_one_line_and_exits_2(monkeypatch: pytest.MonkeyPatch,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN))

    def make() -> Node:
        node = Node(f"irrigation_main_{TAG}")
        try:
            declare_config(node, IrrigationNodeSample())
        except BaseException:
            node.destroy_node()
            raise
        return node

    assert run_node("irrigation", make, run=lambda node: None,
                    args=["--ros-args", "-p", "flow_rate:=-1.0"]) == 2
    assert capsys.readouterr().err == "irrigation: invalid parameter: flow_rate: must be a number in [0.1, 50], " \
                                      "got -1.0\n"


@dataclass(frozen=True)
class _Maybe:
    hours: int | None = setting(3, "Hours", none_means="daylight")


@dataclass(frozen=True)
class _Clash:
    seed: int = setting(0, "Seed")
    other: "_Seeded" = group(lambda: _Seeded(), "other", flatten=True)


@dataclass(frozen=True)
class _Seeded:
    seed: int = setting(1, "Another seed")


def test_fields_that_cannot_be_parameters_are_refused(make_node: Callable[..., Node]) -> None:
    with pytest.raises(TypeError, match=r"_Maybe.hours: an Optional field has no ROS parameter type; declare it with "
                                        r"ros=False"):
        declare_config(make_node("opt"), _Maybe())
    with pytest.raises(TypeError, match=r"seed and other.seed are both the ROS parameter 'seed'"):
        ros_parameters(_Clash)


def test_a_prefix_puts_a_config_under_a_namespace(make_node: Callable[..., Node]) -> None:
    node = make_node("pre", "-p", "irr.controller_id:=5")
    assert declare_config(node, IrrigationNodeSample(), prefix="irr.") == IrrigationNodeSample(controller_id=5)
    assert node.has_parameter("irr.flow_rate") and not node.has_parameter("flow_rate")
    assert descriptor(fields_of(IrrigationNodeSample)[0], prefix="irr.").name == "irr.controller_id"


# Live changes through the parameter service -------------------------------------------------------------


class _Remote:
    """Another node of the same context calling the target's SetParameters services."""

    def __init__(self, executor: SingleThreadedExecutor, client_node: Node, target: Node) -> None:
        self._executor = executor
        name = target.get_fully_qualified_name()
        self._set = client_node.create_client(SetParameters, f"{name}/set_parameters")
        self._atomic = client_node.create_client(SetParametersAtomically, f"{name}/set_parameters_atomically")
        for client in (self._set, self._atomic):
            assert client.wait_for_service(timeout_sec=TIMEOUT_S), f"{client.srv_name} not found"

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        self._executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
        assert future.done(), "no answer from the parameter service"
        return future.result()

    def set(self, name: str, value: Any) -> SetParametersResult:
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        (result,) = self._call(self._set, request).results
        return result

    def set_atomically(self, **values: Any) -> SetParametersResult:
        request = SetParametersAtomically.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        return self._call(self._atomic, request).result


@pytest.fixture
def live_irrigation(make_node: Callable[..., Node],
                    context: Context) -> Iterator[tuple[Node, LiveParameters[Any], list[Any], _Remote]]:
    node = make_node("live_irrigation")
    applied: list[IrrigationNodeSample] = []
    live = LiveParameters.declare(node, IrrigationNodeSample(), applied.append)
    executor = SingleThreadedExecutor(context=context)
    client = make_node("param_client")
    for n in (node, client):
        executor.add_node(n)
    yield node, live, applied, _Remote(executor, client, node)
    executor.shutdown()


def test_a_start_up_parameter_is_refused_by_the_service_as_read_only(live_irrigation: Any) -> None:
    node, live, applied, remote = live_irrigation
    result = remote.set("controller_id", 3)
    assert (result.successful, result.reason) == (False, "Trying to set a read-only parameter: controller_id.")
    assert node.get_parameter("controller_id").value == 0 and live.config.controller_id == 0 and applied == []


def test_a_live_parameter_changes_through_the_service_and_is_applied_at_once(live_irrigation: Any) -> None:
    node, live, applied, remote = live_irrigation
    assert remote.set("flow_rate", 2.5).successful
    assert [c.flow_rate for c in applied] == [2.5] and live.config is applied[-1]
    result = remote.set("flow_rate", 3)  # `ros2 param set /irrigation flow_rate 3` sends an INTEGER
    assert (result.successful, result.reason) == (True, "")
    assert applied[-1].flow_rate == 3.0 and type(applied[-1].flow_rate) is float
    stored = node.get_parameter("flow_rate")
    assert (stored.type_, stored.value) == (Parameter.Type.DOUBLE, 3.0)
    assert remote.set("bed_shares", [0, 1, 1, 1]).successful
    assert applied[-1].bed_shares == (0.0, 1.0, 1.0, 1.0)
    assert applied[-1] == IrrigationNodeSample(flow_rate=3.0, bed_shares=(0.0, 1.0, 1.0, 1.0))


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("flow_rate", 500.0, "Parameter flow_rate out of range Min: 0.1, Max: 50.0, value: 500.0"),
    ("flow_rate", 0, "Parameter flow_rate out of range Min: 0.1, Max: 50.0, value: 0.0"),
    ("flow_rate", "fast", "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'"),
    ("bed_shares", [0.0, 0.0, 0.0, 0.0], "bed_shares: at least one share must be > 0, got [0, 0, 0, 0]"),
    ("bed_shares", [1.0, -1.0, 1.0, 1.0], "bed_shares[1]: must be a number >= 0, got -1.0"),
    ("bed_shares", [1.0], "bed_shares: must be a list of 4 numbers, each >= 0, got 1 items: [1]"),
])
def test_a_refused_live_change_says_why_and_changes_nothing(live_irrigation: Any, name: str, value: Any,
                                                            reason: str) -> None:
    node, live, applied, remote = live_irrigation
    before = node.get_parameter(name).value
    result = remote.set(name, value)
    assert (result.successful, result.reason) == (False, reason)
    assert node.get_parameter(name).value == before and live.config == IrrigationNodeSample() and applied == []


def test_live_thresholds_with_cross_field_rules(make_node: Callable[..., Node], context: Context) -> None:
    node = make_node("live_house")
    applied: list[GreenhouseNodeSample] = []
    live = LiveParameters.declare(node, GreenhouseNodeSample(), applied.append)
    client = make_node("house_client")
    executor = SingleThreadedExecutor(context=context)
    for n in (node, client):
        executor.add_node(n)
    try:
        remote = _Remote(executor, client, node)
        assert remote.set("site", "/x").reason == "Trying to set a read-only parameter: site."
        assert remote.set("dew_margin", 0.0).reason == "dew_margin: must be a number > 0, got 0.0"
        assert remote.set("max_run_s", 50.0).successful
        assert applied[-1].frost.max_run_s == 50.0
        assert remote.set("confirm_s", 55.0).reason == "max_run_s: must exceed confirm_s (55), got 50"
        assert live.config.frost.confirm_s == 2.0 and len(applied) == 1
        result = remote.set_atomically(max_run_s=100.0, confirm_s=55.0)  # together they are fine
        assert (result.successful, result.reason) == (True, "")
        assert len(applied) == 2 and (applied[-1].frost.confirm_s, applied[-1].frost.max_run_s) == (55.0, 100.0)
        assert remote.set_atomically(alarm_repeat_s=1.0, confirm_s=0.1).reason == \
            "Parameter confirm_s out of range Min: 0.5, Max: 90.0, value: 0.1"
        assert live.config.alarm_repeat_s == 5.0
        # the node's own set_parameters goes through the same checks
        (own,) = node.set_parameters([Parameter("confirm_s", value=101)])
        assert own.reason == "Parameter confirm_s out of range Min: 0.5, Max: 90.0, value: 101.0"
        (own,) = node.set_parameters([Parameter("confirm_s", value=7)])
        assert own.successful and live.config.frost.confirm_s == 7.0
    finally:
        executor.shutdown()


def test_parameters_of_other_configs_are_left_to_their_owners(make_node: Callable[..., Node]) -> None:
    node = make_node("two")
    irrigations: list[IrrigationNodeSample] = []
    houses: list[GreenhouseNodeSample] = []
    irr = LiveParameters.declare(node, IrrigationNodeSample(), irrigations.append, prefix="irr.")
    house = LiveParameters.declare(node, GreenhouseNodeSample(), houses.append, prefix="gh.")
    node.declare_parameter("unrelated", 1)
    assert node.set_parameters([Parameter("unrelated", value=2)])[0].successful
    assert node.set_parameters([Parameter("irr.flow_rate", value=4)])[0].successful
    assert node.set_parameters([Parameter("gh.confirm_s", value=4.0)])[0].successful
    assert [s.flow_rate for s in irrigations] == [4.0] and [s.frost.confirm_s for s in houses] == [4.0]
    assert irr.config.flow_rate == 4.0 and house.config.frost.confirm_s == 4.0
    assert node.set_parameters([Parameter("gh.max_run_s", value=1.0)])[0].reason == \
        "gh.max_run_s: must exceed confirm_s (4), got 1"


# Generated params files and tables ----------------------------------------------------------------------


@dataclass(frozen=True)
class _NestedNode:
    rate: float = setting(1e-6, "Tiny rate", unit="1/s", range=(0.0, 1.0), live=True)
    heater: HeaterSample = group(lambda: HeaterSample(max_minutes=3), "The heater")

    def __post_init__(self) -> None:
        validate(self)


def test_parameters_yaml_is_a_commented_params_file_that_ros_reads_back(make_node: Callable[..., Node],
                                                                        context: Context, tmp_path: Path) -> None:
    house_config = GreenhouseNodeSample(site="north", misting=GreenhouseNodeSample().misting)
    irrigation_config = IrrigationNodeSample(controller_id=4, flow_rate=2.5, valve_names=("north:=v1",),
                                             bed_shares=(1.0, 2.0, 0.0, 1e-7))
    nested = _NestedNode()
    names = {"house": f"house_yaml_{TAG}", "irrigation": f"irrigation_yaml_{TAG}", "nested": f"nested_yaml_{TAG}"}
    text = parameters_yaml({names["house"]: house_config, names["irrigation"]: [irrigation_config],
                            names["nested"]: nested}, header="Generated for a test.")
    lines = text.splitlines()
    assert lines[:3] == ["# Generated for a test.", f"/**/{names['house']}:", "  ros__parameters:"]
    assert "    # Frost guard acts once the air stays below freezing this long [s]; in [0.5, 90]; live" in lines
    assert lines[lines.index("    confirm_s: 2.0") - 1].endswith("; live")
    assert lines[lines.index('    site: "north"') - 1] == \
        "    # Name of the greenhouse; empty = the host name; start-up only"
    assert "    bed_shares: [1.0, 2.0, 0.0, 1.0e-07]" in lines
    assert "    rate: 1.0e-06" in lines
    assert "    # The heater" in lines and "    heater:" in lines and "      max_minutes: 3" in lines
    assert not any("serial:" in line for line in lines[lines.index("    heater:"):])  # derived
    assert "    # valve_names: []  (empty by default: ROS cannot type an empty list)" not in lines
    assert max(len(line) for line in lines) <= 120
    loaded = yaml.safe_load(text)  # launch and PyYAML read floats as floats (1e-06 alone would be a string)
    assert loaded[f"/**/{names['nested']}"]["ros__parameters"]["rate"] == 1e-6
    assert loaded[f"/**/{names['irrigation']}"]["ros__parameters"]["bed_shares"][3] == 1e-7

    path = tmp_path / "params.yaml"
    path.write_text(text, encoding="utf-8")
    for key, config in (("house", house_config), ("irrigation", irrigation_config), ("nested", nested)):
        for namespace in ("/", "/robot2"):  # the file applies to the node in any namespace (launch, -r __ns:=)
            node = Node(names[key], namespace=namespace, context=context,
                        cli_args=["--ros-args", "--params-file", str(path)])
            try:
                assert declare_config(node, type(config)()) == config, (key, namespace)
            finally:
                node.destroy_node()
    assert "    # valve_names: []  (empty by default: ROS cannot type an empty list)" in \
        parameters_yaml({"irrigation": IrrigationNodeSample()}).splitlines()


@dataclass(frozen=True)
class _Valves:
    names: tuple[str, ...] = setting((), "Valve names")
    open_s: float = setting(2.0, "Opening time", unit="s", range=(0.0, 60.0))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class _NestedLists:
    valves: _Valves = group(_Valves, "The valves")
    beds: tuple[str, ...] = setting((), "Bed names")

    def __post_init__(self) -> None:
        validate(self)


def test_generated_parameters_reads_a_generated_file_back_with_its_commented_empty_lists() -> None:
    text = parameters_yaml({"irrigation": IrrigationNodeSample(), "nested": _NestedLists()})
    irrigation = generated_parameters(text, "irrigation")
    assert set(irrigation) == set(ros_parameters(IrrigationNodeSample))
    assert irrigation["valve_names"] == [] and irrigation["retry_minutes"] == [2, 5]
    values = generated_parameters(text, "nested")
    assert values == {"valves.names": [], "valves.open_s": 2.0, "beds": []}
    assert set(values) == set(ros_parameters(_NestedLists))
    with pytest.raises(KeyError):
        generated_parameters(text, "house")


def test_parameters_markdown_and_text_tables() -> None:
    table = parameters_markdown(GreenhouseNodeSample()).splitlines()
    assert table[:2] == ["| parameter | default | range | live | meaning |", "|---|---|---|---|---|"]
    assert "| `confirm_s` | `2.0` s | in [0.5, 90] | yes | Frost guard acts once the air stays below freezing this " \
           "long |" in table
    assert '| `site` | `""` |  | start-up | Name of the greenhouse; empty = the host name |' in table
    assert len(table) == 2 + len(ros_parameters(GreenhouseNodeSample))
    assert "| `dew_margin` | `0.004` kg/kg | > 0 | yes |" in parameters_markdown(GreenhouseNodeSample())
    text = parameters_text(IrrigationNodeSample()).splitlines()
    assert text[0] == "  controller_id" and all(line.startswith("      ") for line in text[1:3])
    assert " ".join(line.strip() for line in text[1:3]) == \
        "Bus address of the valve controller on the greenhouse's field bus; in [0, 65535]; start-up only; default 0"


def test_the_command_line_prints_and_checks_generated_files(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    spec = "config_samples:GreenhouseNodeSample@greenhouse"
    other = "config_samples:IrrigationNodeSample@irrigation"
    assert main(["yaml", spec, other]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# Generated from the config classes by: python -m robocap_msgs_py.parameters yaml "
                           f"{spec} {other}\n# Edit the settings in the code")
    assert "\n/**/greenhouse:\n  ros__parameters:\n" in text and "\n/**/irrigation:\n" in text
    shipped = tmp_path / "robocap_params.yaml"
    shipped.write_text(text, encoding="utf-8")
    assert main(["yaml", spec, other, "--check", str(shipped)]) == 0
    shipped.write_text(text.replace("confirm_s: 2.0", "confirm_s: 3.0"), encoding="utf-8")
    assert main(["yaml", spec, other, "--check", str(shipped)]) == 1
    err = capsys.readouterr().err
    assert "-    confirm_s: 3.0\n+    confirm_s: 2.0\n" in err
    assert err.endswith(f"error: {shipped}: out of date; regenerate it with `make params` (or this command with "
                        "--write instead of --check)\n")
    assert main(["yaml", spec, other, "--write", str(shipped)]) == 0
    assert shipped.read_text(encoding="utf-8") == text
    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- BEGIN generated house: make params -->\nold\n<!-- END generated house -->\nrest\n")
    block = ["markdown", "config_samples:GreenhouseNodeSample", "--block", "house"]
    assert main([*block, "--check", str(readme)]) == 1
    capsys.readouterr()
    assert main([*block, "--write", str(readme)]) == 0
    assert readme.read_text() == ("# x\n<!-- BEGIN generated house: make params -->\n"
                                  f"{parameters_markdown(GreenhouseNodeSample())}<!-- END generated house -->\nrest\n")
    assert main([*block, "--check", str(readme)]) == 0
    with pytest.raises(SystemExit):
        main(["markdown", "config_samples:GreenhouseNodeSample", "--block", "other", "--check", str(readme)])
    assert "block other: needs one line" in capsys.readouterr().err
    assert main(["markdown", "config_samples:GreenhouseNodeSample"]) == 0
    assert capsys.readouterr().out == parameters_markdown(GreenhouseNodeSample())
    for argv, line in [
        (["yaml", "config_samples:GreenhouseNodeSample"],
         "config_samples:GreenhouseNodeSample: expected MODULE:CLASS@NODE"),
        (["markdown", "no_such_module_here:X"], "no_such_module_here:X: cannot import no_such_module_here"),
        (["markdown", "config_samples:Nope"], "config_samples:Nope: config_samples has no config dataclass Nope"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        assert capsys.readouterr().err.startswith("error: " + line)
