"""The launch file, checked without `launch` (not on PyPI): it is loaded with a small stand-in for the few launch and
launch_ros classes it uses, which records what it builds, and its OpaqueFunction is called with the arguments'
values as `ros2 launch` would. What is checked is real: every parameter argument reaches a parameter that its nodes
declare, with that parameter's type, and only when given; every topic argument remaps a sensor topic of the
simulator and the segmenter; bad values are refused naming the argument; the executables and params files it names
are installed, and the params files apply to the nodes in the launch file's namespace."""

from __future__ import annotations

import importlib.util
import logging
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from ament_index_python.packages import get_package_prefix, get_package_share_directory

from robocap_captioner.node import CaptionerNodeConfig
from robocap_msgs_py import topics
from robocap_msgs_py.config import check_value, get_path
from robocap_msgs_py.parameters import flatten_parameters, ros_parameters
from robocap_segmenter.node import SegmenterNodeConfig
from robocap_sim.node import SimNodeConfig

CONFIGS: dict[str, type] = {"robocap_sim": SimNodeConfig, "robocap_segmenter": SegmenterNodeConfig,
                            "robocap_captioner": CaptionerNodeConfig}
SENSOR_TOPICS = {topics.JOINT_STATES, topics.HAND_CAMERA_IMAGE, topics.HAND_CAMERA_COMPRESSED, topics.ODOMETRY,
                 topics.BASE_VELOCITY}


@dataclass
class Recorded:
    """What one stand-in class was built with."""

    kind: str
    args: tuple[Any, ...]
    kwargs: dict[str, Any] = field(default_factory=dict)


def _recorder(kind: str) -> type:
    class Stand(Recorded):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(kind, args, kwargs)

    Stand.__name__ = kind
    return Stand


@dataclass
class Launch:
    """The launch file's description, built with the stand-ins."""

    module: types.ModuleType
    entities: list[Recorded]

    @property
    def arguments(self) -> dict[str, dict[str, Any]]:
        """Declared arguments: name -> DeclareLaunchArgument's keyword arguments."""
        return {a.args[0]: a.kwargs for a in self.entities if a.kind == "DeclareLaunchArgument"}

    def nodes(self, **given: str) -> dict[str, Recorded]:
        """The nodes `ros2 launch ... NAME:=VALUE ...` starts (the other arguments at their defaults), by name."""
        unknown = set(given) - set(self.arguments)
        assert not unknown, f"not launch arguments: {unknown}"
        values = {name: kwargs["default_value"] for name, kwargs in self.arguments.items()} | given
        (opaque,) = [a for a in self.entities if a.kind == "OpaqueFunction"]
        built = opaque.kwargs["function"](types.SimpleNamespace(launch_configurations=values))
        assert all(n.kind == "Node" for n in built)
        return {n.kwargs["name"]: n for n in built}


