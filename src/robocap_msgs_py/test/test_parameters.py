"""robocap_msgs_py.parameters with a real rclpy: descriptors, overrides (an integer for a float too), one-line
errors, read-only and live parameters through the parameter service, and the generated params YAML / tables."""

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from config_samples import CAESample, SegmenterNodeSample, SimNodeSample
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
    seg = make_node("seg")
    assert declare_config(seg, SegmenterNodeSample()) == SegmenterNodeSample()
    hold = seg.describe_parameter("hold_time_s")
    assert hold.description == "Still this long (stamp time) after the last motion: the action has ended [s]; " \
                               "in [0.1, 60]"
    assert (hold.type, hold.read_only) == (ParameterType.PARAMETER_DOUBLE, False)
    assert [(r.from_value, r.to_value, r.step) for r in hold.floating_point_range] == [(0.1, 60.0, 0.0)]
    model = seg.describe_parameter("model")
    assert (model.type, model.read_only, model.additional_constraints) == (ParameterType.PARAMETER_STRING, True, "")
    window = seg.describe_parameter("reorder_window_s")  # open lower end: checked by the config
    assert not window.floating_point_range and window.additional_constraints == "in (0, 60]"
    frames = seg.describe_parameter("min_action_frames")
    assert not frames.integer_range and frames.additional_constraints == ">= 1"
    assert seg.describe_parameter("use_boundary_topic").type == ParameterType.PARAMETER_BOOL

    sim = make_node("sim")
    assert declare_config(sim, SimNodeSample()) == SimNodeSample()
    seed = sim.describe_parameter("seed")
    assert [(r.from_value, r.to_value, r.step) for r in seed.integer_range] == [(0, 2**31 - 1, 0)]
    retries = sim.describe_parameter("retries")
    assert (retries.type, retries.additional_constraints) == (ParameterType.PARAMETER_INTEGER_ARRAY,
                                                              "each item in [1, 10]")
    assert list(sim.get_parameter("retries").value) == [1, 2]
    assert sim.describe_parameter("action_mix").type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert sim.describe_parameter("topic_map").type == ParameterType.PARAMETER_STRING_ARRAY
    assert not sim.has_parameter("internal_hz")  # ros=False


def test_overrides_are_read_back_an_integer_for_a_float_too(make_node: Callable[..., Node]) -> None:
    sim = make_node("sim", "-p", "speed_factor:=2", "-p", "seed:=7", "-p", "action_mix:=[1, 0, 0, 0, 2]",
                    "-p", "topic_map:=['/a:=/b']", "-p", "retries:=[3]", "-p", "frame_id:=cam")
    config = declare_config(sim, SimNodeSample())
    assert config == SimNodeSample(speed_factor=2.0, seed=7, action_mix=(1.0, 0.0, 0.0, 0.0, 2.0),
                                   topic_map=("/a:=/b",), retries=(3,), frame_id="cam")
    assert type(config.speed_factor) is float
    stored = sim.get_parameter("speed_factor")
    assert (stored.type_, stored.value) == (Parameter.Type.DOUBLE, 2.0)  # stored as the double it means
    assert sim.get_parameter("action_mix").type_ == Parameter.Type.DOUBLE_ARRAY
    assert sim.describe_parameter("speed_factor").read_only is False
    seg = make_node("seg", "-p", "hold_time_s:=5", "-p", "clock_jump_s:=20.5", "-p", "model:=/tmp/b")
    config_seg = declare_config(seg, SegmenterNodeSample())
    assert (config_seg.boundary.hold_time_s, config_seg.assembly.clock_jump_s, config_seg.model) == \
        (5.0, 20.5, "/tmp/b")


@pytest.mark.parametrize(("cls", "override", "line"), [
    (SimNodeSample, "speed_factor:=0", "speed_factor: must be a number in [0.01, 1000], got 0.0"),  # int, range
    (SimNodeSample, "speed_factor:=5000.0", "speed_factor: must be a number in [0.01, 1000], got 5000.0"),
    (SimNodeSample, "speed_factor:=fast", "speed_factor: must be a number in [0.01, 1000], got 'fast'"),
    (SimNodeSample, "seed:=-1", "seed: must be an integer in [0, 2147483647], got -1"),
    (SimNodeSample, "seed:=1.5", "seed: must be an integer in [0, 2147483647], got 1.5"),
    (SimNodeSample, "seed:=true", "seed: must be an integer in [0, 2147483647], got True"),
    (SimNodeSample, "frame_id:=3", "frame_id: must be a string, got 3"),
    (SimNodeSample, "action_mix:=[1.0, 2.0]", "action_mix: must be a list of 5 numbers, each >= 0, got 2 items: "
                                              "[1, 2]"),
    (SimNodeSample, "action_mix:=[0, 0, 0, 0, 0]", "action_mix: at least one weight must be > 0, got [0, 0, 0, 0, 0]"),
    (SimNodeSample, "retries:=[0]", "retries[0]: must be an integer in [1, 10], got 0"),
    (SegmenterNodeSample, "reorder_window_s:=0.0", "reorder_window_s: must be a number in (0, 60], got 0.0"),
    (SegmenterNodeSample, "clock_jump_s:=0.5", "clock_jump_s: must be larger than reorder_window_s (1), got 0.5"),
    (SegmenterNodeSample, "max_action_s:=2", "max_action_s: must exceed hold_time_s (3), got 2"),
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
        node = Node(f"sim_main_{TAG}")
        try:
            declare_config(node, SimNodeSample())
        except BaseException:
            node.destroy_node()
            raise
        return node

    assert run_node("robocap_sim", make, run=lambda node: None,
                    args=["--ros-args", "-p", "speed_factor:=-1.0"]) == 2
    assert capsys.readouterr().err == "robocap_sim: invalid parameter: speed_factor: must be a number in " \
                                      "[0.01, 1000], got -1.0\n"


@dataclass(frozen=True)
class _Maybe:
    k: int | None = setting(3, "Classes", none_means="elbow")


@dataclass(frozen=True)
class _Clash:
    seed: int = setting(0, "Seed")
    other: "_Seeded" = group(lambda: _Seeded(), "other", flatten=True)


@dataclass(frozen=True)
class _Seeded:
    seed: int = setting(1, "Another seed")


def test_fields_that_cannot_be_parameters_are_refused(make_node: Callable[..., Node]) -> None:
    with pytest.raises(TypeError, match=r"_Maybe.k: an Optional field has no ROS parameter type; declare it with "
                                        r"ros=False"):
        declare_config(make_node("opt"), _Maybe())
    with pytest.raises(TypeError, match=r"seed and other.seed are both the ROS parameter 'seed'"):
        ros_parameters(_Clash)


def test_a_prefix_puts_a_config_under_a_namespace(make_node: Callable[..., Node]) -> None:
    node = make_node("pre", "-p", "sim.seed:=5")
    assert declare_config(node, SimNodeSample(), prefix="sim.") == SimNodeSample(seed=5)
    assert node.has_parameter("sim.speed_factor") and not node.has_parameter("speed_factor")
    assert descriptor(fields_of(SimNodeSample)[0], prefix="sim.").name == "sim.seed"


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
def live_sim(make_node: Callable[..., Node], context: Context) -> Iterator[tuple[Node, LiveParameters[Any],
                                                                                  list[Any], _Remote]]:
    node = make_node("live_sim")
    applied: list[SimNodeSample] = []
    live = LiveParameters.declare(node, SimNodeSample(), applied.append)
    executor = SingleThreadedExecutor(context=context)
    client = make_node("param_client")
    for n in (node, client):
        executor.add_node(n)
    yield node, live, applied, _Remote(executor, client, node)
    executor.shutdown()


def test_a_start_up_parameter_is_refused_by_the_service_as_read_only(live_sim: Any) -> None:
    node, live, applied, remote = live_sim
    result = remote.set("seed", 3)
    assert (result.successful, result.reason) == (False, "Trying to set a read-only parameter: seed.")
    assert node.get_parameter("seed").value == 0 and live.config.seed == 0 and applied == []


def test_a_live_parameter_changes_through_the_service_and_is_applied_at_once(live_sim: Any) -> None:
    node, live, applied, remote = live_sim
    assert remote.set("speed_factor", 2.5).successful
    assert [c.speed_factor for c in applied] == [2.5] and live.config is applied[-1]
    result = remote.set("speed_factor", 3)  # `ros2 param set /robocap_sim speed_factor 3` sends an INTEGER
    assert (result.successful, result.reason) == (True, "")
    assert applied[-1].speed_factor == 3.0 and type(applied[-1].speed_factor) is float
    stored = node.get_parameter("speed_factor")
    assert (stored.type_, stored.value) == (Parameter.Type.DOUBLE, 3.0)
    assert remote.set("action_mix", [0, 1, 1, 1, 1]).successful
    assert applied[-1].action_mix == (0.0, 1.0, 1.0, 1.0, 1.0)
    assert applied[-1] == SimNodeSample(speed_factor=3.0, action_mix=(0.0, 1.0, 1.0, 1.0, 1.0))


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("speed_factor", 5000.0, "Parameter speed_factor out of range Min: 0.01, Max: 1000.0, value: 5000.0"),
    ("speed_factor", 0, "Parameter speed_factor out of range Min: 0.01, Max: 1000.0, value: 0.0"),
    ("speed_factor", "fast", "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'"),
    ("action_mix", [0.0, 0.0, 0.0, 0.0, 0.0], "action_mix: at least one weight must be > 0, got [0, 0, 0, 0, 0]"),
    ("action_mix", [1.0, -1.0, 1.0, 1.0, 1.0], "action_mix[1]: must be a number >= 0, got -1.0"),
    ("action_mix", [1.0], "action_mix: must be a list of 5 numbers, each >= 0, got 1 items: [1]"),
])
def test_a_refused_live_change_says_why_and_changes_nothing(live_sim: Any, name: str, value: Any,
                                                            reason: str) -> None:
    node, live, applied, remote = live_sim
    before = node.get_parameter(name).value
    result = remote.set(name, value)
    assert (result.successful, result.reason) == (False, reason)
    assert node.get_parameter(name).value == before and live.config == SimNodeSample() and applied == []