@pytest.fixture
def launch(monkeypatch: pytest.MonkeyPatch) -> Launch:
    """The launch file's generate_launch_description(), built with the stand-in classes."""
    names = {"launch": ["LaunchContext", "LaunchDescription"],
             "launch.actions": ["DeclareLaunchArgument", "OpaqueFunction"], "launch.logging": [], "launch_ros": [],
             "launch_ros.actions": ["Node"]}
    for module_name, classes in names.items():
        module = types.ModuleType(module_name)
        for cls in classes:
            setattr(module, cls, _recorder(cls))
        monkeypatch.setitem(sys.modules, module_name, module)
    sys.modules["launch.logging"].get_logger = lambda name: logging.getLogger(f"launch.{name}")  # type: ignore[attr-defined]
    path = Path(get_package_share_directory("robocap_captioner")) / "launch" / "robocap.launch.py"
    spec = importlib.util.spec_from_file_location("robocap_launch_under_test", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    built = module.generate_launch_description()
    assert built.kind == "LaunchDescription"
    return Launch(module, list(built.args[0]))


def _overrides(node: Recorded) -> dict[str, Any]:
    """The parameters a node gets from the launch file itself (its last, dict entry)."""
    dicts = [entry for entry in node.kwargs["parameters"] if isinstance(entry, dict)]
    assert len(dicts) == 1 and node.kwargs["parameters"][-1] is dicts[0], "one dict of overrides, applied last"
    return dicts[0]


def _as_text(value: Any) -> str:
    """A parameter value as a user writes it on the command line."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def test_every_argument_is_described_and_left_empty_sets_nothing(launch: Launch) -> None:
    arguments = launch.arguments
    assert {"namespace", "sim", "params_file", "seed", "num_actions", "speed_factor", "model", "use_boundary_topic",
            "intake_poll_period_s", "twist_source", "image_transport", "beam_size", "joint_states_topic",
            "image_topic", "compressed_image_topic", "odom_topic", "base_velocity_topic"} <= set(arguments)
    assert all(kwargs.get("description") for kwargs in arguments.values())
    nodes = launch.nodes()
    assert sorted(nodes) == sorted(CONFIGS)
    assert _overrides(nodes["robocap_sim"]) == launch.module.SIM_FIXED
    assert _overrides(nodes["robocap_segmenter"]) == _overrides(nodes["robocap_captioner"]) == {}
    assert all(node.kwargs["remappings"] == [] for node in nodes.values())


PARAMETER_ARGUMENTS = ["seed", "num_actions", "speed_factor", "model", "use_boundary_topic", "intake_poll_period_s",
                       "twist_source", "image_transport", "beam_size"]


def test_every_parameter_argument_is_tested_and_shows_its_installed_value(launch: Launch) -> None:
    assert [a[0] for a in launch.module.PARAMETER_ARGUMENTS] == PARAMETER_ARGUMENTS
    assert "(installed: 5)" in launch.arguments["beam_size"]["description"]
    assert "(installed: twist)" in launch.arguments["twist_source"]["description"]
    assert "(installed: empty)" in launch.arguments["model"]["description"]


@pytest.mark.parametrize("argument", PARAMETER_ARGUMENTS)
def test_a_given_parameter_argument_reaches_a_declared_parameter_of_its_type(launch: Launch, argument: str) -> None:
    (_, targets, kind, _), = [a for a in launch.module.PARAMETER_ARGUMENTS if a[0] == argument]
    for name in targets:
        info = ros_parameters(CONFIGS[name])[argument]
        assert kind is info.kind.base, f"{name}.{argument}: launch types it {kind}, the node {info.kind.base}"
    # (the node's own default, written as a user would, comes back as the parameter's value and type; an empty
    # string would mean "not given": the model argument gets a directory name instead)
    default = get_path(CONFIGS[targets[0]](), ros_parameters(CONFIGS[targets[0]])[argument].path)
    default = "models/mine" if default == "" else default
    nodes = launch.nodes(**{argument: _as_text(default)})
    for name, node in nodes.items():
        overrides = _overrides(node)
        if name not in targets:
            assert argument not in overrides
            continue
        info = ros_parameters(CONFIGS[name])[argument]
        assert type(overrides[argument]) is info.kind.base and overrides[argument] == default
        check_value(info.path, overrides[argument], info.type, info.spec)


def test_parameter_arguments_take_the_values_given(launch: Launch) -> None:
    nodes = launch.nodes(seed="3", speed_factor="2", intake_poll_period_s="0.1", twist_source="odometry",
                         use_boundary_topic="False", model="models/123")
    assert _overrides(nodes["robocap_sim"]) == {**launch.module.SIM_FIXED, "seed": 3, "speed_factor": 2.0}
    assert _overrides(nodes["robocap_segmenter"]) == {"intake_poll_period_s": 0.1, "twist_source": "odometry",
                                                      "use_boundary_topic": False, "model": "models/123"}
    assert _overrides(nodes["robocap_captioner"]) == {"model": "models/123"}
    # (numbers as float() and int() read them, booleans as launch's IfCondition does)
    nodes = launch.nodes(speed_factor="5e-1", seed="012", use_boundary_topic="1", sim="0")
    assert "robocap_sim" not in nodes
    assert _overrides(nodes["robocap_segmenter"]) == {"use_boundary_topic": True}
    assert _overrides(launch.nodes(speed_factor="5e-1", seed="012")["robocap_sim"]) == {
        **launch.module.SIM_FIXED, "seed": 12, "speed_factor": 0.5}


@pytest.mark.parametrize(("argument", "value", "expected"), [
    ("seed", "1.5", "expected an integer"), ("seed", "true", "expected an integer"),
    ("speed_factor", "fast", "expected a number"), ("speed_factor", "nan", "expected a number"),
    ("use_boundary_topic", "yes", "expected true or false"), ("sim", "on", "expected true or false"),
    ("params_file", "/nonexistent/robot.yaml", "cannot read it")])
def test_a_bad_value_is_refused_naming_the_argument(launch: Launch, argument: str, value: str,
                                                     expected: str) -> None:
    with pytest.raises(ValueError, match=rf"launch argument {argument}:=.*{expected}"):
        launch.nodes(**{argument: value})


def test_topic_arguments_remap_the_simulators_and_the_segmenters_sensor_topics(launch: Launch) -> None:
    remapped = {name: topic for name, topic in launch.module.TOPIC_ARGUMENTS}
    assert set(remapped.values()) == SENSOR_TOPICS
    given = {name: f"/my_robot/{name}" for name in remapped}
    nodes = launch.nodes(**given)
    expected = sorted((topic, given[name]) for name, topic in remapped.items())
    assert sorted(nodes["robocap_sim"].kwargs["remappings"]) == expected
    assert sorted(nodes["robocap_segmenter"].kwargs["remappings"]) == expected
    assert nodes["robocap_captioner"].kwargs["remappings"] == []
    only = launch.nodes(odom_topic="/odom")
    assert only["robocap_segmenter"].kwargs["remappings"] == [(topics.ODOMETRY, "/odom")]
    camera = launch.nodes(image_topic="/camera/color/image_raw")  # (its compressed stream: image_transport's name)
    assert camera["robocap_segmenter"].kwargs["remappings"] == sorted([
        (topics.HAND_CAMERA_IMAGE, "/camera/color/image_raw"),
        (topics.HAND_CAMERA_COMPRESSED, "/camera/color/image_raw/compressed")])


def test_a_params_file_is_read_after_the_installed_one_and_before_the_arguments(
        launch: Launch, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = tmp_path / "my_robot.yaml"
    robot.write_text("/**/robocap_segmenter:\n  ros__parameters:\n    joint_sampling: hold\n"
                     "    joint_map: ['lift:=arm_lift_joint']\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # (a relative path is the launching shell's, given to the nodes absolute)
    nodes = launch.nodes(params_file="my_robot.yaml", sim="false", twist_source="odometry")
    assert sorted(nodes) == ["robocap_captioner", "robocap_segmenter"]
    for node in nodes.values():
        files = [entry for entry in node.kwargs["parameters"] if isinstance(entry, str)]
        assert len(files) == 2 and files[1] == str(robot)
        assert node.kwargs["parameters"].index(files[1]) == len(node.kwargs["parameters"]) - 2
    monkeypatch.setenv("HOME", str(tmp_path))
    assert launch.nodes(params_file="~/my_robot.yaml")["robocap_segmenter"].kwargs["parameters"][1] == str(robot)


@pytest.mark.parametrize(("text", "expected"), [
    ("robocap_segmenter:\n  ros__parameters:\n    twist_source: odometry\n", "use /\\*\\*/robocap_segmenter"),
    ("/**/segmenter:\n  ros__parameters:\n    twist_source: odometry\n", "applies to no robocap node"),
    ("/**/robocap_segmenter:\n  twist_source: odometry\n", "has no ros__parameters mapping"),
    ("- twist_source\n", "expected sections")])
def test_a_params_file_that_would_set_nothing_is_refused(launch: Launch, tmp_path: Path, text: str,
                                                         expected: str) -> None:
    robot = tmp_path / "my_robot.yaml"
    robot.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=rf"launch argument params_file:=.*{expected}"):
        launch.nodes(params_file=str(robot))


def test_a_params_file_name_no_node_declares_is_warned_about(launch: Launch, tmp_path: Path,
                                                             caplog: pytest.LogCaptureFixture) -> None:
    robot = tmp_path / "my_robot.yaml"
    robot.write_text("/**/robocap_segmenter:\n  ros__parameters:\n    twist_sorce: odometry\n"
                     "    max_image_age_s: 0.6\n/robot/robocap_captioner:\n  ros__parameters:\n    beam_size: 3\n"
                     "/**:\n  ros__parameters:\n    use_sim_tim: true\n/**/robocap_sim:\n  ros__parameters:\n"
                     "    use_sim_time: false\n    robot_like:\n      seed: 3\n", encoding="utf-8")
    with caplog.at_level(logging.WARNING):
        launch.nodes(params_file=str(robot))
    warned = sorted(r.getMessage().split(": ", 1)[1] for r in caplog.records)
    assert warned == ["/** sets 'use_sim_tim', which no node there declares (ignored); did you mean 'use_sim_time'?",
                      "/**/robocap_segmenter sets 'twist_sorce', which no node there declares (ignored); did you mean "
                      "'twist_source'?"]


def test_the_simulator_is_needed_only_with_sim_true(launch: Launch, monkeypatch: pytest.MonkeyPatch) -> None:
    real = launch.module.get_package_share_directory

    def without_sim(package: str) -> str:
        if package == "robocap_sim":
            raise launch.module.PackageNotFoundError(package)
        return str(real(package))

    monkeypatch.setattr(launch.module, "get_package_share_directory", without_sim)
    assert sorted(launch.nodes(sim="false")) == ["robocap_captioner", "robocap_segmenter"]
    with pytest.raises(ValueError, match=r"robocap_sim is not installed.*sim:=false"):
        launch.nodes()


def test_the_executables_and_params_files_it_names_are_installed(launch: Launch) -> None:
    for node in launch.nodes().values():
        package, executable = node.kwargs["package"], node.kwargs["executable"]
        assert (Path(get_package_prefix(package)) / "lib" / package / executable).is_file(), (package, executable)
        files = [entry for entry in node.kwargs["parameters"] if isinstance(entry, str)]
        assert files, f"{node.kwargs['name']} reads no params file"
        for path in files:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
            # a bare node name would apply only in the root namespace, never in the launch file's /robot
            key = f"/**/{node.kwargs['name']}"
            assert key in data, f"{path} has no {key} section (keys: {sorted(data)})"
            assert set(flatten_parameters(data[key]["ros__parameters"])) <= set(
                ros_parameters(CONFIGS[node.kwargs["name"]]))


def test_the_simulator_waits_for_the_graph(launch: Launch) -> None:
    fixed = _overrides(launch.nodes()["robocap_sim"])
    assert fixed["wait_for_subscribers"] >= 1 and fixed["wait_for_captioner"] is True


def _effective(node: Recorded, name: str, config: type) -> Any:
    """The value a launched node gets for parameter `name`: its fixed overrides, else its params files, else the
    code's default."""
    value = getattr(config(), name, None)
    for entry in node.kwargs["parameters"]:
        if isinstance(entry, str):
            section = yaml.safe_load(Path(entry).read_text(encoding="utf-8")).get(f"/**/{node.kwargs['name']}", {})
            value = flatten_parameters(section.get("ros__parameters", {})).get(name, value)
        elif name in entry:
            value = entry[name]
    return value


def test_the_simulator_holds_still_longer_than_the_segmenters_hold_time(launch: Launch) -> None:
    """Even a segmenter without an end-pose model, which needs a hold time of stillness to know no action is open,
    captions the first action."""
    nodes = launch.nodes()
    start_still = _effective(nodes["robocap_sim"], "start_still_s", SimNodeConfig)
    hold = _effective(nodes["robocap_segmenter"], "hold_time_s", SegmenterNodeConfig)
    if hold is None:
        hold = get_path(SegmenterNodeConfig(), "boundary.hold_time_s")
    assert isinstance(start_still, float) and start_still > hold
    assert _effective(nodes["robocap_sim"], "publish_boundaries", SimNodeConfig) is True


def test_the_namespace_argument_defaults_to_the_nodes_own_namespace(launch: Launch) -> None:
    """`ros2 run` (no namespace given) and the launch file's default put the graph in the same namespace, and the
    nodes' topics are relative, so the argument moves the whole graph (namespace:=/robot2 for a second robot)."""
    assert launch.arguments["namespace"]["default_value"] == topics.DEFAULT_NAMESPACE == "/robot"
    topics.check_namespace(launch.arguments["namespace"]["default_value"])
    assert {n.kwargs["namespace"] for n in launch.nodes().values()} == {"/robot"}
    assert {n.kwargs["namespace"] for n in launch.nodes(namespace="/robot2").values()} == {"/robot2"}
    names = [getattr(topics, n) for n in dir(topics) if n.isupper() and n != "DEFAULT_NAMESPACE"]
    assert [n for n in names if n.startswith("/")] == [topics.DIAGNOSTICS]
    assert topics.resolve(topics.CAPTION) == "/robot/caption"
    assert topics.resolve(topics.CAPTION, "/robot2") == "/robot2/caption"