def test_live_segmenter_thresholds_with_cross_field_rules(make_node: Callable[..., Node], context: Context) -> None:
    node = make_node("live_seg")
    applied: list[SegmenterNodeSample] = []
    live = LiveParameters.declare(node, SegmenterNodeSample(), applied.append)
    client = make_node("seg_client")
    executor = SingleThreadedExecutor(context=context)
    for n in (node, client):
        executor.add_node(n)
    try:
        remote = _Remote(executor, client, node)
        assert remote.set("model", "/x").reason == "Trying to set a read-only parameter: model."
        assert remote.set("joint_tolerance", 0.0).reason == "joint_tolerance: must be a number > 0, got 0.0"
        assert remote.set("max_action_s", 50.0).successful
        assert applied[-1].boundary.max_action_s == 50.0
        assert remote.set("hold_time_s", 55.0).reason == "max_action_s: must exceed hold_time_s (55), got 50"
        assert live.config.boundary.hold_time_s == 3.0 and len(applied) == 1
        result = remote.set_atomically(max_action_s=100.0, hold_time_s=55.0)  # together they are fine
        assert (result.successful, result.reason) == (True, "")
        assert len(applied) == 2 and (applied[-1].boundary.hold_time_s, applied[-1].boundary.max_action_s) == \
            (55.0, 100.0)
        assert remote.set_atomically(warn_throttle_s=1.0, hold_time_s=0.01).reason == \
            "Parameter hold_time_s out of range Min: 0.1, Max: 60.0, value: 0.01"
        assert live.config.warn_throttle_s == 5.0
        # the node's own set_parameters goes through the same checks
        (own,) = node.set_parameters([Parameter("hold_time_s", value=101)])
        assert own.reason == "Parameter hold_time_s out of range Min: 0.1, Max: 60.0, value: 101.0"
        (own,) = node.set_parameters([Parameter("hold_time_s", value=7)])
        assert own.successful and live.config.boundary.hold_time_s == 7.0
    finally:
        executor.shutdown()


def test_parameters_of_other_configs_are_left_to_their_owners(make_node: Callable[..., Node]) -> None:
    node = make_node("two")
    sims: list[SimNodeSample] = []
    segs: list[SegmenterNodeSample] = []
    sim = LiveParameters.declare(node, SimNodeSample(), sims.append, prefix="sim.")
    seg = LiveParameters.declare(node, SegmenterNodeSample(), segs.append, prefix="seg.")
    node.declare_parameter("unrelated", 1)
    assert node.set_parameters([Parameter("unrelated", value=2)])[0].successful
    assert node.set_parameters([Parameter("sim.speed_factor", value=4)])[0].successful
    assert node.set_parameters([Parameter("seg.hold_time_s", value=4.0)])[0].successful
    assert [s.speed_factor for s in sims] == [4.0] and [s.boundary.hold_time_s for s in segs] == [4.0]
    assert sim.config.speed_factor == 4.0 and seg.config.boundary.hold_time_s == 4.0
    assert node.set_parameters([Parameter("seg.max_action_s", value=1.0)])[0].reason == \
        "seg.max_action_s: must exceed hold_time_s (4), got 1"


# Generated params files and tables ----------------------------------------------------------------------


@dataclass(frozen=True)
class _NestedNode:
    rate: float = setting(1e-6, "Tiny rate", unit="1/s", range=(0.0, 1.0), live=True)
    cae: CAESample = group(lambda: CAESample(epochs=3), "The autoencoder")

    def __post_init__(self) -> None:
        validate(self)


def test_parameters_yaml_is_a_commented_params_file_that_ros_reads_back(make_node: Callable[..., Node],
                                                                        context: Context, tmp_path: Path) -> None:
    seg_config = SegmenterNodeSample(model="/m", assembly=SegmenterNodeSample().assembly)
    sim_config = SimNodeSample(seed=4, speed_factor=2.5, topic_map=("/a:=/b",), action_mix=(1.0, 2.0, 0.0, 0.0, 1e-7))
    nested = _NestedNode()
    names = {"seg": f"seg_yaml_{TAG}", "sim": f"sim_yaml_{TAG}", "nested": f"nested_yaml_{TAG}"}
    text = parameters_yaml({names["seg"]: seg_config, names["sim"]: [sim_config], names["nested"]: nested},
                           header="Generated for a test.")
    lines = text.splitlines()
    assert lines[:3] == ["# Generated for a test.", f"/**/{names['seg']}:", "  ros__parameters:"]
    assert "    # Still this long (stamp time) after the last motion: the action has ended [s]; in [0.1, 60]; live" \
        in lines
    assert lines[lines.index("    hold_time_s: 3.0") - 1].endswith("; live")
    assert lines[lines.index('    model: "/m"') - 1] == \
        "    # Model bundle directory; empty = the default bundle shipped with robocap_captioner; start-up only"
    assert "    action_mix: [1.0, 2.0, 0.0, 0.0, 1.0e-07]" in lines
    assert "    rate: 1.0e-06" in lines
    assert "    # The autoencoder" in lines and "    cae:" in lines and "      epochs: 3" in lines
    assert not any("seed:" in line for line in lines[lines.index("    cae:"):])  # derived
    assert "    # topic_map: []  (empty by default: ROS cannot type an empty list)" not in lines
    assert max(len(line) for line in lines) <= 120
    loaded = yaml.safe_load(text)  # launch and PyYAML read floats as floats (1e-06 alone would be a string)
    assert loaded[f"/**/{names['nested']}"]["ros__parameters"]["rate"] == 1e-6
    assert loaded[f"/**/{names['sim']}"]["ros__parameters"]["action_mix"][4] == 1e-7

    path = tmp_path / "params.yaml"
    path.write_text(text, encoding="utf-8")
    for key, config in (("seg", seg_config), ("sim", sim_config), ("nested", nested)):
        for namespace in ("/", "/robot2"):  # the file applies to the node in any namespace (launch, -r __ns:=)
            node = Node(names[key], namespace=namespace, context=context,
                        cli_args=["--ros-args", "--params-file", str(path)])
            try:
                assert declare_config(node, type(config)()) == config, (key, namespace)
            finally:
                node.destroy_node()
    assert "    # topic_map: []  (empty by default: ROS cannot type an empty list)" in \
        parameters_yaml({"sim": SimNodeSample()}).splitlines()


def test_parameters_markdown_and_text_tables() -> None:
    table = parameters_markdown(SegmenterNodeSample()).splitlines()
    assert table[:2] == ["| parameter | default | range | live | meaning |", "|---|---|---|---|---|"]
    assert "| `hold_time_s` | `3.0` s | in [0.1, 60] | yes | Still this long (stamp time) after the last motion: " \
           "the action has ended |" in table
    assert '| `model` | `""` |  | start-up | Model bundle directory; empty = the default bundle shipped with ' \
           'robocap_captioner |' in table
    assert len(table) == 2 + len(ros_parameters(SegmenterNodeSample))
    assert "| `joint_tolerance` | `0.002` rad or m | > 0 | yes |" in parameters_markdown(SegmenterNodeSample())
    text = parameters_text(SimNodeSample()).splitlines()
    assert text[0] == "  seed" and all(line.startswith("      ") for line in text[1:3])
    assert " ".join(line.strip() for line in text[1:3]) == \
        "Seed of the world layout and of every action drawn; in [0, 2147483647]; start-up only; default 0"


def test_the_command_line_prints_and_checks_generated_files(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    spec = "config_samples:SegmenterNodeSample@robocap_segmenter"
    assert main(["yaml", spec, "config_samples:SimNodeSample@robocap_sim"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# Generated from the config classes by: python -m robocap_msgs_py.parameters yaml "
                           f"{spec} config_samples:SimNodeSample@robocap_sim\n# Edit the settings in the code")
    assert "\n/**/robocap_segmenter:\n  ros__parameters:\n" in text and "\n/**/robocap_sim:\n" in text
    shipped = tmp_path / "robocap_params.yaml"
    shipped.write_text(text, encoding="utf-8")
    assert main(["yaml", spec, "config_samples:SimNodeSample@robocap_sim", "--check", str(shipped)]) == 0
    shipped.write_text(text.replace("hold_time_s: 3.0", "hold_time_s: 2.0"), encoding="utf-8")
    assert main(["yaml", spec, "config_samples:SimNodeSample@robocap_sim", "--check", str(shipped)]) == 1
    err = capsys.readouterr().err
    assert "-    hold_time_s: 2.0\n+    hold_time_s: 3.0\n" in err
    assert err.endswith(f"error: {shipped}: out of date; regenerate it with `make params` (or this command with "
                        "--write instead of --check)\n")
    assert main(["yaml", spec, "config_samples:SimNodeSample@robocap_sim", "--write", str(shipped)]) == 0
    assert shipped.read_text(encoding="utf-8") == text
    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- BEGIN generated seg: make params -->\nold\n<!-- END generated seg -->\nrest\n")
    block = ["markdown", "config_samples:SegmenterNodeSample", "--block", "seg"]
    assert main([*block, "--check", str(readme)]) == 1
    capsys.readouterr()
    assert main([*block, "--write", str(readme)]) == 0
    assert readme.read_text() == ("# x\n<!-- BEGIN generated seg: make params -->\n"
                                  f"{parameters_markdown(SegmenterNodeSample())}<!-- END generated seg -->\nrest\n")
    assert main([*block, "--check", str(readme)]) == 0
    with pytest.raises(SystemExit):
        main(["markdown", "config_samples:SegmenterNodeSample", "--block", "other", "--check", str(readme)])
    assert "block other: needs one line" in capsys.readouterr().err
    assert main(["markdown", "config_samples:SegmenterNodeSample"]) == 0
    assert capsys.readouterr().out == parameters_markdown(SegmenterNodeSample())
    for argv, line in [
        (["yaml", "config_samples:SegmenterNodeSample"],
         "config_samples:SegmenterNodeSample: expected MODULE:CLASS@NODE"),
        (["markdown", "no_such_module_here:X"], "no_such_module_here:X: cannot import no_such_module_here"),
        (["markdown", "config_samples:Nope"], "config_samples:Nope: config_samples has no config dataclass Nope"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        assert capsys.readouterr().err.startswith("error: " + line)
